"""The surface read from a file, the error raised for a bad file, and helpers shared by the readers/writers."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MeshFileError, SurfaceError

__all__ = ["MeshData", "MeshFileError", "make_mesh", "output_path", "checked_cells"]

TRUNCATED = "the file is truncated; re-export it"


@dataclass(frozen=True)
class MeshData:
    """A triangulated surface: vertices (n,3) in mm, faces (m,3) 0-based, per-vertex and per-face arrays."""

    vertices_mm: np.ndarray
    faces: np.ndarray
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""


def fan_triangles(offsets: np.ndarray, conn: np.ndarray, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given as offsets (ncells+1) into conn; returns (triangles, owning cell)."""
    owner, first, j = _runs(offsets, cells)
    return np.stack([conn[first], conn[first + j + 1], conn[first + j + 2]], axis=1), owner


def strip_triangles(offsets: np.ndarray, conn: np.ndarray, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of triangle strips (odd ones flipped to keep the winding), degenerate ones dropped."""
    owner, first, j = _runs(offsets, cells)
    a, b, c = conn[first + j], conn[first + j + 1], conn[first + j + 2]
    odd = (j % 2).astype(bool)
    tris = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return tris[keep], owner[keep]


def _runs(offsets, cells):
    """For each triangle of the selected cells: owning cell, first conn position of the cell, index j >= 0."""
    offsets = np.asarray(offsets, dtype=np.int64)
    cells = np.arange(len(offsets) - 1) if cells is None else np.asarray(cells, dtype=np.int64)
    starts = offsets[cells]
    ntri = np.maximum(offsets[cells + 1] - starts - 2, 0)
    j = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    return np.repeat(cells, ntri), np.repeat(starts, ntri), j


def normalized(values) -> np.ndarray:
    """Data arrays as float64 (floating input) or int64 (integer or boolean input)."""
    values = np.asarray(values)
    return values.astype(np.float64 if values.dtype.kind in "fc" else np.int64)


def make_mesh(path, name: str, vertices, tris, owner=None, ncells=None, point_data=None, cell_data=None) -> MeshData:
    """Check a parsed surface and build MeshData; cell_data has one row per file cell (ncells), and owner
    maps each triangle to its file cell (default: the triangles are the cells)."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if len(tris) == 0:
        raise MeshFileError(name, "holds no triangles; export the surface as triangles or polygons")
    if tris.min() < 0 or tris.max() >= len(vertices):
        bad = tris[(tris < 0) | (tris >= len(vertices))][0]
        raise MeshFileError(name, f"a face references vertex {bad} but the file has {len(vertices)} vertices "
                                  "(0-based): the file is corrupt; re-export it")
    if owner is None:
        owner, ncells = np.arange(len(tris)), len(tris)
    point = {k: _sized(name, "point", k, v, len(vertices)) for k, v in (point_data or {}).items()}
    cell = {k: _sized(name, "cell", k, v, ncells)[owner] for k, v in (cell_data or {}).items()}
    return MeshData(vertices, tris, point, cell, str(path))


def _sized(name, kind, key, values, count):
    values = normalized(values)
    if len(values) != count:
        raise MeshFileError(name, f"{kind} data '{key}' has {len(values)} rows for {count} {kind}s: "
                                  "the file is inconsistent; re-export it")
    return values


def output_path(path) -> Path:
    """The path to write, after checking that its folder exists (writers never create folders)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist; create it first or choose another path")
    return path


def checked_cells(points, cells, width: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Points (n,3) float64 and cells (m,width) int64 for a writer, or a one-line SurfaceError."""
    points = np.asarray(points, dtype=np.float64)
    cells = np.asarray(cells)
    if points.ndim != 2 or points.shape[1] != 3:
        raise SurfaceError(f"points have shape {points.shape}, expected (n, 3); pass an (n, 3) array in mm")
    if not np.isfinite(points).all():
        raise SurfaceError("points contain NaN or infinity; fix or remove those vertices before writing")
    if cells.ndim != 2 or cells.shape[1] != width or cells.dtype.kind not in "iu":
        raise SurfaceError(f"{what} have shape {cells.shape} and dtype {cells.dtype}, expected (m, {width}) integers")
    if cells.size and (cells.min() < 0 or cells.max() >= len(points)):
        raise SurfaceError(f"{what} reference vertices outside 0..{len(points) - 1}; "
                         "pass 0-based indices into the points")
    return points, cells.astype(np.int64)
