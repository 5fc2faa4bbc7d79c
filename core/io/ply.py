"""PLY (ascii, binary_little_endian, binary_big_endian): vertex x,y,z plus extra properties, face index lists
of any count/index type; other elements are read past and dropped."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .mesh_data import TRUNCATED, MeshData, MeshFileError, checked_cells, fan_triangles, make_mesh, output_path

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2",
          "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4",
          "double": "f8", "float64": "f8"}
_ENDIAN = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_INDEX_NAMES = ("vertex_indices", "vertex_index")


def read_ply(path) -> MeshData:
    """Read a PLY surface; polygons are fan-triangulated, extra vertex/face properties become point/cell data."""
    name = Path(path).name
    data = Path(path).read_bytes()
    endian, elements, body = _header(data, name)
    cursor = _Binary(data, body, endian, name) if endian else _Ascii(data, body, name)
    values = {ename: _element(cursor, ename, count, props) for ename, count, props in elements}
    vertex, face = values.get("vertex", {}), values.get("face", {})
    if not all(isinstance(vertex.get(c), np.ndarray) for c in "xyz"):
        raise MeshFileError(name, "has no 'vertex' element with x, y, z properties; export the vertex positions")
    index = next((face[k] for k in _INDEX_NAMES if isinstance(face.get(k), tuple)), None)
    if index is None:
        raise MeshFileError(name, "has no 'face' element with a 'vertex_indices' list; export the faces")
    tris, owner = fan_triangles(*index)
    scalars = {kind: {k: v for k, v in d.items() if isinstance(v, np.ndarray) and k not in "xyz"}
               for kind, d in (("vertex", vertex), ("face", face))}
    return make_mesh(path, name, np.column_stack([vertex[c] for c in "xyz"]), tris, owner, len(index[0]) - 1,
                     scalars["vertex"], scalars["face"])


def _header(data: bytes, name: str):
    """(endianness or None for ascii, [(element, count, [(property, type, list item type or None)])], body start)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError(name, "is not a PLY file (no 'ply' ... 'end_header' header); re-export it as PLY")
    endian, elements = "missing", []
    for number, line in enumerate(data[:end].decode("latin-1").splitlines(), 1):
        t = line.split()
        try:
            if not t or t[0] in ("ply", "comment", "obj_info"):
                continue
            if t[0] == "format":
                endian = _ENDIAN[t[1]]
            elif t[0] == "element":
                elements.append((t[1], int(t[2]), []))
            elif t[0] == "property" and t[1] == "list":
                elements[-1][2].append((t[4], _TYPES[t[2]], _TYPES[t[3]]))
            elif t[0] == "property":
                elements[-1][2].append((t[2], _TYPES[t[1]], None))
            else:
                raise ValueError
        except (IndexError, KeyError, ValueError):
            raise MeshFileError(name, f"header line {number} {line.strip()!r} is not valid PLY; fix or re-export "
                                      "the file") from None
    if endian == "missing":
        raise MeshFileError(name, "header has no 'format' line; re-export the file as PLY")
    newline = data.find(b"\n", end)
    return endian, elements, len(data) if newline < 0 else newline + 1


def _element(cursor, ename, count, props) -> dict:
    """{property: array (scalars) or (offsets, flat values) (lists)}; one fixed-layout pass when every row's
    lists have the first row's lengths, else row by row."""
    cursor.what, cursor.count, cursor.row, start = ename, count, 0, cursor.pos
    if count == 0:
        return {p: (np.zeros(1, np.int64), np.zeros(0)) if item else np.zeros(0) for p, _, item in props}
    lengths = []  # the first row's list lengths
    for _, t, item in props:
        lengths.append(_length(cursor, t) if item else None)
        cursor.take(*((item, lengths[-1]) if item else (t, 1)))
    cursor.pos = start
    table = cursor.table(count, props, lengths)
    if table is not None:
        return table
    columns = {p: [] for p, _, _ in props}
    for cursor.row in range(count):
        for p, t, item in props:
            columns[p].append(cursor.take(item, _length(cursor, t)) if item else cursor.take(t, 1))
    return {p: _as_list(columns[p]) if item else np.concatenate(columns[p]) for p, _, item in props}


def _length(cursor, code) -> int:
    k = int(cursor.take(code, 1)[0])
    if k < 0:
        raise MeshFileError(cursor.name, f"{cursor.what} element row {cursor.row + 1} has a list of length {k}; "
                                         "the file is corrupt; re-export it")
    return k


def _as_list(rows):
    return np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64), np.concatenate(rows)


def _fixed(count, k, values):
    return np.arange(count + 1, dtype=np.int64) * k, values.reshape(-1)


class _Binary:
    def __init__(self, data, pos, endian, name):
        self.data, self.pos, self.endian, self.name = data, pos, endian, name

    def take(self, code, n):
        size = n * np.dtype(code).itemsize
        if self.pos + size > len(self.data):
            raise MeshFileError(self.name, f"binary {self.what} element ends at byte {len(self.data)} in row "
                                           f"{self.row + 1} of {self.count}: {TRUNCATED}")
        out = np.frombuffer(self.data, self.endian + code, n, self.pos)
        self.pos += size
        return out

    def table(self, count, props, lengths):
        fields = []
        for (p, t, item), k in zip(props, lengths):
            fields += [(p + "#n", self.endian + t), (p, self.endian + item, (k,))] if item else [(p, self.endian + t)]
        dtype = np.dtype(fields)
        if self.pos + count * dtype.itemsize > len(self.data):
            return None
        rows = np.frombuffer(self.data, dtype, count, self.pos)
        if any(item and (rows[p + "#n"] != k).any() for (p, _, item), k in zip(props, lengths)):
            return None
        self.pos += count * dtype.itemsize
        return {p: _fixed(count, k, rows[p]) if item else rows[p] for (p, _, item), k in zip(props, lengths)}


class _Ascii:
    def __init__(self, data, pos, name):
        self.tokens, self.pos, self.name = data[pos:].split(), 0, name
        self.last_line = data.count(b"\n") + 1

    def take(self, code, n):
        if self.pos + n > len(self.tokens):
            raise MeshFileError(self.name, f"ASCII {self.what} element ends at line {self.last_line} in row "
                                           f"{self.row + 1} of {self.count}: {TRUNCATED}")
        out = self._numbers(self.tokens[self.pos:self.pos + n], code)
        self.pos += n
        return out

    def _numbers(self, tokens, code):
        try:
            return np.array(tokens, dtype=np.float64).astype(code)
        except ValueError:
            raise MeshFileError(self.name, f"ASCII {self.what} element holds a value that is not a number; fix or "
                                           "re-export the file") from None

    def table(self, count, props, lengths):
        width = sum(1 + k if item else 1 for (_, _, item), k in zip(props, lengths))
        if self.pos + count * width > len(self.tokens):
            return None
        rows = self._numbers(self.tokens[self.pos:self.pos + count * width], "f8").reshape(count, width)
        out, col = {}, 0
        for (p, t, item), k in zip(props, lengths):
            if item and (rows[:, col] != k).any():
                return None
            out[p] = _fixed(count, k, rows[:, col + 1:col + 1 + k].astype(item)) if item else rows[:, col].astype(t)
            col += 1 + k if item else 1
        self.pos += count * width
        return out


def write_ply(path, vertices_mm, faces, binary: bool = True) -> None:
    """Write a triangulated surface (mm) as PLY (binary little-endian or ascii; double x,y,z, int indices)."""
    vertices, faces = checked_cells(vertices_mm, faces, 3, "faces")
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\ncomment rv_parcellation\n"
            f"element vertex {len(vertices)}\nproperty double x\nproperty double y\nproperty double z\n"
            f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(output_path(path), "wb") as f:
        f.write(head.encode("ascii"))
        if binary:
            rows = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
            rows["n"], rows["v"] = 3, faces
            f.write(vertices.astype("<f8").tobytes() + rows.tobytes())
        else:
            np.savetxt(f, vertices, fmt="%.17g")
            np.savetxt(f, faces, fmt="3 %d %d %d")
