"""Tests of core/sidebar/mesh_landmarks.py: landmarks found on a mesh as the user has it, in its own numbering."""
from __future__ import annotations

import numpy as np
import pytest
from support.shapes import uv_sphere

from rv_parcellation.core.errors import LandmarkError
from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.landmarks import LANDMARK_NAMES, landmarks_preset
from rv_parcellation.core.sidebar.mesh_landmarks import find_landmarks


def test_a_closed_repaired_beat_is_opened_along_its_valve_caps_and_gets_the_detection_of_the_open_surface():
    vertices, faces = open_two_patch_export(make_phantom())
    prepared = prepare_surface(vertices, faces, "auto")  # what the importer's object holds
    found = find_landmarks(prepared.vertices_mm, prepared.faces, prepared.valve_faces)
    for name in LANDMARK_NAMES:
        np.testing.assert_array_equal(getattr(found.landmarks, name), np.sort(getattr(prepared.landmarks, name)))
    assert found.report[0].startswith("the mesh is closed: opened along its")
    with pytest.raises(LandmarkError, match="cannot choose landmarks automatically"):
        find_landmarks(prepared.vertices_mm, prepared.faces)  # closed and no valve faces: nothing to go by


def test_an_open_surface_gets_its_annulus_vertices_and_both_copies_of_seam_vertices():
    vertices, faces = open_two_patch_export(make_phantom())
    prepared = prepare_surface(vertices, faces, "auto")
    found = find_landmarks(vertices, faces)
    vertex_map = prepared.repair.vertex_map
    centres = {hole.centre_vertex for hole in prepared.repair.holes}
    for name in ("tricuspid", "pulmonary"):
        members = getattr(found.landmarks, name)
        assert set(vertex_map[members]) == set(getattr(prepared.landmarks, name)) - centres
        assert np.array_equal(members, np.flatnonzero(np.isin(vertex_map, getattr(prepared.landmarks, name))))
    assert sum("cap centres" in line for line in found.report) == 2


def test_the_tomtec_topology_gets_its_preset(shared_data):
    mesh = read_mesh(shared_data / "tomtec_synthetic" / "synthetic_ed.vtk")
    found = find_landmarks(mesh.vertices_mm, mesh.faces)
    preset = landmarks_preset("tomtec_rv_938", n_vertices=len(mesh.vertices_mm))
    for name in LANDMARK_NAMES:
        np.testing.assert_array_equal(getattr(found.landmarks, name), np.sort(getattr(preset, name)))
    assert found.report[-2:] == ["landmarks: preset tomtec_rv_938", "valves: 171 faces whose vertices are all among "
                                 "the 116 valve vertices of the landmarks are valve, not myocardium"]


def test_a_closed_sphere_without_valves_is_refused():
    vertices, faces = uv_sphere(30.0, 12, 6)
    with pytest.raises(LandmarkError):
        find_landmarks(vertices, faces, np.zeros(len(faces), dtype=bool))
