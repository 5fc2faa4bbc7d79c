"""Frames and times that make no sense are refused or reported, never snapped silently."""
from __future__ import annotations

import json

import numpy as np
import pytest
from support.shapes import write_tomtec_zip

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import FrameError
from rv_parcellation.core.frames import choose_ed_es, frame_at_time
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.inputs.subject import load_subject
from rv_parcellation.core.landmarks import save_landmarks_json

TIMES = np.arange(8) * 50.0  # 0..350 ms


@pytest.mark.parametrize("time_ms, frame, note", [(100.0, 2, None), (110.0, 2, "is not a frame time"),
                                                  (370.0, 7, "taken as the nearest frame 7 (350 ms)")])
def test_times_in_the_beat_name_a_frame(time_ms, frame, note):
    index, said = frame_at_time(TIMES, time_ms, "end-systole")
    assert index == frame
    assert (said is None) if note is None else (note in said)


@pytest.mark.parametrize("time_ms", [5000.0, -40.0, float("nan"), float("inf")])
def test_times_outside_the_beat_are_refused_with_the_frames_that_exist(time_ms):
    with pytest.raises(FrameError, match=r"end-systole time .* \(frames 0\.\.7 at 0\.\.350 ms\): give the frame"):
        frame_at_time(TIMES, time_ms, "end-systole")


def test_choice_order_user_then_header_then_volumes():
    volumes = np.array([5.0, 9.0, 7.0, 3.0])
    choice = choose_ed_es(4, lambda: volumes, times_ms=TIMES[:4], header_ed_ms=0.0, es=2)
    assert (choice.ed, choice.es) == (0, 2)
    assert choice.report == ["ED = frame 0 (0 ms), from the header", "ES = frame 2 (given)"]
    choice = choose_ed_es(4, lambda: volumes)
    assert (choice.ed, choice.es) == (1, 3) and "largest volume, 9.00 ml" in choice.report[0]
    with pytest.raises(FrameError, match="ED and ES are both frame 2"):
        choose_ed_es(4, lambda: volumes, ed=2, es=2)
    with pytest.raises(FrameError, match=r"ES frame 9 does not exist: the sequence has frames 0\.\.3"):
        choose_ed_es(4, lambda: volumes, es=9)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sequence")
    phantom = make_phantom(resolution=20)
    save_landmarks_json(folder / "lm.json", phantom.landmarks)
    frames = [phantom.ed_vertices_mm + t * (phantom.es_vertices_mm - phantom.ed_vertices_mm)
              for t in np.sin(np.linspace(0, np.pi, 9))[:8]]  # ED at frame 0, ES at frame 4
    return folder, frames, phantom.faces


def test_an_es_time_beyond_the_beat_is_refused_by_the_command_line(sequence, capsys):
    folder, frames, faces = sequence
    path = write_tomtec_zip(folder / "late.UCD.data.zip", frames, faces, TIMES, ed_ms=0, es_ms=5000)
    status = main(["parcellate", str(path), "--landmarks", str(folder / "lm.json")])
    err = capsys.readouterr().err
    assert status == 2 and "end-systole time as 5000 ms, outside the beat (frames 0..7 at 0..350 ms)" in err
    # Naming the frame instead works, and says so.
    subject = load_subject(path, landmarks=folder / "lm.json", es=4)
    assert "ES = frame 4 (given)" in subject.report and subject.es_time_ms == 200.0


def test_a_zip_without_times_uses_the_volume_extremes_and_says_so(sequence):
    folder, frames, faces = sequence
    path = write_tomtec_zip(folder / "plain.UCD.data.zip", frames, faces, TIMES)
    subject = load_subject(path, landmarks=folder / "lm.json")
    assert subject.report[0].startswith("ED = frame 0 (largest volume")
    assert subject.report[1].startswith("ES = frame 4 (smallest volume")


def test_ed_and_es_options_are_refused_for_two_files(sequence, tmp_path, capsys):
    from rv_parcellation.core.io import write_vtk_polydata

    folder, frames, faces = sequence
    write_vtk_polydata(tmp_path / "ed.vtk", frames[0], faces)
    status = main(["parcellate", str(tmp_path / "ed.vtk"), "--es", "3", "--landmarks", str(folder / "lm.json")])
    assert status == 2 and "--ed and --es choose frames of a sequence" in capsys.readouterr().err


def test_negative_ef_is_a_warning_in_the_results(sequence, tmp_path, capsys):
    folder, frames, faces = sequence
    path = write_tomtec_zip(folder / "swapped.UCD.data.zip", frames, faces, TIMES, ed_ms=200, es_ms=0)
    assert main(["parcellate", str(path), "--landmarks", str(folder / "lm.json"), "--out", str(tmp_path / "o")]) == 0
    assert "warning: the ES frame" in capsys.readouterr().err
    summary = json.loads((tmp_path / "o" / "result.json").read_text())
    assert summary["warnings"] and summary["ejection_fraction_percent"]["total"] < 0
