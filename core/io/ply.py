"""PLY (ascii, binary_little_endian, binary_big_endian): vertex x,y,z plus extra properties, face index lists
of any count/index type; other elements are read past and dropped."""
from __future__ import annotations

import itertools
import re
import struct
from array import array
from pathlib import Path

import numpy as np

from ..errors import quoted
from .mesh_data import (
    TRUNCATED,
    MeshData,
    MeshFileError,
    checked_cells,
    fan_triangles,
    first_bad,
    make_mesh,
    output_path,
    to_numbers,
)

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2",
          "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4",
          "double": "f8", "float64": "f8"}
_ENDIAN = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_INDEX_NAMES = ("vertex_indices", "vertex_index")
_TOKEN = re.compile(rb"\S+")
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}  # list count types
_INT_MAX = {code: int(np.iinfo(code).max) for code in _STRUCT}
_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint", "f4": "float",
          "f8": "double"}  # for messages


def read_ply(path) -> MeshData:
    """Read a PLY surface; polygons are fan-triangulated, extra vertex/face properties become point/cell data.

    ascii, binary_little_endian or binary_big_endian; vertex x, y, z and a face ``vertex_indices`` (or
    ``vertex_index``) list of any count and index type. Scalar properties of the vertex and face
    elements other than x, y, z become point and cell data; other elements are read past and dropped.

    Parameters
    ----------
    path : str or Path
        The .ply file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based;
        point and cell data float64 or int64 per property (a face's row repeated for each of its
        triangles).

    Raises
    ------
    MeshFileError
        A malformed header, a truncated body, a value that does not fit its type, no vertex x, y, z or no
        face index list, float indices that are not whole numbers, an index outside the vertices, a
        coordinate that is not finite, or no triangles.
    OSError
        The file cannot be opened.
    """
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
    if index[1].dtype.kind == "f" and len(index[1]) and not (np.isfinite(index[1]).all()
                                                            and (index[1] == np.round(index[1])).all()):
        raise MeshFileError(name, "face vertex indices are stored as floats that are not whole numbers; export "
                                  "integer indices")
    tris, owner = fan_triangles(index[0], index[1].astype(np.int64))
    scalars = {kind: {k: v for k, v in d.items() if isinstance(v, np.ndarray) and k not in "xyz"}
               for kind, d in (("vertex", vertex), ("face", face))}
    return make_mesh(path, name, np.column_stack([vertex[c] for c in "xyz"]), tris, owner, len(index[0]) - 1,
                     scalars["vertex"], scalars["face"])


def _header(data: bytes, name: str):
    """(endianness or None for ascii, [(element, count, [(property, type, list item type or None)])], body start)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError(name, "is not a PLY file (no 'ply' ... 'end_header' header); re-export it as PLY")
    endian, elements, seen = "missing", [], set()
    for number, line in enumerate(data[:end].decode("latin-1").splitlines(), 1):
        t = line.split()
        problem = None
        try:
            problem = _header_line(t, elements, seen)
            if t and t[0] == "format":
                endian = _ENDIAN[t[1]]
        except (IndexError, KeyError, ValueError):
            problem = "is not valid PLY"
        if problem:
            raise MeshFileError(name, f"header line {number} {quoted(line.strip())} {problem}; fix or re-export "
                                      "the file")
    if endian == "missing":
        raise MeshFileError(name, "header has no 'format' line; re-export the file as PLY")
    newline = data.find(b"\n", end)
    return endian, elements, len(data) if newline < 0 else newline + 1


def _header_line(t: list[str], elements: list, seen: set) -> str | None:
    """Add an element or property line to ``elements`` (``seen`` holds the names so far, to refuse a second one
    in constant time); the problem with the line, if any (raises IndexError, KeyError or ValueError for a
    malformed one)."""
    if not t or t[0] in ("ply", "comment", "obj_info", "format"):
        return None
    if t[0] == "element":
        if ("element", t[1]) in seen:
            return f"declares element {quoted(t[1])} a second time"
        seen.add(("element", t[1]))
        count = int(t[2])  # checked against the file's size when the element is read
        if count < 0:
            return "has a negative count"
        elements.append((t[1], count, []))
        return None
    if t[0] != "property" or not elements:
        raise ValueError
    prop = (t[4], _TYPES[t[2]], _TYPES[t[3]]) if t[1] == "list" else (t[2], _TYPES[t[1]], None)
    if prop[2] and prop[1][0] == "f":
        return f"has a list count of type {quoted(t[2])}; a count must be an integer type"
    if (len(elements), prop[0]) in seen:
        return f"declares property {quoted(prop[0])} of element {quoted(elements[-1][0])} a second time"
    seen.add((len(elements), prop[0]))
    elements[-1][2].append(prop)
    return None


def _element(cursor, ename, count, props) -> dict:
    """{property: array (scalars) or (offsets, flat values) (lists)} of one element."""
    cursor.what, cursor.count = ename, count
    if not props:
        return {}
    if count == 0:
        return {p: (np.zeros(1, np.int64), np.zeros(0, item)) if item else np.zeros(0, t) for p, t, item in props}
    width = sum(cursor.size(t) for _, t, _ in props)  # of a row without lists (else its least width)
    if count * width > cursor.left() and not any(item for _, _, item in props):
        cursor.short(cursor.left() // width)  # (rows with lists are walked: that stops where the file ends)
    starts, lengths = _uniform(cursor, count, props) or _walk(cursor, count, props)
    out, offset = {}, np.zeros(count, np.int64)  # offset of the property within each row
    for (p, t, item), k in zip(props, lengths):
        where = starts + offset
        if item is None:
            out[p] = cursor.gather(t, where, p, lambda i: i)
            offset += cursor.size(t)
            continue
        first = where + cursor.size(t)
        ends = np.cumsum(k)
        rank = np.arange(ends[-1]) - np.repeat(ends - k, k)  # index of each item within its list
        values = cursor.gather(item, np.repeat(first, k) + rank * cursor.size(item), p,
                               lambda i, ends=ends: int(np.searchsorted(ends, i, side="right")))
        out[p] = (np.concatenate([[0], ends]), values)
        offset += cursor.size(t) + k * cursor.size(item)
    cursor.pos = int(starts[-1] + offset[-1])
    return out


def _uniform(cursor, count, props):
    """(row starts, per property its list lengths (or None)) when every row's lists have the first row's lengths
    (one vectorised check), else None."""
    pos, first = cursor.pos, []
    for _, t, item in props:
        k = cursor.length(pos, t, 0) if item else None
        first.append(k)
        pos += cursor.size(t) + (k * cursor.size(item) if item else 0)
    width = pos - cursor.pos
    if count * width > cursor.left():
        return None
    starts = cursor.pos + np.arange(count, dtype=np.int64) * width
    offset = 0
    for (_, t, item), k in zip(props, first):
        if item and (cursor.raw(t, starts + offset) != k).any():  # misaligned guesses are unchecked numbers
            return None
        offset += cursor.size(t) + (k * cursor.size(item) if item else 0)
    return starts, [np.full(count, k, np.int64) if item else None for (_, _, item), k in zip(props, first)]


def _walk(cursor, count, props):
    """(row starts, list lengths) found row by row: each list's length says where the next property starts."""
    starts, lengths = array("q"), {j: array("q") for j, (_, _, item) in enumerate(props) if item}  # 8 bytes a row
    plan, gap = [], 0  # per list: scalar units before its count, count type and sizes, count reader, length store
    for j, (_, t, item) in enumerate(props):
        if item is None:
            gap += cursor.size(t)
        else:
            plan.append((gap, t, cursor.size(t), cursor.size(item), *cursor.counter(t), lengths[j].append))
            gap = 0
    pos, end, add_start = cursor.pos, cursor.pos + cursor.left(), starts.append
    for row in range(count):
        add_start(pos)
        for before, t, csize, isize, read, most, add_length in plan:
            pos += before
            if pos + csize > end:
                cursor.short(row)
            k = read(pos)
            if not 0 <= k <= most or k != int(k):
                cursor.length(pos, t, row)  # raises, naming the row
            k = int(k)
            add_length(k)
            pos += csize + k * isize
        pos += gap
        if pos > end:
            cursor.short(row)
    return np.array(starts, np.int64), [np.array(lengths[j], np.int64) if j in lengths else None
                                        for j in range(len(props))]


class _Binary:
    """The body of a binary PLY: positions are byte offsets."""

    def __init__(self, data, pos, endian, name):
        self.data, self.pos, self.endian, self.name = data, pos, endian, name
        self.what, self.count = "", 0

    def size(self, code) -> int:
        return np.dtype(code).itemsize

    def left(self) -> int:
        return len(self.data) - self.pos

    def short(self, row):
        raise MeshFileError(self.name, f"binary {self.what} element ends at byte {len(self.data)} in row "
                                       f"{row + 1} of {self.count}: {TRUNCATED}")

    def length(self, pos, code, row) -> int:
        """A list's length (its count value) at byte pos of a row."""
        if pos + self.size(code) > len(self.data):
            self.short(row)
        k = struct.unpack_from(self.endian + _STRUCT[code], self.data, pos)[0]
        if k < 0:  # (the only way a binary count can be wrong)
            raise MeshFileError(self.name, f"{self.what} element row {row + 1} has a list of length {k}; the file "
                                           "is corrupt; re-export it")
        return k

    def counter(self, code):
        """(read(pos), the largest count): a fast reader of list counts for walking rows (``length`` words the
        error)."""
        unpack, data = struct.Struct(self.endian + _STRUCT[code]).unpack_from, self.data
        return (lambda pos: unpack(data, pos)[0]), _INT_MAX[code]

    def raw(self, code, positions) -> np.ndarray:
        """The values of a type at byte positions: views of the data at each alignment, no copies of it."""
        dtype = np.dtype(self.endian + code)
        out = np.empty(len(positions), dtype)
        rem = positions % dtype.itemsize
        for a in np.unique(rem):
            sel = rem == a
            view = np.frombuffer(self.data, dtype, (len(self.data) - int(a)) // dtype.itemsize, int(a))
            out[sel] = view[(positions[sel] - a) // dtype.itemsize]
        return out

    def gather(self, code, positions, prop, row_of) -> np.ndarray:
        """The values of a property at byte positions (any bit pattern is a value of its type)."""
        return self.raw(code, positions)


class _Ascii:
    """The body of an ascii PLY as one float64 array of its numbers: positions are token indices."""

    def __init__(self, data, pos, name):
        tokens = data[pos:].split()
        self.numbers = to_numbers(tokens, np.float64)
        self.bad = None  # the first token that is not a number: values stop before it
        if self.numbers is None:
            k = first_bad(tokens, np.float64)
            self.bad, self.numbers = tokens[k], np.array(tokens[:k], dtype=np.float64)
        self.data, self.body, self.pos, self.name = data, pos, 0, name
        self.what, self.count = "", 0

    def size(self, code) -> int:
        return 1

    def left(self) -> int:
        return len(self.numbers) - self.pos

    def short(self, row):
        if self.bad is not None:
            self.fail(len(self.numbers), f"row {row + 1}: {quoted(self.bad.decode('latin-1'))} is not a number")
        lines = self.data.count(b"\n") + 1
        raise MeshFileError(self.name, f"ASCII {self.what} element ends at line {lines} in row {row + 1} of "
                                       f"{self.count}: {TRUNCATED}")

    def fail(self, k, message):
        """Raise a MeshFileError naming the line of token k."""
        token = next(itertools.islice(_TOKEN.finditer(self.data, self.body), k, None), None)
        line = self.data.count(b"\n", 0, token.start() if token else len(self.data)) + 1
        raise MeshFileError(self.name, f"line {line}: {self.what} element {message}; fix or re-export the file")

    def length(self, pos, code, row) -> int:
        """A list's length (its count value) at token pos of a row."""
        if pos >= len(self.numbers):
            self.short(row)
        k = self.numbers.item(pos)
        if not (0 <= k <= _INT_MAX[code] and k == int(k)):
            self.fail(pos, f"row {row + 1} has a list of length {k:g}, which is not a count of type '{_NAMES[code]}'")
        return int(k)

    def counter(self, code):
        """(read(pos), the largest count): a fast reader of list counts (floats: ``length`` refuses fractions)."""
        return self.numbers.item, _INT_MAX[code]

    def raw(self, code, positions) -> np.ndarray:
        """The numbers at token positions, unchecked (float64)."""
        return self.numbers[positions]

    def gather(self, code, positions, prop, row_of) -> np.ndarray:
        """The numbers at token positions as the property's type; integers must be whole and fit the type,
        floats must fit float32 when the type is float."""
        values = self.numbers[positions]
        if np.dtype(code).kind in "iu":
            info = np.iinfo(code)
            bad = ~((values >= info.min) & (values <= info.max) & (values == np.round(values)))
        else:
            bad = np.abs(values) > np.finfo(code).max
            bad &= np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            self.fail(int(positions[i]), f"row {row_of(i) + 1}: {prop} value {values[i]:g} does not fit its type "
                                         f"'{_NAMES[code]}'")
        return values.astype(code)


def write_ply(path, vertices_mm, faces, binary: bool = True) -> None:
    """Write a triangulated surface (mm) as PLY (binary little-endian or ascii; double x,y,z, int indices).

    Parameters
    ----------
    path : str or Path
        The file to write.
    vertices_mm : (n, 3) float array
        Vertices (mm), written as double.
    faces : (m, 3) int array
        Triangles, 0-based, written as 32-bit ints in a list with a uchar count.
    binary : bool
        binary_little_endian (default) or ascii (17 significant digits).

    Raises
    ------
    SurfaceError
        ``vertices_mm`` or ``faces`` has the wrong shape or dtype, a coordinate that is not finite, or an
        index outside 0..n-1.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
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
