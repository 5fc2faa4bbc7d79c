"""Accuracy at the default settings: every regional volume within 0.3% of a converged one, on regular
surfaces and on triangulations as real files have them (anisotropic, jittered, fan-capped valves, open
in two patches). The converged reference is half fTetWild's default edge length, fully optimised,
refined once (benchmarks/bench_accuracy.py compares it with a quarter-edge mesh and prints the table of
the README for more surfaces and settings)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rv_parcellation.core.inputs.phantom import irregular_variants, make_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import DEFAULT_MESH, REFINED_REFERENCE_MESH

TARGET = 0.003
PHANTOM_CASES = ["phantom", "phantom, anisotropic", "phantom, jittered", "phantom, open two patches"]


@pytest.fixture(scope="module")
def variants():
    return irregular_variants(make_phantom(resolution=30))


def regional(vertices, faces, landmarks, settings) -> np.ndarray:
    result = parcellate(vertices, faces, landmarks, mesh_settings=settings)
    return np.array([result.volumes_ml[r] for r in REGIONS])


def assert_accurate(vertices, faces, spec):
    surface = prepare_surface(vertices, faces, spec)
    reference = regional(surface.vertices_mm, surface.faces, surface.landmarks, REFINED_REFERENCE_MESH)
    default = regional(surface.vertices_mm, surface.faces, surface.landmarks, DEFAULT_MESH)
    error = default / reference - 1
    print(f"regional error vs converged: {np.round(100 * error, 3).tolist()} %")
    assert np.abs(error).max() <= TARGET


@pytest.mark.parametrize("name", PHANTOM_CASES)
def test_default_mesh_is_within_a_third_of_a_percent_on_the_phantoms(variants, name):
    assert_accurate(*variants[name])


@pytest.mark.parametrize("fan_capped", [False, True])
def test_default_mesh_is_within_a_third_of_a_percent_on_the_shared_tomtec_frame(shared_data, fan_capped):
    folder = shared_data / "tomtec_synthetic"
    mesh = read_mesh(folder / "synthetic_ed.vtk")
    faces = mesh.faces
    if fan_capped:  # valves open, then capped by the repair with fans of long thin triangles
        keep = np.ones(len(faces), dtype=bool)
        keep[json.loads((folder / "landmarks.json").read_text())["valve_faces"]] = False
        faces = faces[keep]
    assert_accurate(mesh.vertices_mm, faces, "auto" if fan_capped else "tomtec")
