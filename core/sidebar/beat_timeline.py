"""A beat laid out on a timeline: which scene frame shows which frame, and how each frame is keyed.

Front ends that play a sequence as an animation (the Blender importer holds the frames as shape keys of
one object) place frame ``i`` at a scene frame and blend linearly between neighbours: frame ``i``'s
weight is 1 at its own scene frame and 0 at its neighbours' (a hat function), so at every scene frame
between two frames the weights sum to 1 and the shape is the linear blend of the two.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionError

__all__ = ["BeatTimeline", "beat_timeline", "frame_key_names", "SPACINGS"]

SPACINGS = ("times", "one_apart")
"""'times': each frame at the scene frame of its time; 'one_apart': consecutive scene frames."""


@dataclass(frozen=True)
class BeatTimeline:
    """Where the frames of a beat sit on a timeline and how each frame's weight is keyed.

    Attributes
    ----------
    scene_frames : (F,) int64 array
        The scene frame of each frame, strictly increasing.
    keyframes : tuple of tuple of (int, float)
        For each frame, its weight's keyframes as (scene frame, weight): 1 at its own scene frame, 0 at
        the neighbours' (linear in between).
    report : list of str
        How the frames were placed, in plain words.
    """

    scene_frames: np.ndarray
    keyframes: tuple[tuple[tuple[int, float], ...], ...]
    report: list[str] = field(default_factory=list)


def _one_apart(n_frames: int, frame_start: int) -> np.ndarray:
    return frame_start + np.arange(n_frames, dtype=np.int64)


def _at_times(times_ms: np.ndarray, fps: float, frame_start: int) -> np.ndarray:
    return frame_start + np.rint((times_ms - times_ms[0]) * fps / 1000.0).astype(np.int64)


def _hat_keyframes(scene_frames: np.ndarray) -> tuple[tuple[tuple[int, float], ...], ...]:
    frames = [int(s) for s in scene_frames]
    return tuple(
        tuple((frames[j], 1.0 if j == i else 0.0) for j in (i - 1, i, i + 1) if 0 <= j < len(frames))
        for i in range(len(frames))
    )


def beat_timeline(n_frames: int, times_ms=None, fps: float = 24.0, frame_start: int = 1,
                  spacing: str = "times") -> BeatTimeline:
    """Place the frames of a beat on a timeline of ``fps`` scene frames per second.

    Parameters
    ----------
    n_frames : int
        Number of frames (at least 1).
    times_ms : (F,) float array, optional
        Each frame's time in the beat (ms), increasing; None when the input gives none.
    fps : float
        Scene frames per second (Blender: ``render.fps / render.fps_base``).
    frame_start : int
        The scene frame of the first frame.
    spacing : {'times', 'one_apart'}
        'times': at the frames' times (first frame at ``frame_start``), falling back to one scene frame
        apart (reported) when there are no times or two frames would share a scene frame; 'one_apart':
        consecutive scene frames.

    Returns
    -------
    BeatTimeline

    Raises
    ------
    OptionError
        No frames, an unknown spacing, a frame rate that is not positive, or times that do not fit.
    """
    if n_frames < 1:
        raise OptionError("a beat needs at least one frame")
    if spacing not in SPACINGS:
        raise OptionError(f"frame spacing {spacing!r}: use {' or '.join(SPACINGS)}")
    if not np.isfinite(fps) or fps <= 0:
        raise OptionError(f"the scene's frame rate is {fps}: it must be a positive number of frames per second")
    report: list[str] = []
    scene_frames = _one_apart(n_frames, frame_start)
    if spacing == "times" and n_frames > 1:
        if times_ms is None:
            report.append(f"the input gives no frame times: its {n_frames} frames are keyed one scene frame apart")
        else:
            times = np.asarray(times_ms, dtype=np.float64)
            if times.shape != (n_frames,) or not np.all(np.isfinite(times)):
                raise OptionError(f"{times.size} frame times for {n_frames} frames, or times that are not numbers")
            at_times = _at_times(times, fps, frame_start)
            if np.all(np.diff(at_times) > 0):
                scene_frames = at_times
                report.append(f"{n_frames} frames at their times ({times[0]:g}..{times[-1]:g} ms) on scene frames "
                              f"{at_times[0]}..{at_times[-1]} ({fps:g} fps)")
            else:
                step = float(np.min(np.diff(times)))
                report.append(f"frames {step:g} ms apart are closer than one scene frame at {fps:g} fps: the "
                              f"{n_frames} frames are keyed one scene frame apart (raise the scene's frame rate "
                              "to key them at their times)")
    return BeatTimeline(scene_frames, _hat_keyframes(scene_frames), report)


def frame_key_names(names, ed: int, es: int) -> list[str]:
    """Distinct names for the frames' shape keys: each file's stem, ' ED' / ' ES' appended.

    Parameters
    ----------
    names : sequence of str
        Each frame's file (or zip member) name, e.g. 'frame_07.vtk'.
    ed, es : int
        The ED and ES frame positions (-1: none).

    Returns
    -------
    list of str
        One name per frame; repeated stems get the frame position appended.
    """
    stems = [re.sub(r"(\.[A-Za-z0-9]+)+$", "", str(name).replace("\\", "/").rsplit("/", 1)[-1]) or "frame"
             for name in names]
    repeated = {stem for stem in stems if stems.count(stem) > 1}
    keys = []
    for position, stem in enumerate(stems):
        key = f"{stem} {position}" if stem in repeated else stem
        key += " ED" if position == ed else " ES" if position == es else ""
        keys.append(key)
    return keys
