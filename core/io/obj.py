"""Wavefront OBJ: `v` and `f` records (v, v/vt, v//vn, v/vt/vn, negative indices); other records ignored."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import quoted
from .mesh_data import INT64_MAX, MeshData, MeshFileError, checked_cells, fan_triangles, make_mesh, output_path


def read_obj(path) -> MeshData:
    """Read an OBJ surface; polygons are fan-triangulated.

    Only `v` and `f` records are read (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn`` corners; negative
    indices count back from the last vertex so far); other records are ignored.

    Parameters
    ----------
    path : str or Path
        The .obj file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based;
        no point or cell data.

    Raises
    ------
    MeshFileError
        A malformed `v` or `f` record, a face of fewer than 3 vertices or with index 0, an index outside
        the vertices, a coordinate that is not finite, or no faces.
    OSError
        The file cannot be opened.
    """
    name = Path(path).name
    vertices, conn, sizes, face_lines = [], [], [], []
    with open(path, encoding="latin-1") as f:
        for number, line in enumerate(f, 1):
            tokens = line.split()
            if not tokens or tokens[0] not in ("v", "f"):
                continue
            try:
                if tokens[0] == "v":
                    if len(tokens) < 4:
                        raise ValueError
                    vertices.append([float(x) for x in tokens[1:4]])
                    continue
                face = [int(x.split("/")[0]) for x in tokens[1:]]
            except ValueError:
                raise MeshFileError(name, f"line {number}: malformed '{tokens[0]}' record {quoted(line.strip())}; "
                                          "fix or re-export the file") from None
            if len(face) < 3 or 0 in face:
                raise MeshFileError(name, f"line {number}: face {quoted(line.strip())} needs 3 or more nonzero vertex "
                                          "indices; fix or re-export the file")
            conn += [i - 1 if i > 0 else len(vertices) + i for i in face]  # negative: relative to vertices so far
            sizes.append(len(face))
            face_lines.append(number)
    conn = _indices(conn)
    bad = (conn < 0) | (conn >= len(vertices))
    if bad.any():
        face = np.searchsorted(np.cumsum(sizes), np.flatnonzero(bad)[0], side="right")
        raise MeshFileError(name, f"line {face_lines[face]}: face references a vertex outside 1..{len(vertices)}; "
                                  "fix or re-export the file")
    tris, _ = fan_triangles(np.concatenate([[0], np.cumsum(sizes)]), conn)
    return make_mesh(path, name, np.array(vertices).reshape(-1, 3), tris, where=lambda k: _vertex_line(path, k))


def _indices(conn: list[int]) -> np.ndarray:
    """0-based vertex indices as int64; an index beyond int64 becomes -1 (outside, so refused with its line)."""
    try:
        return np.array(conn, dtype=np.int64)
    except OverflowError:
        return np.array([i if -INT64_MAX <= i <= INT64_MAX else -1 for i in conn], dtype=np.int64)


def _vertex_line(path, k: int) -> str:
    """'line N' of the k-th (0-based) `v` record, found again only to name a bad vertex."""
    with open(path, encoding="latin-1") as f:
        for number, line in enumerate(f, 1):
            tokens = line.split(maxsplit=1)
            if tokens and tokens[0] == "v":
                if k == 0:
                    return f"line {number}"
                k -= 1
    return "the end of the file"


def write_obj(path, vertices_mm, faces) -> None:
    """Write a triangulated surface (mm) as OBJ: `v` then 1-based `f` records.

    Parameters
    ----------
    path : str or Path
        The file to write.
    vertices_mm : (n, 3) float array
        Vertices (mm), written with 17 significant digits.
    faces : (m, 3) int array
        Triangles, 0-based.

    Raises
    ------
    SurfaceError
        ``vertices_mm`` or ``faces`` has the wrong shape or dtype, a coordinate that is not finite, or an
        index outside 0..n-1.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
    vertices, faces = checked_cells(vertices_mm, faces, 3, "faces")
    with open(output_path(path), "w", encoding="ascii") as f:
        f.write("# rv_parcellation\n")
        np.savetxt(f, vertices, fmt="v %.17g %.17g %.17g")
        np.savetxt(f, faces + 1, fmt="f %d %d %d")
