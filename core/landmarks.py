"""Landmark vertex sets: apex, tricuspid valve, pulmonary valve (METHOD.md §1).

Sources: a JSON file (vertex indices or points in mm snapped to the nearest vertex), a preset for a known
topology (``presets/landmarks/<name>.json``), or detection from the two valve holes that
:func:`.mesh.repair.repair_surface` capped (:mod:`.inputs.landmark_detection`). This module imports
nothing else of the project's but its error type, so every step can use the :class:`Landmarks` type.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import LandmarkError, quoted

LANDMARK_NAMES = ("apex", "tricuspid", "pulmonary")
PRESET_DIR = Path(__file__).resolve().parents[1] / "presets" / "landmarks"
MAX_SNAP_MM = 5.0
"""Farthest a landmark point may lie from the nearest vertex (mm). The RV is ~50-100 mm across and its
surface vertices ~2-4 mm apart: a point farther than this is in other units or another frame, not a
rounding of a vertex position."""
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
    valve_vertices: np.ndarray | None = None
    """The file's optional ``valve_vertices`` (int64 indices): the vertices of the faces that close the
    valves, which :func:`valve_faces_from_vertices` turns into valve faces."""


def _listed(values: np.ndarray) -> str:
    return "[" + ", ".join(str(int(i)) for i in values[:_SHOW]) + (", ...]" if values.size > _SHOW else "]")


def validate_landmarks(landmarks: Landmarks, n_vertices: int | None) -> None:
    """LandmarkError for an empty set, a non-integer or out-of-range index, or two sets sharing vertices.

    Parameters
    ----------
    landmarks : Landmarks
        The three sets.
    n_vertices : int or None
        The mesh's vertex count; None skips the upper range check (mesh unknown).

    Raises
    ------
    LandmarkError
        A set that is empty or not a 1-D integer array, an index below 0 or not below ``n_vertices``, or
        a vertex in two sets.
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
    """Landmarks carried to a repaired surface's numbering (``RepairedSurface.vertex_map``).

    Parameters
    ----------
    landmarks : Landmarks
        0-based vertex indices of the input surface.
    vertex_map : (n,) int array
        Output index of each input vertex, -1 for a dropped one.

    Returns
    -------
    Landmarks
        Each set's distinct output indices, sorted (int64 for the repair's ``vertex_map``); vertices
        merged by the repair count once.

    Raises
    ------
    LandmarkError
        Landmarks that do not fit the input (:func:`validate_landmarks` with n = ``len(vertex_map)``),
        that use a vertex the repair dropped, or whose sets share a vertex once coincident vertices
        are merged.
    """
    vertex_map = np.asarray(vertex_map)
    validate_landmarks(landmarks, vertex_map.size)
    out = {}
    for name in LANDMARK_NAMES:
        mapped = vertex_map[np.asarray(getattr(landmarks, name))]
        if np.any(mapped < 0):
            raise LandmarkError(f"landmark set '{name}' uses vertices that no face uses (dropped by the repair)")
        out[name] = np.unique(mapped)
    try:
        validate_landmarks(Landmarks(**out), None)
    except LandmarkError as error:
        raise LandmarkError(f"after the repair merged coincident vertices, {error}") from None
    return Landmarks(**out)


_INDEX_LIMIT = 2**63  # a vertex index must fit an int64


def _is_whole_number(x) -> bool:
    """A JSON number that is a whole number (int, or a float such as 3.0), not a bool."""
    if isinstance(x, bool):
        return False
    if isinstance(x, int):
        return True
    return isinstance(x, float) and np.isfinite(x) and x.is_integer()


def _shown(value) -> str:
    """A JSON value as a short quoted text for a message."""
    return quoted(json.dumps(value) if not isinstance(value, str) else value, 40)


def _index_set(name: str, raw, source: str) -> np.ndarray:
    """The 0-based vertex indices of one set given as a JSON number or list of numbers (int64 array)."""
    items = raw if isinstance(raw, list) else [raw]
    form = 'a list of 0-based vertex indices or {"points_mm": [[x, y, z], ...]}'
    for item in items:
        if not _is_whole_number(item):
            raise LandmarkError(f"landmark set '{name}' in {source} must be {form}; it holds {_shown(item)}")
        if not -_INDEX_LIMIT <= item < _INDEX_LIMIT:
            raise LandmarkError(f"landmark set '{name}' in {source} has index {_shown(item)}, which no mesh has: "
                                "indices are 0-based vertex numbers")
    return np.array([int(i) for i in items], dtype=np.int64)


def _points(name: str, raw, source: str) -> np.ndarray:
    """(k, 3) float64 points from a JSON list of [x, y, z] (mm)."""
    ok = isinstance(raw, list) and raw and all(
        isinstance(p, list) and len(p) == 3 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and np.isfinite(c) for c in p)
        for p in raw)
    if not ok:
        raise LandmarkError(f"landmark set '{name}' in {source}: points_mm must be a non-empty list of [x, y, z] "
                            f"numbers in mm; it is {_shown(raw)}")
    return np.array(raw, dtype=np.float64)


def _snapped_set(name: str, raw, vertices_mm, max_snap_mm: float, source: str):
    if vertices_mm is None:
        raise LandmarkError(
            f"landmark set '{name}' in {source} is given as points_mm: pass the mesh vertices to snap them"
        )
    points = _points(name, raw, source)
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


def _read_json_object(path: Path) -> dict:
    """The JSON object in a landmarks file (UTF-8, or UTF-16/32 with or without a byte-order mark)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise LandmarkError(f"landmarks file {path} does not exist") from None
    except IsADirectoryError:
        raise LandmarkError(f"landmarks file {path} is a folder, not a JSON file") from None
    try:
        data = json.loads(raw)  # detects UTF-8, -16 and -32 from the first bytes
    except UnicodeDecodeError:
        raise LandmarkError(f"landmarks file {path} is not UTF-8 (or UTF-16/32) text: save it as UTF-8 JSON") from None
    except json.JSONDecodeError as error:
        raise LandmarkError(f"landmarks file {path} is not valid JSON ({quoted(error)})") from None
    except RecursionError:
        raise LandmarkError(f"landmarks file {path} nests lists or objects too deeply to be a landmarks file") from None
    if not isinstance(data, dict):
        raise LandmarkError(f"landmarks file {path.name} must hold a JSON object with keys {', '.join(LANDMARK_NAMES)}")
    return data


def _topology_size(data: dict, source: str) -> int | None:
    """The optional ``n_vertices`` key: a positive whole number, or None when absent."""
    value = data.get("n_vertices")
    if value is None:
        return None
    if not _is_whole_number(value) or not 0 < value < _INDEX_LIMIT:
        raise LandmarkError(f"key 'n_vertices' in {source} must be the mesh's vertex count (a positive whole "
                            f"number); it is {_shown(value)}")
    return int(value)


def read_landmarks_json(
    path: str | Path,
    vertices_mm: np.ndarray | None = None,
    n_vertices: int | None = None,
    max_snap_mm: float = MAX_SNAP_MM,
) -> LoadedLandmarks:
    """Read a landmarks file: ``{"apex": [906], "tricuspid": [...], "pulmonary": [...]}``.

    Parameters
    ----------
    path : str or Path
        JSON file. Each set is a list of 0-based vertex indices (a single number is a one-vertex set) or
        ``{"points_mm": [[x, y, z], ...]}``, snapped to the nearest vertex of ``vertices_mm``. An
        optional ``"n_vertices"`` key must match the mesh; an optional ``"valve_vertices"`` list names the
        vertices of the faces that close the valves (a face with all three among them is valve, not
        myocardium); other keys (``_about``, ``valve_faces``, ...) are ignored: face numbers do not survive
        a repair, vertex numbers do.
    vertices_mm : (n, 3) float array, optional
        The mesh vertices (mm); needed for sets given as points, and fixes ``n_vertices``.
    n_vertices : int, optional
        The mesh's vertex count, for the range check.
    max_snap_mm : float
        Farthest a point may lie from its vertex (mm).

    Returns
    -------
    LoadedLandmarks
        The validated landmarks (int64 index arrays), snap distances (mm) and report lines.

    Raises
    ------
    LandmarkError
        One line naming the file and the key, for any malformed, missing or out-of-range value.
    """
    path = Path(path)
    source = path.name
    data = _read_json_object(path)
    if vertices_mm is not None:
        count = len(vertices_mm)
        if n_vertices is not None and n_vertices != count:
            raise LandmarkError(f"n_vertices={n_vertices} but vertices_mm has {count} vertices: give one or agree")
        n_vertices = count
    topology = _topology_size(data, source)
    if topology is not None and n_vertices is not None and topology != n_vertices:
        raise LandmarkError(
            f"landmarks file {source} is for a {topology}-vertex topology, this mesh has {n_vertices} "
            "vertices: give landmarks that belong to this mesh (a landmarks file or vertex groups)"
        )
    sets, snaps, report = {}, {}, []
    for name in LANDMARK_NAMES:
        if name not in data:
            raise LandmarkError(f"landmarks file {source} has no '{name}' set: it needs {', '.join(LANDMARK_NAMES)}")
        raw = data[name]
        if isinstance(raw, dict):
            if set(raw) != {"points_mm"}:
                raise LandmarkError(f"landmark set '{name}' in {source} is an object with keys "
                                    f"{_shown(sorted(raw))}: the only key allowed is 'points_mm'")
            sets[name], snaps[name], line = _snapped_set(name, raw["points_mm"], vertices_mm, max_snap_mm, source)
            report.append(line)
        else:
            sets[name] = _index_set(name, raw, source)
    landmarks = Landmarks(**sets)
    size = topology if n_vertices is None else n_vertices
    validate_landmarks(landmarks, size)
    valve = None
    if "valve_vertices" in data:
        if not isinstance(data["valve_vertices"], list):
            raise LandmarkError(f"'valve_vertices' in {source} must be a list of 0-based vertex indices; it is "
                                f"{_shown(data['valve_vertices'])}")
        valve = np.unique(_index_set("valve_vertices", data["valve_vertices"], source))
        outside = valve[(valve < 0) | (valve >= (size if size is not None else _INDEX_LIMIT))]
        if outside.size:
            raise LandmarkError(f"'valve_vertices' in {source} has index {int(outside[0])}, outside the mesh's "
                                f"{size} vertices (0-based)")
    return LoadedLandmarks(landmarks=landmarks, snap_distance_mm=snaps, report=report, valve_vertices=valve)


def load_landmarks_json(
    path: str | Path, vertices_mm: np.ndarray | None = None, n_vertices: int | None = None,
    max_snap_mm: float = MAX_SNAP_MM,
) -> Landmarks:
    """:func:`read_landmarks_json` without the report.

    Parameters
    ----------
    path : str or Path
        JSON file (see :func:`read_landmarks_json`).
    vertices_mm : (n, 3) float array, optional
        The mesh vertices (mm); needed for sets given as points, and fixes ``n_vertices``.
    n_vertices : int, optional
        The mesh's vertex count, for the range check.
    max_snap_mm : float
        Farthest a point may lie from its vertex (mm).

    Returns
    -------
    Landmarks
        The validated sets as int64 arrays of 0-based vertex indices.

    Raises
    ------
    LandmarkError
        One line naming the file and the key, for any malformed, missing or out-of-range value.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> folder = tempfile.TemporaryDirectory()
    >>> path = Path(folder.name) / "landmarks.json"
    >>> _ = path.write_text(json.dumps({"apex": [0], "tricuspid": [5, 6], "pulmonary": [9]}))
    >>> landmarks = load_landmarks_json(path, n_vertices=10)
    >>> landmarks.apex.tolist(), landmarks.tricuspid.tolist(), landmarks.pulmonary.tolist()
    ([0], [5, 6], [9])
    >>> load_landmarks_json(path, n_vertices=8)                 # vertex 9 is not on an 8-vertex mesh
    Traceback (most recent call last):
    ...
    rv_parcellation.core.errors.LandmarkError: landmark set 'pulmonary' has index 9 out of range ...
    >>> folder.cleanup()
    """
    return read_landmarks_json(path, vertices_mm, n_vertices, max_snap_mm).landmarks


def save_landmarks_json(path: str | Path, landmarks: Landmarks, n_vertices: int | None = None,
                        valve_vertices: np.ndarray | None = None) -> Path:
    """Write the three sets as 0-based vertex index lists (the format :func:`load_landmarks_json` reads).

    Parameters
    ----------
    path : str or Path
        The JSON file to write (UTF-8; replaced if it exists).
    landmarks : Landmarks
        The sets to write.
    n_vertices : int, optional
        The mesh's vertex count, written as ``"n_vertices"`` so that the file is refused on a mesh of another
        topology (where its vertex numbers would name other places).
    valve_vertices : (k,) int array, optional
        The vertices of the faces that close the valves, written as ``"valve_vertices"``: a face whose
        vertices are all among them is valve when the file is read.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    LandmarkError
        Landmarks that :func:`validate_landmarks` refuses (with no vertex count).
    """
    validate_landmarks(landmarks, n_vertices)
    path = Path(path)
    data = {name: [int(i) for i in np.asarray(getattr(landmarks, name))] for name in LANDMARK_NAMES}
    if n_vertices is not None:
        data["n_vertices"] = int(n_vertices)
    if valve_vertices is not None:
        data["valve_vertices"] = [int(i) for i in np.unique(valve_vertices)]
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


def names_vertices(path: str | Path) -> bool:
    """Whether a landmarks file gives any set as vertex numbers (not as points), so it fits one topology only.

    A file that cannot be read counts as not naming vertices: reading it later says what is wrong.
    """
    try:
        data = _read_json_object(Path(path))
    except (LandmarkError, OSError):
        return False
    return any(name in data and not isinstance(data[name], dict) for name in LANDMARK_NAMES)


def available_presets() -> list[str]:
    """Names of the landmark presets shipped in ``presets/landmarks``.

    Returns
    -------
    list of str
        The names of the preset JSON files without their extension, sorted.
    """
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def landmarks_preset(name: str, n_vertices: int | None = None) -> Landmarks:
    """Landmarks of a known topology (e.g. ``tomtec_rv_938``); LandmarkError if the mesh has another size.

    Parameters
    ----------
    name : str
        A name from :func:`available_presets`.
    n_vertices : int, optional
        The mesh's vertex count, checked against the preset's.

    Returns
    -------
    Landmarks
        int64 arrays of 0-based vertex indices of the preset's topology (the input numbering).

    Raises
    ------
    LandmarkError
        No preset of that name, or a mesh of another vertex count.

    Examples
    --------
    >>> lm = landmarks_preset("tomtec_rv_938", n_vertices=938)
    >>> [int(lm.apex.size) > 0, int(lm.tricuspid.size) > 0, int(lm.pulmonary.size) > 0]
    [True, True, True]
    """
    _preset_data(name)  # names the available presets if there is none of that name
    return load_landmarks_json(PRESET_DIR / f"{name}.json", n_vertices=n_vertices)


def _preset_data(name: str) -> dict:
    path = PRESET_DIR / f"{name}.json"
    if name not in available_presets():
        raise LandmarkError(f"no landmark preset '{name}': available are {', '.join(available_presets()) or 'none'}")
    return json.loads(path.read_text(encoding="utf-8"))


def presets_for_topology(n_vertices: int, n_faces: int) -> list[str]:
    """Names of the presets made for a mesh with this many vertices and faces.

    Parameters
    ----------
    n_vertices : int
        Vertex count of the mesh as read (landmark indices refer to it).
    n_faces : int
        Face count after the repair dropped degenerate and duplicate faces (a file with one extra
        degenerate face still has the preset's topology).
    """
    return [name for name in available_presets()
            if (data := _preset_data(name)).get("n_vertices") == n_vertices and data.get("n_faces", n_faces) == n_faces]


def valve_faces_from_vertices(valve_vertices: np.ndarray, faces: np.ndarray,
                              vertex_map: np.ndarray | None = None) -> np.ndarray:
    """Boolean mask (m,) of the faces whose three vertices are all valve vertices.

    Parameters
    ----------
    valve_vertices : (k,) int array
        Vertices of the faces that close the valves, in the input numbering.
    faces : (m, 3) int array
        The faces to mark, in the numbering ``vertex_map`` leads to.
    vertex_map : (n,) int array, optional
        Input vertex index -> index in ``faces`` (``RepairedSurface.vertex_map``; −1 for a dropped
        vertex); identity if None.
    """
    valve = np.asarray(valve_vertices, dtype=np.int64)
    if vertex_map is not None:
        valve = np.asarray(vertex_map)[valve]
    faces = np.asarray(faces, dtype=np.int64)
    marked = np.zeros(int(max(faces.max(initial=-1), valve.max(initial=-1))) + 1, dtype=bool)
    marked[valve[valve >= 0]] = True
    return marked[faces].all(axis=1)


def preset_valve_vertices(name: str) -> np.ndarray | None:
    """The ``valve_vertices`` of a landmark preset (int64, input numbering), or None if it lists none.

    For the TomTec topology a face with all three among them is exactly one of its faces 1701-1871, so
    the faces found by :func:`valve_faces_from_vertices` do not depend on the face order or on faces a
    repair dropped.
    """
    data = _preset_data(name)
    return np.asarray(data["valve_vertices"], dtype=np.int64) if "valve_vertices" in data else None
