"""Which frames of a sequence are end-diastole (ED) and end-systole (ES) (METHOD.md §5).

In order of precedence: frame numbers the user gives, the times a file's header gives, and failing both
the frames of largest (ED) and smallest (ES) total volume. A time or number that does not name a frame
of the sequence is refused with the frames that exist; nothing is snapped silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import FrameError

SNAP_NOTE_MS = 1.0
"""A header time this far (ms) or farther from the nearest frame time is reported when snapped to it."""


@dataclass(frozen=True)
class FrameChoice:
    """The ED and ES frames (0-based positions in the sequence) and how they were chosen.

    report: one line per choice, in plain words.
    """

    ed: int
    es: int
    report: list[str] = field(default_factory=list)


def _frames_listed(times_ms: np.ndarray) -> str:
    n = len(times_ms)
    if n == 0:
        return "the sequence has no frames"
    return f"frames 0..{n - 1} at {times_ms[0]:g}..{times_ms[-1]:g} ms"


def frame_at_time(times_ms, time_ms: float, what: str, source: str = "the header") -> tuple[int, str | None]:
    """The frame whose time is nearest ``time_ms``, refusing times outside the beat.

    Parameters
    ----------
    times_ms : (F,) float array
        Frame times (ms), increasing.
    time_ms : float
        The time to look up (ms), e.g. a header's end-systole time.
    what : str
        What the time is ("end-systole"), for messages.
    source : str
        Where the time comes from, for messages.

    Returns
    -------
    (int, str or None)
        The frame position and, when the time is not a frame time (within :data:`SNAP_NOTE_MS`), a report
        line saying which frame it was taken to mean.

    Raises
    ------
    FrameError
        The time is not a finite number or lies outside the beat (beyond half a frame interval from the
        first or last frame).
    """
    times = np.asarray(times_ms, dtype=np.float64)
    if len(times) == 0:
        raise FrameError(f"{source} gives an {what} time but the sequence has no frames")
    if not np.isfinite(time_ms):
        raise FrameError(f"{source} gives the {what} time as {time_ms}, which is not a time ({_frames_listed(times)}): "
                         "give the frame number instead")
    half_step = 0.5 * float(np.median(np.diff(times))) if len(times) > 1 else SNAP_NOTE_MS
    if not times[0] - half_step <= time_ms <= times[-1] + half_step:
        raise FrameError(f"{source} gives the {what} time as {time_ms:g} ms, outside the beat "
                         f"({_frames_listed(times)}): give the frame number instead")
    index = int(np.argmin(np.abs(times - time_ms)))
    note = None
    if abs(times[index] - time_ms) >= SNAP_NOTE_MS:
        note = (f"the {what} time {time_ms:g} ms of {source} is not a frame time: taken as the nearest frame "
                f"{index} ({times[index]:g} ms)")
    return index, note


def check_frame_number(number: int, n_frames: int, what: str) -> int:
    """``number`` as a frame position; FrameError unless 0 <= number < n_frames."""
    if not isinstance(number, (int, np.integer)) or isinstance(number, bool) or not 0 <= number < n_frames:
        raise FrameError(f"{what} frame {number!r} does not exist: the sequence has frames 0..{n_frames - 1}")
    return int(number)


PLAUSIBLE_VOLUME_RATIO = 4.0
"""A frame whose volume is more than this factor from the beat's median is not taken as ED or ES by
volume (a collapsed, flattened or broken export would be the 'smallest'); the RV's EF is below 75%, so
its ES volume is well within a factor of 4 of its median."""


def plausible_frames(total_volumes_ml) -> np.ndarray:
    """(F,) bool: frames whose volume is finite and within :data:`PLAUSIBLE_VOLUME_RATIO` of the median."""
    v = np.asarray(total_volumes_ml, dtype=np.float64)
    finite = np.isfinite(v) & (v > 0)
    if not finite.any():
        return finite
    median = float(np.median(v[finite]))
    return finite & (v >= median / PLAUSIBLE_VOLUME_RATIO) & (v <= median * PLAUSIBLE_VOLUME_RATIO)


def pick_ed_es(total_volumes_ml) -> tuple[int, int]:
    """Frames to use when neither the file nor the user names them: ED = largest, ES = smallest volume,
    among the :func:`plausible_frames` (all frames when none is).

    Parameters
    ----------
    total_volumes_ml : (F,) float array
        Enclosed volume of each frame (ml).
    """
    v = np.asarray(total_volumes_ml, dtype=np.float64)
    ok = plausible_frames(v)
    if not ok.any():
        return int(np.argmax(v)), int(np.argmin(v))
    candidates = np.flatnonzero(ok)
    return int(candidates[np.argmax(v[ok])]), int(candidates[np.argmin(v[ok])])


def choose_ed_es(n_frames: int, volumes_ml, *, times_ms=None, header_ed_ms: float | None = None,
                 header_es_ms: float | None = None, ed: int | None = None, es: int | None = None,
                 source: str = "the header", roles: tuple[str, str] = ("ED", "ES"),
                 given: str = "given") -> FrameChoice:
    """ED and ES frames from user frame numbers, header times, or the volume extremes, each reported.

    Parameters
    ----------
    n_frames : int
        Number of frames in the sequence.
    volumes_ml : callable
        Returns the enclosed volume of each frame, (F,) float (ml); called only when a frame is chosen by
        volume.
    times_ms : (F,) float array, optional
        Frame times (ms).
    header_ed_ms, header_es_ms : float, optional
        End-diastole and end-systole times from a file header (ms); used with ``times_ms``.
    ed, es : int, optional
        Frame positions given by the user; they take precedence.
    source : str
        Where the header times come from, for messages.
    roles : (str, str)
        What the two frames are called in messages about the given ones (``strain``: the reference and
        the deformed frame).
    given : str
        How the given frames were given, for the report ('given'; ``strain`` of two files: 'in the order
        given').

    Raises
    ------
    FrameError
        A frame or time names no frame, or ED and ES are the same frame.
    """
    report: list[str] = []
    chosen: dict[str, int] = {}
    volumes = None
    cases = (("ED", "end-diastole", ed, header_ed_ms), ("ES", "end-systole", es, header_es_ms))
    label = dict(zip(("ED", "ES"), roles))
    for what, long, number, header in cases:
        if number is not None:
            chosen[what] = check_frame_number(number, n_frames, label[what])
            report.append(f"{label[what]} = frame {chosen[what]} ({given})")
        elif header is not None and times_ms is not None:
            chosen[what], note = frame_at_time(times_ms, header, long, source)
            report.append(note or f"{what} = frame {chosen[what]} ({times_ms[chosen[what]]:g} ms), from {source}")
        else:
            volumes = np.asarray(volumes_ml() if volumes is None else volumes, dtype=np.float64)
            chosen[what] = pick_ed_es(volumes)[0 if what == "ED" else 1]
            report.append(f"{what} = frame {chosen[what]} ({'largest' if what == 'ED' else 'smallest'} volume, "
                          f"{volumes[chosen[what]]:.2f} ml): no {long} frame or frame time to take it from")
    odd = np.flatnonzero(~plausible_frames(volumes)) if volumes is not None else []
    if len(odd):
        frames = ", ".join(f"frame {k} ({volumes[k]:.3g} ml)" for k in odd)
        report.append(f"warning: not taken as ED or ES by volume: {frames}, more than {PLAUSIBLE_VOLUME_RATIO:g}x "
                      "from the median volume: check the export")
    if chosen["ED"] == chosen["ES"]:
        options = " (--ed N --es N)" if roles == ("ED", "ES") else ""
        raise FrameError(f"{roles[0]} and {roles[1]} are both frame {chosen['ED']}: give two different "
                         f"frames{options}")
    return FrameChoice(chosen["ED"], chosen["ES"], report)
