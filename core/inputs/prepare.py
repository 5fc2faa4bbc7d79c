"""One surface preparation for every front end: repair the surface, then find its landmarks.

The command line (through :func:`.subject.load_subject`) and the Blender operators both call
:func:`prepare_surface` on the arrays they have, so a surface is repaired the same way, with the same
report, wherever it comes from. Landmarks may be given as vertex indices of the input (Blender vertex
groups), a landmarks JSON file, a preset name, or found automatically.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from ..errors import LandmarkError, SurfaceError, counted, quoted
from ..landmarks import (
    LANDMARK_NAMES,
    Landmarks,
    available_presets,
    landmarks_preset,
    preset_valve_vertices,
    presets_for_topology,
    read_landmarks_json,
    remap_landmarks,
    validate_landmarks,
    valve_faces_from_vertices,
)
from ..mesh.cost import check_surface_size
from ..mesh.repair import RepairedSurface, carry_frame_mm, repair_surface
from .landmark_detection import detect_landmarks

TOMTEC_PRESET = "tomtec_rv_938"
PRESET_ALIASES = {"tomtec": TOMTEC_PRESET}

LandmarkSpec = Union[str, Path, Landmarks, None]
"""'auto' (or None), a preset name or alias ('tomtec'), a JSON file path, or :class:`Landmarks` given as
vertex indices of the input surface (before repair)."""


@dataclass(frozen=True)
class PreparedSurface:
    """A repaired surface ready to parcellate, its landmarks, and what was done to get there.

    vertices_mm (n, 3) float64 and faces (m, 3) int64: the repaired, closed, outward surface (mm);
    valve_faces (m,) bool: faces that are valve, not myocardium (caps added by the repair, or marked by a
    preset); landmarks: in the repaired numbering; preset: the landmark preset used, if any; report: one
    line per repair and per choice, in plain words ('warning: ...' lines call for a look).
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray
    landmarks: Landmarks
    repair: RepairedSurface
    preset: str | None
    report: list[str]

    @property
    def warnings(self) -> list[str]:
        """The report lines that are warnings."""
        return [line for line in self.report if line.startswith("warning:")]

    def carry_frame(self, frame_vertices_mm: np.ndarray, name: str = "frame") -> np.ndarray:
        """Another frame of the same sequence (input numbering, (n_in, 3) mm) with this repair applied."""
        return carry_frame_mm(self.repair, frame_vertices_mm, name)


def prepare_surface(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: LandmarkSpec = "auto",
                    merge_tolerance_mm: float | None = None,
                    valve_faces: np.ndarray | None = None) -> PreparedSurface:
    """Repair a surface and choose its landmarks, reporting each step.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Input vertices (mm).
    faces : (m, 3) int array
        Input triangles, 0-based.
    landmarks : LandmarkSpec
        'auto' (default): two open valve holes are the valves (the larger the tricuspid) and the apex is
        the vertex farthest from both; a surface with a preset's topology (vertex and face counts) uses
        that preset. Or a preset name ('tomtec'), a JSON file, or :class:`Landmarks` (input numbering).
    merge_tolerance_mm : float, optional
        See :func:`.repair.repair_surface`.
    valve_faces : (m,) bool array, optional
        Input faces already known to be valve (the caps of an earlier repair, which a closed surface
        would otherwise lose; Blender's face attribute); added to the repair's and a preset's.

    Returns
    -------
    PreparedSurface

    Raises
    ------
    SurfaceError, LandmarkError
        What cannot be repaired, landmarks that are missing or do not fit, or a surface past the size limit
        (:func:`.cost.check_surface_size`).

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> prepared = prepare_surface(p.ed_vertices_mm, p.faces, p.landmarks)
    >>> prepared.report[0]                                    # doctest: +ELLIPSIS
    'nothing to repair: ... vertices, ... faces, closed, manifold, one component, oriented outward (...)'
    """
    check_surface_size(len(vertices_mm))  # before the repair: its checks also grow with the size
    try:
        repaired = repair_surface(vertices_mm, faces, merge_tolerance_mm)
        report = list(repaired.report)
        chosen, preset, valve_vertices = _choose_landmarks(landmarks, repaired,
                                                           np.asarray(vertices_mm, dtype=np.float64), report)
    except (SurfaceError, LandmarkError) as error:
        hint = _truncation_hint(len(vertices_mm), faces)
        if not hint:
            raise
        raise type(error)(f"{error}; {hint}") from None
    valve = repaired.valve_faces.copy()
    if valve_vertices is not None:
        marked = valve_faces_from_vertices(valve_vertices, repaired.faces, repaired.vertex_map)
        report.append(f"valves: {int(np.count_nonzero(marked & ~valve))} faces whose vertices are all among the "
                      f"{len(valve_vertices)} valve vertices of the landmarks are valve, not myocardium")
        valve |= marked
    valve = valve_faces_after_repair(valve, valve_faces, repaired.face_map)
    return PreparedSurface(repaired.vertices_mm, repaired.faces, valve, chosen, repaired, preset, report)


def _truncation_hint(n_vertices: int, faces: np.ndarray) -> str:
    """What to add to a refusal when the faces use fewer than half the vertices (a file cut off in its
    faces: a closed surface has about twice as many faces as vertices, and uses them all); else ''."""
    used = np.unique(np.asarray(faces)).size if np.size(faces) else 0
    if used >= n_vertices / 2:
        return ""
    return (f"its {counted(len(faces), 'face uses', 'faces use')} {used} of its {n_vertices} vertices: is the file "
            "truncated? re-export it")


def _choose_landmarks(spec: LandmarkSpec, repaired: RepairedSurface, input_vertices_mm: np.ndarray,
                      report: list[str]) -> tuple[Landmarks, str | None, np.ndarray | None]:
    """(Landmarks in the repaired numbering, the preset used or None, the valve vertices the preset or file
    lists, in the input numbering, or None)."""
    n_input = len(input_vertices_mm)
    if isinstance(spec, Landmarks):
        landmarks = remap_landmarks(spec, repaired.vertex_map)
        sizes = ", ".join(f"{getattr(spec, k).size} {k}" for k in LANDMARK_NAMES)
        report.append(f"landmarks: given ({sizes} vertices)")
        return landmarks, None, None
    spec = "auto" if spec is None else str(spec)
    if spec == "auto":
        if len(repaired.holes) == 2:
            detected = detect_landmarks(repaired.vertices_mm, repaired.faces, repaired.holes)
            report.extend(detected.report)
            return detected.landmarks, None, None
        n_kept_faces = int(np.count_nonzero(repaired.face_map >= 0))
        matching = presets_for_topology(n_input, n_kept_faces)
        if len(matching) != 1:
            raise LandmarkError(
                f"cannot choose landmarks automatically: the surface had "
                f"{counted(len(repaired.holes), 'open valve hole', 'open valve holes')} (automatic detection "
                f"needs 2) and its {n_input} vertices and {n_kept_faces} faces "
                f"match {len(matching)} presets; give --landmarks FILE.json with 'apex', 'tricuspid' "
                "and 'pulmonary' vertex indices")
        spec = matching[0]
        report.append(f"the surface has {n_input} vertices and {n_kept_faces} faces, the topology of preset {spec}")
    spec = PRESET_ALIASES.get(spec, spec)
    if spec in available_presets():
        landmarks, preset = landmarks_preset(spec, n_vertices=n_input), spec
        valve_vertices = preset_valve_vertices(spec)
        report.append(f"landmarks: preset {spec}")
    elif Path(spec).suffix.lower() == ".json":
        loaded = read_landmarks_json(spec, vertices_mm=input_vertices_mm)
        landmarks, preset, valve_vertices = loaded.landmarks, None, loaded.valve_vertices
        report.extend(loaded.report)
        report.append(f"landmarks: {Path(spec).name}")
    else:
        raise LandmarkError(f"--landmarks {quoted(spec)} is neither a .json file, 'auto', 'tomtec' nor a preset "
                            f"({', '.join(available_presets())})")
    landmarks = remap_landmarks(landmarks, repaired.vertex_map)
    validate_landmarks(landmarks, len(repaired.vertices_mm))
    return landmarks, preset, valve_vertices


def valve_faces_after_repair(repaired_valve_faces: np.ndarray, input_valve_faces: np.ndarray | None,
                             face_map: np.ndarray) -> np.ndarray:
    """The repair's valve faces plus the input's own valve faces carried to the repaired numbering.

    Parameters
    ----------
    repaired_valve_faces : (m_out,) bool array
        ``PreparedSurface.valve_faces`` (caps the repair added, faces a preset marks).
    input_valve_faces : (m_in,) bool array or None
        Faces the input marks as valve (e.g. the caps of an earlier repair), or None.
    face_map : (m_in,) int array
        Repaired index of each input face, -1 for a dropped one (``RepairedSurface.face_map``).

    Returns
    -------
    (m_out,) bool array
    """
    valve = np.asarray(repaired_valve_faces, dtype=bool).copy()
    if input_valve_faces is not None:
        face_map = np.asarray(face_map, dtype=np.int64)
        marked = np.asarray(input_valve_faces, dtype=bool) & (face_map >= 0)
        valve[face_map[marked]] = True
    return valve
