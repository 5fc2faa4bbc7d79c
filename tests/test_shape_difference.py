"""Shape differences (METHOD.md §11): Dice, node-to-surface and node-to-node distances, meeting points, compare."""
from __future__ import annotations

import json

import numpy as np
import pytest
from support.shapes import equator_landmarks, uv_sphere, write_phantom_pair

from rv_parcellation.core.cli import main
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import read_mesh, write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.mesh.surface_meshing import jitter_tangentially
from rv_parcellation.core.parcellation.geodesics import landmark_distances
from rv_parcellation.core.reproducibility.shape_difference import (
    dice,
    meeting_points,
    node_to_surface_mm,
    shape_difference,
)


def test_dice_of_a_surface_with_itself_is_one():
    phantom = make_phantom(resolution=24)
    v, f = phantom.ed_vertices_mm, phantom.faces
    assert dice(v, f, v, f) == pytest.approx(1.0, abs=1e-9)
    v, f = uv_sphere(20.0, 48, 24)
    v = jitter_tangentially(v, f, 0.2, seed=1)
    assert dice(v, f, v + [0.0, 0.0, 0.0], f) == pytest.approx(1.0, abs=1e-9)


def test_dice_of_concentric_and_of_offset_spheres_is_analytic():
    r, big = 25.0, 30.0
    small = uv_sphere(r, 192, 96)
    large = uv_sphere(big, 150, 76)  # another tessellation: the ratio is not exact by construction
    assert dice(*small, *large) == pytest.approx(2 * r**3 / (r**3 + big**3), rel=1e-3)
    d = 12.0  # two equal spheres 12 mm apart: the lens volume π (4r + d)(2r − d)² / 12
    a = uv_sphere(r, 192, 96)
    b = (a[0] + [d, 0.0, 0.0], a[1])
    lens = np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    assert dice(*a, *b) == pytest.approx(lens / (4 / 3 * np.pi * r**3), rel=1e-3)


def test_node_to_surface_distance_of_a_copy_moved_along_its_normals():
    v, f = uv_sphere(30.0, 192, 96)
    moved = v * (31.0 / 30.0)  # every vertex 1 mm out along the sphere's normal
    np.testing.assert_allclose(node_to_surface_mm(moved, v, f), 1.0, atol=1e-3)
    difference = shape_difference(v, f, moved, f)
    assert difference.node_to_node_mean_mm == pytest.approx(1.0, abs=1e-12)
    assert difference.volume_difference_percent == pytest.approx(100 * ((31 / 30) ** 3 - 1), rel=1e-9)
    assert shape_difference(v, f, *uv_sphere(31.0, 48, 24)).node_to_node_mean_mm is None  # other topology


def test_the_regions_meet_at_the_poles_of_a_sphere_with_three_equatorial_landmarks():
    v, f = uv_sphere(30.0, 48, 24)
    distances = landmark_distances(v, f, equator_landmarks(48, 24)).as_columns()
    points = meeting_points(v, f, distances)
    assert len(points) == 2
    poles = np.sort(points[:, 2])
    np.testing.assert_allclose(poles, [-30.0, 30.0], atol=0.5)
    for p in points:  # on the surface, where the three distances are equal
        assert np.linalg.norm(p[:2]) < 1.0


def test_rvparc_compare_writes_the_figures_and_the_distance_map(tmp_path, capsys):
    phantom = make_phantom(resolution=24)
    a, b, lm = write_phantom_pair(tmp_path, phantom)
    out = tmp_path / "out"
    status = main(["compare", str(a), str(b), "--landmarks", str(lm), "--out", str(out)])
    printed, err = capsys.readouterr()
    assert status == 0, err
    assert "Dice" in printed
    document = json.loads((out / "compare.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == sorted(document["files"])
    assert 0.3 < document["dice"] < 0.9 and document["volume_difference_ml"] < 0
    regional = document["regional_volumes"]
    assert sum(regional[r]["difference_ml"] for r in regional) == pytest.approx(
        document["volume_difference_ml"], rel=0.01)
    assert len(document["meeting_points_mm"]["displacement_mm"]) == len(document["meeting_points_mm"]["a"])
    mesh = read_mesh(out / "compare.vtk")
    expected = node_to_surface_mm(phantom.ed_vertices_mm, phantom.es_vertices_mm, phantom.faces)
    np.testing.assert_allclose(mesh.point_data["distance_to_b_mm"], expected, atol=1e-9)
    assert document["node_to_surface_mm"]["a_to_b_max"] == pytest.approx(expected.max(), rel=1e-9)
    assert (out / "compare.png").read_bytes()[:4] == b"\x89PNG"
    # A's regions as rvparc parcellate measures them (refined until the estimate is met), not on the unrefined
    # single-frame mesh (0.35% apart on HC 30's ED frame, where parcellate's estimate was 0.02-0.07%)
    from rv_parcellation.core.parcellation.cycle import parcellate_surface

    alone = parcellate_surface(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks).volumes_ml
    for region in ("inlet", "outflow", "apical"):
        assert regional[region]["a_ml"] == pytest.approx(alone[region], rel=1e-9), region
    assert main(["compare", str(a), str(tmp_path / "missing.vtk")]) == 2
    assert "missing.vtk" in capsys.readouterr().err


def test_compare_align_undoes_a_rigid_motion_by_the_landmarks(tmp_path):
    from support.shapes import rotation

    from rv_parcellation.core.jobs.compare_job import run_compare

    phantom = make_phantom(resolution=20)
    a, b = tmp_path / "a.vtk", tmp_path / "b.vtk"
    write_vtk_polydata(a, phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(b, phantom.ed_vertices_mm @ rotation((0.3, 0.9, -0.5)).T + [4.0, -2.0, 7.0], phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    plain = run_compare(a, b, landmarks=str(tmp_path / "lm.json")).document
    aligned = run_compare(a, b, landmarks=str(tmp_path / "lm.json"), align=True).document
    assert plain["dice"] < 0.9 and aligned["aligned"]
    assert aligned["dice"] == pytest.approx(1.0, abs=1e-9) and aligned["node_to_node_mean_mm"] < 1e-9


def test_compare_with_es_frames_gives_the_regional_ef_of_both_and_their_difference(tmp_path, capsys):
    from rv_parcellation.core.errors import OptionError
    from rv_parcellation.core.jobs.compare_job import run_compare
    from rv_parcellation.core.parcellation.cycle import parcellate_ed_es

    phantom = make_phantom(resolution=20)
    a_ed, a_es, lm = write_phantom_pair(tmp_path, phantom)
    b_ed, b_es = tmp_path / "b_ed.vtk", tmp_path / "b_es.vtk"  # B: the same beat 1.1 times larger
    write_vtk_polydata(b_ed, 1.1 * phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(b_es, 1.1 * phantom.es_vertices_mm, phantom.faces)
    document = run_compare(a_ed, b_ed, landmarks=str(lm), es_a=a_es, es_b=b_es).document
    reference = parcellate_ed_es(phantom.ed_vertices_mm, phantom.es_vertices_mm, phantom.faces,
                                 phantom.landmarks).ejection_fraction_percent
    ef = document["regional_ef"]
    assert sorted(ef) == sorted(reference)
    for region, figures in ef.items():
        assert figures["a_percent"] == pytest.approx(reference[region], abs=0.5), region  # fTetWild's spread
        assert figures["difference_points"] == pytest.approx(figures["b_percent"] - figures["a_percent"], abs=1e-12)
        assert abs(figures["difference_points"]) < 0.5, region  # EF does not change with the size
    for region, volumes in document["regional_volumes"].items():
        assert volumes["b_ml"] == pytest.approx(1.1**3 * volumes["a_ml"], rel=5e-3), region
    assert run_compare(a_ed, b_ed, landmarks=str(lm)).document["regional_ef"] is None  # no ES: no EF
    with pytest.raises(OptionError, match="remesh"):
        run_compare(a_ed, b_ed, landmarks=str(lm), es_b=b_es, remesh_mm=3.0)
    assert main(["compare", str(a_ed), str(b_ed), "--es-a", str(a_es), "--es-b", str(b_es), "--landmarks",
                 str(lm)]) == 0
    assert "EF" in capsys.readouterr().out


def test_compare_refuses_one_file_of_vertex_numbers_for_two_topologies(tmp_path, capsys):
    """A's landmark numbers name other places on a B meshed differently: refused, not a confident figure."""
    a_phantom, b_phantom = make_phantom(resolution=20), make_phantom(resolution=24)
    a, _, lm = write_phantom_pair(tmp_path, a_phantom)
    b = tmp_path / "b.vtk"
    write_vtk_polydata(b, b_phantom.ed_vertices_mm, b_phantom.faces)
    assert max(max(getattr(a_phantom.landmarks, k)) for k in ("apex", "tricuspid", "pulmonary")) < len(
        b_phantom.ed_vertices_mm)  # every number is a vertex of B too: only the topology tells
    assert main(["compare", str(a), str(b), "--landmarks", str(lm)]) == 2
    assert "meshed differently" in capsys.readouterr().err
    # given as points, the same sets fit both meshes
    points = {k: {"points_mm": a_phantom.ed_vertices_mm[getattr(a_phantom.landmarks, k)].tolist()}
              for k in ("apex", "tricuspid", "pulmonary")}
    (tmp_path / "points.json").write_text(json.dumps(points))
    assert main(["compare", str(a), str(b), "--landmarks", str(tmp_path / "points.json")]) == 0, capsys.readouterr().err


def test_a_saved_landmarks_file_with_its_vertex_count_is_refused_on_another_mesh(tmp_path):
    from rv_parcellation.core.errors import LandmarkError
    from rv_parcellation.core.landmarks import load_landmarks_json

    phantom = make_phantom(resolution=20)
    path = save_landmarks_json(tmp_path / "lm.json", phantom.landmarks, len(phantom.ed_vertices_mm))
    assert json.loads(path.read_text())["n_vertices"] == len(phantom.ed_vertices_mm)
    load_landmarks_json(path, n_vertices=len(phantom.ed_vertices_mm))
    with pytest.raises(LandmarkError, match="topology"):
        load_landmarks_json(path, n_vertices=len(phantom.ed_vertices_mm) + 1)
