"""Tests of core/sidebar/beat_timeline.py: frames placed on a timeline, hat-function keyframes, shape key names."""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.sidebar.beat_timeline import beat_timeline, frame_key_names


def weights_at(timeline, scene_frame: float) -> np.ndarray:
    """Each frame's weight at a scene frame, interpolating its keyframes linearly (held outside them)."""
    return np.array([np.interp(scene_frame, [f for f, _ in keys], [w for _, w in keys])
                     for keys in timeline.keyframes])


def test_frames_sit_at_their_times_at_the_scene_frame_rate():
    timeline = beat_timeline(3, [0.0, 350.0, 800.0], fps=24.0, frame_start=1)
    np.testing.assert_array_equal(timeline.scene_frames, [1, 1 + 8, 1 + 19])  # 8.4 -> 8, 19.2 -> 19
    assert timeline.report == ["3 frames at their times (0..800 ms) on scene frames 1..20 (24 fps)"]


def test_each_key_is_one_at_its_frame_zero_at_its_neighbours_and_the_weights_sum_to_one():
    timeline = beat_timeline(4, None, fps=30.0, frame_start=10)
    np.testing.assert_array_equal(timeline.scene_frames, [10, 11, 12, 13])
    assert timeline.keyframes[0] == ((10, 1.0), (11, 0.0))
    assert timeline.keyframes[2] == ((11, 0.0), (12, 1.0), (13, 0.0))
    assert timeline.keyframes[3] == ((12, 0.0), (13, 1.0))
    for frame in np.linspace(10, 13, 13):
        weights = weights_at(timeline, frame)
        assert weights.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.count_nonzero(weights) <= 2
    np.testing.assert_allclose(weights_at(timeline, 11.25), [0, 0.75, 0.25, 0])
    assert "no frame times" in timeline.report[0]


def test_frames_closer_than_a_scene_frame_fall_back_to_one_apart_and_say_so():
    times = np.arange(25) * 32.0  # 800 ms beat, 25 frames: 0.77 scene frames apart at 24 fps
    timeline = beat_timeline(25, times, fps=24.0, frame_start=1)
    np.testing.assert_array_equal(timeline.scene_frames, np.arange(1, 26))
    assert "closer than one scene frame at 24 fps" in timeline.report[0]
    at_96 = beat_timeline(25, times, fps=96.0, frame_start=1)
    assert np.all(np.diff(at_96.scene_frames) >= 3)


def test_one_apart_ignores_the_times_and_a_single_frame_has_one_key():
    assert list(beat_timeline(2, [0.0, 350.0], spacing="one_apart").scene_frames) == [1, 2]
    single = beat_timeline(1, [0.0])
    assert single.keyframes == (((1, 1.0),),) and single.report == []


@pytest.mark.parametrize("kwargs, message", [
    (dict(n_frames=0), "at least one frame"),
    (dict(n_frames=2, spacing="even"), "frame spacing 'even'"),
    (dict(n_frames=2, fps=0.0), "positive number"),
    (dict(n_frames=2, times_ms=[0.0]), "1 frame times for 2 frames"),
])
def test_bad_options_are_refused(kwargs, message):
    with pytest.raises(OptionError, match=message):
        beat_timeline(**kwargs)


def test_key_names_are_the_stems_with_ed_and_es_marked_and_distinct():
    names = frame_key_names(["synthetic_00.ucd", "synthetic_01.ucd", "dir/x.UCD.data"], ed=0, es=1)
    assert names == ["synthetic_00 ED", "synthetic_01 ES", "x"]
    assert frame_key_names(["a/f.vtk", "b/f.vtk"], ed=1, es=-1) == ["f 0", "f 1 ED"]
