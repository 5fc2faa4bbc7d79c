"""STL, ASCII and binary (binary recognised by its size 84 + 50 n, not by a 'solid' prefix); exactly identical
corner coordinates are merged into shared vertices."""
from __future__ import annotations

import functools
import itertools
import re
from pathlib import Path

import numpy as np

from ..errors import quoted
from .mesh_data import TRUNCATED, MeshData, MeshFileError, checked_cells, first_bad, make_mesh, output_path, to_numbers

_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.IGNORECASE)
_NL = b"\n"
_BINARY_ROW = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def read_stl(path) -> MeshData:
    """Read an STL surface into shared vertices (first-occurrence order) and triangles.

    ASCII or binary (binary recognised by its size, 84 + 50 n bytes for the n triangles its header
    announces); corners with exactly identical coordinates become one vertex. Normals and attribute
    bytes are ignored.

    Parameters
    ----------
    path : str or Path
        The .stl file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based;
        no point or cell data.

    Raises
    ------
    MeshFileError
        A truncated file, an ASCII facet without exactly three vertices or with a coordinate that is not
        a number, a coordinate that is not finite, or no triangles.
    OSError
        The file cannot be opened.
    """
    name = Path(path).name
    data = Path(path).read_bytes()
    count = int(np.frombuffer(data, "<u4", 1, 80)[0]) if len(data) >= 84 else -1
    if count >= 0 and len(data) == 84 + 50 * count:
        corners = np.frombuffer(data, _BINARY_ROW, count, 84)["corners"].reshape(-1, 3)
        _check_finite(name, corners, lambda k: f"byte {84 + 50 * (k // 3) + 12 * (1 + k % 3)}")
    elif data.lstrip()[:5].lower() == b"solid" and b"\0" not in data:
        corners = _ascii_corners(data, name)
    elif count >= 0:
        raise MeshFileError(name, f"binary STL announces {count} triangles ({84 + 50 * count} bytes) but the file "
                                  f"ends at byte {len(data)}: {TRUNCATED}")
    else:
        raise MeshFileError(name, f"has {len(data)} bytes, fewer than a binary STL header, and is not ASCII STL: "
                                  f"{TRUNCATED}")
    vertices, first, inverse = np.unique(corners.astype(np.float64), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return make_mesh(path, name, vertices[order], rank[inverse.reshape(-1)].reshape(-1, 3))


def _check_finite(name, corners, where) -> None:
    """Refuse a corner with a NaN or infinite coordinate (before identical corners are merged); ``where(k)``
    names the place of corner k."""
    bad = ~np.isfinite(corners).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        coords = ", ".join(f"{x:g}" for x in corners[k])
        raise MeshFileError(name, f"{where(k)}: corner {k % 3 + 1} of triangle {k // 3 + 1} has a coordinate that is "
                                  f"not a finite number ({coords}); fix or re-export the file")


def _ascii_corners(data: bytes, name: str) -> np.ndarray:
    lines = data.count(b"\n") + 1
    if not re.search(rb"endsolid", data, re.IGNORECASE):
        raise MeshFileError(name, f"ASCII STL ends at line {lines} without 'endsolid': {TRUNCATED}")
    facets = len(re.findall(rb"\bendfacet\b", data, re.IGNORECASE))
    corners = _VERTEX.findall(data)
    if len(corners) != 3 * facets:
        raise MeshFileError(name, f"ASCII STL has {len(corners)} vertices for {facets} facets; every facet needs "
                                  "exactly 3; fix or re-export the file")
    where = functools.partial(_vertex_line, data)
    values = to_numbers(corners, np.float64)
    if values is None:
        k = first_bad(corners, np.float64)
        text = b" ".join(corners[k]).decode("latin-1")
        raise MeshFileError(name, f"{where(k)}: ASCII STL vertex {quoted(text)} has a coordinate that is not a "
                                  "number; fix or re-export the file")
    _check_finite(name, values, where)
    return values


def _vertex_line(data: bytes, k: int) -> str:
    """'line N' of the k-th (0-based) ASCII `vertex` record, found again only to name a bad one."""
    match = next(itertools.islice(_VERTEX.finditer(data), k, None))
    return f"line {data.count(_NL, 0, match.start()) + 1}"


def write_stl(path, vertices_mm, faces) -> None:
    """Write a triangulated surface (mm) as binary STL: one record per face, float32 corners and unit normals.

    STL has no shared vertices: :func:`read_stl` merges identical corners again, in first-occurrence order,
    so a surface read from STL and written back with its faces in the same order keeps its numbering
    (unless two of its vertices round to the same float32 coordinates). Unreferenced vertices are not
    written.

    Parameters and errors as :func:`.obj.write_obj`, except that the vertices are written as float32 (about
    7 significant digits) and a degenerate face gets a zero normal.
    """
    vertices, faces = checked_cells(vertices_mm, faces, 3, "faces")
    corners = vertices[faces]  # (m, 3, 3)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    rows = np.zeros(len(faces), dtype=_BINARY_ROW)
    rows["normal"] = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rows["corners"] = corners
    with open(output_path(path), "wb") as f:
        f.write(b"binary STL written by rv_parcellation".ljust(80, b" "))
        f.write(np.uint32(len(faces)).astype("<u4").tobytes() + rows.tobytes())
