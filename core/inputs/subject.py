"""From files on disk to what the method needs: a repaired ED surface, its ES frame and landmarks.

Each choice made on the user's behalf (repairs, which frames are ED and ES, where the landmarks came
from) is recorded in plain words in ``report``. The surface preparation itself is
:func:`.prepare.prepare_surface`, shared with the Blender operators.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FrameError, OptionError
from ..io import read_mesh, require_file
from ..landmarks import Landmarks
from ..mesh.repair import RepairedSurface
from ..mesh.surface_checks import check_frame_correspondence
from .prepare import LandmarkSpec, prepare_surface
from .sequence import load_sequence


@dataclass(frozen=True)
class Subject:
    """One beat ready to parcellate: ED (and optionally ES) vertices on shared faces.

    ed_vertices_mm, es_vertices_mm: (n, 3) float64 (mm), ES None for a single frame; faces: (m, 3) int64;
    valve_faces: (m,) bool, faces that are valve, not myocardium (caps added by the repair, or marked by a
    preset); landmarks: in this numbering; ed_time_ms, es_time_ms: frame times when the file gives them;
    report: one line per repair and choice ('warning: ...' lines call for a look); repair: how a single
    mesh file became this surface (its ``vertex_map`` leads from the file's numbering to this one), None
    for a TomTec zip.
    """

    name: str
    ed_vertices_mm: np.ndarray
    es_vertices_mm: np.ndarray | None
    faces: np.ndarray
    valve_faces: np.ndarray
    landmarks: Landmarks
    ed_time_ms: float | None = None
    es_time_ms: float | None = None
    report: list[str] = field(default_factory=list)
    repair: RepairedSurface | None = None

    @property
    def warnings(self) -> list[str]:
        """The report lines that are warnings."""
        return [line for line in self.report if line.startswith("warning:")]


def _is_tomtec_zip(path: Path) -> bool:
    return path.name.lower().endswith(".zip")


def _read_pair(mesh: Path, es_mesh: Path | None, ed: int | None, es: int | None):
    """(ED vertices, ES vertices or None, faces) of one mesh file or an ED/ES pair of them."""
    if ed is not None or es is not None:
        raise OptionError("--ed and --es choose frames of a sequence (a TomTec zip); with one or two mesh files "
                          "the first is ED and the second ES")
    ed_data = read_mesh(mesh)
    es_vertices = None
    if es_mesh is not None:
        es_data = read_mesh(es_mesh)
        es_vertices = check_frame_correspondence(len(ed_data.vertices_mm), es_data.vertices_mm,
                                                 f"ES frame {es_mesh.name}")
        if not np.array_equal(es_data.faces, ed_data.faces):
            raise FrameError(f"{es_mesh.name} has other faces than {mesh.name}: ED and ES must be the same mesh "
                             "tracked over the beat (vertex correspondence)")
    return ed_data.vertices_mm, es_vertices, ed_data.faces


def load_subject(mesh, es_mesh=None, landmarks: LandmarkSpec = "auto", ed: int | None = None,
                 es: int | None = None) -> Subject:
    """Read a surface (or a TomTec zip, or an ED/ES pair), repair it and find its landmarks.

    Parameters
    ----------
    mesh : str or Path
        The ED surface (VTK, OBJ, PLY, STL, UCD; mm) or a TomTec ``*.UCD.data.zip``.
    es_mesh : str or Path, optional
        The ES surface, in vertex correspondence with ``mesh``.
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface` ('auto', 'tomtec', a preset, a JSON file).
    ed, es : int, optional
        Frame positions (0-based) in a TomTec zip; default: the header's times, else the largest and
        smallest volume.

    Returns
    -------
    Subject

    Raises
    ------
    RVParcellationError
        Any problem with the files, surface, frames or landmarks, in one line.
    OSError
        A file that cannot be opened.

    Examples
    --------
    >>> import tempfile
    >>> from rv_parcellation.core.inputs.phantom import write_phantom_beat
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 3)          # frame_00.obj ... frame_02.obj
    >>> subject = load_subject(folder / "frame_00.obj", es_mesh=folder / "frame_01.obj", landmarks=p.landmarks)
    >>> subject.name, subject.ed_vertices_mm.shape == subject.es_vertices_mm.shape
    ('frame_00', True)
    >>> tmp.cleanup()
    """
    mesh = require_file(mesh)
    es_mesh = require_file(es_mesh) if es_mesh is not None else None
    if _is_tomtec_zip(mesh):  # a whole sequence: its ED and ES frames
        if es_mesh is not None:
            raise OptionError(f"{mesh.name} holds the whole sequence: give it alone, without a second mesh")
        seq = load_sequence(mesh, landmarks, ed=ed, es=es)
        times = seq.times_ms
        return Subject(seq.name, seq.frames_mm[seq.ed], seq.frames_mm[seq.es], seq.faces, seq.valve_faces,
                       seq.landmarks, float(times[seq.ed]), float(times[seq.es]), seq.report)
    ed_vertices, es_vertices, faces = _read_pair(mesh, es_mesh, ed, es)
    prepared = prepare_surface(ed_vertices, faces, landmarks)
    es_out = prepared.carry_frame(es_vertices, "ES frame") if es_vertices is not None else None
    return Subject(mesh.name.split(".")[0], prepared.vertices_mm, es_out, prepared.faces, prepared.valve_faces,
                   prepared.landmarks, None, None, list(prepared.report), prepared.repair)
