"""Synthetic remodelling (METHOD.md §8): the local description, both reconstructions, prescribed strain, the
volume search, the presets, the validation figures and ``rvparc remodel`` / ``rvparc validate``."""
from __future__ import annotations

import json

import numpy as np
import pytest
from support.shapes import cap_landmarks, capsule, rotation

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import OptionError, SurfaceError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import read_mesh, write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.mesh.surface_meshing import jitter_tangentially
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.remodelling.cases import PAPER_CASES, available_cases, case_from_dict, load_case
from rv_parcellation.core.remodelling.growth import imposed_strain, remodel
from rv_parcellation.core.remodelling.local_description import describe, face_frames, with_strain
from rv_parcellation.core.remodelling.reconstruction import (
    _edge_vectors,
    _log_energy_and_gradient,
    reconstruct_linear,
    reconstruct_log,
    rotation_exp,
    rotation_log,
)
from rv_parcellation.core.remodelling.validation import parcellation_accuracy, validate_cases
from rv_parcellation.core.reproducibility.shape_difference import best_fit_transform
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
from rv_parcellation.core.strain.surface_strain import strain_between


@pytest.fixture(scope="module")
def phantom():
    return make_phantom(resolution=20)  # 457 vertices: the searches stay quick


def rigid_fit_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between b and a moved rigidly onto it (Kabsch), relative to b's size."""
    _, r, ca, cb = best_fit_transform(a, b, with_scale=False)
    return float(np.abs((a - ca) @ r + cb - b).max() / np.abs(b - cb).max())


def test_the_description_holds_edge_lengths_and_frame_rotations(phantom):
    v, f = jitter_tangentially(phantom.ed_vertices_mm, phantom.faces, 0.2, seed=3), phantom.faces
    d = describe(v, f)
    frames = face_frames(v, f)
    i, j = d.edge_faces.T
    np.testing.assert_allclose(frames[i], frames[j] @ d.rotation, atol=1e-12)  # f_i = f_j R_ij
    edge_0 = np.linalg.norm(v[f[:, 1]] - v[f[:, 0]], axis=1)
    np.testing.assert_allclose(np.linalg.norm(d.coords_mm[:, 1], axis=1), edge_0, rtol=1e-12)
    assert (d.coords_mm[:, 0] == 0).all() and (d.coords_mm[:, 1, 1] == 0).all() and (d.coords_mm[:, 2, 1] > 0).all()
    moved = describe(v @ rotation((0.2, 1.0, -0.4)).T + 7.0, f)  # intrinsic: a rigid motion changes nothing
    np.testing.assert_allclose(moved.coords_mm, d.coords_mm, atol=1e-10)
    np.testing.assert_allclose(moved.dihedral_rad, d.dihedral_rad, atol=1e-10)
    with pytest.raises(SurfaceError, match="open or non-manifold"):
        describe(v, f[:-1])


@pytest.mark.parametrize("method", ["linear", "log"])
def test_round_trip_gives_the_reference_back(phantom, method):
    v, f = phantom.ed_vertices_mm, phantom.faces
    d = describe(v, f)
    moved = v @ rotation((0.5, -0.3, 1.2)).T + [10.0, 0.0, -3.0]
    if method == "linear":
        result = reconstruct_linear(d, moved, anchor_face=17)
    else:  # from a start far from the answer: the reference, bent and rotated
        start = reconstruct_linear(d, moved, anchor_face=17)
        bent = type(start)(moved + 0.3 * np.sin(moved / 9.0), start.frames @ rotation_exp(
            np.full((len(f), 3), 0.05)), 0.0, 0, 0.0, "start")
        result = reconstruct_log(d, moved, anchor_face=17, start=bent)
    assert rigid_fit_error(result.vertices_mm, v) < 1e-8
    np.testing.assert_allclose(result.vertices_mm, moved, atol=1e-8 * np.abs(moved).max())  # the gauge holds


def test_the_analytic_gradient_matches_finite_differences(phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    rng = np.random.default_rng(2)
    d = with_strain(describe(v, f), rng.normal(0, 0.05, (len(f), 2, 2)))
    tails, heads, e = _edge_vectors(d)
    n = len(v)
    frames = face_frames(v, f) @ rotation_exp(rng.normal(0, 0.3, (len(f), 3)))
    z = np.concatenate([(v + rng.normal(0, 0.2, v.shape)).ravel(), rotation_log(frames).ravel()])
    value, gradient = _log_energy_and_gradient(z, d, tails, heads, e, -1, -1, n)
    h = 1e-6
    for k in rng.choice(len(z), 12, replace=False):
        step = np.zeros_like(z)
        step[k] = h
        plus = _log_energy_and_gradient(z + step, d, tails, heads, e, -1, -1, n)[0]
        minus = _log_energy_and_gradient(z - step, d, tails, heads, e, -1, -1, n)[0]
        assert gradient[k] == pytest.approx((plus - minus) / (2 * h), rel=1e-6, abs=1e-6 * np.abs(gradient).max())


def test_rotation_exp_and_log_are_inverse_up_to_pi():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    v = axes * rng.uniform(0, np.pi - 1e-6, (500, 1))
    v[:5] *= 1e-9  # tiny angles
    r = rotation_exp(v)
    np.testing.assert_allclose(r @ np.transpose(r, (0, 2, 1)), np.tile(np.eye(3), (500, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(rotation_log(r), v, atol=1e-9)


def test_linear_reconstruction_shrinks_a_bent_stretched_surface_and_the_log_domain_does_not():
    """A circumferential stretch of a capsule's side wall (compatible: a wider cylinder): the log-domain
    rebuild widens it as prescribed, the linear one shrinks (its frames lose their scale)."""
    v, f, _ = capsule()
    lm = cap_landmarks(v, 30.0 + 20.0 * np.cos(np.pi / 4))
    frame = anatomical_frame(v, f, lm)
    z = v[f].mean(axis=1)[:, 2]
    weight = np.exp(-(z / 15.0) ** 2) * frame.myocardial
    d = describe(v, f)
    strained = with_strain(d, imposed_strain(d, face_frames(v, f), frame.circumferential, weight, 0.1))
    anchor = int(np.argmax(z))  # a face of the unstrained top
    log = reconstruct_log(strained, v, anchor)
    linear = reconstruct_linear(strained, v, anchor)
    middle = np.abs(v[:, 2]) < 0.5
    radius = np.linalg.norm(log.vertices_mm[middle, :2] - log.vertices_mm[middle, :2].mean(axis=0), axis=1)
    assert radius.mean() == pytest.approx(20.0 * 1.1, rel=0.01)
    np.testing.assert_allclose(np.linalg.det(log.frames), 1.0, atol=1e-12)
    assert enclosed_volume_ml(log.vertices_mm, f) > 1.05 * enclosed_volume_ml(v, f)
    assert np.linalg.det(linear.frames).min() < 0.9  # the linear frames shrink
    assert enclosed_volume_ml(linear.vertices_mm, f) < enclosed_volume_ml(v, f)


def test_presets_hold_the_papers_nine_cases_and_bad_case_files_are_named(tmp_path):
    assert available_cases()[:9] == list(PAPER_CASES)
    cases = {name: load_case(name) for name in PAPER_CASES}
    assert sum(c.kind == "local" and c.target_ml == 5.0 for c in cases.values()) == 6
    assert sum(c.kind == "global" and c.target_percent == 10.0 for c in cases.values()) == 3
    assert cases["inlet_circumferential"].expected_region == "inlet"
    assert cases["rvot_longitudinal"].landmark == "pulmonary" and cases["rvot_longitudinal"].omega_mm == 15.0
    own = tmp_path / "mine.json"
    own.write_text(json.dumps({"kind": "local", "landmark": "apex", "direction": "longitudinal", "omega_mm": 20,
                               "target_percent": 3}))
    assert load_case(own).omega_mm == 20.0 and load_case(own).name == "mine"
    for bad, message in (({"kind": "local", "landmark": "apex", "direction": "radial", "target_ml": 1}, "'direction'"),
                         ({"kind": "local", "landmark": "apex", "direction": "longitudinal"}, "exactly one of"),
                         ({"kind": "global", "direction": "scaling", "target_ml": 1, "omega_mm": -3}, "'omega_mm'"),
                         ([1, 2], "JSON object")):
        with pytest.raises(OptionError, match=message):
            case_from_dict(bad, "case.json")
    with pytest.raises(OptionError, match="no remodelling preset"):
        load_case("apex_radial")
    (tmp_path / "broken.json").write_bytes(b"{\xff")
    with pytest.raises(OptionError, match="not a JSON case file"):
        load_case(tmp_path / "broken.json")


def test_a_local_case_reaches_its_target_and_the_strain_is_the_imposed_one():
    phantom = make_phantom(resolution=28)  # 906 vertices: the paper's TomTec meshes have 938
    v, f, lm, valve = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces
    case = load_case("rvot_longitudinal")
    result = remodel(v, f, lm, case, valve, target_ml=3.0)
    assert result.volume_after_ml - result.volume_before_ml == pytest.approx(3.0, abs=0.01)
    assert enclosed_volume_ml(result.vertices_mm, f) == pytest.approx(result.volume_after_ml, abs=1e-9)
    assert [lam for lam, _ in result.history][0] == 0.0 and result.scale > 0
    frame = anatomical_frame(v, f, lm, valve)
    obtained = strain_between(v, result.vertices_mm, f, frame).components("small")["longitudinal"]
    ok = frame.myocardial
    relative = np.abs(obtained[ok] - result.imposed[ok]).mean() / np.abs(result.imposed[ok]).max()
    assert relative < 0.016  # the paper: below 1.6% for the longitudinal cases
    # the valves do not deform: the principal stretches of the valve faces stay at 1
    stretch = np.linalg.svd(_face_stretches(v, result.vertices_mm, f), compute_uv=False)  # (m, 2)
    assert np.abs(stretch[valve] - 1.0).max() < 1e-3


def test_a_local_case_shrinks_a_ventricle_to_its_target_and_one_that_grows_it_instead_is_refused_as_such():
    """A negative target stopped after the first step as 'the volume turns back', the volume having moved
    towards the goal (a shrinkage's volume rises with λ as a growth's does: the bracket's test took its sign
    the wrong way)."""
    phantom = make_phantom(resolution=16)
    v, f, lm, valve = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces
    result = remodel(v, f, lm, load_case("apex_circumferential"), valve, target_ml=-2.0)
    assert result.volume_after_ml - result.volume_before_ml == pytest.approx(-2.0, abs=0.01)
    assert result.scale < 0 and len(result.history) > 3  # the bracket grew past its first step
    # shortening the apex along the axis grows this phantom: refused for moving away from the goal
    with pytest.raises(SurfaceError, match="the volume moves away from the goal of .* from the start"):
        remodel(v, f, lm, load_case("apex_longitudinal"), valve, target_ml=-1.0)


def _face_stretches(reference, deformed, faces):
    """(m, 3, 2) F of each face from its own reference frame (e1, e2) to the deformed positions."""
    frames = face_frames(reference, faces)[:, :, :2]
    e_ref = np.stack([reference[faces[:, 1]] - reference[faces[:, 0]], reference[faces[:, 2]] - reference[faces[:, 0]]],
                     axis=2)
    e_def = np.stack([deformed[faces[:, 1]] - deformed[faces[:, 0]], deformed[faces[:, 2]] - deformed[faces[:, 0]]],
                     axis=2)
    local = np.transpose(frames, (0, 2, 1)) @ e_ref
    return e_def @ np.linalg.inv(local)


def test_an_unreachable_target_and_a_bad_method_are_refused(phantom):
    v, f, lm, valve = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces
    with pytest.raises(SurfaceError, match="cannot be reached"):
        remodel(v, f, lm, load_case("rvot_circumferential"), valve, target_ml=200.0)
    with pytest.raises(OptionError, match="use log or linear"):
        remodel(v, f, lm, load_case("rvot_circumferential"), valve, method="newton")
    with pytest.raises(OptionError, match="not both"):
        remodel(v, f, lm, load_case("global_scaling"), valve, target_ml=1.0, target_percent=1.0)


@pytest.mark.parametrize("name, power", [("global_scaling", 3), ("global_circumferential", 2),
                                         ("global_longitudinal", 1)])
def test_global_cases_are_exact(phantom, name, power):
    v, f, lm, valve = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces
    result = remodel(v, f, lm, load_case(name), valve)
    assert result.volume_after_ml / result.volume_before_ml == pytest.approx(1.10, rel=1e-12)
    assert (1 + result.scale) ** power == pytest.approx(1.10, rel=1e-12)


def test_accuracy_formula():
    case = load_case("apex_circumferential")
    reference = {"inlet": 10.0, "outflow": 6.0, "apical": 4.0}
    assert parcellation_accuracy({"inlet": 0.0, "outflow": 0.0, "apical": 5.0}, reference, case)[0] == 100.0
    assert parcellation_accuracy({"inlet": 2.5, "outflow": 0.0, "apical": 2.5}, reference, case)[0] == 50.0
    scaling = load_case("global_scaling")
    accuracy, expected = parcellation_accuracy({"inlet": 1.0, "outflow": 0.6, "apical": 0.4}, reference, scaling)
    assert accuracy == pytest.approx(100.0) and expected["outflow"] == pytest.approx(0.6)


def test_global_scaling_is_assigned_in_proportion_on_the_phantom_and_the_tomtec_mesh(phantom, shared_data):
    from rv_parcellation.core.inputs.prepare import prepare_surface

    mesh = read_mesh(shared_data / "tomtec_synthetic" / "synthetic_ed.vtk")
    tomtec = prepare_surface(mesh.vertices_mm, mesh.faces, str(shared_data / "tomtec_synthetic" / "landmarks.json"))
    surfaces = {"phantom": (phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces),
                "tomtec": (tomtec.vertices_mm, tomtec.faces, tomtec.landmarks, tomtec.valve_faces)}
    for name, (v, f, lm, valve) in surfaces.items():
        reference, outcomes = validate_cases(v, f, lm, [load_case("global_scaling")], valve)
        outcome = outcomes[0]
        assert outcome.accuracy_percent >= 99.5, name
        # registration (the reference's distances carried by correspondence): the same partition when scaled
        assert outcome.registration_accuracy_percent >= 99.5, name
        assert outcome.registration_delta_ml["total"] == pytest.approx(outcome.delta_ml["total"], rel=1e-3)
        for region, before in reference.items():  # every region grows by the same factor
            assert (before + outcome.delta_ml[region]) / before == pytest.approx(1.10, rel=0.006), (name, region)


def test_rvparc_remodel_and_validate_write_their_files(phantom, tmp_path, capsys):
    mesh = tmp_path / "ref.vtk"
    write_vtk_polydata(mesh, phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    out = tmp_path / "remodel"
    status = main(["remodel", str(mesh), "--preset", "inlet_longitudinal", "--target-ml", "2", "--landmarks",
                   str(tmp_path / "lm.json"), "--out", str(out)])
    printed, err = capsys.readouterr()
    assert status == 0, err
    document = json.loads((out / "remodel.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == sorted(document["files"])
    assert document["volume_after_ml"] - document["volume_before_ml"] == pytest.approx(2.0, abs=0.01)
    surface = read_mesh(out / "ref_remodelled.vtk")
    np.testing.assert_array_equal(surface.faces, phantom.faces)
    assert enclosed_volume_ml(surface.vertices_mm, surface.faces) == pytest.approx(document["volume_after_ml"],
                                                                                    abs=1e-4)
    cells = read_mesh(out / "remodelled.vtk").cell_data
    assert np.nanmax(cells["imposed_longitudinal"]) == pytest.approx(document["max_imposed_strain"], rel=1e-6)
    assert np.nanmax(np.abs(cells["imposed_circumferential"])) == 0.0
    stretch = np.linalg.svd(_face_stretches(phantom.ed_vertices_mm, surface.vertices_mm, phantom.faces),
                            compute_uv=False)[phantom.valve_faces]
    assert document["max_valve_stretch"] == pytest.approx(np.abs(stretch - 1).max(), rel=1e-3, abs=1e-7)
    out = tmp_path / "validate"
    status = main(["validate", str(mesh), "--cases", "global_scaling,rvot_longitudinal", "--local-target-ml", "2",
                   "--landmarks", str(tmp_path / "lm.json"), "--out", str(out)])
    printed, err = capsys.readouterr()
    assert status == 0, err
    table = json.loads((out / "validation.json").read_text())
    figures = table["cases"]["rvot_longitudinal"]
    assert figures["strain_error_relative_percent"] < 3.0 and figures["paper"]["accuracy_percent"] == -4.2
    assert table["cases"]["global_scaling"]["accuracy_percent"] > 99.0
    assert "| rvot_longitudinal |" in printed and "Parcellation accuracy" in (out / "validation.md").read_text()
    assert len((out / "validation.csv").read_text().splitlines()) == 3
    assert table["cases"]["rvot_longitudinal"]["max_valve_stretch"] < 2e-3 and "valves: max" in printed
    assert main(["remodel", str(mesh), "--preset", "no_such_case", "--out", str(tmp_path / "x")]) == 2
    assert "no remodelling preset" in capsys.readouterr().err



def test_rvparc_remodel_writes_an_open_patched_input_back_in_its_own_numbering(phantom, tmp_path, capsys):
    """A CMR-style export (open valves, two patches with duplicated seam vertices, mixed windings) comes back
    as the same file layout: its own vertices moved, its own faces; remodelled.vtk is the capped surface."""
    from rv_parcellation.core.inputs.phantom import open_two_patch_export
    from rv_parcellation.core.inputs.subject import load_subject
    from rv_parcellation.core.io import write_obj

    vertices, faces = open_two_patch_export(phantom)
    mesh = tmp_path / "open.obj"
    write_obj(mesh, vertices, faces)
    out = tmp_path / "remodel"
    assert main(["remodel", str(mesh), "--preset", "global_scaling", "--out", str(out)]) == 0, capsys.readouterr().err
    written = read_mesh(out / "open_remodelled.obj")
    np.testing.assert_array_equal(written.faces, faces)
    subject = load_subject(mesh)
    centre = subject.ed_vertices_mm.mean(axis=0)  # the affine map's centre: the capped surface's
    np.testing.assert_allclose(written.vertices_mm, (vertices - centre) * np.cbrt(1.1) + centre, atol=1e-9)
    capped = read_mesh(out / "remodelled.vtk")
    assert len(capped.vertices_mm) < len(vertices) and capped.cell_data["valve"].sum() > 0  # seams merged, caps
    assert enclosed_volume_ml(capped.vertices_mm, capped.faces) == pytest.approx(
        1.1 * enclosed_volume_ml(subject.ed_vertices_mm, subject.faces), rel=1e-9)


def test_rvparc_remodel_of_a_tomtec_export_writes_its_ed_frame_as_ucd(tmp_path, shared_data, capsys):
    zipped = shared_data / "tomtec_synthetic" / "synthetic.UCD.data.zip"
    out = tmp_path / "remodel"
    assert main(["remodel", str(zipped), "--preset", "global_scaling", "--out", str(out)]) == 0, capsys.readouterr().err
    document = json.loads((out / "remodel.json").read_text())
    assert "synthetic_remodelled.ucd" in document["files"]
    written = read_mesh(out / "synthetic_remodelled.ucd")
    ed = read_mesh(shared_data / "tomtec_synthetic" / "synthetic_ed.vtk")
    np.testing.assert_array_equal(written.faces, ed.faces)
    assert enclosed_volume_ml(written.vertices_mm, written.faces) == pytest.approx(
        1.1 * enclosed_volume_ml(ed.vertices_mm, ed.faces), rel=1e-5)  # ED frame; the VTK's float32 points


def test_validation_markdown_keeps_a_refusal_whole_and_the_table_intact():
    from rv_parcellation.core.jobs.remodel_job import validation_markdown

    case = load_case("apex_circumferential")
    reason = ("the target volume cannot be reached: at the largest plausible strain (λ g h = +1.00) the volume "
              "is 24.70 ml, the goal 24.82 ml | choose a smaller target or a wider ω")
    figures = {"accuracy_percent": None, "registration_accuracy_percent": None, "strain_error_mean": None,
               "strain_error_relative_percent": None, "max_imposed_strain": None, "delta_ml": None,
               "errors": [reason]}
    text = validation_markdown({"meshes": {"m": {}}, "method": "log", "cases": {case.name: figures}}, [case])
    row = next(line for line in text.splitlines() if line.startswith("| apex_circumferential |") and "goal" in line)
    assert "or a wider ω" in row and row.count(" | ") == 7  # 8 cells: the pipe in the message is escaped


def test_validation_markdown_of_a_cohort_says_how_many_meshes_each_mean_is_over():
    """On ten real meshes the note cell held ten refusals end to end, and nothing said a mean was over 3."""
    from rv_parcellation.core.jobs.remodel_job import validation_markdown

    case = load_case("apex_circumferential")
    figures = {"accuracy_percent": 66.9, "registration_accuracy_percent": 90.0, "strain_error_mean": 0.007,
               "strain_error_relative_percent": 1.03, "max_imposed_strain": 0.69,
               "delta_ml": {"inlet": 1.2, "outflow": 0.5, "apical": 3.3, "total": 5.0},
               "errors": ["the target volume cannot be reached"] * 7, "meshes_run": 3, "meshes": 10}
    meshes = {f"m{k}": {} for k in range(10)}
    text = validation_markdown({"meshes": meshes, "method": "log", "cases": {case.name: figures}}, [case])
    strain_row, row = [line for line in text.splitlines() if line.startswith("| apex_circumferential | 3 of 10 |")]
    assert row.endswith("| not reached on 7 of 10: validation.csv says why, per mesh |")
    assert row.count("cannot be reached") == 0 and row.count(" | ") == 7
    assert strain_row.count(" | ") == 6 and " 1.03 | 1.05 " in strain_row


def test_a_surface_beyond_the_log_domain_limit_is_refused(phantom, monkeypatch):
    from rv_parcellation.core.remodelling import reconstruction

    monkeypatch.setattr(reconstruction, "VERTEX_LIMIT", 100)
    v, f = phantom.ed_vertices_mm, phantom.faces
    with pytest.raises(SurfaceError, match="limited to 100"):
        reconstruct_log(describe(v, f), v)


def test_a_turned_over_triangle_is_counted(phantom):
    from rv_parcellation.core.remodelling.growth import _folded_faces

    v, f = phantom.ed_vertices_mm, phantom.faces
    frames = face_frames(v, f)
    assert _folded_faces(v, f, frames) == 0
    flipped = v.copy()
    a, b, c = f[40]
    flipped[c] = flipped[a] + flipped[b] - flipped[c]  # corner c mirrored across edge ab: face 40 turns over
    assert _folded_faces(flipped, f, frames) >= 1


@pytest.mark.parametrize("name", ["rvot_longitudinal", "inlet_circumferential", "global_scaling"])
def test_every_case_kind_measures_its_valves_on_two_meshes(phantom, shared_data, name):
    """Local cases hold the valves rigid to 2e-3 (the largest |principal stretch - 1| over valve faces, as
    reported, equals an independent SVD of each face's deformation); a global scaling stretches them by it."""
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.io import read_mesh as read

    tomtec_mesh = read(shared_data / "tomtec_synthetic" / "synthetic_ed.vtk")
    tomtec = prepare_surface(tomtec_mesh.vertices_mm, tomtec_mesh.faces, "tomtec")
    surfaces = [(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces),
                (tomtec.vertices_mm, tomtec.faces, tomtec.landmarks, tomtec.valve_faces)]
    for v, f, lm, valve in surfaces:
        result = remodel(v, f, lm, load_case(name), valve, target_ml=1.0)
        stretch = np.linalg.svd(_face_stretches(v, result.vertices_mm, f), compute_uv=False)[valve]
        assert result.max_valve_stretch == pytest.approx(np.abs(stretch - 1).max(), rel=1e-3, abs=1e-7)
        if name == "global_scaling":
            s = (result.volume_after_ml / result.volume_before_ml) ** (1 / 3)
            assert result.max_valve_stretch == pytest.approx(s - 1, rel=1e-4)
        else:
            assert result.max_valve_stretch < 2e-3


def test_validate_in_two_processes_gives_the_figures_of_one(phantom, tmp_path, capsys):
    """-j 2 validates the meshes in worker processes: the same remodelling, the tables in the given order."""
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    meshes = []
    for name, scale in (("a", 1.0), ("b", 1.1)):
        (tmp_path / name).mkdir()
        write_vtk_polydata(tmp_path / name / "ref.vtk", scale * phantom.ed_vertices_mm, phantom.faces)
        meshes.append(tmp_path / name / "ref.vtk")
    tables = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        status = main(["validate", *map(str, meshes), "--cases", "global_scaling,rvot_longitudinal", "-j", str(jobs),
                       "--local-target-ml", "1", "--landmarks", str(tmp_path / "lm.json"), "--out", str(out)])
        assert status == 0, capsys.readouterr().err
        tables[jobs] = json.loads((out / "validation.json").read_text())
    assert list(tables[2]["meshes"]) == list(tables[1]["meshes"]) == ["a/ref", "b/ref"]
    for mesh in tables[1]["meshes"]:
        for case, one in tables[1]["meshes"][mesh]["cases"].items():
            two = tables[2]["meshes"][mesh]["cases"][case]
            assert two["lambda"] == pytest.approx(one["lambda"], rel=1e-9)  # the remodelling is deterministic
            assert two["accuracy_percent"] == pytest.approx(one["accuracy_percent"], abs=1.0)  # fTetWild is not
    assert main(["validate", str(meshes[0]), "-j", "0", "--out", str(tmp_path / "bad")]) == 2


def test_validate_one_mesh_in_two_processes_runs_its_cases_there_with_the_figures_of_one(phantom, tmp_path,
                                                                                          capsys):
    """-j 2 on one mesh: its cases in worker processes on one reference parcellation, the cases in their order."""
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    write_vtk_polydata(tmp_path / "ref.vtk", phantom.ed_vertices_mm, phantom.faces)
    tables = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        status = main(["validate", str(tmp_path / "ref.vtk"), "--cases", "rvot_longitudinal,global_scaling,"
                       "inlet_longitudinal", "-j", str(jobs), "--local-target-ml", "1", "--landmarks",
                       str(tmp_path / "lm.json"), "--out", str(out)])
        assert status == 0, capsys.readouterr().err
        tables[jobs] = json.loads((out / "validation.json").read_text())
    one, two = (tables[j]["meshes"]["ref"] for j in (1, 2))
    assert list(two["cases"]) == list(one["cases"]) == ["rvot_longitudinal", "global_scaling", "inlet_longitudinal"]
    for case, figures in one["cases"].items():
        assert two["cases"][case]["lambda"] == pytest.approx(figures["lambda"], rel=1e-9)  # deterministic
        assert two["cases"][case]["accuracy_percent"] == pytest.approx(figures["accuracy_percent"], abs=1.0)
    assert two["reference_ml"]["inlet"] == pytest.approx(one["reference_ml"]["inlet"], rel=1e-3)


def test_a_case_files_valve_weight_reaches_the_reconstruction(tmp_path):
    """The valve faces' weight was a constant (100): a case file's ``valve_weight`` now sets it (the paper's is
    1), and at 1 the valves stretch several times as much for the same +3 ml."""
    from rv_parcellation.core.remodelling.cases import PRESET_DIR

    phantom = make_phantom(resolution=28)
    v, f, lm, valve = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks, phantom.valve_faces
    held = load_case("rvot_longitudinal")
    data = json.loads((PRESET_DIR / "rvot_longitudinal.json").read_text())
    (tmp_path / "loose.json").write_text(json.dumps(dict(data, name="loose", valve_weight=1.0)))
    loose = load_case(tmp_path / "loose.json")
    assert (held.valve_weight, loose.valve_weight) == (100.0, 1.0)
    stretches = {c.name: remodel(v, f, lm, c, valve, target_ml=3.0).max_valve_stretch for c in (held, loose)}
    assert stretches["loose"] > 3 * stretches["rvot_longitudinal"], stretches
    (tmp_path / "bad.json").write_text(json.dumps(dict(data, valve_weight=-1)))
    with pytest.raises(OptionError, match="'valve_weight' is -1"):
        load_case(tmp_path / "bad.json")
