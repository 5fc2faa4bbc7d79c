"""Real beats: a hard synthetic beat carried on one mesh, the discretisation estimate, TomTec OBJ exports."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from support.shapes import write_tomtec_obj_export

from rv_parcellation.core.cli import main
from rv_parcellation.core.inputs.phantom import hard_beat, make_phantom, phantom_sequence
from rv_parcellation.core.inputs.sequence import load_sequence, prepare_frames, read_sequence
from rv_parcellation.core.io import MeshFileError
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation import cycle as cycle_module
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.cycle import (
    ACCURACY_TARGET,
    FOLDS_TOLERATED,
    discretisation_error_ml,
    parcellate_cycle,
)
from rv_parcellation.core.parcellation.mesh_motion import anchor_volume_mesh, carry_mesh, move_volume_mesh
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import (
    DEFAULT_MESH,
    SURFACE_MESH,
    median_triangle_aspect,
    tetrahedralise,
)


@pytest.fixture(scope="module")
def hard():
    frames, faces, times, es = hard_beat()
    names = tuple(f"frame_{k:02d}.obj" for k in range(len(frames)))
    sequence, _ = prepare_frames(frames, faces, "auto", 0, es, times_ms=times, names=names, name="hard", source="-")
    return sequence, parcellate_cycle(sequence.frames_mm, sequence.faces, sequence.landmarks, 0, es, times)


def test_the_hard_beat_moves_as_a_real_one_on_a_fitted_like_triangulation(hard):
    sequence, _ = hard
    ed, es = sequence.frames_mm[0], sequence.frames_mm[sequence.es]
    volumes = [enclosed_volume_ml(f, sequence.faces) for f in sequence.frames_mm]
    assert 50 <= 100 * (volumes[0] - volumes[sequence.es]) / volumes[0] <= 60
    assert 10 <= ed[:, 2].max() - es[:, 2].max() <= 15  # the base descends towards the apex
    assert any(line.startswith("merged") and "seams of patches" in line for line in sequence.report)
    assert sum(line.startswith("capped an open boundary loop") for line in sequence.report) == 2
    tri = ed[sequence.faces]
    longest = (np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2) ** 2).max(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert (longest / (area * 4 / np.sqrt(3))).max() > 5  # thin wall triangles and the caps' fans
    assert median_triangle_aspect(ed, sequence.faces) < 3  # ... where the old rule never optimised


def test_the_old_unoptimised_mesh_folds_on_the_hard_beat_and_the_beat_mesh_carries_every_frame(hard):
    sequence, cycle = hard
    old = anchor_volume_mesh(tetrahedralise(sequence.frames_mm[0], sequence.faces, DEFAULT_MESH),
                             sequence.frames_mm[0], sequence.faces)
    folding = [move_volume_mesh(old, f, sequence.faces).n_inverted > 0 for f in sequence.frames_mm[1:]]
    assert sum(folding) >= len(folding) // 2  # the mesh the old code carried turns tetrahedra over
    assert [f.mesh for f in cycle.frames] == ["ED"] + ["carried"] * (len(cycle.frames) - 1)
    # fTetWild is not deterministic: a run may turn over a tetrahedron or two of the ~40k on some frame, which
    # is tolerated (below FOLDS_TOLERATED of the cavity, in the estimate; the report's one line names them);
    # the old one folds on most frames
    left = [line for line in cycle.report if "tetrahedra turned over that the untangling could not" in line]
    assert len(left) == any(f.n_inverted for f in cycle.frames) and len(cycle.report) == len(left), cycle.report
    for f in cycle.frames[1:]:  # what FOLDS_TOLERATED bounds: the turned-over volume, not the count (one run
        # turned over 4 of 27,272 tetrahedra, over the 2.7 a count bound of the same 1e-4 allowed)
        assert f.inverted_volume_ml <= FOLDS_TOLERATED * f.volume_mesh_volume_ml * (1 + 1e-9), f.frame
    for f in cycle.frames:
        assert f.total_ml == pytest.approx(f.volume_mesh_volume_ml, rel=1e-12)
        assert f.volume_mesh_volume_ml == pytest.approx(f.enclosed_volume_ml, rel=1e-3)
        assert max(f.error_ml[r] / f.volumes_ml[r] for r in REGIONS) < 0.003


def test_the_estimate_bounds_the_change_to_a_finer_level_and_is_in_the_target(hard):
    sequence, cycle = hard
    ed = cycle.frames[0]
    assert max(ed.error_ml[r] / ed.volumes_ml[r] for r in REGIONS) <= ACCURACY_TARGET + 1e-3
    # the beat's own mesh: one optimisation pass, which carries this beat (the report above names no re-meshing)
    coarse = tetrahedralise(sequence.frames_mm[0], sequence.faces, SURFACE_MESH)
    finer = carry_mesh(coarse, sequence.frames_mm[0], sequence.faces, refinements=2)
    _, levels = finer.levels(sequence.frames_mm[0], sequence.faces)
    by_level = [parcellate(sequence.frames_mm[0], sequence.faces, distances=cycle.ed_parcellation.distances,
                           volume_mesh=mesh) for mesh in levels[1:]]
    estimate = discretisation_error_ml(by_level[0], parcellate(sequence.frames_mm[0], sequence.faces,
                                                               distances=cycle.ed_parcellation.distances,
                                                               volume_mesh=levels[0]).volumes_ml)
    # the level-1 volume is within its estimate of the level-2 one (8x the tetrahedra), give or take 0.01% of
    # the region: fTetWild is not deterministic, and the change it leaves is 0.5-0.75 of the estimate run to
    # run on this beat's RVOT (it failed 1 run in 8 without the allowance; README, *Real beats*)
    for r in REGIONS:
        fine_ml = by_level[1].volumes_ml[r]
        assert abs(by_level[0].volumes_ml[r] - fine_ml) <= estimate[r] + 1e-4 * fine_ml


def test_a_frame_above_the_warning_level_is_named(hard, monkeypatch):
    sequence, _ = hard
    monkeypatch.setattr(cycle_module, "ACCURACY_WARNING", 0.0)
    frames = sequence.frames_mm[[0, sequence.es]]
    cycle = parcellate_cycle(frames, sequence.faces, sequence.landmarks, 0, 1)
    assert any("the ES frame: the" in line and "estimated discretisation error" in line for line in cycle.warnings)


@pytest.fixture(scope="module")
def beat():
    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, 10)
    return phantom, frames, times


def test_a_tomtec_export_takes_its_times_and_tomtecs_own_ed_and_es(beat, tmp_path):
    phantom, frames, times = beat
    # the header's ED/ES times on another clock (as in most real exports), five timestamps of the next beat
    folder = write_tomtec_obj_export(tmp_path / "Subject 1", frames, phantom.faces, times, ed_ms=154.5, es_ms=470.0,
                                     extra_times=5)
    (folder / "notes.txt").write_text("not a frame")
    seq = read_sequence(folder)
    assert seq.names == tuple(f"Subject 1_{k:03d}.obj" for k in range(10))
    np.testing.assert_allclose(seq.times_ms, times)
    assert seq.reference.edv_ml == pytest.approx(enclosed_volume_ml(frames[0], phantom.faces), abs=0.01)
    prepared = load_sequence(folder, phantom.landmarks)
    volumes = [enclosed_volume_ml(f, phantom.faces) for f in frames]
    assert (prepared.ed, prepared.es) == (int(np.argmax(volumes)), int(np.argmin(volumes)))
    assert any("peak" in line and "TomTec's volume curve" in line for line in prepared.report)
    assert any("are not used" in line and "another clock" in line for line in prepared.report)
    assert not any(line.startswith(f"{len(frames)} frames in the natural order") for line in prepared.report)


def test_a_tomtec_export_without_its_report_uses_header_times_only_when_they_are_frame_times(beat, tmp_path):
    phantom, frames, times = beat
    on_clock = write_tomtec_obj_export(tmp_path / "a", frames, phantom.faces, times, ed_ms=times[1], es_ms=times[6],
                                       report=False)
    assert (load_sequence(on_clock, phantom.landmarks).ed, load_sequence(on_clock, phantom.landmarks).es) == (1, 6)
    off_clock = write_tomtec_obj_export(tmp_path / "b", frames, phantom.faces, times, ed_ms=154.5, es_ms=470.0,
                                        report=False)
    prepared = load_sequence(off_clock, phantom.landmarks)
    volumes = [enclosed_volume_ml(f, phantom.faces) for f in frames]
    assert (prepared.ed, prepared.es) == (int(np.argmax(volumes)), int(np.argmin(volumes)))
    assert any("not frame times" in line and "taken by volume" in line for line in prepared.report)
    # and the lines that follow do not say that no time was given
    assert any(line.startswith("ED = frame") and "no end-diastole frame or frame time" in line
               for line in prepared.report) and not any("was given" in line for line in prepared.report)


def test_a_tomtec_export_with_a_broken_report_or_too_few_timestamps(beat, tmp_path):
    phantom, frames, times = beat
    folder = write_tomtec_obj_export(tmp_path / "s", frames, phantom.faces, times, ed_ms=0, es_ms=times[4])
    (folder / "Subject 1.txt").write_text("EDV,abc,ml\n")
    prepared = load_sequence(folder, phantom.landmarks)  # the report is named, not fatal
    assert prepared.reference is None
    assert any(line.startswith("warning: TomTec's report Subject 1.txt is not used") for line in prepared.report)
    header = folder / "Subject 1_header.txt"
    header.write_text(header.read_text().split("#Timestamps")[0] + "#Timestamps\n0\t\tms\n")
    with pytest.raises(MeshFileError, match="lists 1 timestamps but the frames run to number 9"):
        read_sequence(folder)


def test_a_tomtec_export_numbered_from_1_takes_the_timestamps_of_its_numbers(beat, tmp_path):
    phantom, frames, times = beat
    folder = write_tomtec_obj_export(tmp_path / "s", frames, phantom.faces, times, ed_ms=0, es_ms=0, first_number=1,
                                     extra_times=3)
    seq = read_sequence(folder)
    assert seq.names[0] == "Subject 1_001.obj"
    np.testing.assert_allclose(seq.times_ms, times)  # timestamp k for frame _00k, not the first ten
    volumes = [enclosed_volume_ml(f, phantom.faces) for f in frames]
    np.testing.assert_allclose([seq.reference.curve_at(t) for t in seq.times_ms], volumes, atol=0.006)


def test_a_frame_missing_from_a_tomtec_exports_numbering_is_warned_with_what_frame_k_then_is(beat, tmp_path):
    """A folder without its _004.obj read as 9 frames with no word: the result's frame 4 was file _005."""
    phantom, frames, times = beat
    folder = write_tomtec_obj_export(tmp_path / "s", frames, phantom.faces, times, ed_ms=0, es_ms=0)
    (folder / "Subject 1_004.obj").unlink()
    seq = read_sequence(folder)
    assert len(seq.names) == 9 and seq.names[4] == "Subject 1_005.obj"
    np.testing.assert_allclose(seq.times_ms, np.delete(times, 4))  # each at its own timestamp
    (warning,) = [line for line in seq.notes if line.startswith("warning:")]
    assert "1 frame missing from the numbering (Subject 1_004.obj)" in warning
    assert "frame 4 is Subject 1_005.obj" in warning
    assert warning in load_sequence(folder, phantom.landmarks).report
    whole = write_tomtec_obj_export(tmp_path / "whole", frames, phantom.faces, times, ed_ms=0, es_ms=0)
    assert not [line for line in read_sequence(whole).notes if line.startswith("warning:")]


def test_rvparc_cycle_and_batch_set_tomtecs_figures_beside_ours(beat, tmp_path, capsys):
    phantom, frames, times = beat
    cohort = tmp_path / "cohort"
    write_tomtec_obj_export(cohort / "Subject 1", frames, phantom.faces, times, ed_ms=154.5, es_ms=470.0)
    from rv_parcellation.core.landmarks import save_landmarks_json

    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    status = main(["cycle", str(cohort / "Subject 1"), "--landmarks", str(tmp_path / "lm.json"),
                   "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "TomTec's report: EDV" in err and "ED error (%)" in out
    document = json.loads((tmp_path / "out" / "result.json").read_text())
    ours, theirs = document["tomtec_report"]["ours"], document["tomtec_report"]["tomtec"]
    assert ours["edv_ml"] == pytest.approx(theirs["edv_ml"], rel=3e-3)
    assert ours["ef_percent"] == pytest.approx(theirs["ef_percent"], abs=0.3)
    from support.png import read_png

    from rv_parcellation.core.outputs.plots import REFERENCE_RGB

    curves = read_png(tmp_path / "out" / "volumes.png")  # TomTec's curve drawn beside ours
    assert (np.abs(curves.astype(int) - REFERENCE_RGB).max(axis=-1) < 30).sum() > 200
    rows = list(csv.DictReader(open(tmp_path / "out" / "volumes.csv")))
    for r in REGIONS:
        errors = [float(row[f"{r}_error_ml"]) for row in rows]
        assert all(0 < e < 0.003 * float(row[f"{r}_ml"]) for e, row in zip(errors, rows))
    status = main(["batch", str(cohort), "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "b")])
    assert status == 0, capsys.readouterr().err
    summary = list(csv.DictReader(open(tmp_path / "b" / "cohort_summary.csv")))[0]
    assert float(summary["tomtec_edv_ml"]) == pytest.approx(theirs["edv_ml"])
    assert 0 < float(summary["max_error_percent"]) < 0.3


def test_tomtecs_curve_running_on_past_the_last_frame_gives_ed_and_es_within_the_frames(beat, tmp_path):
    phantom, frames, times = beat
    volumes = np.array([enclosed_volume_ml(f, phantom.faces) for f in frames])
    step = times[1] - times[0]
    # the curve peaks just after the last frame (nearest to it) and goes on, higher still, past the beat
    curve_t = np.concatenate([times, [times[-1] + 0.4 * step, times[-1] + 2 * step]])
    curve_v = np.concatenate([volumes, [volumes.max() + 1.0, volumes.max() + 2.0]])
    folder = write_tomtec_obj_export(tmp_path / "s", frames, phantom.faces, times, ed_ms=0, es_ms=0,
                                     curve=(curve_t, curve_v))
    prepared = load_sequence(folder, phantom.landmarks)  # refused before: the peak was outside the beat
    assert prepared.ed == len(frames) - 1 and prepared.es == int(np.argmin(volumes))
    assert any("the curve runs on past them" in line for line in prepared.report)


def test_tomtecs_report_survives_its_json_round_trip_and_a_broken_one_is_named(beat, tmp_path):
    from rv_parcellation.core.errors import RVParcellationError
    from rv_parcellation.core.io.tomtec import TomtecReport

    phantom, frames, times = beat
    report = read_sequence(write_tomtec_obj_export(tmp_path / "S", frames, phantom.faces, times, ed_ms=0.0,
                                                   es_ms=times[4])).reference
    again = TomtecReport.from_json(report.to_json())
    assert (again.edv_ml, again.esv_ml, again.ef_percent) == (report.edv_ml, report.esv_ml, report.ef_percent)
    np.testing.assert_array_equal(again.curve_times_ms, report.curve_times_ms)
    np.testing.assert_array_equal(again.curve_volumes_ml, report.curve_volumes_ml)
    assert again.es_time_ms == report.es_time_ms and TomtecReport.from_json("") is None
    without_curve = TomtecReport(100.0, 40.0, 60.0)
    assert TomtecReport.from_json(without_curve.to_json()) == without_curve
    for broken in ("{", '{"edv_ml": 1}', '{"edv_ml": 1, "esv_ml": 1, "ef_percent": 0, "curve": [[1, 2], [3]]}'):
        with pytest.raises(RVParcellationError, match="TomTec report.*import the export again"):
            TomtecReport.from_json(broken)
