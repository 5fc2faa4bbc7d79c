"""Sequences of frames in vertex correspondence: read from files, repaired once, ED and ES chosen.

A sequence comes as a TomTec ``*.UCD.data.zip`` (frames and times from its header), a folder of frame
files, a glob pattern or a list of files (VTK, OBJ, PLY, STL, UCD), ordered naturally by name
(``frame_2`` before ``frame_10``), or a single file (one frame). All frames must share the first frame's
topology. The ED surface is repaired once, and the same repair (merged seams, dropped faces, flips, caps
with their centres recomputed per frame) is applied to every frame, so an open or patched sequence keeps
one topology (:mod:`.prepare`).
"""
from __future__ import annotations

import glob
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import FrameError, OptionError, quoted
from ..frames import choose_ed_es
from ..io import READERS, read_mesh, read_tomtec_zip, require_file
from ..io.tomtec import TomtecFolder, TomtecReport, find_tomtec_folder
from ..landmarks import Landmarks
from ..mesh.volume import enclosed_volume_ml
from .prepare import LandmarkSpec, PreparedSurface, prepare_surface, valve_faces_after_repair

__all__ = ["FrameSequence", "PreparedSequence", "read_sequence", "load_sequence", "prepare_frames", "natural_key"]


@dataclass(frozen=True)
class FrameSequence:
    """Frames as read, before any repair.

    Attributes
    ----------
    frames_mm : (F, n, 3) float64 array
        Vertices of every frame (mm).
    faces : (m, 3) int64 array
        The shared triangles.
    names : tuple of str
        Each frame's file (or zip member) name.
    times_ms : (F,) float64 array or None
        Frame times, when the input gives them (a TomTec header).
    header_ed_ms, header_es_ms : float or None
        The input's end-diastole and end-systole times (on the frames' clock).
    source : str
        What was read, for messages.
    reference : TomtecReport or None
        TomTec's own EDV, ESV and EF, when a TomTec OBJ export has its report.
    notes : tuple of str
        What reading decided (a TomTec export's times, ED and ES), for the report.
    """

    frames_mm: np.ndarray
    faces: np.ndarray
    names: tuple[str, ...]
    times_ms: np.ndarray | None = None
    header_ed_ms: float | None = None
    header_es_ms: float | None = None
    source: str = ""
    reference: TomtecReport | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class PreparedSequence:
    """A sequence ready to parcellate: every frame on the repaired ED topology.

    Attributes
    ----------
    name : str
        The subject's name (the input's stem).
    frames_mm : (F, n, 3) float64 array
        Every frame's vertices in the repaired numbering (mm).
    faces : (m, 3) int64 array
        The repaired, closed, outward faces.
    valve_faces : (m,) bool array
        Faces that are valve, not myocardium.
    landmarks : Landmarks
        In the repaired numbering.
    ed, es : int
        The ED and ES frames.
    times_ms : (F,) float64 array or None
        Frame times.
    names : tuple of str
        Each frame's file name.
    report : list of str
        Every repair and choice ('warning: ...' lines call for a look).
    reference : TomtecReport or None
        TomTec's own figures for the beat, when the input came with them.
    """

    name: str
    frames_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray
    landmarks: Landmarks
    ed: int
    es: int
    times_ms: np.ndarray | None
    names: tuple[str, ...]
    report: list[str] = field(default_factory=list)
    reference: TomtecReport | None = None

    @property
    def warnings(self) -> list[str]:
        """The report lines that are warnings."""
        return [line for line in self.report if line.startswith("warning:")]


def natural_key(name: str) -> list:
    """Sort key that orders the digit runs of a name by value: 'frame_2' < 'frame_10'."""
    # ASCII digits only: str.isdigit() also holds for '²', which int() refuses
    return [int(part) if part.isascii() and part.isdigit() else part.lower() for part in re.split(r"([0-9]+)", name)]


def _frame_files(inputs, keep_order: bool = False) -> tuple[list[Path], str]:
    """The frame files of a folder, a glob pattern or a list, in natural order (a list of files kept in its
    own order with ``keep_order``), and what was given."""
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    paths: list[Path] = []
    for item in inputs:
        text = str(item)
        path = Path(item)
        if path.is_dir():
            found = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in READERS]
            if not found:
                raise FrameError(f"folder {path} holds no frame files ({', '.join(READERS)})")
            paths += found
        elif any(c in text for c in "*?[") and not path.exists():
            found = [Path(p) for p in glob.glob(text) if Path(p).is_file()]
            if not found:
                raise FrameError(f"no file matches {quoted(text)}")
            paths += found
        else:
            paths.append(require_file(path))
    paths = list(dict.fromkeys(paths))
    if not keep_order:
        paths.sort(key=lambda p: natural_key(p.name))
    single = Path(inputs[0])
    name = single.name if len(inputs) == 1 and single.is_dir() else re.sub(r"[\W_]*\d+$", "", paths[0].stem)
    return paths, name or paths[0].stem


def read_sequence(inputs, keep_order: bool = False) -> FrameSequence:
    """Read a sequence: a TomTec zip, a folder, a glob pattern, a list of files, or one file.

    Parameters
    ----------
    inputs : str, Path or list of them
        See the module docstring. Files of a folder, pattern or list are taken in natural order of
        their names.
    keep_order : bool
        Take a list of files in the order given (``strain``'s reference and deformed frame), not by name.

    Returns
    -------
    FrameSequence

    Raises
    ------
    FrameError
        No frames, or a frame whose vertex count or faces differ from the first frame's (named).
    MeshFileError
        A file that cannot be read.

    Examples
    --------
    >>> import tempfile
    >>> from rv_parcellation.core.inputs.phantom import write_phantom_beat
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 3)          # frame_00.obj ... frame_02.obj
    >>> sequence = read_sequence(folder)
    >>> sequence.names, sequence.frames_mm.shape == (3, len(p.ed_vertices_mm), 3)
    (('frame_00.obj', 'frame_01.obj', 'frame_02.obj'), True)
    >>> tmp.cleanup()
    """
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if not items:
        raise OptionError("no input given: name a TomTec zip, a folder of frames, a pattern or files")
    if len(items) == 1 and str(items[0]).lower().endswith(".zip"):
        zip_path = require_file(items[0])
        seq = read_tomtec_zip(zip_path)
        return FrameSequence(seq.frames_mm, seq.faces, seq.frame_names, seq.times_ms, seq.ed_time_ms,
                             seq.es_time_ms, zip_path.name)
    tomtec = None if keep_order else _tomtec_export(items)
    if tomtec is not None:
        ed_ms, es_ms, choice = tomtec.ed_es_times()
        frames = _read_frames(tomtec.frames)
        return replace(frames, source=tomtec.frames[0].parent.name, times_ms=tomtec.times_ms, header_ed_ms=ed_ms,
                       header_es_ms=es_ms, reference=tomtec.report, notes=tuple(tomtec.notes + choice))
    paths, source = _frame_files(items, keep_order)
    if any(p.name.lower().endswith(".zip") for p in paths):
        raise OptionError("a TomTec zip holds a whole sequence: give it alone")
    return replace(_read_frames(paths), source=source)


def _tomtec_export(items) -> TomtecFolder | None:
    """The TomTec OBJ export that ``items`` name: its folder, or all its frame files (as a file browser
    selects them); None for anything else."""
    paths = [Path(item) for item in items]
    if len(paths) == 1 and paths[0].is_dir():
        return find_tomtec_folder(paths[0])
    folders = {p.parent for p in paths}
    if len(folders) != 1 or not all(p.is_file() and p.suffix.lower() == ".obj" for p in paths):
        return None
    export = find_tomtec_folder(folders.pop())
    if export is None or {p.resolve() for p in export.frames} != {p.resolve() for p in paths}:
        return None
    return export


def _read_frames(paths: list[Path]) -> FrameSequence:
    """The frames of these files, in this order, checked to share the first one's topology."""
    first = read_mesh(paths[0])
    frames = [first.vertices_mm]
    for path in paths[1:]:
        mesh = read_mesh(path)
        if len(mesh.vertices_mm) != len(first.vertices_mm) or not np.array_equal(mesh.faces, first.faces):
            what = _how_it_differs(mesh, first, paths[0].name)
            raise FrameError(f"{path.name} has {what}: every frame of a sequence must be the first frame's mesh "
                             f"tracked over the beat (vertex correspondence); frames in order: "
                             f"{', '.join(p.name for p in paths[:4])}{', ...' if len(paths) > 4 else ''}")
        frames.append(mesh.vertices_mm)
    return FrameSequence(np.stack(frames), first.faces, tuple(p.name for p in paths))


def _how_it_differs(mesh, first, first_name: str) -> str:
    """'870 vertices, f_000.obj has 938 (a truncated or incomplete file?)', '8 faces, ...', 'other faces'."""
    for what, count, expected in (("vertices", len(mesh.vertices_mm), len(first.vertices_mm)),
                                  ("faces", len(mesh.faces), len(first.faces))):
        if count != expected:
            hint = " (a truncated or incomplete file?)" if count < expected else ""
            return f"{count} {what}, {first_name} has {expected}{hint}"
    return "other faces"


def _times_source(seq: FrameSequence) -> str:
    """Where a sequence's ED and ES times come from, for messages."""
    if seq.reference is not None and seq.reference.curve_times_ms is not None:
        return "TomTec's volume curve"
    return f"the header of {seq.source}"


def load_sequence(inputs, landmarks: LandmarkSpec = "auto", ed: int | None = None,
                  es: int | None = None, keep_order: bool = False, **naming) -> PreparedSequence:
    """Read a sequence, repair its ED surface once for every frame, find its landmarks, choose ED and ES.

    Parameters
    ----------
    inputs : str, Path or list of them
        See :func:`read_sequence`.
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface`.
    ed, es : int, optional
        Frame positions (0-based); default: the header's times, else the largest and smallest volume
        (measured on the repaired, closed frames).
    keep_order : bool
        See :func:`read_sequence`.
    **naming
        ``roles`` and ``given``: what the given frames are called in messages (:func:`.frames.choose_ed_es`).

    Returns
    -------
    PreparedSequence

    Raises
    ------
    RVParcellationError
        Files, frames, surface or landmarks that do not fit, in one line.
    OSError
        A file that cannot be opened.

    Examples
    --------
    >>> import tempfile
    >>> from rv_parcellation.core.inputs.phantom import write_phantom_beat
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 3)          # frame_00.obj ... frame_02.obj
    >>> sequence = load_sequence(folder, landmarks=p.landmarks)
    >>> sequence.ed, sequence.es                               # chosen by volume: the largest and the smallest
    (0, 1)
    >>> tmp.cleanup()
    """
    seq = read_sequence(inputs, keep_order)
    name = seq.source.split(".")[0] or "sequence"
    sequence, _ = prepare_frames(seq.frames_mm, seq.faces, landmarks, ed, es, times_ms=seq.times_ms,
                                 header_ed_ms=seq.header_ed_ms, header_es_ms=seq.header_es_ms, names=seq.names,
                                 name=name, source=_times_source(seq), **naming)
    sequence = replace(sequence, report=[*seq.notes, *sequence.report], reference=seq.reference)
    n_frames, names = len(seq.names), seq.names
    if n_frames < 3 or seq.times_ms is not None:
        return sequence
    shown = ", ".join(names) if n_frames <= 4 else f"{', '.join(names[:3])}, ..., {names[-1]}"
    order = f"{n_frames} frames in the natural order of their names: {shown}"
    return replace(sequence, report=[order, *sequence.report])


def prepare_frames(frames_mm: np.ndarray, faces: np.ndarray, landmarks: LandmarkSpec = "auto",
                   ed: int | None = None, es: int | None = None, *, times_ms: np.ndarray | None = None,
                   header_ed_ms: float | None = None, header_es_ms: float | None = None,
                   names: tuple[str, ...], name: str, source: str,
                   valve_faces: np.ndarray | None = None, **naming) -> tuple[PreparedSequence, PreparedSurface]:
    """Frames in correspondence (from files or from memory) repaired once on ED, landmarks, ED and ES.

    The ED surface is repaired and its landmarks found, and every frame is carried through that repair.
    ED and ES are the given positions, else the header's times, else the largest and smallest volume of
    the repaired frames; when ED is not the frame first repaired, the preparation is made again on it.

    Parameters
    ----------
    frames_mm : (F, n, 3) float array
        Every frame's vertices (mm) on the same ``faces``.
    faces : (m, 3) int array
        The shared triangles.
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface`.
    ed, es : int, optional
        Frame positions (0-based).
    times_ms : (F,) float array, optional
        Frame times (ms).
    header_ed_ms, header_es_ms : float, optional
        The input's ED and ES times (ms).
    names : tuple of str
        Each frame's name, for messages.
    name : str
        The sequence's name (the subject).
    source : str
        Where the times come from, for messages.
    valve_faces : (m,) bool array, optional
        Input faces already known to be valve (e.g. the caps of an earlier repair, which the repair sees
        as wall); added to the repair's and a preset's.
    **naming
        ``roles`` and ``given`` for the messages of :func:`.frames.choose_ed_es`.

    Returns
    -------
    (PreparedSequence, PreparedSurface)
        The prepared frames, and the ED frame's preparation (its ``repair`` maps input to prepared
        faces and vertices).

    Raises
    ------
    FrameError
        ED or ES not a frame, or an ES asked of a single frame.
    SurfaceError, LandmarkError
        The ED surface cannot be repaired, or its landmarks do not fit.
    """
    n_frames = len(frames_mm)

    def prepared_on(k: int):
        """The repair and landmarks of frame k, and every frame carried through that repair."""
        surface = prepare_surface(frames_mm[k], faces, landmarks)
        return surface, np.stack([surface.carry_frame(f, f"frame {j} ({names[j]})")
                                  for j, f in enumerate(frames_mm)])

    first_guess = ed if ed is not None and 0 <= ed < n_frames else 0
    prepared, frames = prepared_on(first_guess)
    if n_frames == 1:
        if es is not None or (ed or 0) != 0:
            raise FrameError("the input has one frame: there is no ES frame to choose")
        choice_ed, choice_es, choice_report = 0, 0, []
    else:
        choice = choose_ed_es(n_frames, lambda: [enclosed_volume_ml(f, prepared.faces) for f in frames],
                              times_ms=times_ms, header_ed_ms=header_ed_ms, header_es_ms=header_es_ms,
                              ed=ed, es=es, source=source, **naming)
        choice_ed, choice_es, choice_report = choice.ed, choice.es, choice.report
        if choice.ed != first_guess:  # the ED surface is the one repaired (and its landmarks found)
            prepared, frames = prepared_on(choice.ed)
    valve = valve_faces_after_repair(prepared.valve_faces, valve_faces, prepared.repair.face_map)
    times = None if times_ms is None else np.asarray(times_ms, dtype=np.float64)
    sequence = PreparedSequence(name, frames, prepared.faces, valve, prepared.landmarks, choice_ed, choice_es,
                                times, tuple(names), choice_report + prepared.report)
    return sequence, prepared
