"""Legacy VTK: reader for POLYDATA and UNSTRUCTURED_GRID (ASCII or big-endian BINARY, the 4.x count-prefixed
and the 5.1 OFFSETS/CONNECTIVITY cell layouts) and ASCII 4.2 writers."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SurfaceError
from .mesh_data import (TRUNCATED, MeshData, MeshFileError, checked_cells, fan_triangles, make_mesh, normalized,
                        output_path, strip_triangles)

_TYPES = {"unsigned_char": "u1", "char": "i1", "unsigned_short": "u2", "short": "i2", "unsigned_int": "u4",
          "int": "i4", "unsigned_long": "u8", "long": "i8", "float": "f4", "double": "f8",
          "vtktypeint64": "i8", "vtktypeuint64": "u8", "vtkidtype": "i4"}
_POLY_SECTIONS = {"VERTICES": 1, "LINES": 3, "POLYGONS": 7, "TRIANGLE_STRIPS": 6}  # VTK cell type per section
_FAN_TYPES, _STRIP_TYPE, _TETRA_TYPE = (5, 7, 9), 6, 10  # triangle, polygon, quad; triangle strip; tetra
_WIDTH = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}
_NONSPACE, _NL = re.compile(rb"\S"), b"\n"


@dataclass(frozen=True)
class VtkCells:
    """A legacy VTK file's points (mm), cells as offsets (ncells+1) into connectivity with VTK cell types,
    and point/cell arrays (one row per point / per cell)."""

    points_mm: np.ndarray
    offsets: np.ndarray
    connectivity: np.ndarray
    cell_types: np.ndarray
    point_data: dict[str, np.ndarray]
    cell_data: dict[str, np.ndarray]


def read_vtk(path) -> MeshData:
    """Read a legacy .vtk surface (triangles, polygons, quads and strips become triangles)."""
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
    """Read any legacy POLYDATA / UNSTRUCTURED_GRID file into its points, cells and arrays."""
    return _Parser(path).parse()


class _Parser:
    def __init__(self, path):
        self.name = Path(path).name
        self.data = Path(path).read_bytes()
        self.pos = self.start = 0
        self.binary = False

    def fail(self, message):
        raise MeshFileError(self.name, f"{self.where(self.start)}: {message}")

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

    def values(self, n: int, vtk_type: str, what: str) -> np.ndarray:
        code = _TYPES.get(vtk_type.lower())
        if code is None:
            self.fail(f"{what} has data type '{vtk_type}', which is not supported; save it as float, double or int")
        if self.binary:
            size = n * np.dtype(code).itemsize
            if self.pos + size > len(self.data):
                self.fail(f"binary {what} block ends at byte {len(self.data)}, {size} bytes expected from byte "
                          f"{self.pos}: {TRUNCATED}")
            out = np.frombuffer(self.data, ">" + code, n, self.pos)
            self.pos += size
            return out
        parts = self.data[self.pos:].split(maxsplit=n) if n else []
        if len(parts) < n:
            self.fail(f"ASCII {what} block has {len(parts)} of {n} values when the file ends at "
                      f"{self.where(len(self.data.rstrip()))}: {TRUNCATED}")
        self.pos = len(self.data) - len(parts[n]) if len(parts) > n else len(self.data)
        try:
            return np.array(parts[:n]).astype("f8" if code[0] == "f" else "i8")
        except ValueError:
            self.fail(f"{what} block holds a value that is not a number; fix or re-export the file")

    def cells(self, n: int, size: int, what: str):
        """(offsets, connectivity) of a cell section in the 5.1 layout (n offsets) or 4.x layout (n cells)."""
        if self.next_is(b"OFFSETS"):
            t = self.line()
            offsets = self.values(n, t[1], f"{what} OFFSETS").astype(np.int64)
            t = self.line()
            if t is None or t[0].upper() != "CONNECTIVITY":
                self.fail(f"{what} OFFSETS are not followed by CONNECTIVITY; the file is corrupt; re-export it")
            conn = self.values(size, t[1], f"{what} CONNECTIVITY").astype(np.int64)
            offsets = offsets if n else np.zeros(1, np.int64)
            if offsets[0] != 0 or offsets[-1] != size or (np.diff(offsets) < 0).any():
                self.fail(f"{what} OFFSETS do not run from 0 to {size}; the file is corrupt; re-export it")
            return offsets, conn
        flat = self.values(size, "int", what).astype(np.int64)
        return self.unprefix(flat, n, what)

    def unprefix(self, flat, n, what):
        """Offsets and connectivity from count-prefixed cells (k, i1..ik, k, ...)."""
        k = int(flat[0]) if len(flat) else 0
        if n and len(flat) == n * (k + 1) and (flat[::k + 1] == k).all():
            return np.arange(n + 1, dtype=np.int64) * k, flat.reshape(n, k + 1)[:, 1:].ravel()
        bad = f"{what} cell sizes do not add up to the announced {len(flat)} values; the file is corrupt; re-export it"
        starts, p = np.empty(n, np.int64), 0
        for i in range(n):
            if p >= len(flat):
                self.fail(bad)
            starts[i], p = p, p + int(flat[p]) + 1
        if p != len(flat):
            self.fail(bad)
        keep = np.ones(len(flat), bool)
        keep[starts] = False
        return np.concatenate([[0], np.cumsum(flat[starts])]), flat[keep]

    def skip_metadata(self):
        """Skip a METADATA block: text lines up to the first blank line."""
        while self.pos < len(self.data):
            end = self.data.find(b"\n", self.pos)
            end = len(self.data) if end < 0 else end
            line, self.pos = self.data[self.pos:end], end + 1
            if not line.strip():
                return

    def attribute(self, key, t, target, count):
        name, dtype = _decode(t[1]), t[2] if len(t) > 2 else "float"
        ncomp = _WIDTH.get(key, 1)
        if key == "SCALARS":
            ncomp = int(t[3]) if len(t) > 3 else 1
            if self.next_is(b"LOOKUP_TABLE"):
                self.line()
        elif key in ("COLOR_SCALARS", "LOOKUP_TABLE"):
            dtype = "unsigned_char" if self.binary else "float"
            ncomp, count = (int(t[2]), count) if key == "COLOR_SCALARS" else (4, int(t[2]))
            target = target if key == "COLOR_SCALARS" else None
        elif key == "TEXTURE_COORDINATES":
            ncomp, dtype = int(t[2]), t[3]
        values = self.values(count * ncomp, dtype, f"{key} {name}")
        if target is not None:
            target[name] = normalized(values.reshape(count, ncomp) if ncomp > 1 else values)

    def field(self, t, target):
        for _ in range(int(t[2])):
            a = self.line()
            if a is None:
                self.fail(f"FIELD {t[1]} announces {t[2]} arrays but the file ends first: {TRUNCATED}")
            if a[0].upper() == "NULL_ARRAY":
                continue
            ncomp, ntuples = int(a[1]), int(a[2])
            values = self.values(ncomp * ntuples, a[3], f"FIELD array {a[0]}")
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
            raise MeshFileError(self.name, f"line 3 is {mode.decode('latin-1')!r}, expected ASCII or BINARY; "
                                           "the file is corrupt; re-export it")
        self.binary = mode == b"BINARY"
        self.pos = sum(len(x) + 1 for x in lines[:3])

    def parse(self) -> VtkCells:
        self.header()
        points, sections, grid, grid_types = None, [], None, None
        data, target, count = {"POINT_DATA": {}, "CELL_DATA": {}}, None, 0
        while (t := self.line()) is not None:
            key = t[0].upper()
            try:
                if key == "DATASET":
                    if t[1].upper() not in ("POLYDATA", "UNSTRUCTURED_GRID"):
                        self.fail(f"DATASET {t[1]} is not a surface; save it as POLYDATA or UNSTRUCTURED_GRID")
                elif key == "POINTS":
                    points = self.values(3 * int(t[1]), t[2], "POINTS").astype(np.float64).reshape(-1, 3)
                elif key in _POLY_SECTIONS:
                    off, conn = self.cells(int(t[1]), int(t[2]), key)
                    sections.append((off, conn, np.full(len(off) - 1, _POLY_SECTIONS[key])))
                elif key == "CELLS":
                    grid = self.cells(int(t[1]), int(t[2]), key)
                elif key == "CELL_TYPES":
                    grid_types = self.values(int(t[1]), "int", key).astype(np.int64)
                elif key in data:
                    target, count = data[key], int(t[1])
                elif key == "METADATA":
                    self.skip_metadata()
                elif key == "FIELD":
                    self.field(t, target)
                elif key in ("SCALARS", "COLOR_SCALARS", "LOOKUP_TABLE", "TEXTURE_COORDINATES") or key in _WIDTH:
                    self.attribute(key, t, target, count)
                else:
                    self.fail(f"unknown section {t[0][:30]!r}; the file is corrupt or not legacy VTK; re-export it")
            except (IndexError, ValueError) as e:
                if isinstance(e, MeshFileError):
                    raise
                self.fail(f"malformed line {' '.join(t)[:80]!r}; the file is corrupt; re-export it")
        if points is None:
            raise MeshFileError(self.name, "has no POINTS section; the file is truncated or empty; re-export it")
        if grid is not None:
            if grid_types is None or len(grid_types) != len(grid[0]) - 1:
                raise MeshFileError(self.name, "CELL_TYPES is missing or does not match CELLS; re-export the file")
            sections.append((*grid, grid_types))
        offsets, conn, types = _concat(sections)
        return VtkCells(points, offsets, conn, types, data["POINT_DATA"], data["CELL_DATA"])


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


def write_vtk_polydata(path, vertices_mm, faces, point_data=None, cell_data=None) -> None:
    """Write a triangulated surface (mm) as legacy ASCII VTK 4.2 POLYDATA; arrays as double or int."""
    points, faces = checked_cells(vertices_mm, faces, 3, "faces")
    _write(path, "POLYDATA", "POLYGONS", points, faces, None, point_data, cell_data)


def write_vtk_tetra(path, points_mm, tets, point_data=None, cell_data=None) -> None:
    """Write a tetrahedral mesh (mm) as legacy ASCII VTK 4.2 UNSTRUCTURED_GRID (cell type 10)."""
    points, tets = checked_cells(points_mm, tets, 4, "tets")
    _write(path, "UNSTRUCTURED_GRID", "CELLS", points, tets, _TETRA_TYPE, point_data, cell_data)


def _write(path, dataset, cells_key, points, cells, cell_type, point_data, cell_data):
    path = output_path(path)
    blocks = [("POINT_DATA", _arrays("point_data", point_data, len(points))),
              ("CELL_DATA", _arrays("cell_data", cell_data, len(cells)))]
    m, k = cells.shape
    with open(path, "w", encoding="ascii") as f:
        f.write(f"# vtk DataFile Version 4.2\nrv_parcellation\nASCII\nDATASET {dataset}\n"
                f"POINTS {len(points)} double\n")
        np.savetxt(f, points, fmt="%.17g")
        f.write(f"{cells_key} {m} {m * (k + 1)}\n")
        np.savetxt(f, np.column_stack([np.full(m, k), cells]), fmt="%d")
        if cell_type is not None:
            f.write(f"CELL_TYPES {m}\n")
            np.savetxt(f, np.full(m, cell_type), fmt="%d")
        for key, arrays in blocks:
            if not arrays:
                continue
            count = len(points) if key == "POINT_DATA" else m
            f.write(f"{key} {count}\n")
            fields = [a for a in arrays if a[1].ndim == 2]
            for name, values, vtk_type, fmt in arrays:
                if values.ndim == 1:
                    f.write(f"SCALARS {name} {vtk_type} 1\nLOOKUP_TABLE default\n")
                    np.savetxt(f, values, fmt=fmt)
            if fields:
                f.write(f"FIELD FieldData {len(fields)}\n")
            for name, values, vtk_type, fmt in fields:
                f.write(f"{name} {values.shape[1]} {count} {vtk_type}\n")
                np.savetxt(f, values, fmt=fmt)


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
