"""AVS UCD ASCII surfaces (TomTec flavour) and TomTec `*.UCD.data.zip` exports (a header plus one UCD per frame)."""
from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mesh_data import TRUNCATED, MeshData, MeshFileError, fan_triangles, make_mesh

_CELL_SIZES = {"tri": 3, "quad": 4}
_FRAME = re.compile(r"_(\d+)\.ucd$", re.IGNORECASE)


@dataclass(frozen=True)
class TomtecSequence:
    """Frames of one surface in vertex correspondence: faces (m,3), frames_mm (F,n,3), times_ms (F,);
    ed_index/es_index are the frames nearest the header's end-diastole/end-systole times (None if absent)."""

    faces: np.ndarray
    frames_mm: np.ndarray
    times_ms: np.ndarray
    rr_duration_ms: float | None
    ed_index: int | None
    es_index: int | None
    header: dict[str, str]
    frame_names: tuple[str, ...]


def read_ucd(path) -> MeshData:
    """Read an AVS UCD ASCII surface (tri/quad cells; node and cell data blocks become point/cell data)."""
    return _parse(Path(path).read_text(encoding="latin-1"), Path(path).name, path)[0]


def _parse(text: str, name: str, path) -> tuple[MeshData, np.ndarray]:
    """The surface and the node id of each vertex row."""
    at = _Cursor([(i, line) for i, line in enumerate(text.splitlines(), 1)
                  if line.strip() and not line.lstrip().startswith("#")], name)
    counts = at.take(1, 5, "count", "'nnodes ncells nnodedata ncelldata nmodeldata'")
    nn, nc, nnd, ncd = (int(x) for x in at.numbers(0, counts, slice(0, 4), np.int64))
    nodes = at.take(nn, 4, "node", "'id x y z'")
    node_ids = at.ids(nodes, "node", at.first - nn)
    vertices = at.numbers(at.first - nn, nodes, slice(1, 4), np.float64).reshape(-1, 3)
    cells_at = at.first
    cells = at.take(nc, 4, "cell", "'id material type nodes...'")
    sizes = [_CELL_SIZES.get(r[2].lower(), 0) for r in cells]
    for k, (r, size) in enumerate(zip(cells, sizes)):
        if not size or len(r) != 3 + size:
            at.fail(cells_at + k, f"cell type '{r[2]}' with {len(r) - 3} nodes is not a tri or quad surface cell",
                    "export the surface only")
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    refs = at.numbers(cells_at, cells, slice(3, None), np.int64)
    conn = at.rows_of(node_ids, refs, lambda k: (cells_at + np.searchsorted(offsets, k, "right") - 1,
                                                 f"the cell references node id {refs[k]}, which no node line defines"))
    point_data = at.data_block(nnd, node_ids, "node")
    cell_data = at.data_block(ncd, at.ids(cells, "cell", cells_at), "cell")
    tris, owner = fan_triangles(offsets, conn)
    return make_mesh(path, name, vertices, tris, owner, nc, point_data, cell_data), node_ids


class _Cursor:
    """Walks the non-blank, non-comment lines, with their 1-based line numbers for error messages."""

    def __init__(self, rows, name):
        self.rows, self.name, self.first = rows, name, 0

    def fail(self, k, message, fix="the file is corrupt; re-export it"):
        raise MeshFileError(self.name, f"line {self.rows[k][0]}: {message}; {fix}")

    def take(self, count, min_tokens, what, form, raw=False):
        """The next count lines split into tokens (or raw text), each with at least min_tokens tokens."""
        chunk = self.rows[self.first:self.first + count]
        if len(chunk) < count:
            last = self.rows[-1][0] if self.rows else 0
            raise MeshFileError(self.name, f"line {last}: the file ends after {len(chunk)} of {count} {what} lines "
                                           f"{form}: {TRUNCATED}")
        out = []
        for k, (_, line) in enumerate(chunk):
            tokens = line.split()
            if len(tokens) < min_tokens:
                self.fail(self.first + k, f"expected a {what} line {form}, found {line.strip()!r}")
            out.append(line if raw else tokens)
        self.first += count
        return out

    def numbers(self, start, rows, cols, dtype) -> np.ndarray:
        """The tokens rows[k][cols] of all rows as one flat array; names the line of a non-number."""
        try:
            return np.array([x for r in rows for x in r[cols]], dtype=dtype)
        except ValueError:
            for k, r in enumerate(rows):
                try:
                    np.array(r[cols], dtype=dtype)
                except ValueError:
                    expected = "integers" if dtype is np.int64 else "numbers"
                    self.fail(start + k, f"{' '.join(r[cols])!r} should be {expected}")

    def ids(self, rows, kind, start) -> np.ndarray:
        ids = self.numbers(start, rows, slice(0, 1), np.int64)
        unique, first = np.unique(ids, return_index=True)
        if len(unique) != len(ids):
            dup = np.setdiff1d(np.arange(len(ids)), first)[0]
            self.fail(start + dup, f"{kind} id {ids[dup]} appears twice; ids must be unique")
        return ids

    def rows_of(self, ids, refs, missing) -> np.ndarray:
        """The row of each referenced id (ids need not start at 0 or 1, nor be sorted); missing(k) gives the
        line index and message for the first reference k that no id matches."""
        order = np.argsort(ids)
        pos = np.clip(np.searchsorted(ids, refs, sorter=order), 0, max(len(ids) - 1, 0))
        found = ids[order][pos] == refs if len(ids) else np.zeros(len(refs), bool)
        if not found.all():
            self.fail(*missing(int(np.flatnonzero(~found)[0])))
        return order[pos]

    def data_block(self, nvalues, ids, kind) -> dict[str, np.ndarray]:
        """A UCD data block: 'ncomp size...', ncomp label lines 'name, unit', then 'id values...' lines."""
        if nvalues == 0:
            return {}
        head_line = self.take(1, 1, f"{kind}-data header", "'ncomp sizes...'")
        head = self.numbers(self.first - 1, head_line, slice(None), np.int64).tolist()
        sizes = head[1:1 + head[0]]
        if len(sizes) != head[0] or sum(sizes) != nvalues:
            self.fail(self.first - 1, f"{kind}-data sizes {sizes} do not add up to {nvalues} values")
        label_lines = self.take(head[0], 1, f"{kind}-data label", "'name, unit'", raw=True)
        labels = [raw.split(",")[0].strip() for raw in label_lines]
        start = self.first
        lines = self.take(len(ids), 1 + nvalues, f"{kind}-data", "'id values...'")
        refs = self.ids(lines, f"{kind}-data", start)
        rows = self.rows_of(ids, refs, lambda k: (start + k, f"{kind} id {refs[k]} is not defined"))
        values = np.empty((len(ids), nvalues))
        values[rows] = self.numbers(start, lines, slice(1, 1 + nvalues), np.float64).reshape(-1, nvalues)
        ends = np.cumsum([0] + sizes)
        return {label: values[:, a] if b == a + 1 else values[:, a:b] for label, a, b in zip(labels, ends, ends[1:])}


def read_tomtec_zip(path) -> TomtecSequence:
    """Read a TomTec `*.UCD.data.zip`: the `*_header.txt` and the `*_NN.ucd` frames (sorted by NN)."""
    path = Path(path)
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        headers = [n for n in names if n.lower().endswith("_header.txt")]
        if len(headers) != 1:
            raise MeshFileError(path.name, f"holds {len(headers)} '*_header.txt' files, expected one; "
                                           "pass the zip exactly as TomTec exported it")
        header, times = _header(z.read(headers[0]).decode("latin-1"), f"{path.name}/{headers[0]}")
        frames = sorted((int(m[1]), n) for n in names if (m := _FRAME.search(n)))
        meshes = [_parse(z.read(n).decode("latin-1"), f"{path.name}/{n}", path) for _, n in frames]
    if not meshes:
        raise MeshFileError(path.name, "holds no '*_NN.ucd' frame files; pass a TomTec UCD export")
    announced = _number(header, "Number of frames", path.name)
    if announced is not None and announced != len(meshes):
        raise MeshFileError(path.name, f"the header announces {announced:g} frames but the zip holds {len(meshes)} "
                                       "'*_NN.ucd' files; re-export the sequence")
    if len(times) != len(meshes):
        raise MeshFileError(path.name, f"the header lists {len(times)} timestamps for {len(meshes)} frames; "
                                       "re-export the sequence")
    (first, ids0), frame_names = meshes[0], tuple(n for _, n in frames)
    coords = []
    for (mesh, ids), fname in zip(meshes, frame_names):
        if len(ids) != len(ids0) or set(ids.tolist()) != set(ids0.tolist()):
            raise MeshFileError(f"{path.name}/{fname}", f"has other node ids than {frame_names[0]}; every frame "
                                                        "of a sequence must share one topology; re-export it")
        order = np.argsort(ids)
        rows = order[np.searchsorted(ids, ids0, sorter=order)]  # frame k's row of each frame-0 vertex
        inverse = np.empty_like(rows)
        inverse[rows] = np.arange(len(rows))
        if not np.array_equal(inverse[mesh.faces], first.faces):
            raise MeshFileError(f"{path.name}/{fname}", f"has other triangles than {frame_names[0]}; every frame "
                                                        "of a sequence must share one topology; re-export it")
        coords.append(mesh.vertices_mm[rows])
    rr = _number(header, "Average RR Duration", path.name)
    nearest = (lambda t: None if t is None else int(np.argmin(np.abs(times - t))))
    return TomtecSequence(first.faces, np.stack(coords), times, rr,
                          nearest(_number(header, "Enddiastole time", path.name)),
                          nearest(_number(header, "Endsystole time", path.name)), header, frame_names)


def _header(text: str, name: str) -> tuple[dict[str, str], np.ndarray]:
    """Tab-separated 'key<TAB>value' properties and the '# Timestamps' section (one time in ms per line)."""
    header, times, section = {}, [], ""
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        if line.lstrip().startswith("#"):
            section = line.strip("# \t").lower()
        elif section == "timestamps":
            try:
                times.append(float(line.split()[0]))
            except ValueError:
                raise MeshFileError(name, f"line {i}: timestamp {line.strip()!r} is not a number; re-export it")
        else:
            key, _, value = line.partition("\t") if "\t" in line else line.rstrip().rpartition(" ")
            header[key.strip()] = value.strip()
    return header, np.array(times, dtype=np.float64)


def _number(header, key, name) -> float | None:
    """A numeric header property, looked up case-insensitively; None if absent."""
    value = next((v for k, v in header.items() if k.lower() == key.lower()), None)
    try:
        return None if value in (None, "") else float(value)
    except ValueError:
        raise MeshFileError(name, f"header property '{key}' is {value!r}, not a number; re-export it") from None
