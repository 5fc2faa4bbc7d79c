"""Tests of core/sidebar/distance_maps.py: distances on the input numbering, nearest regions, colours."""
from __future__ import annotations

import numpy as np
import pytest
from support.shapes import equator_landmarks, uv_sphere

from rv_parcellation.core.errors import LandmarkError, OptionError
from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
from rv_parcellation.core.inputs.prepare import prepare_surface, valve_faces_after_repair
from rv_parcellation.core.landmarks import Landmarks
from rv_parcellation.core.mesh.repair import to_input_numbering
from rv_parcellation.core.parcellation.geodesics import surface_distances
from rv_parcellation.core.sidebar.distance_maps import (
    LINE_SHADE,
    distance_maps,
    landmarks_in_input_numbering,
    region_colours,
)

PALETTE = {"inlet": (0.0, 0.0, 1.0, 1.0), "outflow": (1.0, 0.5, 0.0, 1.0), "apical": (0.0, 1.0, 0.0, 1.0)}


def test_a_closed_surface_gets_cores_surface_distances_and_the_argmin_region():
    vertices, faces = uv_sphere(30.0, 24, 12)
    landmarks = equator_landmarks(24, 12)
    maps = distance_maps(vertices, faces, landmarks)
    reference = surface_distances(vertices, faces, landmarks)
    np.testing.assert_allclose(maps.as_columns(), reference.as_columns(), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(maps.nearest, np.argmin(reference.as_columns(), axis=1))
    assert maps.nearest[landmarks.tricuspid[0]] == 0 and maps.nearest[landmarks.pulmonary[0]] == 1
    assert maps.nearest[landmarks.apex[0]] == 2
    assert 0.30 < np.mean(maps.nearest == 2) < 0.37  # three landmarks 120 degrees apart: thirds
    assert maps.report and maps.report[-1].startswith("landmarks: given")


def test_an_open_two_patch_surface_gets_the_distances_of_its_repaired_surface_at_each_input_vertex():
    vertices, faces = open_two_patch_export(make_phantom())
    auto = prepare_surface(vertices, faces, "auto")
    given, lost = landmarks_in_input_numbering(auto.landmarks, auto.repair.vertex_map)
    assert len(lost) == 2 and "cap centres" in lost[0]  # tricuspid and pulmonary lose their cap centre
    assert given.apex.size >= 1 and given.tricuspid.size > 10
    # Each seam vertex has a twin: both are in the set.
    vertex_map = auto.repair.vertex_map
    centres = {hole.centre_vertex for hole in auto.repair.holes}
    assert set(vertex_map[given.tricuspid]) == set(auto.landmarks.tricuspid) - centres
    maps = distance_maps(vertices, faces, given)
    prepared = prepare_surface(vertices, faces, given)
    reference = surface_distances(prepared.vertices_mm, prepared.faces, prepared.landmarks).as_columns()
    np.testing.assert_allclose(maps.as_columns(), reference[vertex_map], rtol=0, atol=1e-9)
    assert any(line.startswith("capped an open boundary loop") for line in maps.report)
    np.testing.assert_array_equal(maps.tricuspid_mm[given.tricuspid], 0.0)


def test_values_of_dropped_vertices_are_filled():
    values = np.array([[1.0, 2.0], [3.0, 4.0]])
    out = to_input_numbering(values, np.array([1, -1, 0]))
    np.testing.assert_array_equal(out[[0, 2]], [[3.0, 4.0], [1.0, 2.0]])
    assert np.all(np.isnan(out[1]))


def test_landmarks_that_do_not_fit_are_refused():
    vertices, faces = uv_sphere(30.0, 24, 12)
    bad = Landmarks(np.array([0]), np.array([0]), np.array([5]))
    with pytest.raises(LandmarkError, match="share vertices"):
        distance_maps(vertices, faces, bad)


def test_colours_are_the_nearest_regions_darkened_on_iso_lines_and_borders():
    vertices, faces = uv_sphere(30.0, 48, 24)
    maps = distance_maps(vertices, faces, equator_landmarks(48, 24))
    colours = region_colours(maps, PALETTE, iso_spacing_mm=10.0, line_width_mm=1.0)
    assert colours.shape == (len(vertices), 4) and np.all(colours[:, 3] == 1.0)
    expected = np.array([PALETTE[r] for r in ("inlet", "outflow", "apical")])[maps.nearest]
    darkened = ~np.all(np.isclose(colours, expected), axis=1)
    np.testing.assert_allclose(colours[darkened, :3], LINE_SHADE * expected[darkened, :3])
    nearest = np.min(maps.as_columns(), axis=1)
    assert 0.05 < darkened.mean() < 0.5
    on_iso = np.abs(nearest - 10.0 * np.round(nearest / 10.0)) < 1.0
    assert np.all(darkened[on_iso & (nearest > 1.0)])
    plain = region_colours(maps, PALETTE, iso_spacing_mm=0.0, line_width_mm=0.0)
    np.testing.assert_allclose(plain, expected)
    with pytest.raises(OptionError):
        region_colours(maps, PALETTE, iso_spacing_mm=-1.0)


def test_the_inputs_valve_faces_are_carried_through_the_repair():
    repaired = np.array([False, False, False, True])
    input_valve = np.array([True, False, True, False])
    out = valve_faces_after_repair(repaired, input_valve, np.array([2, 0, -1, 1]))
    np.testing.assert_array_equal(out, [False, False, True, True])
    np.testing.assert_array_equal(valve_faces_after_repair(repaired, None, np.arange(4)), repaired)
