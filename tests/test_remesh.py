"""Isotropic remeshing (core/mesh/remesh.py), landmark transfer, ``rvparc remesh`` and ``compare --remesh``."""
import json

import numpy as np
import pytest
from support.shapes import uv_sphere

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import LandmarkError, RVParcellationError, SurfaceError
from rv_parcellation.core.inputs.phantom import irregular_variants, make_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.jobs.remesh_job import PAPER_REMESHING, run_remesh
from rv_parcellation.core.landmarks import LANDMARK_NAMES, Landmarks, load_landmarks_json, save_landmarks_json
from rv_parcellation.core.mesh.closest_points import closest_points
from rv_parcellation.core.mesh.remesh import (
    MAX_OUTPUT_VERTICES,
    RemeshError,
    edge_lengths_mm,
    min_angles_deg,
    remesh,
)
from rv_parcellation.core.mesh.surface_checks import check_manifold_edges, check_surface
from rv_parcellation.core.mesh.topology import HalfEdges, boundary_loops, row_keys
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.reproducibility.landmark_transfer import transfer_landmarks


@pytest.fixture(scope="module")
def phantom():
    return make_phantom()


@pytest.fixture(scope="module")
def variants(phantom):
    return irregular_variants(phantom)


def _loops(vertices, faces):
    half = HalfEdges(faces, len(vertices))
    border = half.boundary()
    return boundary_loops(half.tails[border], half.heads[border], len(vertices))


def _check_manifold_oriented(vertices, faces):
    """Manifold edges, consistent windings, no repeated vertex in a face; closed ones meet the full contract."""
    half = HalfEdges(faces, len(vertices))
    check_manifold_edges(vertices, half)
    directed = row_keys(np.column_stack([half.tails, half.heads]))
    assert len(np.unique(directed)) == len(directed)
    assert np.all((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0]))
    assert len(np.unique(faces)) == len(vertices)  # no unused vertex
    if not half.boundary().size:
        check_surface(vertices, faces)


def _distance_to_polyline(points, polyline):
    a, d = polyline, np.roll(polyline, -1, axis=0) - polyline
    t = np.clip(np.einsum("qsk,sk->qs", points[:, None] - a[None], d) / np.einsum("ij,ij->i", d, d), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


@pytest.fixture(scope="module")
def fan_capped(variants):
    """The open export's valve holes capped by the repair: fans of long thin triangles round a centre vertex."""
    v, f, _ = variants["phantom, fan-capped valves"]
    prepared = prepare_surface(v, f)
    return prepared.vertices_mm, prepared.faces, prepared.repair.valve_faces


@pytest.mark.parametrize("name", ["phantom, anisotropic", "phantom, jittered", "fan-capped"])
@pytest.mark.parametrize("edge_mm", [2.0, 3.0])
def test_irregular_inputs_become_isotropic(variants, fan_capped, name, edge_mm):
    v, f, _ = fan_capped if name == "fan-capped" else variants[name]
    result = remesh(v, f, edge_mm)
    lengths = edge_lengths_mm(result.vertices_mm, result.faces)
    assert abs(np.median(lengths) / edge_mm - 1) < 0.10
    assert np.mean((lengths >= 0.5 * edge_mm) & (lengths <= 1.5 * edge_mm)) >= 0.9
    assert result.edge_length_mm["within_half"] >= 0.9
    assert min_angles_deg(result.vertices_mm, result.faces).min() > min_angles_deg(v, f).min()
    assert result.min_angle_deg["output"]["p01"] > max(30.0, result.min_angle_deg["input"]["p01"])
    assert result.max_distance_mm < 0.6 * edge_mm  # the valve rims' creases are cut by about half an edge
    on_original = closest_points(result.vertices_mm, v, f).distance_mm
    assert on_original.max() < 1e-9
    _check_manifold_oriented(result.vertices_mm, result.faces)
    if result.boundary_loops == 0:
        change = enclosed_volume_ml(result.vertices_mm, result.faces) / enclosed_volume_ml(v, f) - 1
        assert abs(change) < 0.002 * edge_mm


def test_an_open_surface_stays_open_and_isotropic(variants):
    v, f, _ = variants["phantom, fan-capped valves"]
    result = remesh(v, f, 2.0)
    assert abs(result.edge_length_mm["median"] / 2.0 - 1) < 0.10 and result.edge_length_mm["within_half"] >= 0.9
    assert result.max_distance_mm < 0.5 * 2.0 and result.boundary_loops == 2
    _check_manifold_oriented(result.vertices_mm, result.faces)


def test_open_boundaries_are_kept_on_the_original_rims(variants):
    v, f, _ = variants["phantom, fan-capped valves"]
    old = _loops(v, f)
    result = remesh(v, f, 2.5)
    new = _loops(result.vertices_mm, result.faces)
    assert len(old) == len(new) == result.boundary_loops == 2
    for loop in new:
        distance = np.min([_distance_to_polyline(result.vertices_mm[loop], v[o]) for o in old], axis=0)
        assert distance.max() < 1e-9
    rim_length = [np.linalg.norm(np.roll(v[o], -1, axis=0) - v[o], axis=1).sum() for o in old]
    for loop, length in zip(sorted(new, key=len), sorted(rim_length)):  # rim vertices about L apart
        assert 0.5 <= length / len(loop) / 2.5 <= 1.5


@pytest.mark.parametrize("edge_mm", [1.5, 3.0, 6.0])
def test_sphere_volume_and_distance(edge_mm):
    radius = 30.0
    v, f = uv_sphere(radius, 192, 96)  # its own volume is within 0.02% of the sphere's
    result = remesh(v, f, edge_mm)
    exact_ml = 4.0 / 3.0 * np.pi * radius**3 / 1000.0
    error = abs(enclosed_volume_ml(result.vertices_mm, result.faces) / exact_ml - 1)
    # An inscribed mesh of edge L loses about L² / (4 R²) of the volume: the bound shrinks with L.
    assert error < 0.5 * (edge_mm / radius) ** 2 + 5e-4
    assert result.max_distance_mm < 0.1 * edge_mm
    radii = np.linalg.norm(result.vertices_mm, axis=1)
    assert np.abs(radii - radius).max() < 0.01
    _check_manifold_oriented(result.vertices_mm, result.faces)
    assert abs(result.edge_length_mm["median"] / edge_mm - 1) < 0.10


def test_deterministic(variants):
    v, f, _ = variants["phantom, jittered"]
    first, second = remesh(v, f, 3.0), remesh(v, f, 3.0)
    assert np.array_equal(first.vertices_mm, second.vertices_mm)
    assert np.array_equal(first.faces, second.faces)


def test_the_result_reports_its_figures(phantom):
    result = remesh(phantom.ed_vertices_mm, phantom.faces, 3.0, iterations=5)
    doc = result.document()
    assert doc["vertices"] == len(result.vertices_mm) and doc["iterations"] == 5
    assert {"split", "collapse", "flip", "smooth", "project", "total"} <= set(doc["timings_s"])
    assert doc["edge_length_mm"]["min"] <= doc["edge_length_mm"]["median"] <= doc["edge_length_mm"]["max"]
    json.dumps(doc)


# ---------------------------------------------------------------- landmarks


def test_landmarks_on_a_closed_surface(phantom):
    v, f, lm = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks
    result = remesh(v, f, 2.0)
    carried = transfer_landmarks(lm, v, result.vertices_mm, f, result.faces)
    sets = [getattr(carried, k) for k in LANDMARK_NAMES]
    assert all(s.size for s in sets)
    assert len(np.unique(np.concatenate(sets))) == sum(s.size for s in sets)  # disjoint
    assert carried.apex.size == 1
    assert np.linalg.norm(result.vertices_mm[carried.apex[0]] - v[lm.apex[0]]) < 2.0
    for name in ("tricuspid", "pulmonary"):  # the valve areas: about as much area, on the same place
        old, new = getattr(lm, name), getattr(carried, name)
        assert np.linalg.norm(result.vertices_mm[new].mean(axis=0) - v[old].mean(axis=0)) < 1.0
        assert closest_points(result.vertices_mm[new], v, f[np.isin(f, old).all(axis=1)]).distance_mm.max() < 2.0


def test_a_ring_stays_an_unbroken_ring():
    v, f = uv_sphere(30.0, 48, 24)
    equator = 1 + 11 * 48 + np.arange(48)  # row 11 of the rings: z ≈ 0
    lm = Landmarks(apex=np.array([0]), tricuspid=equator[:24], pulmonary=np.array([len(v) - 1]))
    result = remesh(v, f, 2.0)
    carried = transfer_landmarks(lm, v, result.vertices_mm, f, result.faces)
    ring = result.vertices_mm[carried.tricuspid]
    assert np.abs(ring[:, 2] - v[equator[0], 2]).max() < 2.0  # near the ring
    angle = np.sort(np.arctan2(ring[:, 1], ring[:, 0]))
    assert np.diff(angle).max() * 30.0 < 2.5  # no gap wider than about an edge along the half ring


def test_an_open_rim_maps_to_the_new_rim(variants):
    v, f, _ = variants["phantom, fan-capped valves"]
    loops = _loops(v, f)
    apex = int(np.argmin(v[:, 2]))
    lm = Landmarks(apex=np.array([apex]), tricuspid=loops[0], pulmonary=loops[1])
    result = remesh(v, f, 2.5)
    carried = transfer_landmarks(lm, v, result.vertices_mm, f, result.faces)
    new_loops = _loops(result.vertices_mm, result.faces)
    assert sorted(map(tuple, (np.sort(carried.tricuspid), np.sort(carried.pulmonary)))) == \
        sorted(map(tuple, (np.sort(loop) for loop in new_loops)))


def test_landmarks_that_do_not_fit_are_refused(phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    bad = Landmarks(apex=np.array([len(v) + 5]), tricuspid=np.array([0, 1]), pulmonary=np.array([2, 3]))
    with pytest.raises(LandmarkError):
        transfer_landmarks(bad, v, v, f, f)


# ---------------------------------------------------------------- hostile input


def _tetrahedron():
    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


@pytest.mark.parametrize("edge", [0.0, -1.0, float("nan"), float("inf"), "two"])
def test_edge_lengths_that_make_no_sense(edge):
    v, f = uv_sphere()
    with pytest.raises(RemeshError, match="edge length"):
        remesh(v, f, edge)


def test_an_absurdly_small_edge_is_refused_before_any_work():
    v, f = uv_sphere()
    with pytest.raises(RemeshError, match="at least") as caught:
        remesh(v, f, 1e-3)
    assert f"{MAX_OUTPUT_VERTICES:,}" in str(caught.value)


def test_an_edge_too_large_for_the_surface_is_refused():
    v, f = uv_sphere()
    with pytest.raises(RemeshError, match="at most"):
        remesh(v, f, 100.0)


@pytest.mark.parametrize("case", ["empty", "no faces", "nan", "repeated vertex", "non-manifold", "mis-wound",
                                  "bad index", "touching loops"])
def test_hostile_surfaces_are_refused_in_words(case):
    v, f = _tetrahedron()
    if case == "empty":
        v, f = np.zeros((0, 3)), np.zeros((0, 3), dtype=int)
    elif case == "no faces":
        f = np.zeros((0, 3), dtype=int)
    elif case == "nan":
        v[1, 0] = np.nan
    elif case == "repeated vertex":
        f = np.vstack([f, [0, 0, 1]])
    elif case == "non-manifold":
        v = np.vstack([v, [5, 5, -10]])
        f = np.vstack([f, [0, 1, 4]])
    elif case == "mis-wound":
        f[0] = f[0, ::-1]
    elif case == "bad index":
        f[0, 0] = 17
    elif case == "touching loops":  # two triangles sharing one vertex only (a bow tie)
        v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [-10, 0, 0], [0, -10, 0]], dtype=float)
        f = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.raises(SurfaceError):
        remesh(v, f, 3.0)


def test_iterations_must_be_sensible():
    v, f = uv_sphere()
    for bad in (0, -3, 1000, 2.5):
        with pytest.raises(RemeshError, match="iterations"):
            remesh(v, f, 3.0, iterations=bad)


def test_every_refusal_is_a_project_error():
    assert issubclass(RemeshError, RVParcellationError)


# ---------------------------------------------------------------- the paper's remeshing table


def _assert_below_the_paper(document):
    paper = PAPER_REMESHING["geodesic"]
    for tag, remeshing in document["remeshings"].items():
        for region, (ml, _percent) in paper.items():
            change = abs(remeshing["differences"][region]["difference_ml"])
            assert change < ml, f"{tag}: {region} changed by {change:.3f} ml, the paper's mean is {ml} ml"


def test_phantom_regional_volumes_survive_remeshing(tmp_path, phantom):
    mesh, lm = tmp_path / "ph.vtk", tmp_path / "ph.json"
    write_vtk_polydata(mesh, phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(lm, phantom.landmarks)
    document = run_remesh(mesh, [2.0, 3.0], tmp_path, lm).document
    _assert_below_the_paper(document)
    for tag in ("2mm", "3mm"):
        assert (tmp_path / f"ph_remeshed_{tag}.vtk").is_file()
        carried = json.loads((tmp_path / f"ph_remeshed_{tag}_landmarks.json").read_text())
        assert all(carried[k] for k in LANDMARK_NAMES)
    table = (tmp_path / "remesh.md").read_text()
    assert "0.55 ml (0.8%)" in table and "2mm" in table
    assert (tmp_path / "remesh.csv").read_text().count("\n") == 3


def test_open_phantom_is_remeshed_open_and_capped_again(tmp_path, variants):
    v, f, _ = variants["phantom, fan-capped valves"]
    mesh = tmp_path / "open.obj"
    from rv_parcellation.core.io import write_obj

    write_obj(mesh, v, f)
    document = run_remesh(mesh, [2.5], tmp_path, "auto").document
    _assert_below_the_paper(document)
    from rv_parcellation.core.io import read_mesh

    remeshed = read_mesh(tmp_path / "open_remeshed_2.5mm.obj")
    assert len(_loops(remeshed.vertices_mm, remeshed.faces)) == 2
    assert (tmp_path / "open_remeshed_2.5mm.vtk").is_file()


def test_a_remeshed_stl_is_numbered_as_its_reader_rebuilds_it(tmp_path, phantom):
    """STL keeps no numbering: the remeshed STL, read back, fits its landmarks file and its VTK twin."""
    from rv_parcellation.core.io import read_mesh, write_stl

    mesh = tmp_path / "ph.stl"
    write_stl(mesh, phantom.ed_vertices_mm, phantom.faces)
    document = run_remesh(mesh, [3.0], tmp_path, _landmarks_file(tmp_path, mesh, phantom)).document
    stl, vtk = read_mesh(tmp_path / "ph_remeshed_3mm.stl"), read_mesh(tmp_path / "ph_remeshed_3mm.vtk")
    np.testing.assert_array_equal(stl.faces, vtk.faces)
    np.testing.assert_allclose(stl.vertices_mm, vtk.vertices_mm, atol=1e-4)  # float32
    volumes = parcellate(stl.vertices_mm, stl.faces,
                         load_landmarks_json(tmp_path / "ph_remeshed_3mm_landmarks.json")).volumes_ml
    expected = document["remeshings"]["3mm"]["volumes_ml"]
    for region in ("inlet", "outflow", "apical"):
        assert volumes[region] == pytest.approx(expected[region], abs=0.05)


def _landmarks_file(folder, stl_path, p):
    """Phantom ``p``'s landmarks in the numbering the STL reader gives ``stl_path``."""
    from rv_parcellation.core.io import read_mesh

    read = read_mesh(stl_path)
    index = {tuple(np.float32(x)): i for i, x in enumerate(read.vertices_mm)}
    to_read = np.array([index[tuple(np.float32(x))] for x in p.ed_vertices_mm])
    path = folder / "stl_landmarks.json"
    save_landmarks_json(path, Landmarks(*(to_read[getattr(p.landmarks, k)] for k in LANDMARK_NAMES)))
    return path


def test_tomtec_regional_volumes_survive_remeshing_with_their_valves(tmp_path, shared_data):
    """TomTec's surface is closed, its valves faces of the surface (the landmarks' valve_vertices): they were
    remeshed into the myocardium, so the remeshed surface had no valves (its pictures, strain and remodelling
    took the discs for myocardium; the landmarks file written listed none). They are remeshed as a group of
    their own, rims kept.
    (3 mm edges cross this 24 ml surface's rims; a real RV's, 90-320 ml, remeshes at 3 mm.)"""
    from rv_parcellation.core.landmarks import valve_faces_from_vertices

    folder = shared_data / "tomtec_synthetic"
    job = run_remesh(folder / "synthetic_ed.vtk", [2.0, 2.5], tmp_path, folder / "landmarks.json")
    _assert_below_the_paper(job.document)
    assert job.document["original"]["vertices"] == 938
    original = json.loads((folder / "landmarks.json").read_text())["valve_vertices"]
    v0, f0 = _tomtec_ed(folder)
    valve_area = _areas(v0, f0)[valve_faces_from_vertices(np.array(original), f0, np.arange(len(v0)))].sum()
    for edge, remeshed in job.surfaces.items():
        r, valve = remeshed.result, remeshed.valve_faces
        assert valve is not None and 0.95 < _areas(r.vertices_mm, r.faces)[valve].sum() / valve_area < 1.05, edge
        assert remeshed.prepared.valve_faces.sum() == valve.sum()  # what the parcellation leaves out
        written = json.loads((tmp_path / f"synthetic_ed_remeshed_{edge:g}mm_landmarks.json").read_text())
        again = valve_faces_from_vertices(np.array(written["valve_vertices"]), r.faces, np.arange(len(r.vertices_mm)))
        np.testing.assert_array_equal(again, valve)  # the file read back marks the same faces valve


def _tomtec_ed(folder):
    from rv_parcellation.core.io import read_mesh

    mesh = read_mesh(folder / "synthetic_ed.vtk")
    return mesh.vertices_mm, mesh.faces


def _areas(vertices, faces):
    t = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


# ---------------------------------------------------------------- command line


def test_cli_remesh_and_refusals(tmp_path, phantom, capsys):
    mesh = tmp_path / "ph.vtk"
    write_vtk_polydata(mesh, phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    given = ["--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "bad")]
    assert main(["remesh", str(mesh), "--edge-mm", "0", *given]) == 2
    assert "edge length" in capsys.readouterr().err
    assert main(["remesh", str(mesh), "--edge-mm", "3", "3", *given]) == 2
    assert "repeat" in capsys.readouterr().err
    assert main(["remesh", str(mesh), "--edge-mm", "1e-4", *given]) == 2
    assert "at least" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    out = tmp_path / "out"
    assert main(["remesh", str(mesh), "--landmarks", str(tmp_path / "lm.json"), "--edge-mm", "3",
                 "--out", str(out)]) == 0
    assert "paper, geodesic" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} >= {"remesh.json", "remesh.csv", "remesh.md", "ph_remeshed_3mm.vtk",
                                                "ph_remeshed_3mm_landmarks.json"}
    # the written surface and landmarks parcellate as the table says
    assert main(["parcellate", str(out / "ph_remeshed_3mm.vtk"), "--landmarks",
                 str(out / "ph_remeshed_3mm_landmarks.json")]) == 0
    printed = capsys.readouterr().out
    inlet = json.loads((out / "remesh.json").read_text())["remeshings"]["3mm"]["volumes_ml"]["inlet"]
    printed_inlet = float(printed.splitlines()[1].split()[2])  # 'ed (ml)  INLET ...'
    assert printed_inlet == pytest.approx(inlet, rel=5e-4)  # two fTetWild runs (not deterministic), both ±0.03%


def test_cli_compare_with_its_remeshed_self(tmp_path, phantom, capsys):
    mesh = tmp_path / "ph.vtk"
    write_vtk_polydata(mesh, phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    assert main(["compare", str(mesh)]) == 2  # B is needed without --remesh
    capsys.readouterr()
    out = tmp_path / "cmp"
    assert main(["compare", str(mesh), "--remesh", "3", "--landmarks", str(tmp_path / "lm.json"),
                 "--out", str(out)]) == 0
    document = json.loads((out / "compare.json").read_text())
    assert document["remesh_mm"] == 3.0 and document["node_to_node_mean_mm"] is None
    assert document["dice"] > 0.99
    for region, (ml, _percent) in PAPER_REMESHING["geodesic"].items():
        assert abs(document["regional_volumes"][region]["difference_ml"]) < ml


def test_borders_between_face_groups_are_kept(fan_capped):
    v, f, prepared_valve = fan_capped
    result = remesh(v, f, 2.0, face_groups=prepared_valve)
    assert result.border_loops == 2 and result.face_groups.shape == (len(result.faces),)
    assert result.min_angle_deg["output"]["min"] > 20.0  # the rims' sharp creases no longer cut
    rims = [loop for loop in _loops(v, f[~prepared_valve])]
    valve_vertices = np.unique(result.faces[result.face_groups])
    wall_vertices = np.unique(result.faces[~result.face_groups])
    shared = np.intersect1d(valve_vertices, wall_vertices)  # the new rims
    distance = np.min([_distance_to_polyline(result.vertices_mm[shared], v[r]) for r in rims], axis=0)
    assert distance.max() < 1e-9
    with pytest.raises(RemeshError, match="face_groups"):
        remesh(v, f, 2.0, face_groups=prepared_valve[:-1])


def test_validation_on_remeshed_remodelled_surfaces(phantom):
    from rv_parcellation.core.remodelling.cases import load_case
    from rv_parcellation.core.remodelling.validation import validate_cases

    reference_ml, (outcome,) = validate_cases(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks,
                                              [load_case("global_scaling")], phantom.valve_faces, remesh_mm=2.5)
    assert outcome.error is None
    assert outcome.accuracy_percent > 95.0  # the paper: 99.8 (geodesic)
    assert outcome.registration_accuracy_percent > 85.0  # the paper: 95.8 (registration, remeshed)
    assert abs(outcome.delta_ml["total"] / sum(reference_ml.values()) - 0.10) < 0.01
