"""A beat held as arrays (e.g. the shape keys of a Blender object) made ready to parcellate, as a file's is.

:func:`.sequence.load_sequence` reads a sequence from files; :func:`prepare_beat` takes the frames
already in memory and does the same preparation: the ED surface repaired once and the same repair
carried to every frame, its landmarks, and ED and ES chosen (given, or by the volume extremes): both
call :func:`.sequence.prepare_frames`. The result is a
:class:`.sequence.PreparedSequence`, what :func:`.cycle.parcellate_cycle` and
:func:`.cycle_job.cycle_strain` take.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import FrameError
from ..inputs.prepare import LandmarkSpec, PreparedSurface
from ..inputs.sequence import PreparedSequence, prepare_frames
from ..io.tomtec import TomtecReport
from ..mesh.surface_checks import check_frame_correspondence

__all__ = ["PreparedBeat", "prepare_beat"]


@dataclass(frozen=True)
class PreparedBeat:
    """A beat ready to parcellate, and the repair that maps its faces back to the input's.

    Attributes
    ----------
    sequence : PreparedSequence
        Every frame on the repaired ED topology, landmarks, ED and ES, the report.
    surface : PreparedSurface
        The ED frame's preparation (``surface.repair.face_map``: the prepared face of each input triangle).
    """

    sequence: PreparedSequence
    surface: PreparedSurface


def prepare_beat(frames_mm: np.ndarray, faces: np.ndarray, landmarks: LandmarkSpec = "auto",
                 ed: int | None = None, es: int | None = None, times_ms: np.ndarray | None = None,
                 names: tuple[str, ...] | None = None, name: str = "beat",
                 valve_faces: np.ndarray | None = None, reference: TomtecReport | None = None,
                 notes: tuple[str, ...] = ()) -> PreparedBeat:
    """Repair the ED frame once for every frame, take its landmarks, choose ED and ES.

    Parameters
    ----------
    frames_mm : (F, n, 3) float array
        Every frame's vertices (mm), in vertex correspondence, on the same ``faces``; F >= 2.
    faces : (m, 3) int array
        The shared triangles (repaired like a file's: seams merged, windings fixed, valves capped).
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface` (vertex indices of the input numbering, 'auto', a preset).
    ed, es : int, optional
        Frame positions (0-based); default: the largest and smallest enclosed volume.
    times_ms : (F,) float array, optional
        Frame times (ms), kept with the frames.
    names : tuple of str, optional
        Frame names for messages (default 'frame k').
    name : str
        The beat's name (the subject).
    valve_faces : (m,) bool array, optional
        Input faces already known to be valve (e.g. the caps of an earlier repair, which the repair sees
        as wall); added to the repair's and a preset's.
    reference : TomtecReport, optional
        TomTec's own report of the beat (read where it was imported), set beside ours as ``rvparc cycle``
        does (the sequence's ``reference``).
    notes : tuple of str
        What the beat's import said (where its ED, ES and landmarks came from), put first in the report,
        each as 'import: ...' (the preparation below then takes them as given).

    Returns
    -------
    PreparedBeat

    Raises
    ------
    FrameError
        Fewer than two frames, frames of another vertex count, ED or ES not a frame, or the same frame.
    SurfaceError, LandmarkError
        The ED surface cannot be repaired, or its landmarks do not fit.
    """
    frames_mm = np.asarray(frames_mm, dtype=np.float64)
    if frames_mm.ndim != 3 or len(frames_mm) < 2:
        raise FrameError(f"{name}: a beat needs two or more frames of (n, 3) vertices, got shape {frames_mm.shape}")
    for k, frame in enumerate(frames_mm):
        check_frame_correspondence(len(frames_mm[0]), frame, f"frame {k}")
    names = tuple(names) if names is not None else tuple(f"frame {k}" for k in range(len(frames_mm)))
    sequence, surface = prepare_frames(frames_mm, faces, landmarks, ed, es, times_ms=times_ms, names=names, name=name,
                                       source=name, valve_faces=valve_faces)
    imported = [f"import: {line}" for line in notes]
    return PreparedBeat(replace(sequence, reference=reference, report=[*imported, *sequence.report]), surface)
