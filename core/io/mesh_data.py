"""The surface read from a file, the error raised for a bad file, and helpers shared by the readers/writers."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MeshFileError, SurfaceError, quoted
from ..mesh.topology import ranks_within

__all__ = ["MeshData", "MeshFileError", "checked_cells", "first_bad", "kind_of", "make_mesh", "output_path",
           "parse_count", "to_numbers"]

TRUNCATED = "the file is truncated; re-export it"
INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class MeshData:
    """A triangulated surface: vertices (n,3) in mm, faces (m,3) 0-based, per-vertex and per-face arrays.

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        Vertices (mm, as written in the file).
    faces : (m, 3) int64 array
        Triangles, 0-based.
    point_data : dict of str to array
        Per-vertex arrays, (n,) or (n, k), float64 (floating data) or int64 (integer or boolean data).
    cell_data : dict of str to array
        Per-face arrays, (m,) or (m, k), float64 or int64: a file polygon's row is repeated for each of
        its triangles.
    source : str
        The path the surface was read from.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""


def fan_triangles(offsets: np.ndarray, conn: np.ndarray, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given as offsets (ncells+1) into conn; returns (triangles, owning cell).

    Polygon i is conn[offsets[i]:offsets[i + 1]]; one of k >= 3 vertices v0..v(k-1) gives the k - 2
    triangles (v0, vj, vj+1), j = 1..k-2, with its winding; one of fewer than 3 vertices gives none.

    Parameters
    ----------
    offsets : (c + 1,) int array
        Start of each polygon in ``conn``, then the end of the last.
    conn : (s,) int array
        Vertex indices.
    cells : (p,) int array, optional
        The polygons to triangulate, in this order (default all).

    Returns
    -------
    triangles : (t, 3) int array
        Vertex indices (dtype of ``conn``).
    owner : (t,) int64 array
        The polygon each triangle comes from.
    """
    owner, first, j = _runs(offsets, cells)
    return np.stack([conn[first], conn[first + j + 1], conn[first + j + 2]], axis=1), owner


def strip_triangles(offsets: np.ndarray, conn: np.ndarray, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of triangle strips (odd ones flipped to keep the winding), degenerate ones dropped.

    A strip of k vertices gives the k - 2 triangles of consecutive vertices, less those with a
    repeated vertex.

    Parameters
    ----------
    offsets : (c + 1,) int array
        Start of each strip in ``conn``, then the end of the last.
    conn : (s,) int array
        Vertex indices.
    cells : (p,) int array, optional
        The strips to triangulate, in this order (default all).

    Returns
    -------
    triangles : (t, 3) int array
        Vertex indices (dtype of ``conn``).
    owner : (t,) int64 array
        The strip each triangle comes from.
    """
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
    j = ranks_within(ntri)
    return np.repeat(cells, ntri), np.repeat(starts, ntri), j


def normalized(values) -> np.ndarray:
    """Data arrays as float64 (floating input) or int64 (integer or boolean input).

    Parameters
    ----------
    values : array_like
        A data array of any shape.

    Returns
    -------
    float64 or int64 array
        The same shape.
    """
    values = np.asarray(values)
    return values.astype(np.float64 if values.dtype.kind in "fc" else np.int64)


def make_mesh(path, name: str, vertices, tris, owner=None, ncells=None, point_data=None, cell_data=None,
              where=None) -> MeshData:
    """Check a parsed surface and build MeshData.

    Parameters
    ----------
    path : str or Path
        The file read (kept as ``MeshData.source``).
    name : str
        The file's name, for messages.
    vertices : array_like
        Coordinates (mm), reshaped to (n, 3) float64.
    tris : array_like
        Triangles, 0-based, reshaped to (t, 3) int64.
    owner : (t,) int array, optional
        The file cell each triangle comes from; default: the triangles are the cells.
    ncells : int, optional
        Number of file cells, the rows of ``cell_data``; needed with ``owner``.
    point_data : dict of str to array, optional
        One row per vertex.
    cell_data : dict of str to array, optional
        One row per file cell, repeated for each of its triangles.
    where : callable, optional
        ``where(k)`` names the place of vertex k in the file (such as ``"line 12"``) for the message
        about a non-finite coordinate.

    Returns
    -------
    MeshData

    Raises
    ------
    MeshFileError
        A coordinate that is not finite, no triangles, a face index outside the vertices, or a data
        array with another number of rows.
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    check_finite(name, vertices, where)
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


def check_finite(name: str, vertices: np.ndarray, where=None) -> None:
    """Refuse a vertex with a NaN or infinite coordinate.

    Parameters
    ----------
    name : str
        The file's name, for the message.
    vertices : (n, 3) float array
        Coordinates (mm).
    where : callable, optional
        ``where(k)`` names the place of vertex k (0-based) in the file.

    Raises
    ------
    MeshFileError
        Naming the first such vertex (1-based) and its coordinates.
    """
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        place = f"{where(k)}: " if where else ""
        coords = ", ".join(f"{x:g}" for x in vertices[k])
        raise MeshFileError(name, f"{place}vertex {k + 1} has a coordinate that is not a finite number ({coords}); "
                                  "fix or re-export the file")


def parse_count(token, what: str, most: int, fail, least: int = 0) -> int:
    """``token`` (str or bytes) as a count from ``least`` to ``most``, else ``fail(message)`` (which raises).

    Parameters
    ----------
    token : str or bytes
        The text of the count, as read from the file.
    what : str
        What the count counts, for the message (such as ``"POINTS count"``).
    most : int
        The largest count the file can possibly hold (such as its size in bytes): checking it before allocating
        anything keeps a corrupt count from asking for terabytes.
    fail : callable
        Raises the reader's MeshFileError (with its line or byte) for a message.
    least : int
        The smallest count that makes sense (1 for a number of components).

    Returns
    -------
    int
        The count.

    Raises
    ------
    MeshFileError
        Through ``fail``, for a token that is not a whole number from ``least`` to ``most``.
    """
    try:
        value = int(token)
    except ValueError:  # also for more than sys.get_int_max_str_digits() digits
        value = least - 1
    text = token.decode("latin-1") if isinstance(token, bytes) else str(token)
    if value < least:
        fail(f"{what} {quoted(text)} is not a whole number >= {least}; the file is corrupt; re-export it")
    if value > most:
        fail(f"{what} {quoted(text)} is more than the file can hold ({most:,} at most): the file is truncated or "
             "corrupt; re-export it")
    return value


def to_numbers(tokens, dtype) -> np.ndarray | None:
    """``tokens`` (a list of str or bytes) as an int64 or float64 array; None if one of them is not a number
    of that kind (or an integer beyond 64 bits).

    Parameters
    ----------
    tokens : list of str or bytes
        Number tokens.
    dtype : numpy.int64 or numpy.float64
        The kind of number.

    Returns
    -------
    (k,) array of ``dtype``, or None
    """
    try:
        return np.array(tokens, dtype=dtype)
    except (ValueError, OverflowError, TypeError):
        return None


def first_bad(tokens, dtype) -> int:
    """The index of the first token that ``to_numbers`` refuses (there must be one); O(len(tokens)) by halving.

    Parameters
    ----------
    tokens : list of str or bytes
        Tokens of which :func:`to_numbers` refuses at least one.
    dtype : numpy.int64 or numpy.float64
        The kind of number.

    Returns
    -------
    int
        0-based index into ``tokens``.
    """
    lo, hi = 0, len(tokens)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if to_numbers(tokens[lo:mid], dtype) is None else (mid, hi)
    return lo


def kind_of(dtype) -> str:
    """'an integer' or 'a number', for messages about a token that does not parse as ``dtype``.

    Parameters
    ----------
    dtype : numpy dtype
        The type the token should have had.

    Returns
    -------
    str
        'an integer (64-bit)' for an integer dtype, else 'a number'.
    """
    return "an integer (64-bit)" if np.dtype(dtype).kind in "iu" else "a number"


def _sized(name, kind, key, values, count):
    values = normalized(values)
    if len(values) != count:
        raise MeshFileError(name, f"{kind} data {quoted(key)} has {len(values)} rows for {count} {kind}s: "
                                  "the file is inconsistent; re-export it")
    return values


def output_path(path) -> Path:
    """The path to write, after checking that its folder exists (writers never create folders).

    Parameters
    ----------
    path : str or Path
        The file to write.

    Returns
    -------
    Path

    Raises
    ------
    FileNotFoundError
        The folder does not exist.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist; create it first or choose another path")
    return path


def checked_cells(points, cells, width: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Points and cells for a writer, or a one-line SurfaceError.

    Parameters
    ----------
    points : (n, 3) float array
        Coordinates (mm).
    cells : (m, width) int array
        0-based point indices.
    width : int
        Points per cell (3 for triangles, 4 for tetrahedra).
    what : str
        The cells' name, for messages ("faces", "tets").

    Returns
    -------
    points : (n, 3) float64 array
    cells : (m, width) int64 array

    Raises
    ------
    SurfaceError
        Points not (n, 3) or not finite, cells not (m, width) integers, or an index outside 0..n-1.
    """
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
