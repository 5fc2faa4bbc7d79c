"""The whole beat: sequences read and repaired once, one volume mesh carried to every frame, curves and EF."""
from __future__ import annotations

import csv
import json
import sys
from dataclasses import replace

import numpy as np
import pytest

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import FrameError, SurfaceError
from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export, phantom_sequence
from rv_parcellation.core.inputs.sequence import load_sequence, natural_key, read_sequence
from rv_parcellation.core.io import write_obj, write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.cycle import parcellate_cycle
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import forget_meshes

N_FRAMES = 20


@pytest.fixture(scope="module")
def phantom():
    return make_phantom(resolution=24)


@pytest.fixture(scope="module")
def beat(phantom):
    frames, times = phantom_sequence(phantom, N_FRAMES)
    es = int(np.argmin([abs(t - 0.4 * 800) for t in times]))
    return frames, times, es, parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, es, times)


def volumes(result) -> np.ndarray:
    return np.array([result.volumes_ml[r] for r in REGIONS])


def test_every_frame_on_the_carried_mesh_matches_a_fresh_parcellation(phantom, beat):
    frames, times, es, cycle = beat
    assert [f.mesh for f in cycle.frames] == ["ED"] + ["carried"] * (N_FRAMES - 1)
    assert cycle.report == []
    ed = cycle.ed_parcellation
    # fTetWild is not deterministic: the fresh meshes' own spread, from two fresh runs of one frame
    again = [forget_meshes() or volumes(parcellate(frames[es], phantom.faces, distances=ed.distances))
             for _ in range(2)]  # two fTetWild runs, not one kept
    spread = np.abs(again[0] - again[1]) / again[0]
    for k in (3, es, 13, N_FRAMES - 1):
        fresh = volumes(parcellate(frames[k], phantom.faces, distances=ed.distances))
        carried = volumes(cycle.frames[k])
        # the fresh default mesh is itself up to 0.23% off converged on the phantom (README's accuracy table)
        np.testing.assert_array_less(np.abs(carried / fresh - 1), spread + 3e-3, err_msg=f"frame {k}")
    # The regions of every carried frame add up to its mesh, and the mesh to the surface.
    for f in cycle.frames:
        assert f.total_ml == pytest.approx(f.volume_mesh_volume_ml, rel=1e-12)
        assert f.volume_mesh_volume_ml == pytest.approx(f.enclosed_volume_ml, rel=2e-3)


def test_a_beat_the_one_pass_mesh_carries_is_meshed_once_with_one_pass(phantom, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module

    frames, times = phantom_sequence(phantom, 6)
    passes = []
    real = cycle_module.tetrahedralise
    monkeypatch.setattr(cycle_module, "tetrahedralise", lambda *a: passes.append(a[2].max_iterations) or real(*a))
    cycle = parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 2, times)
    assert passes == [1]  # the ten passes of BEAT_MESH are not paid for
    assert [f.mesh for f in cycle.frames] == ["ED"] + ["carried"] * 5 and cycle.report == []


def test_of_two_ed_meshes_that_fold_the_one_folding_on_fewer_frames_is_kept(phantom, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module

    frames, times = phantom_sequence(phantom, 6)
    made = []
    real = cycle_module.tetrahedralise
    monkeypatch.setattr(cycle_module, "tetrahedralise", lambda *a: made.append(real(*a)) or made[-1])
    folding = iter([[1, 3], [1, 3, 4]])  # the one-pass mesh on 2 frames, the ten-pass one on 3
    monkeypatch.setattr(cycle_module, "_folding_frames", lambda *a: next(folding))
    cycle = parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 2, times)
    assert len(made) == 2 and cycle.mesh_levels[0] == len(made[0].tets)  # the first, one-pass mesh carries
    assert ("the ED volume mesh of one optimisation pass would turn over more than 0.01% of the cavity on frame 1 "
            "and 1 more frame; meshed again with up to 10 passes, on frame 1 and 2 more frames: the one-pass mesh "
            "kept") in cycle.report


def test_the_volume_mesh_line_says_which_frames_were_not_carried(beat):
    from rv_parcellation.core.jobs.cycle_job import _where_carried

    cycle = beat[3]
    assert _where_carried(cycle) == "carried to every frame"
    frames = [replace(f, mesh="fresh" if f.frame in (2, 5) else "failed" if f.frame == 7 else f.mesh)
              for f in cycle.frames]
    assert _where_carried(replace(cycle, frames=frames)) == (f"carried to {N_FRAMES - 3} frames (2 frames meshed "
                                                             "afresh, 1 frame left out)")
    assert frames[7].progress_line().endswith("left out (not a valid surface; the report says why)")


def _record_of(cycle):
    """A beat's frames as parcellate_cycle records them (for its warnings)."""
    from rv_parcellation.core.parcellation import cycle as cycle_module

    record = cycle_module._FrameRecord(len(cycle.frames), cycle.ed, cycle.es, None, None)
    record.done = dict(enumerate(cycle.frames))
    record.report = list(cycle.report)
    return record


def _three_frames_whose_es_crosses_itself(monkeypatch):
    """(phantom, frames, times) of a 3-frame phantom beat whose ES frame (2) is taken to cross itself."""
    from types import SimpleNamespace

    from rv_parcellation.core.parcellation import cycle as cycle_module

    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, 3)
    real = cycle_module.find_self_intersections
    crossing = lambda v, f, max_pairs=None: (SimpleNamespace(count=1) if np.array_equal(v, frames[2])  # noqa: E731
                                            else real(v, f, max_pairs=max_pairs))
    monkeypatch.setattr(cycle_module, "find_self_intersections", crossing)
    return phantom, frames, times


def test_an_es_frame_measured_across_its_crossing_is_reported_once_for_the_level_kept(monkeypatch):
    """HC 42's ES frame crosses itself: the report said so twice, once per level the refinement tried
    (1,325 and 10,620 tetrahedra turned over), as if they were two findings."""
    from rv_parcellation.core.parcellation import cycle as cycle_module
    from rv_parcellation.core.parcellation import mesh_motion

    phantom, frames, times = _three_frames_whose_es_crosses_itself(monkeypatch)
    levels = mesh_motion.CarriedMesh.levels  # and a few slivers turned over there, more on a finer level

    def slivers_turned(carried, vertices_mm, faces):
        moved, meshes = levels(carried, vertices_mm, faces)
        return replace(moved, n_inverted=len(moved.mesh.tets) // 1000), meshes

    monkeypatch.setattr(mesh_motion.CarriedMesh, "levels", slivers_turned)
    cycle = parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 2, times, target_error=1e-9)
    assert len(cycle.mesh_levels) >= 3  # refined more than once: more than one level was tried
    said = [line for line in cycle.report if "intersects itself" in line]
    assert len(said) == 1, said
    # its estimate's warning says it crosses itself and is not refined for, not to check the convergence
    monkeypatch.setattr(cycle_module, "ACCURACY_WARNING", 0.0)
    warned = [line for line in cycle_module._accuracy_warnings(_record_of(cycle)) if "the ES frame" in line]
    assert warned and (f"the frame's surface crosses itself, so it is measured across the crossing on the carried "
                       f"mesh ({cycle.mesh_levels[-1] // 1000} tetrahedra turned over there, counted in full) and not "
                       "refined for") in warned[0]
    assert "--check-convergence" not in warned[0]
    assert not any("crosses itself" in line for line in cycle_module._accuracy_warnings(_record_of(cycle))
                   if "the ED frame" in line)  # the others: check the convergence
    assert said[0].startswith(f"the ES frame (frame 2) intersects itself (1 pair of faces cross): parcellated on the "
                              f"carried ED mesh, which turns over {cycle.mesh_levels[-1] // 1000} tetrahedra")
    # the frame says it crosses itself, the report's words aside (the warning read them before), and so do
    # volumes.csv and result.json, with the tetrahedra turned over on each frame
    assert [f.crosses_itself for f in cycle.frames] == [False, False, True]
    quiet = _record_of(cycle)
    quiet.report = []
    assert "crosses itself" in next(w for w in cycle_module._accuracy_warnings(quiet) if "the ES frame" in w)
    from rv_parcellation.core.jobs.cycle_job import cycle_rows

    rows = cycle_rows(cycle)
    assert [r["crosses_itself"] for r in rows] == [False, False, True]
    assert [r["turned_over_tetrahedra"] for r in rows] == [f.n_inverted for f in cycle.frames]
    assert rows[2]["turned_over_tetrahedra"] == cycle.mesh_levels[-1] // 1000


def test_a_frame_that_crosses_itself_does_not_drive_the_refinement(monkeypatch):
    """HC 42's ES frame crosses itself: its folds, untangled differently on each level, changed its regions
    by 0.5% between levels, and refining for it took the beat to 275k tetrahedra and 151 s (from 9 s)."""
    from rv_parcellation.core.parcellation import cycle as cycle_module

    phantom, frames, times = _three_frames_whose_es_crosses_itself(monkeypatch)
    changes = []

    def far_from_converged_but_on_ed(result, coarse_ml):  # each level does ED first, then the checked ES frame
        changes.append(result)
        return {r: 0.0 if result is changes[0] or len(changes) % 2 else 0.5 * result.volumes_ml[r] for r in coarse_ml}

    monkeypatch.setattr(cycle_module, "_change_ml", far_from_converged_but_on_ed)
    monkeypatch.setattr(cycle_module, "MAX_BEAT_TETRAHEDRA", 1_000_000)
    cycle = parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 2, times)
    assert len(cycle.mesh_levels) == 2  # the first level was kept: ED had converged
    said = [line for line in cycle.report if "intersects itself" in line]
    assert cycle.frames[2].mesh == "carried" and said
    assert "turns over 0 tetrahedra there (0 mm³" in said[0]  # it said '-0 mm³'
    assert said[0].endswith("the mesh is not refined for this frame)")


def test_regional_ef_and_curves(beat):
    frames, times, es, cycle = beat
    table = cycle.volumes_ml()
    assert table.shape == (N_FRAMES, 3)
    assert cycle.es == es and np.argmin(table.sum(axis=1)) == es and np.argmax(table.sum(axis=1)) == 0
    ef = cycle.ejection_fraction_percent
    ed_ml, es_ml = table[0], table[es]
    np.testing.assert_allclose([ef[r] for r in REGIONS], 100 * (ed_ml - es_ml) / ed_ml, rtol=1e-12)
    assert cycle.warnings == []


@pytest.fixture(scope="module")
def dented(phantom):
    """ED, ED with a sharp dent 14 mm deep in the middle of the free wall, ES."""
    v, f = phantom.ed_vertices_mm, phantom.faces
    tri = v[f]
    normal = np.zeros_like(v)
    for k in range(3):
        np.add.at(normal, f[:, k], np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    centre = np.argmin(v[:, 1])  # the middle of the free wall
    direction = normal[centre] / np.linalg.norm(normal[centre])
    dent = v - 14.0 * np.exp(-np.sum((v - v[centre]) ** 2, axis=1) / 25.0)[:, None] * direction  # a sharp fold in
    return np.stack([v, dent, phantom.es_vertices_mm])


def test_a_dent_that_folds_the_carried_mesh_is_untangled_and_carried(phantom, dented):
    cycle = parcellate_cycle(dented, phantom.faces, phantom.landmarks, 0, 2)
    dent = cycle.frames[1]
    assert [f.mesh for f in cycle.frames] == ["ED", "carried", "carried"] and cycle.report == []
    # without untangling it is meshed afresh (the next test); any left have their four points on the surface
    assert dent.n_inverted < 20
    fresh = volumes(parcellate(dented[1], phantom.faces, distances=cycle.ed_parcellation.distances))
    error = np.array([dent.error_ml[r] for r in REGIONS])
    # the fresh default mesh is itself up to 0.23% off converged on the phantom (README's accuracy table)
    np.testing.assert_array_less(np.abs(volumes(dent) - fresh), error + 3e-3 * fresh)
    assert dent.total_ml == pytest.approx(dent.enclosed_volume_ml, rel=2e-3)


def test_the_untangled_points_kept_for_a_frame_are_not_the_ones_handed_out(phantom, dented):
    """A frame's untangled points are kept for its second move; the kept array was the returned mesh's."""
    from rv_parcellation.core.parcellation.mesh_motion import carry_mesh
    from rv_parcellation.core.parcellation.tetrahedralise import SURFACE_MESH, tetrahedralise

    carried = carry_mesh(tetrahedralise(dented[0], phantom.faces, SURFACE_MESH), dented[0], phantom.faces)
    first = carried.levels(dented[1], phantom.faces)[1]
    assert carried._untangled  # the dent folded the mesh, and its untangled points are kept
    kept = [mesh.points_mm.copy() for mesh in first]
    for mesh in first:
        mesh.points_mm[:] *= 2.0  # a caller that moves what it got
    for mesh, points in zip(carried.levels(dented[1], phantom.faces)[1], kept):
        np.testing.assert_array_equal(mesh.points_mm, points)


def test_a_refined_carried_mesh_does_not_untangle_its_coarser_levels_again(phantom, dented, monkeypatch):
    """Its coarser levels are the unrefined mesh's: they were untangled a second time (review)."""
    from rv_parcellation.core.parcellation import mesh_motion
    from rv_parcellation.core.parcellation.tetrahedralise import SURFACE_MESH, tetrahedralise

    untangled = []  # the levels (by their tetrahedra) untangle moved points on
    real = mesh_motion.untangle

    def counted(mesh, ed_volumes_mm3, volumes_mm3=None):
        out = real(mesh, ed_volumes_mm3, volumes_mm3)
        if out is not mesh:
            untangled.append(len(mesh.tets))
        return out

    monkeypatch.setattr(mesh_motion, "untangle", counted)
    carried = mesh_motion.carry_mesh(tetrahedralise(dented[0], phantom.faces, SURFACE_MESH), dented[0],
                                     phantom.faces)
    before = carried.levels(dented[1], phantom.faces)[1]
    first = list(untangled)
    assert first  # the dent folds the mesh
    after = carried.refined_once_more().levels(dented[1], phantom.faces)[1]
    assert not set(untangled[len(first):]) & set(first)  # only the new level, if it folds
    for old, new in zip(before, after):
        np.testing.assert_array_equal(old.points_mm, new.points_mm)


def test_a_fold_the_untangling_cannot_undo_is_meshed_afresh(phantom, dented, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module
    from rv_parcellation.core.parcellation import mesh_motion

    # Without untangling the dent turns over tetrahedra of the carried (optimised) mesh: frame 1 alone is
    # meshed afresh.
    monkeypatch.setattr(mesh_motion, "untangle", lambda mesh, ed_volumes_mm3, volumes_mm3=None: mesh)
    frames, f = dented, phantom.faces
    passes = []
    real = cycle_module.tetrahedralise
    monkeypatch.setattr(cycle_module, "tetrahedralise", lambda *a: passes.append(a[2].max_iterations) or real(*a))
    cycle = parcellate_cycle(frames, f, phantom.landmarks, 0, 2)
    assert cycle.frames[1].mesh == "fresh" and cycle.frames[1].n_inverted > 0
    assert cycle.frames[2].mesh == "carried"
    # the one-pass mesh folds there: the ED frame is meshed again with ten passes, which fold too
    assert passes[:2] == [1, 10] and len(passes) == 3
    assert cycle.report[0].startswith("frame 1: the carried ED volume mesh would invert")
    assert any(line.startswith("the ED volume mesh of one optimisation pass would turn over more than 0.01% of the "
                               "cavity on frame 1; meshed again with up to 10 passes, on frame 1: that one kept")
               for line in cycle.report)
    assert len(cycle.frames[1].error_ml) == 3
    assert cycle.frames[1].timings_s["tetrahedralise"] > 0  # its own fTetWild run is in its timings
    assert cycle.frames[1].total_ml == pytest.approx(cycle.frames[1].enclosed_volume_ml, rel=2e-3)


def test_frames_are_read_in_natural_order_and_must_share_a_topology(phantom, tmp_path):
    frames, _ = phantom_sequence(phantom, 12)
    for k, x in enumerate(frames):
        write_vtk_polydata(tmp_path / f"beat_{k + 1}.vtk", x, phantom.faces)
    sequence = read_sequence(tmp_path)
    assert sequence.names == tuple(f"beat_{k}.vtk" for k in range(1, 13))  # beat_2 before beat_10
    np.testing.assert_array_equal(sequence.frames_mm, frames)
    assert sorted(["f10", "f2", "F1"], key=natural_key) == ["F1", "f2", "f10"]
    assert sorted(["f10", "f1²0", "f2"], key=natural_key) == ["f1²0", "f2", "f10"]  # '²' is not a digit to sort by
    assert read_sequence(str(tmp_path / "beat_*.vtk")).names == sequence.names  # a pattern, the same order
    assert read_sequence([tmp_path / "beat_10.vtk", tmp_path / "beat_9.vtk"]).names == ("beat_9.vtk", "beat_10.vtk")
    write_vtk_polydata(tmp_path / "beat_7.vtk", frames[6][:-1], phantom.faces[np.all(phantom.faces < len(frames[6]) - 1,
                                                                                     axis=1)])
    with pytest.raises(FrameError, match=r"beat_7\.vtk has \d+ vertices, beat_1\.vtk has \d+ \(a truncated or "
                                         r"incomplete file\?\): every frame"):
        read_sequence(tmp_path)
    # cut inside the faces: all the vertices, 8 faces (it said 'other faces')
    write_vtk_polydata(tmp_path / "beat_7.vtk", frames[6], phantom.faces[:8])
    expected = rf"beat_7\.vtk has 8 faces, beat_1\.vtk has {len(phantom.faces)} \(a truncated"
    with pytest.raises(FrameError, match=expected):
        read_sequence(tmp_path)


def test_an_open_two_patch_sequence_is_repaired_once_into_one_topology(phantom, tmp_path):
    frames, _ = phantom_sequence(phantom, 6)
    for k, x in enumerate(frames):
        write_obj(tmp_path / f"cmr_{k}.obj", *open_two_patch_export(replace(phantom, ed_vertices_mm=x)))
    sequence = load_sequence(tmp_path)
    assert sequence.frames_mm.shape[0] == 6 and sequence.faces.max() < sequence.frames_mm.shape[1]
    assert any(line.startswith("capped an open boundary loop") for line in sequence.report)
    assert sequence.ed == 0 and sequence.es in (2, 3)  # frames 2 and 3 are equally contracted
    # every frame is closed with the ED faces, and each cap centre follows its own frame's annulus
    from rv_parcellation.core.mesh.surface_checks import check_surface

    for x in sequence.frames_mm:
        check_surface(x, sequence.faces, carried=True)
    cycle = parcellate_cycle(sequence.frames_mm, sequence.faces, sequence.landmarks, sequence.ed, sequence.es)
    assert all(f.mesh in ("ED", "carried") for f in cycle.frames)


def test_rvparc_cycle_writes_curves_tables_and_ef(phantom, tmp_path, capsys):
    frames, times = phantom_sequence(phantom, 8)
    from support.shapes import write_tomtec_zip

    path = write_tomtec_zip(tmp_path / "p.UCD.data.zip", frames, phantom.faces, times, ed_ms=0, es_ms=times[3])
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    status = main(["cycle", str(path), "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "frame 5 (500 ms)" in err and "EF (%)" in out
    rows = list(csv.DictReader(open(tmp_path / "out" / "volumes.csv")))
    assert [int(r["frame"]) for r in rows] == list(range(8)) and float(rows[5]["time_ms"]) == 500.0
    assert {r["mesh"] for r in rows} == {"ED", "carried"}
    summary = json.loads((tmp_path / "out" / "result.json").read_text())
    assert (summary["ed_frame"], summary["es_frame"]) == (0, 3)
    # the mesh the beat kept is recorded (the settings say up to ten passes; the one-pass mesh carried it)
    assert summary["ed_mesh_optimisation_passes"] == 1 and summary["mesh_settings"]["max_iterations"] == 10
    assert "carried to every frame" in err
    for r in REGIONS:
        ed_ml, es_ml = float(rows[0][f"{r}_ml"]), float(rows[3][f"{r}_ml"])
        assert summary["ejection_fraction_percent"][r] == pytest.approx(100 * (ed_ml - es_ml) / ed_ml, rel=1e-9)
    # strain against ED: zero at ED, the wall shrinks towards ES, and the peaks name their frame
    assert all(float(rows[0][f"strain_{c}_whole"]) == 0.0 for c in ("longitudinal", "circumferential", "area"))
    assert float(rows[3]["strain_area_whole"]) < -0.05
    peak = summary["strain"]["peaks"]["area"]["whole"]
    assert peak["frame"] == 3 and peak["value"] == pytest.approx(float(rows[3]["strain_area_whole"]), rel=1e-9)
    for name in ("volumes.png", "strain.png", "ed_regions.png", "es_regions.png"):
        assert (tmp_path / "out" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(summary["files"])


def test_a_broken_frame_is_left_out_with_a_warning_but_a_broken_es_frame_stops(phantom, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module

    frames, times = phantom_sequence(phantom, 5)
    broken = frames.copy()
    broken[3, 0] = [0.0, 0.0, -200.0]  # a vertex pulled through the far wall: frame 3 intersects itself
    passes = []
    real = cycle_module.tetrahedralise
    monkeypatch.setattr(cycle_module, "tetrahedralise", lambda *a: passes.append(a[2].max_iterations) or real(*a))
    cycle = parcellate_cycle(broken, phantom.faces, phantom.landmarks, 0, 2, times)
    # the broken frame folds every mesh: it did not make the beat pay for a ten-pass mesh of ED as well
    assert passes == [1] and not any("meshed again" in line for line in cycle.report)
    assert cycle.frames[3].mesh == "failed" and np.isnan(cycle.frames[3].total_ml)
    assert cycle.warnings[0].startswith("warning: frame 3 is left out: frame 3 intersects itself")
    assert np.isfinite(cycle.volumes_ml()[[0, 1, 2, 4]]).all()
    with pytest.raises(SurfaceError, match="the ES frame \\(frame 3\\) intersects itself"):
        parcellate_cycle(broken, phantom.faces, phantom.landmarks, 0, 3, times)


def test_collapsed_flat_and_mirrored_frames_are_refused_before_any_native_library(phantom):
    frames, times = phantom_sequence(phantom, 5)
    for broken in (lambda x: x * 0 + x.mean(axis=0), lambda x: x * [1, 1, 0], lambda x: x * [-1, 1, 1]):
        beat = frames.copy()
        beat[3] = broken(beat[3])  # collapsed to a point (crashed fTetWild), flattened, mirrored
        cycle = parcellate_cycle(beat, phantom.faces, phantom.landmarks, 0, 2, times)
        assert cycle.frames[3].mesh == "failed" and cycle.warnings[0].startswith("warning: frame 3 is left out")
        beat[2] = broken(beat[2])
        with pytest.raises(SurfaceError, match="the ES frame \\(frame 2\\)"):
            parcellate_cycle(beat, phantom.faces, phantom.landmarks, 0, 2, times)


def test_a_collapsed_or_broken_middle_frame_is_not_taken_as_es_and_the_beat_is_written(phantom, tmp_path, capsys):
    """ES by volume skips a frame that is no ventricle (0 ml when collapsed), and a frame left out (NaN)
    does not break the volume plot (it stopped the run with exit 1)."""
    from rv_parcellation.core.cli import main
    from rv_parcellation.core.io import write_vtk_polydata
    from rv_parcellation.core.landmarks import save_landmarks_json

    frames, _ = phantom_sequence(phantom, 6)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    for kind, where, broken in (("collapsed", 3, lambda x: x * 0 + x.mean(axis=0)),  # frame 3 was ES
                                ("pushed", 1, lambda x: np.vstack([[[0.0, 0.0, -200.0]], x[1:]]))):
        beat = tmp_path / kind
        beat.mkdir()
        for k, frame in enumerate(frames):
            write_vtk_polydata(beat / f"f{k:02d}.vtk", broken(frame) if k == where else frame, phantom.faces)
        out = tmp_path / f"out_{kind}"
        status = main(["cycle", str(beat), "--landmarks", str(tmp_path / "lm.json"), "--out", str(out)])
        err = capsys.readouterr().err
        assert status == 0, err
        summary = json.loads((out / "result.json").read_text())
        assert summary["es_frame"] != where and f"frame {where} is left out" in err
        assert (out / "volumes.png").read_bytes()[:4] == b"\x89PNG"
        # no strain of a frame that is no valid surface: its peaks were taken from it (a 180% "peak")
        peaks = [p for regions in summary["strain"]["peaks"].values() for p in regions.values() if p]
        assert peaks and all(p["frame"] != where for p in peaks)
        with open(out / "volumes.csv", newline="") as table:
            row = list(csv.DictReader(table))[where]
        assert all(row[c] == "" for c in row if c.startswith("strain_")), row
        assert row["turned_over_tetrahedra"] == row["crosses_itself"] == "" and row["mesh"] == "failed", row


def test_without_matplotlib_cycle_strain_and_batch_write_every_file_figures_included(phantom, tmp_path, capsys,
                                                                                      monkeypatch):
    """Blender ships no matplotlib: ``blender --command rv_parcellation cycle`` wrote no curves (volumes.png,
    strain.png), strain no maps and batch no cohort_ef.png. The figures are now drawn with numpy, so every
    file is written without it, as in Blender."""
    from support.png import read_png
    from support.shapes import write_tomtec_zip

    from rv_parcellation.core.outputs.figure import REGION_RGB

    frames, times = phantom_sequence(phantom, 4)
    path = write_tomtec_zip(tmp_path / "p.UCD.data.zip", frames, phantom.faces, times, ed_ms=0, es_ms=times[2])
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as in Blender: import matplotlib fails
    lm = ["--landmarks", str(tmp_path / "lm.json")]
    assert main(["cycle", str(path), *lm, "--out", str(tmp_path / "cycle")]) == 0
    assert "not drawn" not in capsys.readouterr().err
    summary = json.loads((tmp_path / "cycle" / "result.json").read_text())
    written = sorted(p.name for p in (tmp_path / "cycle").iterdir())
    assert written == sorted(summary["files"]) == ["ed_regions.png", "es_regions.png", "result.json", "strain.png",
                                                   "volumes.csv", "volumes.png"]
    curves = read_png(tmp_path / "cycle" / "volumes.png")
    for rgb in REGION_RGB.values():  # each region's curve is drawn in its colour
        assert (np.abs(curves.astype(int) - rgb).max(axis=-1) < 12).sum() > 200, rgb
    assert main(["strain", str(path), *lm, "--out", str(tmp_path / "strain")]) == 0
    assert sorted(p.name for p in (tmp_path / "strain").iterdir()) == ["strain.json", "strain.png", "strain.vtk"]
    manifest = tmp_path / "cohort.csv"
    manifest.write_text(f"subject,input,landmarks,ed,es\ns1,{path},{tmp_path / 'lm.json'},,\n")
    assert main(["batch", str(manifest), "--out", str(tmp_path / "batch")]) == 0
    assert sorted(p.name for p in (tmp_path / "batch").iterdir() if p.is_file()) == [
        "batch.json", "cohort_ef.png", "cohort_summary.csv", "cohort_volumes.csv"]


@pytest.mark.parametrize("command", ["cycle", "batch"])
def test_an_edge_length_outside_its_range_is_refused_naming_the_option(tmp_path, capsys, command):
    (tmp_path / "beat").mkdir()
    assert main([command, str(tmp_path / "beat"), "--edge-length", "0.9", "--out", str(tmp_path / "out")]) == 2
    assert "--edge-length: the edge length 0.9 is not a fraction of the diagonal between 0.002 and 0.5" in \
        capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def carried_beat(phantom):
    """A beat's _Beat after its ED and ES frames, and the jobs of its other frames (the last one broken)."""
    from rv_parcellation.core.parcellation import cycle as cycle_module

    frames, times = phantom_sequence(phantom, 8)
    frames[7, 0] = [0.0, 0.0, -200.0]  # a vertex pulled through the far wall: frame 7 is refused
    seen = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cycle_module, "_carry_all", lambda beat, jobs, done: seen.update(
            beat=beat, jobs=jobs, notes=list(beat.notes), serial=cycle_module._carry_frames(beat, jobs, done)[0]))
        parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 3, times)
    del seen["beat"].notes[len(seen["notes"]):]  # as before the other frames
    return seen["beat"], seen["jobs"], seen["serial"]


def _comparable(outcome):
    """A carried frame's outcome without its timings (which differ run to run)."""
    if isinstance(outcome, Exception):
        return type(outcome).__name__, str(outcome)
    return replace(outcome, timings_s={})


def test_frames_carried_in_a_child_process_are_those_carried_here_to_the_bit(carried_beat, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module

    beat, jobs, serial = carried_beat
    serial = [(k, _comparable(o)) for k, o in serial]
    assert [k for k, _ in serial] == [1, 2, 4, 5, 6, 7] and isinstance(serial[-1][1], tuple)
    before = list(beat.notes)
    started = []
    real_run_beside = cycle_module.run_beside
    monkeypatch.setattr(cycle_module, "CHILD_START_S", 0.0)  # a child that costs nothing to start
    monkeypatch.setattr(cycle_module, "run_beside", lambda *a: started.append(len(a[1][1])) or real_run_beside(*a))
    told = []
    cycle_module._carry_all(beat, jobs, lambda k, outcome: told.append((k, _comparable(outcome))))
    assert started == [3]  # half the frames went to the child, the broken one among them
    assert told == serial  # the same figures, told in frame order; the child's error came back
    assert beat.notes == before


def test_frames_are_carried_here_when_no_worker_may_start(carried_beat, monkeypatch):
    from rv_parcellation.core.parcellation import cycle as cycle_module

    beat, jobs, _ = carried_beat
    monkeypatch.setattr(cycle_module, "CHILD_START_S", 0.0)
    monkeypatch.setattr(cycle_module, "workers_available", lambda: False)  # inside Blender, or in a worker
    monkeypatch.setattr(cycle_module, "run_beside", lambda *a: pytest.fail("a child was started"))
    told = []
    cycle_module._carry_all(beat, jobs[:2], lambda k, outcome: told.append(k))
    assert told == [1, 2]


def test_a_carried_mesh_pickles_without_its_factorisation_and_moves_alike_after(carried_beat):
    import pickle

    beat, jobs, _ = carried_beat
    anchors = beat.carried.anchors
    assert "_solve" not in anchors.__getstate__()  # SuperLU's factorisation does not pickle
    again = pickle.loads(pickle.dumps(beat))
    vertices_mm = jobs[1][1]
    here, _ = beat.carried.levels(vertices_mm, beat.faces)
    there, _ = again.carried.levels(vertices_mm, again.faces)
    np.testing.assert_array_equal(here.mesh.points_mm, there.mesh.points_mm)


def test_a_frame_with_points_at_infinity_is_left_out_without_numpy_warnings(monkeypatch):
    """It was moved, refined and measured for folds before being checked: 'invalid value' warnings."""
    import warnings

    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, 5)
    frames[3, :40] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        cycle = parcellate_cycle(frames, phantom.faces, phantom.landmarks, 0, 2, times)
    assert [f.mesh for f in cycle.frames] == ["ED", "carried", "carried", "failed", "carried"]
    assert "NaN or infinite coordinates" in cycle.warnings[0]


def test_carried_frames_that_keep_tetrahedra_turned_over_are_named_in_one_line():
    """HC 45's export keeps 1-59 tetrahedra turned over on 24 frames that do not cross themselves (folds with
    all four points on the surface, which the untangling cannot reach): volumes.csv counted them, and the
    report said nothing of them. Frames crossing themselves have their own line; ED and fresh frames none."""
    from rv_parcellation.core.parcellation.cycle import FrameVolumes, _FrameRecord, _turned_over_note

    record = _FrameRecord(8, 0, 3, None, None)
    kinds = [("ED", 0, False), ("carried", 2, False), ("carried", 5, False), ("carried", 0, False),
             ("carried", 7, True), ("carried", 1, False), ("fresh", 900, False), ("carried", 3, False)]
    for k, (mesh, turned_over, crosses) in enumerate(kinds):
        record.done[k] = FrameVolumes(k, None, {r: 10.0 for r in REGIONS}, 30.0, 30.0, mesh, turned_over,
                                      crosses_itself=crosses)
    (line,) = _turned_over_note(record)
    assert line.startswith("frames 1-2, 5 and 7: the carried ED mesh keeps 1-5 tetrahedra turned over"), line
    assert "0.01% of the cavity" in line and "error estimate" in line
    record.done = {k: replace(f, n_inverted=0) if k != 5 else f for k, f in record.done.items()}
    assert _turned_over_note(record)[0].startswith("frame 5: the carried ED mesh keeps 1 tetrahedra")
    record.done[5] = replace(record.done[5], n_inverted=0)
    assert _turned_over_note(record) == []


def test_the_convergence_check_measures_ed_on_a_mesh_finer_than_the_beats(tmp_path, capsys, monkeypatch):
    """--check-convergence took the single frame's refinement rule, which stops at a fixed edge length while
    the beat refines until its estimate is met: its "half the edge length" mesh had as few tetrahedra as the
    beat's (41,976 against 37,216 on ToF 20), or 8x fewer with --edge-length 0.1."""
    from rv_parcellation.core.inputs.phantom import write_phantom_beat
    from rv_parcellation.core.jobs import cycle_job

    p, folder = write_phantom_beat(tmp_path, 3, resolution=16)
    save_landmarks_json(tmp_path / "lm.json", p.landmarks)
    for edge in ("0.05", "0.1"):
        out = tmp_path / f"out{edge}"
        assert main(["cycle", str(folder), "--landmarks", str(tmp_path / "lm.json"), "--check-convergence",
                     "--edge-length", edge, "--out", str(out)]) == 0
        document = json.loads((out / "result.json").read_text())
        check, levels = document["convergence"], document["volume_mesh"]["tetrahedra_per_level"]
        assert check["finer_refinements"] == len(levels) and check["default_tetrahedra"] == levels[-1]
        assert check["finer_tetrahedra"] > 4 * levels[-1], (edge, check)  # 8x of another fTetWild run's levels
        assert check["converged"] and max(abs(c) for c in check["change_percent"].values()) < 0.3
        assert "on a mesh of half the edge length (" in capsys.readouterr().err
    monkeypatch.setattr(cycle_job, "CHECK_TETRAHEDRA", 1000)  # too large a check is skipped, and said
    assert main(["cycle", str(folder), "--landmarks", str(tmp_path / "lm.json"), "--check-convergence",
                 "--out", str(tmp_path / "skipped")]) == 0
    document = json.loads((tmp_path / "skipped" / "result.json").read_text())
    assert document["convergence"]["converged"] is None and "the beat's own estimate is the guide" in document[
        "convergence"]["skipped"]
    assert any(w.startswith("warning: the convergence check is skipped") for w in document["warnings"])


def test_a_few_frames_are_listed_whole_and_a_list_can_keep_its_own_order(phantom, tmp_path):
    """Three frames were listed 'a, b, c, ..., c' (the last one again after the dots)."""
    frames, _ = phantom_sequence(phantom, 3)
    paths = [tmp_path / f"beat_{k}.vtk" for k in (10, 9, 2)]
    for path, x in zip(paths, frames):
        write_vtk_polydata(path, x, phantom.faces)
    report = load_sequence(paths, phantom.landmarks).report
    assert "3 frames in the natural order of their names: beat_2.vtk, beat_9.vtk, beat_10.vtk" in report
    assert read_sequence(paths[:2], keep_order=True).names == ("beat_10.vtk", "beat_9.vtk")  # strain's two files
