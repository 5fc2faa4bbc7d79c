"""Legacy VTK: reader for POLYDATA and UNSTRUCTURED_GRID (ASCII or big-endian BINARY, the 4.x count-prefixed
and the 5.1 OFFSETS/CONNECTIVITY cell layouts) and ASCII 4.2 writers."""
from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SurfaceError, quoted
from .mesh_data import (
    INT64_MAX,
    TRUNCATED,
    MeshData,
    MeshFileError,
    checked_cells,
    fan_triangles,
    first_bad,
    kind_of,
    make_mesh,
    normalized,
    output_path,
    parse_count,
    strip_triangles,
    to_numbers,
)

_TYPES = {"unsigned_char": "u1", "char": "i1", "unsigned_short": "u2", "short": "i2", "unsigned_int": "u4",
          "int": "i4", "unsigned_long": "u8", "long": "i8", "float": "f4", "double": "f8",
          "vtktypeint64": "i8", "vtktypeuint64": "u8", "vtkidtype": "i4"}
_POLY_SECTIONS = {"VERTICES": 1, "LINES": 3, "POLYGONS": 7, "TRIANGLE_STRIPS": 6}  # VTK cell type per section
_FAN_TYPES, _STRIP_TYPE, _TETRA_TYPE = (5, 7, 9), 6, 10  # triangle, polygon, quad; triangle strip; tetra
_WIDTH = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}
_NONSPACE, _TOKEN, _NL = re.compile(rb"\S"), re.compile(rb"\S+"), b"\n"


@dataclass(frozen=True)
class VtkCells:
    """A legacy VTK file's points (mm), cells as offsets (ncells+1) into connectivity with VTK cell types,
    and point/cell arrays (one row per point / per cell).

    Attributes
    ----------
    points_mm : (n, 3) float64 array
        Points (mm, as written in the file).
    offsets : (c + 1,) int64 array
        Cell i's points are ``connectivity[offsets[i]:offsets[i + 1]]``.
    connectivity : (s,) int64 array
        0-based point indices (not checked against the points).
    cell_types : (c,) int64 array
        VTK cell type of each cell: POLYDATA sections give 1 (vertices), 3 (lines), 7 (polygons) and 6
        (strips); UNSTRUCTURED_GRID cells have their CELL_TYPES.
    point_data, cell_data : dict of str to array
        Arrays by name, (rows,) or (rows, k), float64 or int64, with the rows the POINT_DATA / CELL_DATA
        line announces (lookup tables are not kept).
    """

    points_mm: np.ndarray
    offsets: np.ndarray
    connectivity: np.ndarray
    cell_types: np.ndarray
    point_data: dict[str, np.ndarray]
    cell_data: dict[str, np.ndarray]


def read_vtk(path) -> MeshData:
    """Read a legacy .vtk surface (triangles, polygons, quads and strips become triangles).

    Other cells (vertices, lines, volume cells) are ignored; triangles keep the file's cell order and a
    polygon's or strip's cell data is repeated for each of its triangles.

    Parameters
    ----------
    path : str or Path
        The .vtk file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based, and
        the file's point and cell arrays.

    Raises
    ------
    MeshFileError
        What :func:`read_vtk_cells` refuses, no surface cells, an index outside the points, or a data
        array with another number of rows.
    OSError
        The file cannot be opened.
    """
    cells = read_vtk_cells(path)
    fan = np.flatnonzero(np.isin(cells.cell_types, _FAN_TYPES))
    strips = np.flatnonzero(cells.cell_types == _STRIP_TYPE)
    parts = [fan_triangles(cells.offsets, cells.connectivity, fan),
             strip_triangles(cells.offsets, cells.connectivity, strips)]
    tris, owner = (np.concatenate(a) for a in zip(*parts))
    if not len(tris):
        found = sorted(set(cells.cell_types.tolist()))
        raise MeshFileError(Path(path).name, f"holds no surface cells (VTK cell types {found}); "
                                             "extract its boundary surface as triangles first")
    order = np.argsort(owner, kind="stable")  # keep the file's cell order
    return make_mesh(path, Path(path).name, cells.points_mm, tris[order], owner[order], len(cells.cell_types),
                     cells.point_data, cells.cell_data)


def read_vtk_cells(path) -> VtkCells:
    """Read any legacy POLYDATA / UNSTRUCTURED_GRID file into its points, cells and arrays.

    Parameters
    ----------
    path : str or Path
        The .vtk file, ASCII or BINARY (big-endian).

    Returns
    -------
    VtkCells

    Raises
    ------
    MeshFileError
        Not a legacy VTK file, another dataset, an unsupported data type, a malformed, inconsistent or
        truncated section, a point coordinate that is not finite, or no POINTS.
    OSError
        The file cannot be opened.
    """
    return _Parser(path).parse()


class _Parser:
    def __init__(self, path):
        self.name = Path(path).name
        self.data = Path(path).read_bytes()
        self.pos = self.start = 0
        self.binary = False

    def fail(self, message, pos=None):
        """Raise a MeshFileError at the current section's line (or at byte/line of ``pos``)."""
        raise MeshFileError(self.name, f"{self.where(self.start if pos is None else pos)}: {message}")

    def where(self, pos):
        return f"byte {pos}" if self.binary else f"line {self.data.count(_NL, 0, pos) + 1}"

    def line(self):
        """The next non-blank line's tokens (None at the end of the file)."""
        m = _NONSPACE.search(self.data, self.pos)
        if m is None:
            self.pos = len(self.data)
            return None
        self.start = m.start()
        end = self.data.find(b"\n", self.start)
        end = len(self.data) if end < 0 else end
        self.pos = end + 1
        return self.data[self.start:end].decode("latin-1").split()

    def next_is(self, word: bytes) -> bool:
        m = _NONSPACE.search(self.data, self.pos)
        return m is not None and self.data[m.start():m.start() + len(word)].upper() == word

    def count(self, token, what, least=0) -> int:
        """A count read from the current line: no more than the file's size in bytes (``values`` then checks the
        block exactly, with a message about truncation, before anything is allocated)."""
        return parse_count(token, what, len(self.data), self.fail, least)

    def values(self, n: int, vtk_type: str, what: str, finite: bool = False) -> np.ndarray:
        """The next n values of a data type (binary big-endian or ASCII; ASCII as float64 or int64); ``finite``
        refuses NaN and infinity, naming the line or byte of the first one."""
        code = _TYPES.get(vtk_type.lower())
        if code is None:
            self.fail(f"{what} has data type {quoted(vtk_type)}, which is not supported; save it as float, double "
                      "or int")
        start = self.pos
        out = self.binary_values(n, code, what) if self.binary else self.ascii_values(n, code, what)
        if finite and out.dtype.kind == "f" and not np.isfinite(out).all():
            k = int(np.flatnonzero(~np.isfinite(out))[0])
            at = start + k * out.itemsize if self.binary else _token_start(self.data, start, k)
            self.fail(f"{what} value {out[k]} is not a finite number; fix or re-export the file", at)
        return out

    def binary_values(self, n, code, what):
        size = n * np.dtype(code).itemsize
        if self.pos + size > len(self.data):
            self.fail(f"binary {what} block ends at byte {len(self.data)}, {size} bytes expected from byte "
                      f"{self.pos}: {TRUNCATED}")
        out = np.frombuffer(self.data, ">" + code, n, self.pos)
        self.pos += size
        return out

    def ascii_values(self, n, code, what):
        dtype = np.float64 if code[0] == "f" else np.int64
        if n > (len(self.data) - self.pos + 1) // 2:  # each value takes a character and a separator
            self.fail(f"ASCII {what} block needs {n:,} values but only {len(self.data) - self.pos:,} bytes follow: "
                      f"{TRUNCATED}")
        start = self.pos
        parts = self.tokens(n)
        if len(parts) < n:
            self.fail(f"ASCII {what} block has {len(parts)} of {n} values when the file ends at "
                      f"{self.where(len(self.data.rstrip()))}: {TRUNCATED}")
        out = to_numbers(parts, dtype)
        if out is None:
            k = first_bad(parts, dtype)
            self.fail(f"{what} value {quoted(parts[k].decode('latin-1'))} is not {kind_of(dtype)}; fix or re-export "
                      "the file", _token_start(self.data, start, k))
        return out

    def tokens(self, n: int) -> list[bytes]:
        """The next n whitespace-separated tokens (fewer at the end of the file). Only a window of about n tokens
        is split (grown when too short), so a file of many small blocks reads in linear time."""
        if n == 0:
            return []
        size = 32 * n + 64
        while True:
            end = min(len(self.data), self.pos + size)
            parts = self.data[self.pos:end].split(maxsplit=n)
            if len(parts) > n or end == len(self.data):
                break
            size *= 4
        self.pos = end - len(parts[n]) if len(parts) > n else end
        return parts[:n]

    def ints(self, n: int, vtk_type: str, what: str) -> np.ndarray:
        """n values of an integer data type as int64 (unsigned 64-bit values beyond int64 become its maximum)."""
        if _TYPES.get(vtk_type.lower(), "i")[0] == "f":
            self.fail(f"{what} has data type {quoted(vtk_type)}; cells need an integer type; re-export the file")
        values = self.values(n, vtk_type, what)
        if values.dtype.kind == "u" and values.itemsize == 8:
            values = np.minimum(values, INT64_MAX)
        return values.astype(np.int64)

    def cells(self, t, what: str):
        """(offsets, connectivity) of a cell section in the 5.1 layout (n offsets) or 4.x layout (n cells)."""
        n, size = self.count(t[1], f"{what} count"), self.count(t[2], f"{what} size")
        if self.next_is(b"OFFSETS"):
            a = self.line()
            offsets = self.ints(n, a[1], f"{what} OFFSETS")
            a = self.line()
            if a is None or a[0].upper() != "CONNECTIVITY":
                self.fail(f"{what} OFFSETS are not followed by CONNECTIVITY; the file is corrupt; re-export it")
            conn = self.ints(size, a[1], f"{what} CONNECTIVITY")
            offsets = offsets if n else np.zeros(1, np.int64)
            if offsets[0] != 0 or offsets[-1] != size or (np.diff(offsets) < 0).any():
                self.fail(f"{what} OFFSETS do not run from 0 to {size}; the file is corrupt; re-export it")
            return offsets, conn
        return self.unprefix(self.ints(size, "int", what), n, what)

    def unprefix(self, flat, n, what):
        """Offsets and connectivity from count-prefixed cells (k, i1..ik, k, ...)."""
        k = int(flat[0]) if len(flat) else 0
        if n and k >= 0 and len(flat) == n * (k + 1) and (flat[::k + 1] == k).all():
            return np.arange(n + 1, dtype=np.int64) * k, flat.reshape(n, k + 1)[:, 1:].ravel()
        bad = f"{what} cell sizes do not add up to the announced {len(flat)} values; the file is corrupt; re-export it"
        if n > len(flat):  # every cell has its size value
            self.fail(bad)
        starts, p = [], 0
        for i in range(n):
            if p >= len(flat):
                self.fail(bad)
            size = int(flat[p])
            if size < 0:
                self.fail(f"{what} cell {i + 1} has {size} points; the file is corrupt; re-export it")
            starts.append(p)
            p += size + 1
        if p != len(flat):
            self.fail(bad)
        keep = np.ones(len(flat), bool)
        keep[starts] = False
        return np.concatenate([[0], np.cumsum(flat[starts])]).astype(np.int64), flat[keep]

    def skip_metadata(self):
        """Skip a METADATA block: text lines up to the first blank line."""
        while self.pos < len(self.data):
            end = self.data.find(b"\n", self.pos)
            end = len(self.data) if end < 0 else end
            line, self.pos = self.data[self.pos:end], end + 1
            if not line.strip():
                return

    def components(self, token, what) -> int:
        return self.count(token, f"{what} component count", least=1)

    def attribute(self, key, t, target, count):
        name, dtype = _decode(t[1]), t[2] if len(t) > 2 else "float"
        ncomp = _WIDTH.get(key, 1)
        if key == "SCALARS":
            ncomp = self.components(t[3], key) if len(t) > 3 else 1
            if self.next_is(b"LOOKUP_TABLE"):
                self.line()
        elif key == "COLOR_SCALARS":
            dtype, ncomp = "unsigned_char" if self.binary else "float", self.components(t[2], key)
        elif key == "LOOKUP_TABLE":
            dtype, ncomp, target = "unsigned_char" if self.binary else "float", 4, None
            count = self.count(t[2], "LOOKUP_TABLE size")
        elif key == "TEXTURE_COORDINATES":
            ncomp, dtype = self.components(t[2], key), t[3]
        values = self.values(count * ncomp, dtype, f"{key} {quoted(name)}")
        if target is not None:
            target[name] = normalized(values.reshape(count, ncomp) if ncomp > 1 else values)

    def field(self, t, target):
        for _ in range(self.count(t[2], "FIELD array count")):
            a = self.line()
            if a is None:
                self.fail(f"FIELD {quoted(t[1])} announces {t[2]} arrays but the file ends first: {TRUNCATED}")
            if a[0].upper() == "NULL_ARRAY":
                continue
            what = f"FIELD array {quoted(_decode(a[0]))}"
            ncomp = self.components(a[1], what)
            ntuples = self.count(a[2], f"{what} tuple count")
            values = self.values(ncomp * ntuples, a[3], what)
            if self.next_is(b"METADATA"):
                self.line()
                self.skip_metadata()
            if target is not None:
                target[_decode(a[0])] = normalized(values.reshape(ntuples, ncomp) if ncomp > 1 else values)

    def header(self):
        lines = self.data.split(b"\n", 3)
        if len(lines) < 4 or not lines[0].lower().startswith(b"# vtk datafile version"):
            raise MeshFileError(self.name, "line 1 is not '# vtk DataFile Version x.y': not a legacy VTK file; "
                                           "save it as legacy VTK")
        mode = lines[2].strip().upper()
        if mode not in (b"ASCII", b"BINARY"):
            raise MeshFileError(self.name, f"line 3 is {quoted(mode.decode('latin-1'))}, expected ASCII or BINARY; "
                                           "the file is corrupt; re-export it")
        self.binary = mode == b"BINARY"
        self.pos = sum(len(x) + 1 for x in lines[:3])

    def section(self, key, t, state):
        """Read one section (its keyword line t already read) into the parse state."""
        if key == "DATASET":
            if t[1].upper() not in ("POLYDATA", "UNSTRUCTURED_GRID"):
                self.fail(f"DATASET {quoted(t[1])} is not a surface; save it as POLYDATA or UNSTRUCTURED_GRID")
        elif key == "POINTS":
            n = self.count(t[1], "POINTS count")
            state["points"] = self.values(3 * n, t[2], "POINTS", finite=True).astype(np.float64).reshape(-1, 3)
        elif key in _POLY_SECTIONS:
            off, conn = self.cells(t, key)
            state["sections"].append((off, conn, np.full(len(off) - 1, _POLY_SECTIONS[key])))
        elif key == "CELLS":
            state["grid"] = self.cells(t, key)
        elif key == "CELL_TYPES":
            state["grid_types"] = self.ints(self.count(t[1], "CELL_TYPES count"), "int", key)
        elif key in state["data"]:  # POINT_DATA, CELL_DATA
            state["target"], state["count"] = state["data"][key], self.count(t[1], f"{key} count")
        elif key == "METADATA":
            self.skip_metadata()
        elif key == "FIELD":
            self.field(t, state["target"])
        elif key in ("SCALARS", "COLOR_SCALARS", "LOOKUP_TABLE", "TEXTURE_COORDINATES") or key in _WIDTH:
            self.attribute(key, t, state["target"], state["count"])
        else:
            self.fail(f"unknown section {quoted(t[0])}; the file is corrupt or not legacy VTK; re-export it")

    def parse(self) -> VtkCells:
        self.header()
        state = {"points": None, "sections": [], "grid": None, "grid_types": None,
                 "data": {"POINT_DATA": {}, "CELL_DATA": {}}, "target": None, "count": 0}
        while (t := self.line()) is not None:
            try:
                self.section(t[0].upper(), t, state)
            except (IndexError, ValueError) as e:  # a keyword line with too few or malformed fields
                if isinstance(e, MeshFileError):
                    raise
                self.fail(f"malformed line {quoted(' '.join(t))}; the file is corrupt; re-export it")
        points, sections, grid = state["points"], state["sections"], state["grid"]
        if points is None:
            raise MeshFileError(self.name, "has no POINTS section; the file is truncated or empty; re-export it")
        if grid is not None:
            if state["grid_types"] is None or len(state["grid_types"]) != len(grid[0]) - 1:
                raise MeshFileError(self.name, "CELL_TYPES is missing or does not match CELLS; re-export the file")
            sections.append((*grid, state["grid_types"]))
        offsets, conn, types = _concat(sections)
        return VtkCells(points, offsets, conn, types, state["data"]["POINT_DATA"], state["data"]["CELL_DATA"])


def _token_start(data: bytes, pos: int, k: int) -> int:
    """The byte offset of the k-th (0-based) whitespace-separated token from pos (only to name a bad value)."""
    return next(itertools.islice(_TOKEN.finditer(data, pos), k, None)).start()


def _concat(sections):
    if not sections:
        return np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    shifts = np.cumsum([0] + [len(conn) for _, conn, _ in sections])
    offsets = np.concatenate([[0]] + [off[1:] + s for (off, _, _), s in zip(sections, shifts)])
    return (offsets.astype(np.int64), np.concatenate([c for _, c, _ in sections]),
            np.concatenate([t for _, _, t in sections]).astype(np.int64))


def _decode(name: str) -> str:
    """VTK array names encode spaces and other special characters as %XX."""
    return re.sub(r"(%[0-9A-Fa-f]{2})+", lambda m: bytes.fromhex(m[0].replace("%", "")).decode("utf-8", "replace"),
                  name)


def _encode(name: str) -> str:
    return "".join(c if 32 < ord(c) < 127 and c not in '%"' else "".join(f"%{b:02X}" for b in c.encode())
                   for c in name)


def write_vtk_polydata(path, vertices_mm, faces, point_data=None, cell_data=None, binary: bool = False) -> None:
    """Write a triangulated surface (mm) as legacy VTK 4.2 POLYDATA (ASCII, or BINARY); arrays as double or int.

    1-D arrays become SCALARS, 2-D arrays one FIELD block; floating arrays are written as double,
    integer and boolean ones as int (vtktypeint64 when a value does not fit 32 bits). Names are
    %XX-encoded where VTK needs it.

    Parameters
    ----------
    path : str or Path
        The file to write.
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    point_data : dict of str to (n,) or (n, k) array, optional
        Per-vertex arrays.
    cell_data : dict of str to (m,) or (m, k) array, optional
        Per-face arrays.
    binary : bool
        Write the blocks as big-endian binary (what VTK's legacy reader expects; about 20 times faster
        and half the size) instead of ASCII.

    Raises
    ------
    SurfaceError
        Points, faces or an array of the wrong shape or dtype, a coordinate that is not finite, or an
        index outside 0..n-1.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
    points, faces = checked_cells(vertices_mm, faces, 3, "faces")
    _write(path, "POLYDATA", "POLYGONS", points, faces, None, point_data, cell_data, binary)


def write_vtk_tetra(path, points_mm, tets, point_data=None, cell_data=None, binary: bool = False) -> None:
    """Write a tetrahedral mesh (mm) as legacy VTK 4.2 UNSTRUCTURED_GRID (cell type 10), ASCII or BINARY.

    Arrays are written as by :func:`write_vtk_polydata`.

    Parameters
    ----------
    path : str or Path
        The file to write.
    points_mm : (k, 3) float array
        Points (mm).
    tets : (t, 4) int array
        Tetrahedra, 0-based point indices (positively oriented, as VTK expects).
    point_data : dict of str to (k,) or (k, j) array, optional
        Per-point arrays.
    cell_data : dict of str to (t,) or (t, j) array, optional
        Per-tetrahedron arrays.
    binary : bool
        As for :func:`write_vtk_polydata`.

    Raises
    ------
    SurfaceError
        Points, tets or an array of the wrong shape or dtype, a coordinate that is not finite, or an
        index outside 0..k-1.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
    points, tets = checked_cells(points_mm, tets, 4, "tets")
    _write(path, "UNSTRUCTURED_GRID", "CELLS", points, tets, _TETRA_TYPE, point_data, cell_data, binary)


_BIG_ENDIAN = {"double": ">f8", "int": ">i4", "vtktypeint64": ">i8"}


def _write(path, dataset, cells_key, points, cells, cell_type, point_data, cell_data, binary=False):
    """One legacy VTK file; ``binary``: big-endian blocks (what VTK's legacy reader expects), else ASCII."""
    path = output_path(path)
    blocks = [("POINT_DATA", _arrays("point_data", point_data, len(points))),
              ("CELL_DATA", _arrays("cell_data", cell_data, len(cells)))]
    m, k = cells.shape
    with open(path, "wb") as f:
        def text(line: str) -> None:
            f.write(line.encode("ascii"))

        def values(array, vtk_type, fmt) -> None:
            if binary:
                f.write(np.ascontiguousarray(array, dtype=_BIG_ENDIAN[vtk_type]).tobytes() + b"\n")
            else:
                np.savetxt(f, array, fmt=fmt)

        text(f"# vtk DataFile Version 4.2\nrv_parcellation\n{'BINARY' if binary else 'ASCII'}\nDATASET {dataset}\n"
             f"POINTS {len(points)} double\n")
        values(points, "double", "%.17g")
        text(f"{cells_key} {m} {m * (k + 1)}\n")
        values(np.column_stack([np.full(m, k), cells]), "int", "%d")
        if cell_type is not None:
            text(f"CELL_TYPES {m}\n")
            values(np.full(m, cell_type), "int", "%d")
        for key, arrays in blocks:
            if not arrays:
                continue
            count = len(points) if key == "POINT_DATA" else m
            text(f"{key} {count}\n")
            fields = [a for a in arrays if a[1].ndim == 2]
            for name, array, vtk_type, fmt in arrays:
                if array.ndim == 1:
                    text(f"SCALARS {name} {vtk_type} 1\nLOOKUP_TABLE default\n")
                    values(array, vtk_type, fmt)
            if fields:
                text(f"FIELD FieldData {len(fields)}\n")
            for name, array, vtk_type, fmt in fields:
                text(f"{name} {array.shape[1]} {count} {vtk_type}\n")
                values(array, vtk_type, fmt)


def _arrays(what, data, count):
    """(encoded name, values, VTK type, format) per array, after checking shapes and dtypes."""
    out = []
    for name, values in (data or {}).items():
        values = np.asarray(values)
        if values.ndim not in (1, 2) or len(values) != count:
            raise SurfaceError(f"{what} '{name}' has shape {values.shape}, expected ({count},) or ({count}, k); "
                             "pass one row per point (point_data) or per cell (cell_data)")
        if values.dtype.kind in "biu":
            values = values.astype(np.int64)
            small = not values.size or (values.min() >= -2**31 and values.max() < 2**31)
            out.append((_encode(name), values, "int" if small else "vtktypeint64", "%d"))
        elif values.dtype.kind == "f":
            out.append((_encode(name), values.astype(np.float64), "double", "%.17g"))
        else:
            raise SurfaceError(f"{what} '{name}' has dtype {values.dtype}; convert it to integers or floats")
    return out
