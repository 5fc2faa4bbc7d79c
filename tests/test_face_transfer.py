"""core.face_transfer (prepared faces -> input polygons, colours) and core.beat_preparation (a beat from arrays)."""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.errors import FrameError
from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.inputs.sequence import load_sequence
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.outputs.figure import REGION_RGB, VALVE_RGB
from rv_parcellation.core.sidebar.beat_preparation import prepare_beat
from rv_parcellation.core.sidebar.face_transfer import (
    NO_FACE,
    diverging_rgba,
    face_regions,
    polygon_faces,
    region_rgba,
    symmetric_limit,
    take_faces,
)


def test_each_polygon_takes_the_prepared_face_of_its_largest_kept_triangle():
    # Two quads (0, 1) and a triangle (2), triangulated; the repair dropped triangle 3 and reordered the rest.
    vertices = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [3, 0, 0], [3, 1, 0]], dtype=float)
    triangles = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2], [2, 5, 3]])
    vertices[3] = [0, 3, 0]  # triangle 1 (0, 2, 3) is now the larger one of quad 0
    triangle_polygon = np.array([0, 0, 1, 1, 2])
    face_map = np.array([7, 4, 5, -1, 2])
    faces = polygon_faces(face_map, triangle_polygon, vertices, triangles, 4)
    np.testing.assert_array_equal(faces, [4, 5, 2, NO_FACE])  # polygon 3 has no triangle
    values = np.arange(8.0) * 10
    np.testing.assert_array_equal(take_faces(values, faces, np.nan)[:3], [40.0, 50.0, 20.0])
    assert np.isnan(take_faces(values, faces, np.nan)[3])
    vectors = np.arange(24.0).reshape(8, 3)
    np.testing.assert_array_equal(take_faces(vectors, faces, 0.0)[0], vectors[4])
    with pytest.raises(FrameError, match="same triangles"):
        polygon_faces(face_map[:3], triangle_polygon, vertices, triangles, 4)
    with pytest.raises(FrameError, match="outside"):
        polygon_faces(face_map, triangle_polygon, vertices, triangles, 2)


def test_an_open_surface_maps_every_input_triangle_to_its_repaired_face():
    vertices, faces = open_two_patch_export(make_phantom(resolution=16))
    prepared = prepare_surface(vertices, faces)
    mapped = polygon_faces(prepared.repair.face_map, np.arange(len(faces)), vertices, faces, len(faces))
    np.testing.assert_array_equal(mapped, prepared.repair.face_map)
    kept = mapped != NO_FACE
    # the same triangle (as a vertex set) before and after the repair
    before = np.sort(prepared.repair.vertex_map[faces[kept]], axis=1)
    after = np.sort(prepared.faces[mapped[kept]], axis=1)
    np.testing.assert_array_equal(before, after)


def test_region_and_strain_colours():
    regions = face_regions(np.array([[0.2, 0.7, 0.1], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0], [0.9, 0.1, 0.0]]))
    np.testing.assert_array_equal(regions, [1, 0, 2, 0])
    rgba = region_rgba(np.append(regions, NO_FACE), valve=np.array([False, False, False, True, False]))
    np.testing.assert_allclose(rgba[0, :3], np.array(REGION_RGB["outflow"]) / 255)
    np.testing.assert_allclose(rgba[2, :3], np.array(REGION_RGB["apical"]) / 255)
    np.testing.assert_allclose(rgba[3:, :3], np.tile(np.array(VALVE_RGB) / 255, (2, 1)))
    assert (rgba[:, 3] == 1).all()

    values = np.array([-0.2, -0.1, 0.0, 0.1, 0.4, np.nan, 0.05])
    colours = diverging_rgba(values, 0.2, valve=np.array([0, 0, 0, 0, 0, 0, 1], dtype=bool))
    np.testing.assert_allclose(colours[2, :3], 1.0)  # white at zero
    np.testing.assert_allclose(colours[0, :3], [0.13, 0.40, 0.67])  # -limit: blue
    np.testing.assert_allclose(colours[4, :3], [0.70, 0.09, 0.17])  # beyond +limit: clipped red
    np.testing.assert_allclose(colours[1, :3], 0.5 * (colours[0, :3] + 1.0))  # linear
    np.testing.assert_allclose(colours[5:, :3], np.tile(np.array(VALVE_RGB) / 255, (2, 1)))
    assert symmetric_limit(np.array([np.nan, *np.linspace(-1, 1, 101)])) == pytest.approx(0.98)
    assert symmetric_limit(np.array([np.nan])) == 1.0
    with pytest.raises(FrameError, match="positive"):
        diverging_rgba(values, 0.0)


def test_a_beat_from_arrays_is_prepared_as_the_same_file_is(shared_data):
    zip_path = shared_data / "tomtec_synthetic" / "synthetic.UCD.data.zip"
    from_file = load_sequence(zip_path)
    raw = np.stack([from_file.frames_mm[0], from_file.frames_mm[1]])
    beat = prepare_beat(raw, from_file.faces, "auto", ed=from_file.ed, es=from_file.es, times_ms=from_file.times_ms)
    sequence = beat.sequence
    np.testing.assert_array_equal(sequence.frames_mm, from_file.frames_mm)
    np.testing.assert_array_equal(sequence.faces, from_file.faces)
    np.testing.assert_array_equal(sequence.valve_faces, from_file.valve_faces)
    for name in ("apex", "tricuspid", "pulmonary"):
        np.testing.assert_array_equal(getattr(sequence.landmarks, name), getattr(from_file.landmarks, name))
    assert (sequence.ed, sequence.es) == (from_file.ed, from_file.es)
    assert sequence.report == ["ED = frame 0 (given)", "ES = frame 1 (given)", *from_file.report[2:]]
    np.testing.assert_array_equal(sequence.times_ms, from_file.times_ms)
    np.testing.assert_array_equal(beat.surface.repair.face_map, np.arange(len(from_file.faces)))

    marked = np.zeros(len(from_file.faces), dtype=bool)
    marked[[3, 7]] = True  # e.g. an earlier repair's caps, which this repair sees as wall
    with_valves = prepare_beat(raw, from_file.faces, "auto", ed=0, es=1, valve_faces=marked).sequence
    np.testing.assert_array_equal(with_valves.valve_faces, from_file.valve_faces | marked)

    # Without ED and ES: the largest and smallest enclosed volume (no header here).
    volumes = [enclosed_volume_ml(f, from_file.faces) for f in raw]
    by_volume = prepare_beat(raw, from_file.faces, "auto").sequence
    assert (by_volume.ed, by_volume.es) == (int(np.argmax(volumes)), int(np.argmin(volumes)))
    assert "largest volume" in by_volume.report[0] and "smallest volume" in by_volume.report[1]
    np.testing.assert_array_equal(by_volume.frames_mm, from_file.frames_mm)
    with pytest.raises(FrameError, match="two or more frames"):
        prepare_beat(raw[:1], from_file.faces)
    with pytest.raises(FrameError, match="same frame|two different"):
        prepare_beat(raw, from_file.faces, ed=0, es=0)
