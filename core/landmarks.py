"""Landmark vertex sets: apex, tricuspid valve, pulmonary valve (METHOD.md §1).

Sources: a JSON file (vertex indices or points in mm snapped to the nearest vertex), a preset for a known
topology (``presets/landmarks/<name>.json``), or detection from the two valve holes that
:func:`rv_parcellation.core.repair.repair_surface` capped.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .errors import LandmarkError

if TYPE_CHECKING:
    from .repair import CappedHole

LANDMARK_NAMES = ("apex", "tricuspid", "pulmonary")
PRESET_DIR = Path(__file__).resolve().parents[1] / "presets" / "landmarks"
MAX_SNAP_MM = 5.0
"""Farthest a landmark point may lie from the nearest vertex (mm). The RV is ~50-100 mm across and its
surface vertices ~2-4 mm apart: a point farther than this is in other units or another frame, not a
rounding of a vertex position."""
_SIMILAR_DIAMETERS = 1.1  # tricuspid/pulmonary diameter ratio below which detection warns
_SHOW = 5


@dataclass(frozen=True)
class Landmarks:
    """0-based vertex index arrays of the three landmark sets."""

    apex: np.ndarray
    tricuspid: np.ndarray
    pulmonary: np.ndarray


@dataclass(frozen=True)
class LoadedLandmarks:
    """Landmarks read from a file; ``snap_distance_mm`` per set given as points (distance to its vertex)."""

    landmarks: Landmarks
    snap_distance_mm: dict[str, np.ndarray]
    report: list[str]


@dataclass(frozen=True)
class DetectedLandmarks:
    """Landmarks found from the two capped valve holes, and how."""

    landmarks: Landmarks
    report: list[str]


def _listed(values: np.ndarray) -> str:
    return "[" + ", ".join(str(int(i)) for i in values[:_SHOW]) + (", ...]" if values.size > _SHOW else "]")


def validate_landmarks(landmarks: Landmarks, n_vertices: int | None) -> None:
    """LandmarkError for an empty set, a non-integer or out-of-range index, or two sets sharing vertices.

    ``n_vertices`` None skips the upper range check (mesh unknown).
    """
    sets = {}
    for name in LANDMARK_NAMES:
        values = np.asarray(getattr(landmarks, name))
        if values.size == 0:
            raise LandmarkError(f"landmark set '{name}' is empty: give at least one vertex index")
        if values.ndim != 1 or not np.issubdtype(values.dtype, np.integer):
            raise LandmarkError(
                f"landmark set '{name}' must be a 1-D array of integer vertex indices, got {values.dtype} "
                f"with shape {values.shape}"
            )
        upper = np.iinfo(np.int64).max if n_vertices is None else n_vertices
        bad = values[(values < 0) | (values >= upper)]
        if bad.size:
            valid = "indices are 0-based" if n_vertices is None else f"valid: 0..{n_vertices - 1}"
            raise LandmarkError(
                f"landmark set '{name}' has index {int(bad[0])} out of range"
                + ("" if n_vertices is None else f" for a mesh of {n_vertices} vertices")
                + f" ({valid}; {bad.size} such indices): the landmarks do not belong to this mesh"
            )
        sets[name] = values
    for i, a in enumerate(LANDMARK_NAMES):
        for b in LANDMARK_NAMES[i + 1:]:
            shared = np.intersect1d(sets[a], sets[b])
            if shared.size:
                raise LandmarkError(
                    f"landmark sets '{a}' and '{b}' share vertices {_listed(shared)}: each vertex may "
                    "belong to one set only"
                )


def remap_landmarks(landmarks: Landmarks, vertex_map: np.ndarray) -> Landmarks:
    """Landmarks carried to a repaired surface's numbering (``RepairedSurface.vertex_map``)."""
    vertex_map = np.asarray(vertex_map)
    validate_landmarks(landmarks, vertex_map.size)
    out = {}
    for name in LANDMARK_NAMES:
        mapped = vertex_map[np.asarray(getattr(landmarks, name))]
        if np.any(mapped < 0):
            raise LandmarkError(f"landmark set '{name}' uses vertices that no face uses (dropped by the repair)")
        out[name] = np.unique(mapped)
    return Landmarks(**out)


def _index_set(name: str, raw, source: str) -> np.ndarray:
    values = np.atleast_1d(np.asarray(raw))
    if values.dtype == bool or values.ndim != 1 or not (
        values.size == 0 or np.issubdtype(values.dtype, np.integer)
        or (np.issubdtype(values.dtype, np.floating) and np.all(values == np.round(values)))
    ):
        raise LandmarkError(
            f"landmark set '{name}' in {source} must be a list of 0-based vertex indices or "
            '{"points_mm": [[x, y, z], ...]}'
        )
    return values.astype(np.int64)


def _snapped_set(name: str, raw, vertices_mm, max_snap_mm: float, source: str):
    if vertices_mm is None:
        raise LandmarkError(
            f"landmark set '{name}' in {source} is given as points_mm: pass the mesh vertices to snap them"
        )
    points = np.asarray(raw, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise LandmarkError(f"landmark set '{name}' in {source}: points_mm must be a non-empty list of [x, y, z]")
    from scipy.spatial import cKDTree

    distance_mm, index = cKDTree(np.asarray(vertices_mm, dtype=np.float64)).query(points)
    far = np.flatnonzero(~(distance_mm <= max_snap_mm))
    if far.size:
        p = points[far[0]]
        raise LandmarkError(
            f"landmark set '{name}' in {source}: {far.size} of {len(points)} points lie farther than "
            f"{max_snap_mm:g} mm from every vertex (e.g. ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm is "
            f"{distance_mm[far[0]]:.1f} mm away): points and mesh must be in the same frame and in mm"
        )
    _, first = np.unique(index, return_index=True)
    unique = index[np.sort(first)].astype(np.int64)
    line = (
        f"{name}: snapped {len(points)} points to {unique.size} vertices "
        f"(distance mean {distance_mm.mean():.2f} mm, max {distance_mm.max():.2f} mm)"
    )
    return unique, distance_mm, line


def read_landmarks_json(
    path: str | Path,
    vertices_mm: np.ndarray | None = None,
    n_vertices: int | None = None,
    max_snap_mm: float = MAX_SNAP_MM,
) -> LoadedLandmarks:
    """Read ``{"apex": [906], "tricuspid": [...], "pulmonary": [...]}`` (0-based vertex indices).

    A set may instead be ``{"points_mm": [[x, y, z], ...]}``, snapped to the nearest vertex of
    ``vertices_mm`` (LandmarkError beyond ``max_snap_mm``). An optional ``"n_vertices"`` key must match the
    mesh; other keys (``_about``, ``valve_faces``, ...) are ignored. The result is validated.
    """
    path = Path(path)
    source = path.name
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LandmarkError(f"landmarks file {path} does not exist") from None
    except json.JSONDecodeError as error:
        raise LandmarkError(f"landmarks file {path} is not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise LandmarkError(f"landmarks file {source} must hold a JSON object with keys {', '.join(LANDMARK_NAMES)}")
    if vertices_mm is not None:
        count = len(vertices_mm)
        if n_vertices is not None and n_vertices != count:
            raise LandmarkError(f"n_vertices={n_vertices} but vertices_mm has {count} vertices: give one or agree")
        n_vertices = count
    topology = data.get("n_vertices")
    if topology is not None and n_vertices is not None and int(topology) != n_vertices:
        raise LandmarkError(
            f"landmarks file {source} is for a {int(topology)}-vertex topology, this mesh has {n_vertices} "
            "vertices: give landmarks that belong to this mesh (a landmarks file or vertex groups)"
        )
    sets, snaps, report = {}, {}, []
    for name in LANDMARK_NAMES:
        if name not in data:
            raise LandmarkError(f"landmarks file {source} has no '{name}' set: it needs {', '.join(LANDMARK_NAMES)}")
        raw = data[name]
        if isinstance(raw, dict) and "points_mm" in raw:
            sets[name], snaps[name], line = _snapped_set(name, raw["points_mm"], vertices_mm, max_snap_mm, source)
            report.append(line)
        else:
            sets[name] = _index_set(name, raw, source)
    landmarks = Landmarks(**sets)
    if n_vertices is None and topology is not None:
        n_vertices = int(topology)
    validate_landmarks(landmarks, n_vertices)
    return LoadedLandmarks(landmarks=landmarks, snap_distance_mm=snaps, report=report)


def load_landmarks_json(
    path: str | Path, vertices_mm: np.ndarray | None = None, n_vertices: int | None = None,
    max_snap_mm: float = MAX_SNAP_MM,
) -> Landmarks:
    """:func:`read_landmarks_json` without the report."""
    return read_landmarks_json(path, vertices_mm, n_vertices, max_snap_mm).landmarks


def save_landmarks_json(path: str | Path, landmarks: Landmarks) -> Path:
    """Write the three sets as 0-based vertex index lists (the format :func:`load_landmarks_json` reads)."""
    validate_landmarks(landmarks, None)
    path = Path(path)
    data = {name: [int(i) for i in np.asarray(getattr(landmarks, name))] for name in LANDMARK_NAMES}
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


def available_presets() -> list[str]:
    """Names of the landmark presets shipped in ``presets/landmarks``."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def landmarks_preset(name: str, n_vertices: int | None = None) -> Landmarks:
    """Landmarks of a known topology (e.g. ``tomtec_rv_938``); LandmarkError if the mesh has another size."""
    path = PRESET_DIR / f"{name}.json"
    if not path.is_file():
        raise LandmarkError(f"no landmark preset '{name}': available are {', '.join(available_presets()) or 'none'}")
    return load_landmarks_json(path, n_vertices=n_vertices)


def presets_for_topology(n_vertices: int, n_faces: int) -> list[str]:
    """Names of the presets made for a mesh with this many vertices and faces."""
    matching = []
    for name in available_presets():
        data = json.loads((PRESET_DIR / f"{name}.json").read_text())
        if data.get("n_vertices") == n_vertices and data.get("n_faces", n_faces) == n_faces:
            matching.append(name)
    return matching


def preset_valve_faces(name: str, n_faces: int) -> np.ndarray | None:
    """Boolean mask of the faces a preset marks as valve (not myocardium), or None if it marks none.

    LandmarkError if the preset is for a mesh with another face count.
    """
    data = json.loads((PRESET_DIR / f"{name}.json").read_text())
    if "valve_faces" not in data:
        return None
    if data.get("n_faces", n_faces) != n_faces:
        raise LandmarkError(f"landmark preset '{name}' is for a {data['n_faces']}-face topology, "
                            f"this mesh has {n_faces} faces")
    mask = np.zeros(n_faces, dtype=bool)
    mask[np.asarray(data["valve_faces"], dtype=np.int64)] = True
    return mask


def detect_landmarks(vertices_mm: np.ndarray, faces: np.ndarray, holes: Sequence["CappedHole"]) -> DetectedLandmarks:
    """Landmarks of a surface whose two valve orifices were open and capped by the repair.

    The larger annulus (diameter) is the tricuspid, the smaller the pulmonary; each set is the loop
    vertices plus the cap centre. The apex is the vertex geodesically farthest from both valves.
    Numbering is the repaired surface's.
    """
    from .geodesics import geodesic_distance_mm

    if len(holes) != 2:
        raise LandmarkError(
            f"found {len(holes)} open valve holes; detection needs exactly 2 (tricuspid and pulmonary): "
            "landmarks must be given (a landmarks file or vertex groups)"
        )
    large, small = sorted(holes, key=lambda h: (h.diameter_mm, h.perimeter_mm), reverse=True)
    tricuspid = np.append(large.loop_vertices, large.centre_vertex).astype(np.int64)
    pulmonary = np.append(small.loop_vertices, small.centre_vertex).astype(np.int64)
    distance_mm = geodesic_distance_mm(vertices_mm, faces, np.concatenate([tricuspid, pulmonary]))
    apex = int(np.argmax(distance_mm))
    landmarks = Landmarks(apex=np.array([apex], dtype=np.int64), tricuspid=tricuspid, pulmonary=pulmonary)
    validate_landmarks(landmarks, len(vertices_mm))
    report = [
        f"tricuspid valve: the larger hole ({large.diameter_mm:.1f} mm across, {large.n_boundary_vertices} "
        "vertices and the cap centre)",
        f"pulmonary valve: the smaller hole ({small.diameter_mm:.1f} mm across, {small.n_boundary_vertices} "
        "vertices and the cap centre)",
        f"apex: vertex {apex}, the farthest from both valves ({distance_mm[apex]:.1f} mm along the surface)",
    ]
    if large.diameter_mm < _SIMILAR_DIAMETERS * small.diameter_mm:
        report.append(
            f"warning: the two holes have similar sizes ({large.diameter_mm:.1f} and {small.diameter_mm:.1f} mm): "
            "check that tricuspid and pulmonary are not swapped"
        )
    return DetectedLandmarks(landmarks=landmarks, report=report)
