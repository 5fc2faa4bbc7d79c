"""Strain between two frames (METHOD.md §7): analytic deformations, the exact region split, mesh independence,
the strain over a beat, and ``rvparc strain``."""
from __future__ import annotations

import json

import numpy as np
import pytest
from support.shapes import cap_landmarks, capsule, rotation, sphere_with_polar_landmarks, write_phantom_pair

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import FrameError
from rv_parcellation.core.inputs.phantom import irregular_variants, make_phantom, phantom_sequence, subdivide_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh, write_vtk_polydata
from rv_parcellation.core.landmarks import Landmarks
from rv_parcellation.core.mesh.surface_meshing import jitter_tangentially
from rv_parcellation.core.outputs.results import json_finite
from rv_parcellation.core.parcellation.triangle_split import region_area_fractions
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
from rv_parcellation.core.strain.beat_strain import strain_over_beat
from rv_parcellation.core.strain.surface_strain import COMPONENTS, MEASURES, regional_strain, strain_between


@pytest.fixture(scope="module")
def phantom():
    return make_phantom()


def smooth_map(x: np.ndarray) -> np.ndarray:
    """A smooth, non-affine deformation of R^3 (strains of about 10%, varying over the ventricle)."""
    z = x[:, 2]
    return np.column_stack([x[:, 0] * (1 + 0.1 * np.sin(z / 25)), x[:, 1] * (1 - 0.08 * np.cos(x[:, 0] / 30)),
                            1.12 * z + 0.002 * x[:, 0] ** 2])


def regional_table(result) -> np.ndarray:
    """(3 components, 4 regions) mean small strain: longitudinal, circumferential, area."""
    small = result.mean_strain["small"]
    return np.array([[small[c][r] for r in ("inlet", "outflow", "apical", "whole")]
                     for c in ("longitudinal", "circumferential", "area")])


@pytest.mark.parametrize("s", [0.8, 1.0, 1.3])
def test_uniform_scaling(s):
    v, f, lm = sphere_with_polar_landmarks(48, 24)
    v = jitter_tangentially(v, f, 0.2, seed=4)
    frame = anatomical_frame(v, f, lm)
    field = strain_between(v, s * v + [3.0, 1.0, -2.0], f, frame)
    ok = ~frame.valve_faces
    assert field.defined[ok].all()
    small, green = field.components("small"), field.components("green_lagrange")
    for name, expected in (("longitudinal", s - 1), ("circumferential", s - 1), ("shear", 0.0), ("area", s**2 - 1)):
        np.testing.assert_allclose(small[name][ok], expected, atol=1e-12, err_msg=name)
    for name, expected in (("longitudinal", (s**2 - 1) / 2), ("circumferential", (s**2 - 1) / 2), ("shear", 0.0),
                           ("area", (s**4 - 1) / 2)):
        np.testing.assert_allclose(green[name][ok], expected, atol=1e-12, err_msg=name)


def test_rigid_motion_has_no_strain():
    v, f, lm = sphere_with_polar_landmarks(48, 24)
    v = jitter_tangentially(v, f, 0.2, seed=5)
    frame = anatomical_frame(v, f, lm)
    field = strain_between(v, v @ rotation((1.0, 0.5, -2.5)).T + [30.0, -7.0, 4.0], f, frame)
    for measure in MEASURES:
        for name, values in field.components(measure).items():
            np.testing.assert_allclose(values[frame.myocardial], 0.0, atol=1e-12, err_msg=f"{measure} {name}")


def stretched_side_wall(vertices, faces, s):
    lm = cap_landmarks(vertices, 30.0 + 20.0 * np.cos(np.pi / 4))
    frame = anatomical_frame(vertices, faces, lm)
    stretched = vertices * [1.0, 1.0, s]
    side = np.abs(vertices[faces].mean(axis=1)[:, 2]) < 20.0  # the cylinder, 10 mm away from the caps
    return frame, strain_between(vertices, stretched, faces, frame).components("small"), side


@pytest.mark.parametrize("s", [0.85, 1.2])
def test_a_capsule_stretched_along_its_axis(s):
    v, f, _ = capsule()
    frame, small, side = stretched_side_wall(v, f, s)
    np.testing.assert_allclose(small["longitudinal"][side], s - 1, atol=1e-3)
    np.testing.assert_allclose(small["circumferential"][side], 0.0, atol=1e-3)
    np.testing.assert_allclose(small["shear"][side], 0.0, atol=1e-3)


def test_a_jittered_capsule_stretched_along_its_axis():
    """Vertices moved at random along the cylinder (a third of the spacing): the per-face directions of
    slivers tilt with them, but the side wall's area-weighted means hold to 1e-3."""
    v, f, _ = capsule()
    rng = np.random.default_rng(3)
    wall = np.abs(v[:, 2]) < 30.0 - 1e-9
    phi = np.arctan2(v[wall, 1], v[wall, 0]) + rng.uniform(-0.3, 0.3, wall.sum()) * 2 * np.pi / 48
    z = v[wall, 2] + rng.uniform(-0.3, 0.3, wall.sum()) * 2.0
    v[wall] = np.column_stack([20.0 * np.cos(phi), 20.0 * np.sin(phi), z])
    frame, small, side = stretched_side_wall(v, f, 1.2)
    area = frame.area_mm2[side]
    mean = {name: (area * small[name][side]).sum() / area.sum() for name in small}
    assert mean["longitudinal"] == pytest.approx(0.2, abs=1e-3)
    assert mean["circumferential"] == pytest.approx(0.0, abs=1e-3)
    within = np.abs(small["longitudinal"][side] - 0.2) < 1e-3
    assert area[within].sum() > 0.95 * area.sum()


def test_the_triangle_split_tiles_each_triangle_and_matches_monte_carlo():
    rng = np.random.default_rng(7)
    m = 400
    corners = rng.normal(size=(m, 3, 3))
    faces = np.arange(3 * m).reshape(m, 3)
    distances = rng.uniform(0, 10, (3 * m, 3))
    distances[:50] = [1.0, 1.0, 1.0]  # ties everywhere on the first faces: they go to the first region
    fractions = region_area_fractions(distances, faces)
    np.testing.assert_allclose(fractions.sum(axis=1), 1.0, atol=1e-12)
    assert (fractions >= 0).all()
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    assert (area * fractions.sum(axis=1)).sum() == pytest.approx(area.sum(), rel=1e-12)
    # Monte Carlo: uniform points in each triangle, the region of the smallest interpolated distance
    samples = 4000
    a, b = rng.uniform(size=(2, m, samples))
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    weights = np.stack([1 - a - b, a, b], axis=-1)  # (m, samples, 3 corners)
    d = np.einsum("msk,mkr->msr", weights, distances[faces])
    estimate = np.stack([(d.argmin(axis=2) == r).mean(axis=1) for r in range(3)], axis=1)
    sigma = np.sqrt(fractions * (1 - fractions) / samples)
    assert np.all(np.abs(estimate - fractions) <= 5 * sigma + 1e-12)
    np.testing.assert_array_equal(fractions[:16], np.tile([1.0, 0.0, 0.0], (16, 1)))


def test_regional_means_are_mesh_independent(phantom):
    """A smooth deformation measured on the phantom, its midpoint-subdivided copy, irregular triangulations
    (anisotropic, jittered, fan-capped, open and stitched) and a converged reference (two subdivisions)."""
    reference = subdivide_phantom(phantom, 2)
    converged = regional_table(regional_strain(reference.ed_vertices_mm, smooth_map(reference.ed_vertices_mm),
                                               reference.faces, reference.landmarks, reference.valve_faces))
    scale = np.abs(converged).max()  # about 0.13
    once = subdivide_phantom(phantom, 1)
    original = regional_table(regional_strain(phantom.ed_vertices_mm, smooth_map(phantom.ed_vertices_mm),
                                              phantom.faces, phantom.landmarks, phantom.valve_faces))
    subdivided = regional_table(regional_strain(once.ed_vertices_mm, smooth_map(once.ed_vertices_mm), once.faces,
                                                once.landmarks, once.valve_faces))
    assert np.abs(subdivided - original).max() < 0.01 * scale
    for name, (v, f, lm) in irregular_variants(phantom).items():
        valve = phantom.valve_faces if len(f) == len(phantom.faces) else None
        if isinstance(lm, str):  # open valves: capped and detected; the apex is the phantom's (at the origin)
            surface = prepare_surface(v, f, lm)
            v, f, valve = surface.vertices_mm, surface.faces, surface.valve_faces
            apex = np.array([int(np.argmin(np.linalg.norm(v, axis=1)))])
            lm = Landmarks(apex, surface.landmarks.tricuspid, surface.landmarks.pulmonary)
        table = regional_table(regional_strain(v, smooth_map(v), f, lm, valve))
        assert np.abs(table - converged).max() < 0.01 * scale, name


def test_strain_over_a_beat_peaks_at_es_and_is_zero_at_ed(phantom):
    frames, _ = phantom_sequence(phantom, 10, systole_fraction=0.4)
    result = regional_strain(frames[0], frames[4], phantom.faces, phantom.landmarks, phantom.valve_faces)
    beat = strain_over_beat(frames, phantom.faces, result.frame, result.region_fractions, 0)
    assert beat.curves.shape == (10, len(COMPONENTS), 4)
    assert (beat.curves[0] == 0).all()
    # frame k of the beat is the strain computed on its own for that pair
    for c in ("longitudinal", "circumferential", "area"):
        assert beat.curve(c, "outflow")[4] == pytest.approx(result.mean_strain["small"][c]["outflow"], abs=1e-14)
    peaks = beat.peaks()
    for c in ("longitudinal", "circumferential", "area"):
        for region in ("inlet", "outflow", "apical", "whole"):
            assert peaks[c][region]["frame"] == 4, (c, region)  # ES: the frame of largest motion
    assert peaks["area"]["whole"]["value"] < -0.05  # the wall shrinks in systole
    # the beat rises and falls with the same motion: frames of equal phase have equal strain
    np.testing.assert_allclose(beat.curves[2], beat.curves[7], atol=1e-12)
    with pytest.raises(FrameError, match="no strain curve"):
        beat.curve("radial")


def test_frames_that_do_not_correspond_are_refused(phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    frame = anatomical_frame(v, f, phantom.landmarks, phantom.valve_faces)
    with pytest.raises(FrameError, match="same \\(n, 3\\) vertices"):
        strain_between(v, v[:-1], f, frame)
    with pytest.raises(FrameError, match="anatomical frame is for"):
        strain_between(v, v, f[:-1], frame)
    with pytest.raises(FrameError, match="'small' or 'green_lagrange'"):
        strain_between(v, v, f, frame).components("engineering")
    with pytest.raises(FrameError, match="reference frame 3 is not one of the 2"):
        strain_over_beat(np.stack([v, v]), f, frame, np.ones((len(f), 3)) / 3, 3)


def test_a_collapsed_triangle_has_undefined_strain_not_a_number_in_the_means(phantom):
    v, f, lm = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks
    wall = np.flatnonzero(~phantom.valve_faces)[100]
    squashed = v.copy()
    squashed[f[wall]] = squashed[f[wall]].mean(axis=0)  # one triangle (and its neighbours' corners) to a point
    result = regional_strain(v, squashed, f, lm, phantom.valve_faces)
    assert np.isnan(result.field.small[wall]).all()
    assert all(np.isfinite(value) for measure in result.mean_strain.values() for component in measure.values()
               for value in component.values())


def test_json_finite_turns_nan_and_numpy_into_plain_json():
    document = json_finite({"a": np.float64("nan"), "b": [np.int64(3), np.inf, (1.5, np.float32(2))],
                            "c": np.array([1.0, np.nan])})
    assert document == {"a": None, "b": [3, None, [1.5, 2.0]], "c": [1.0, None]}
    json.dumps(document, allow_nan=False)


def test_rvparc_strain_writes_the_table_the_maps_and_the_per_face_mesh(phantom, tmp_path, capsys):
    ed, es, lm = write_phantom_pair(tmp_path, phantom)
    out = tmp_path / "out"
    status = main(["strain", str(ed), str(es), "--landmarks", str(lm), "--out", str(out)])
    printed, err = capsys.readouterr()
    assert status == 0, err
    assert "global longitudinal axis" in printed and "circumferential" in printed
    document = json.loads((out / "strain.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == sorted(document["files"])
    assert set(document["mean_strain"]) == set(MEASURES)
    for measure in MEASURES:
        assert set(document["mean_strain"][measure]) == set(COMPONENTS)
        for component in COMPONENTS:
            assert set(document["mean_strain"][measure][component]) == {"inlet", "outflow", "apical", "whole"}
    direct = regional_strain(phantom.ed_vertices_mm, phantom.es_vertices_mm, phantom.faces, phantom.landmarks)
    assert document["mean_strain"]["small"]["area"]["whole"] == pytest.approx(
        direct.mean_strain["small"]["area"]["whole"], rel=1e-9)
    assert (document["reference_frame"], document["deformed_frame"]) == (0, 1)
    np.testing.assert_allclose(document["global_axis"], direct.frame.global_longitudinal, atol=1e-12)
    mesh = read_mesh(out / "strain.vtk")
    np.testing.assert_allclose(mesh.vertices_mm, phantom.ed_vertices_mm, atol=1e-9)
    np.testing.assert_allclose(mesh.point_data["u"], direct.frame.u, atol=1e-9)
    np.testing.assert_allclose(mesh.point_data["displacement_mm"], phantom.es_vertices_mm - phantom.ed_vertices_mm,
                               atol=1e-9)
    ok = direct.frame.myocardial
    np.testing.assert_allclose(mesh.cell_data["small_circumferential"][ok],
                               direct.field.components()["circumferential"][ok], atol=1e-9)
    np.testing.assert_allclose(mesh.cell_data["longitudinal"][ok], direct.frame.longitudinal[ok], atol=1e-9)
    assert (out / "strain.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a second run does not overwrite without --overwrite
    assert main(["strain", str(ed), str(es), "--landmarks", str(lm), "--out", str(out)]) == 2


def test_rvparc_strain_refuses_frames_that_do_not_correspond(phantom, tmp_path, capsys):
    ed, other = tmp_path / "ed.vtk", tmp_path / "other.vtk"
    write_vtk_polydata(ed, phantom.ed_vertices_mm, phantom.faces)
    small = make_phantom(resolution=20)
    write_vtk_polydata(other, small.ed_vertices_mm, small.faces)
    assert main(["strain", str(ed), str(other), "--landmarks", "auto"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert main(["strain", str(ed), str(ed), "--reference", "0", "--deformed", "0"]) == 2
    assert "both frame 0" in capsys.readouterr().err


@pytest.mark.parametrize("names", [("z_reference.vtk", "a_deformed.vtk"), ("pre.obj", "post.obj"),
                                   ("es.vtk", "ed.vtk")])
def test_rvparc_strain_takes_the_first_file_as_the_reference_whatever_their_names(phantom, tmp_path, capsys, names):
    from rv_parcellation.core.io import write_surface
    from rv_parcellation.core.landmarks import save_landmarks_json

    reference, deformed = (tmp_path / n for n in names)
    write_surface(reference, phantom.ed_vertices_mm, phantom.faces)
    write_surface(deformed, 1.1 * phantom.ed_vertices_mm, phantom.faces)  # a 10% stretch of the first file
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    out = tmp_path / "out"
    assert main(["strain", str(reference), str(deformed), "--landmarks", str(tmp_path / "lm.json"),
                 "--out", str(out)]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err  # no frame was given: the report said "ED = frame 0 (given)"
    assert "reference = frame 0 (the files in the order given)" in err and "(given)" not in err, err
    assert "beyond what a heartbeat does" not in err  # a 10% stretch is a heartbeat's
    document = json.loads((out / "strain.json").read_text())
    assert document["frame_names"] == list(names)
    # frames numbered in the order given, the subject named after the reference (they were numbered by name)
    assert (document["reference_frame"], document["deformed_frame"]) == (0, 1), document
    assert document["subject"] == reference.stem and f"strain of frame 1 ({names[1]}) against frame 0" in err
    assert document["mean_strain"]["small"]["longitudinal"]["whole"] == pytest.approx(0.1, abs=1e-6)


def test_rvparc_strain_refuses_a_mirrored_deformed_frame(phantom, tmp_path, capsys):
    from rv_parcellation.core.landmarks import save_landmarks_json

    write_vtk_polydata(tmp_path / "ed.vtk", phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(tmp_path / "mirror.vtk", phantom.ed_vertices_mm * [-1, 1, 1], phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    assert main(["strain", str(tmp_path / "ed.vtk"), str(tmp_path / "mirror.vtk"), "--landmarks",
                 str(tmp_path / "lm.json")]) == 2
    assert "mirrored or turned inside out" in capsys.readouterr().err


def test_rvparc_strain_names_a_frame_that_does_not_exist_by_its_option(phantom, tmp_path, capsys):
    """``--deformed 99`` on a sequence was refused as 'ES frame 99 does not exist'."""
    from rv_parcellation.core.inputs.phantom import write_phantom_beat
    from rv_parcellation.core.landmarks import save_landmarks_json

    p, folder = write_phantom_beat(tmp_path, 3)
    save_landmarks_json(tmp_path / "lm.json", p.landmarks)
    for option, role in (("--deformed", "deformed"), ("--reference", "reference")):
        assert main(["strain", str(folder), "--landmarks", str(tmp_path / "lm.json"), option, "99"]) == 2
        assert f"{role} frame 99 does not exist: the sequence has frames 0..2" in capsys.readouterr().err
    assert main(["strain", str(folder), "--landmarks", str(tmp_path / "lm.json"), "--deformed", "0"]) == 2
    assert "reference and deformed are both frame 0" in capsys.readouterr().err  # the reference by volume: 0


def test_strain_between_two_ventricles_is_warned_as_beyond_a_heartbeat(phantom, tmp_path, capsys):
    """Two TomTec exports share one topology: HC 22's ES frame against ToF 33's ED ran without a word and
    reported an area strain of +268%."""
    from rv_parcellation.core.io import write_surface
    from rv_parcellation.core.landmarks import save_landmarks_json

    write_surface(tmp_path / "a.vtk", phantom.ed_vertices_mm, phantom.faces)
    write_surface(tmp_path / "b.vtk", 1.9 * phantom.ed_vertices_mm, phantom.faces)  # another, larger heart
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    out = tmp_path / "out"
    assert main(["strain", str(tmp_path / "a.vtk"), str(tmp_path / "b.vtk"), "--landmarks", str(tmp_path / "lm.json"),
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "mean strain (longitudinal +90%, circumferential +90%, area +261%) is beyond what a heartbeat does" in err
    assert any("beyond what a heartbeat does" in w for w in json.loads((out / "strain.json").read_text())["warnings"])
