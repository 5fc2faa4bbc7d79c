"""Heat-method distances (the paper's alternative to exact geodesics): accuracy, convergence, the option."""
from __future__ import annotations

import json

import numpy as np
import pytest
from support.shapes import uv_sphere

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_phantom
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.parcellation.geodesics import landmark_distances, surface_distances
from rv_parcellation.core.parcellation.heat_distances import heat_distance_mm


def test_heat_distance_on_a_sphere_is_the_great_circle_distance():
    v, f = uv_sphere(30.0, 96, 48)
    heat = heat_distance_mm(v, f, [np.array([0])])[0]
    exact = 30.0 * np.arccos(np.clip(v[:, 2] / 30.0, -1, 1))
    assert heat[0] == 0.0
    assert np.mean(np.abs(heat - exact)[1:] / exact[1:]) < 2e-3
    assert np.abs(heat - exact).max() < 0.1  # mm, on a 60 mm sphere


def test_heat_distances_approach_the_exact_geodesics_as_the_mesh_is_refined():
    phantom = make_phantom(resolution=24)
    errors = []
    for level in (0, 1):
        p = subdivide_phantom(phantom, level)
        exact = landmark_distances(p.ed_vertices_mm, p.faces, p.landmarks).as_columns()
        heat = surface_distances(p.ed_vertices_mm, p.faces, p.landmarks, "heat").as_columns()
        errors.append(np.abs(heat - exact).mean() / exact.mean())
    assert errors[0] < 0.03 and errors[1] < 0.7 * errors[0]
    with pytest.raises(OptionError, match="use geodesic or heat"):
        surface_distances(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, "dijkstra")


def test_rvparc_parcellate_with_heat_distances(tmp_path, capsys):
    phantom = make_phantom(resolution=24)
    mesh = tmp_path / "ed.vtk"
    write_vtk_polydata(mesh, phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    volumes = {}
    for method in ("geodesic", "heat"):
        out = tmp_path / method
        assert main(["parcellate", str(mesh), "--landmarks", str(tmp_path / "lm.json"), "--distances", method,
                     "--out", str(out)]) == 0
        summary = json.loads((out / "result.json").read_text())
        assert summary["distances"] == method
        volumes[method] = np.array([summary["frames"][0][f"{r}_ml"] for r in ("inlet", "outflow", "apical")])
    capsys.readouterr()
    assert volumes["heat"].sum() == pytest.approx(volumes["geodesic"].sum(), rel=2e-3)
    np.testing.assert_allclose(volumes["heat"], volumes["geodesic"], rtol=0.08)
    assert not np.allclose(volumes["heat"], volumes["geodesic"], rtol=1e-4)  # another method, other regions
