"""AVS UCD ASCII surfaces (TomTec flavour) and TomTec `*.UCD.data.zip` exports (a header plus one UCD per frame)."""
from __future__ import annotations

import bisect
import itertools
import math
import re
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import quoted
from ..frames import frame_at_time
from .mesh_data import (
    TRUNCATED,
    MeshData,
    MeshFileError,
    checked_cells,
    fan_triangles,
    first_bad,
    kind_of,
    make_mesh,
    output_path,
    parse_count,
    to_numbers,
)

try:
    from lzma import LZMAError
except ImportError:  # a Python built without lzma: zipfile then refuses such members with a RuntimeError
    LZMAError = OSError

_CELL_SIZES = {"tri": 3, "quad": 4}
_FRAME = re.compile(r"_([0-9]+)\.ucd$", re.IGNORECASE)
_KEPT = re.compile(r"^[^\S\n]*+([^\s#][^\n]*)", re.MULTILINE)  # a line neither blank nor comment, from its 1st token
_TO_NEWLINE = bytes.maketrans(b"\r\x0b\x0c\x1c\x1d\x1e\x85", b"\n" * 7)  # latin-1 line breaks of str.splitlines()
_SEP = "\x00"  # joins lines for one split of a block (see _grid)
_CORRUPT = "the file is corrupt; re-export it"
_CHUNK_CHARS = 1 << 20  # lines are split into tokens about this many characters at a time (bounded memory)

MEMBER_CAP = 64 << 20
"""The most one member of a TomTec zip may inflate to (bytes). A UCD frame takes about 110 bytes per vertex (a
40k-vertex frame, two triangles per vertex and a two-value node-data block, is 4.4 MB; TomTec's RV topology has
938 vertices, 86 KB a frame), so 64 MiB holds some 600k vertices: over ten times the largest plausible RV frame
(50k vertices, 5.5 MB), while a zip bomb stops here instead of filling the memory."""
TOTAL_CAP = 512 << 20
"""The most all the members read from one zip may inflate to together (bytes): 8 members at the cap, or 100
frames of 40k vertices (440 MB); it also bounds the memory of the frames kept while the zip is read."""
_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA)
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, LZMAError, EOFError, NotImplementedError,
               RuntimeError, OSError, ValueError, OverflowError, IndexError, KeyError, struct.error)
"""What zipfile and its decompressors raise for a corrupt, truncated or unsupported zip (OSError: bz2)."""


@dataclass(frozen=True)
class TomtecSequence:
    """Frames of one surface in vertex correspondence, read from a TomTec zip.

    Attributes
    ----------
    faces : (m, 3) int64 array
        Triangles, 0-based, shared by all frames (in the first frame's vertex order).
    frames_mm : (F, n, 3) float64 array
        Vertices of each frame (mm), frames in the order of their '_NN' numbers.
    times_ms : (F,) float64 array
        Frame times (ms), from the header's '# Timestamps' section.
    rr_duration_ms : float or None
        The header's average RR duration (ms); None if absent.
    ed_time_ms, es_time_ms : float or None
        The header's end-diastole / end-systole times (ms) as written; None if absent.
    header : dict of str to str
        All 'key<TAB>value' properties of the header.
    frame_names : tuple of str
        The frames' member names in the zip, in frame order.
    """

    faces: np.ndarray
    frames_mm: np.ndarray
    times_ms: np.ndarray
    rr_duration_ms: float | None
    ed_time_ms: float | None
    es_time_ms: float | None
    header: dict[str, str]
    frame_names: tuple[str, ...]

    @property
    def ed_index(self) -> int | None:
        """0-based frame at the header's end-diastole time (None if it gives none); FrameError outside the beat."""
        return self._frame_at(self.ed_time_ms, "end-diastole")

    @property
    def es_index(self) -> int | None:
        """0-based frame at the header's end-systole time (None if it gives none); FrameError outside the beat."""
        return self._frame_at(self.es_time_ms, "end-systole")

    def _frame_at(self, time_ms, what) -> int | None:
        return None if time_ms is None else frame_at_time(self.times_ms, time_ms, what)[0]


def read_ucd(path) -> MeshData:
    """Read an AVS UCD ASCII surface (tri/quad cells; node and cell data blocks become point/cell data).

    Node ids need not start at 0 or 1 nor be sorted: vertices keep the order of the node lines. Each
    data component becomes one float64 array named by its label, (n,) or (n, size).

    Parameters
    ----------
    path : str or Path
        The .ucd file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based rows
        of the node lines, and the data blocks.

    Raises
    ------
    MeshFileError
        A malformed, truncated or inconsistent file: counts or sizes that do not add up, a repeated id,
        a reference to an undefined id, a cell that is not tri or quad, a value that is not a number, a
        coordinate that is not finite, or no triangles.
    OSError
        The file cannot be opened.
    """
    return _parse(Path(path).read_bytes(), Path(path).name, path)[0]


def _parse(data: bytes, name: str, path) -> tuple[MeshData, np.ndarray]:
    """The surface and the node id of each vertex row."""
    at = _Cursor(data, name)
    counts = at.take(1, 5, "count", "'nnodes ncells nnodedata ncelldata nmodeldata'")[0]
    nn, nc, nnd, ncd = (at.count(0, x, f"{what} count") for x, what in zip(counts, ("node", "cell", "node-data",
                                                                                  "cell-data")))
    nodes_at = at.first
    node_ids, vertices = at.nodes(nn)
    at.unique(node_ids, "node", nodes_at)
    cells_at = at.first
    cell_ids, offsets, refs = at.cells(nc)
    at.unique(cell_ids, "cell", cells_at)
    conn = at.rows_of(node_ids, refs, lambda k: (cells_at + np.searchsorted(offsets, k, "right") - 1,
                                                 f"the cell references node id {refs[k]}, which no node line defines"))
    point_data = at.data_block(nnd, node_ids, "node")
    cell_data = at.data_block(ncd, cell_ids, "cell")
    tris, owner = fan_triangles(offsets, conn)
    return make_mesh(path, name, vertices, tris, owner, nc, point_data, cell_data,
                     where=lambda k: f"line {at.line_number(nodes_at + k)}"), node_ids


class _Cursor:
    """Streams the non-blank, non-comment lines of a UCD text, a region of about _CHUNK_CHARS characters at a
    time (memory stays bounded, a blank-line flood is skipped at regex speed); kept lines are counted from 0 and
    a line's number in the file is found again only for an error message."""

    def __init__(self, data: bytes, name: str):
        # One '\n' for every line break of str.splitlines() (the text is latin-1): line numbers are kept.
        self.body = data.replace(b"\r\n", b"\n").translate(_TO_NEWLINE).decode("latin-1")
        self.name, self.pos, self.first = name, 0, 0
        self.buffer, self.buffer_first = [], 0  # kept lines found but not all consumed; index of buffer[0]
        self.regions = []  # (index of the region's first kept line, the region's start in body)

    def line_number(self, k) -> int:
        """The 1-based line number of kept line k (one that has been read)."""
        i = bisect.bisect_right(self.regions, (k, math.inf)) - 1
        first, start = self.regions[i]
        match = next(itertools.islice(_KEPT.finditer(self.body, start), k - first, None))
        return self.body.count("\n", 0, match.start()) + 1

    def fail(self, k, message):
        raise MeshFileError(self.name, f"line {self.line_number(k)}: {message}")

    def count(self, k, token, what, least=0, most=None) -> int:
        """A count on kept line k, from least to most (by default the file's length: blocks are read a chunk at a
        time, so a count allocates nothing before its lines are there)."""
        most = len(self.body) if most is None else most
        return parse_count(token, what, most, lambda message: self.fail(k, message), least)

    def _refill(self) -> bool:
        """Find the kept lines of the next region; False at the end of the text."""
        while self.pos < len(self.body):
            stop = self.body.find("\n", self.pos + _CHUNK_CHARS)
            stop = len(self.body) if stop < 0 else stop
            lines, start, self.pos = _KEPT.findall(self.body, self.pos, stop), self.pos, stop + 1
            if lines:
                self.buffer, self.buffer_first = lines, self.first
                self.regions.append((self.first, start))
                return True
        return False

    def chunks(self, count, what, form):
        """Yield (index of the first line, lines) over the next count lines, a region at a time."""
        end = self.first + count
        while self.first < end:
            if self.first == self.buffer_first + len(self.buffer) and not self._refill():
                last = self.line_number(self.first - 1) if self.first else 0
                raise MeshFileError(self.name, f"line {last}: the file ends after {count - (end - self.first)} of "
                                               f"{count} {what} lines {form}: {TRUNCATED}")
            a = self.first - self.buffer_first
            lines = self.buffer[a:a + end - self.first]
            start, self.first = self.first, self.first + len(lines)
            yield start, lines

    def take(self, count, min_tokens, what, form, raw=False):
        """The next count lines (a few: headers, labels) split into tokens (or raw text), each with at least
        min_tokens tokens."""
        out = []
        for start, lines in self.chunks(count, what, form):
            rows = self.split(start, lines, min_tokens, what, form)
            out += lines if raw else rows
        return out

    def bad_line(self, k, line, what, form):
        self.fail(k, f"expected a {what} line {form}, found {quoted(line.strip())}; {_CORRUPT}")

    def split(self, start, lines, min_tokens, what, form) -> list[list[str]]:
        """The token lists of lines (from kept line start), each with at least min_tokens tokens."""
        rows = [line.split() for line in lines]
        short = next((k for k, r in enumerate(rows) if len(r) < min_tokens), None)
        if short is not None:
            self.bad_line(start + short, lines[short], what, form)
        return rows

    def numbers(self, start, tokens, width, dtype, what) -> np.ndarray:
        """Tokens of the lines from kept line start (``width`` a line, or a list of widths) as a dtype array;
        names the line of one that is not a number of that kind."""
        out = to_numbers(tokens, dtype)
        if out is None:
            k = first_bad(tokens, dtype)
            row = k // width if isinstance(width, int) else int(np.searchsorted(np.cumsum(width), k, "right"))
            self.fail(start + row, f"{what} {quoted(tokens[k])} is not {kind_of(dtype)}; {_CORRUPT}")
        return out

    def table(self, count, width, what, form):
        """Yield (index of the first line, id tokens, value tokens row by row) over the next count lines of
        'id values...' with width - 1 values each (tokens beyond them are ignored)."""
        for start, lines in self.chunks(count, what, form):
            tokens = _grid(lines, width)
            if tokens is None:  # irregular lines: one by one
                rows = self.split(start, lines, width, what, form)
                yield start, [r[0] for r in rows], [x for r in rows for x in r[1:width]]
            else:
                ids = tokens[::width]
                del tokens[::width]
                yield start, ids, tokens

    def nodes(self, count) -> tuple[np.ndarray, np.ndarray]:
        """Node ids and coordinates (n,3) of count 'id x y z' lines."""
        ids, xyz = [], []
        for start, id_tokens, values in self.table(count, 4, "node", "'id x y z'"):
            ids.append(self.numbers(start, id_tokens, 1, np.int64, "node id"))
            xyz.append(self.numbers(start, values, 3, np.float64, "node coordinate"))
        return _joined(ids, np.int64), _joined(xyz, np.float64).reshape(-1, 3)

    def cells(self, count) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell ids, offsets (count+1) and node-id references of count 'id material type nodes...' lines."""
        ids, sizes, refs = [], [], []
        for start, lines in self.chunks(count, "cell", "'id material type nodes...'"):
            id_tokens, size, ref_tokens = _uniform_cells(lines) or self.cell_rows(start, lines)
            ids.append(self.numbers(start, id_tokens, 1, np.int64, "cell id"))
            refs.append(self.numbers(start, ref_tokens, size, np.int64, "cell node id"))
            sizes.append(np.full(len(lines), size, np.int64) if isinstance(size, int) else np.array(size, np.int64))
        offsets = np.concatenate([[0], np.cumsum(_joined(sizes, np.int64))]).astype(np.int64)
        return _joined(ids, np.int64), offsets, _joined(refs, np.int64)

    def cell_rows(self, start, lines):
        """(id tokens, nodes per cell, node-id tokens) of cell lines, one by one (tri and quad mixed)."""
        rows = self.split(start, lines, 4, "cell", "'id material type nodes...'")
        size = [_CELL_SIZES.get(r[2].lower(), 0) for r in rows]
        for k, (r, n) in enumerate(zip(rows, size)):
            if not n or len(r) != 3 + n:
                self.fail(start + k, f"cell type {quoted(r[2])} with {len(r) - 3} nodes is not a tri or quad "
                                     "surface cell; export the surface only")
        return [r[0] for r in rows], size, [x for r in rows for x in r[3:]]

    def unique(self, ids, kind, start):
        """Refuse an id that appears twice (ids of the lines from kept line start)."""
        unique, first = np.unique(ids, return_index=True)
        if len(unique) != len(ids):
            dup = np.setdiff1d(np.arange(len(ids)), first)[0]
            self.fail(start + dup, f"{kind} id {ids[dup]} appears twice; ids must be unique; {_CORRUPT}")

    def rows_of(self, ids, refs, missing) -> np.ndarray:
        """The row of each referenced id (ids need not start at 0 or 1, nor be sorted); missing(k) gives the
        line index and message for the first reference k that no id matches."""
        order = np.argsort(ids)
        pos = np.clip(np.searchsorted(ids, refs, sorter=order), 0, max(len(ids) - 1, 0))
        found = ids[order][pos] == refs if len(ids) else np.zeros(len(refs), bool)
        if not found.all():
            k, message = missing(int(np.flatnonzero(~found)[0]))
            self.fail(k, f"{message}; {_CORRUPT}")
        return order[pos]

    def data_block(self, nvalues, ids, kind) -> dict[str, np.ndarray]:
        """A UCD data block: 'ncomp size...', ncomp label lines 'name, unit', then 'id values...' lines."""
        if nvalues == 0:
            return {}
        head_at = self.first
        head = self.take(1, 1, f"{kind}-data header", "'ncomp sizes...'")[0]
        ncomp = self.count(head_at, head[0], f"{kind}-data component count")
        sizes = [self.count(head_at, x, f"{kind}-data component size", 1, nvalues) for x in head[1:1 + ncomp]]
        if len(sizes) != ncomp or sum(sizes) != nvalues:
            self.fail(head_at, f"{kind}-data sizes {quoted(' '.join(head[1:1 + ncomp]))} do not add up to {nvalues} "
                               f"values; {_CORRUPT}")
        labels = [raw.split(",")[0].strip() for raw in self.take(ncomp, 1, f"{kind}-data label", "'name, unit'",
                                                                 raw=True)]
        start, refs, values = self.first, [], []
        for a, id_tokens, value_tokens in self.table(len(ids), 1 + nvalues, f"{kind}-data", "'id values...'"):
            refs.append(self.numbers(a, id_tokens, 1, np.int64, f"{kind}-data id"))
            values.append(self.numbers(a, value_tokens, nvalues, np.float64, f"{kind}-data value"))
        refs = _joined(refs, np.int64)
        self.unique(refs, f"{kind}-data", start)
        rows = self.rows_of(ids, refs, lambda k: (start + k, f"{kind} id {refs[k]} is not defined"))
        table = np.empty((len(ids), nvalues))
        table[rows] = _joined(values, np.float64).reshape(-1, nvalues)
        ends = np.cumsum([0] + sizes)
        return {label: table[:, a] if b == a + 1 else table[:, a:b] for label, a, b in zip(labels, ends, ends[1:])}


def _joined(parts, dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype)


def _grid(lines: list[str], width: int) -> list[str] | None:
    """The tokens of lines as one flat list when every line has exactly ``width`` tokens, else None: one split of
    the lines joined with a separator token (NUL, which the lines must not hold) that shows where each line ends."""
    tokens = f" {_SEP} ".join(lines).split()
    n = len(lines)
    if (len(tokens) != (width + 1) * n - 1 or tokens.count(_SEP) != n - 1
            or tokens[width::width + 1].count(_SEP) != n - 1):
        return None
    del tokens[width::width + 1]
    return tokens


def _uniform_cells(lines: list[str]):
    """(id tokens, nodes per cell, node-id tokens) when the lines are all triangles or all quads with no extra
    tokens, else None."""
    for size in (3, 4):
        tokens = _grid(lines, 3 + size)
        if tokens is not None:
            if {t.lower() for t in set(tokens[2::3 + size])} != {("tri", "quad")[size - 3]}:
                return None
            del tokens[1::3 + size]  # material
            del tokens[1::2 + size]  # type
            ids = tokens[::1 + size]
            del tokens[::1 + size]
            return ids, size, tokens
    return None


def read_tomtec_zip(path) -> TomtecSequence:
    """Read a TomTec `*.UCD.data.zip`: the `*_header.txt` and the `*_NN.ucd` frames (sorted by NN). Members are
    inflated with a ceiling (MEMBER_CAP each, TOTAL_CAP together) and never written to disk.

    Every frame must have the first frame's node ids and triangles; its vertices are put in the first
    frame's order.

    Parameters
    ----------
    path : str or Path
        The zip.

    Returns
    -------
    TomtecSequence

    Raises
    ------
    MeshFileError
        A zip that cannot be read (corrupt, encrypted, an unknown compression, a member beyond the
        ceiling); not exactly one header; no frames, or two with one number; a frame or timestamp count
        that disagrees with the frames; frames of different topologies; a malformed frame or header
        number.
    OSError
        The file cannot be opened.

    Examples
    --------
    >>> import tempfile, zipfile
    >>> from pathlib import Path
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "subject.UCD.data.zip"
    >>> tetrahedron = ["4 4 0 0 0", "1 0 0 0", "2 10 0 0", "3 0 10 0", "4 0 0 10",
    ...                "1 0 tri 1 3 2", "2 0 tri 1 2 4", "3 0 tri 1 4 3", "4 0 tri 2 3 4"]
    >>> with zipfile.ZipFile(path, "w") as z:
    ...     z.writestr("subject_header.txt", "# Timestamps\\n0\\n40\\n")
    ...     for k in (0, 1):
    ...         z.writestr(f"subject_{k:02d}.ucd", "\\n".join(tetrahedron) + "\\n")
    >>> sequence = read_tomtec_zip(path)
    >>> sequence.frames_mm.shape, sequence.faces.shape, sequence.times_ms.tolist()
    ((2, 4, 3), (4, 3), [0.0, 40.0])
    >>> tmp.cleanup()
    """
    path = Path(path)
    with open(path, "rb") as f, _open_zip(f, path.name) as z:  # OSError for a path that cannot be opened
        infos = [i for i in z.infolist() if not i.is_dir()]
        headers = [i for i in infos if i.filename.lower().endswith("_header.txt")]
        if len(headers) != 1:
            raise MeshFileError(path.name, f"holds {len(headers)} '*_header.txt' files, expected one; "
                                           "pass the zip exactly as TomTec exported it")
        budget = [TOTAL_CAP]
        header, times = _header(_member(z, headers[0], path.name, budget).decode("latin-1"),
                                _source(path.name, headers[0]))
        frames = _frames(infos, path.name)
        meshes = [_parse(_member(z, i, path.name, budget), _source(path.name, i), path) for i in frames]
    if not meshes:
        raise MeshFileError(path.name, "holds no '*_NN.ucd' frame files; pass a TomTec UCD export")
    announced = _number(header, "Number of frames", path.name)
    if announced is not None and announced != len(meshes):
        raise MeshFileError(path.name, f"the header announces {announced:g} frames but the zip holds {len(meshes)} "
                                       "'*_NN.ucd' files; re-export the sequence")
    if len(times) != len(meshes):
        raise MeshFileError(path.name, f"the header lists {len(times)} timestamps for {len(meshes)} frames; "
                                       "re-export the sequence")
    (first, ids0), frame_names = meshes[0], tuple(i.filename for i in frames)
    coords = []
    for (mesh, ids), info in zip(meshes, frames):
        fname = _source(path.name, info)
        if len(ids) != len(ids0) or set(ids.tolist()) != set(ids0.tolist()):
            raise MeshFileError(fname, f"has other node ids than {frame_names[0]}; every frame "
                                       "of a sequence must share one topology; re-export it")
        order = np.argsort(ids)
        rows = order[np.searchsorted(ids, ids0, sorter=order)]  # frame k's row of each frame-0 vertex
        inverse = np.empty_like(rows)
        inverse[rows] = np.arange(len(rows))
        if not np.array_equal(inverse[mesh.faces], first.faces):
            raise MeshFileError(fname, f"has other triangles than {frame_names[0]}; every frame "
                                       "of a sequence must share one topology; re-export it")
        coords.append(mesh.vertices_mm[rows])
    rr = _number(header, "Average RR Duration", path.name)
    return TomtecSequence(first.faces, np.stack(coords), times, rr,
                          _number(header, "Enddiastole time", path.name),
                          _number(header, "Endsystole time", path.name), header, frame_names)


def _source(name: str, info: zipfile.ZipInfo) -> str:
    """'zip/member' for messages (a very long member name is cut)."""
    member = info.filename if len(info.filename) <= 100 else info.filename[:100] + "..."
    return f"{name}/{member}"


def _size(n: int) -> str:
    return f"{n >> 20} MiB" if n >= 1 << 20 else f"{n} bytes"


def _why(error: BaseException) -> str:
    return quoted(str(error) or type(error).__name__)


def _open_zip(f, name: str) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(f)
    except _ZIP_ERRORS as e:
        raise MeshFileError(name, f"is not a readable zip file ({_why(e)}): it is truncated or corrupt; pass the "
                                  "'*.UCD.data.zip' exactly as TomTec exported it") from None


def _member(z: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, budget: list[int]) -> bytes:
    """A member's bytes, inflated as a stream up to a ceiling (the sizes the zip declares are not trusted);
    budget[0] is what all members may still inflate to together."""
    source = _source(name, info)
    if info.flag_bits & 0x1:
        raise MeshFileError(source, "is encrypted; export the sequence without a password")
    if info.compress_type not in _METHODS:
        raise MeshFileError(source, f"uses zip compression method {info.compress_type}, which cannot be read; "
                                    "re-zip it with the usual (deflate) compression")
    cap = min(MEMBER_CAP, budget[0])
    try:
        with z.open(info) as member:
            data = member.read(cap + 1)
    except _ZIP_ERRORS as e:
        raise MeshFileError(source, f"cannot be read from the zip ({_why(e)}): the zip is truncated or corrupt; "
                                    "re-export it") from None
    if len(data) > cap:
        limit = (f"{_size(MEMBER_CAP)}, far more than any frame" if cap == MEMBER_CAP else
                 f"what is left of the {_size(TOTAL_CAP)} that all members may inflate to together")
        raise MeshFileError(source, f"inflates to more than {limit}: the zip is corrupt (or a zip bomb); re-export it")
    budget[0] -= len(data)
    return data


def _frames(infos, name: str) -> list[zipfile.ZipInfo]:
    """The '*_NN.ucd' members sorted by NN (compared as numbers of any length); two members with one NN are refused."""
    numbered = []
    for info in infos:
        if m := _FRAME.search(info.filename):
            digits = m[1].lstrip("0") or "0"
            numbered.append(((len(digits), digits), info))
    numbered.sort(key=lambda item: (item[0], item[1].filename))
    for (a, x), (b, y) in itertools.pairwise(numbered):
        if a == b:
            raise MeshFileError(name, f"holds two frames numbered {quoted(a[1])}: {quoted(x.filename)} and "
                                      f"{quoted(y.filename)}; pass the zip exactly as TomTec exported it")
    return [info for _, info in numbered]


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
                times.append(math.nan)
            if not math.isfinite(times[-1]):
                raise MeshFileError(name, f"line {i}: timestamp {quoted(line.strip())} is not a finite number; "
                                          "re-export it")
        else:
            key, _, value = line.partition("\t") if "\t" in line else line.rstrip().rpartition(" ")
            header[key.strip()] = value.strip()
    return header, np.array(times, dtype=np.float64)


def _number(header, key, name) -> float | None:
    """A numeric header property, looked up case-insensitively; None if absent."""
    value = next((v for k, v in header.items() if k.lower() == key.lower()), None)
    try:  # the first token: TomTec's OBJ headers write the unit after the number ('154.484<TAB><TAB>ms')
        number = None if value in (None, "") else float(value.split()[0])
    except ValueError:
        number = math.nan
    if number is not None and not math.isfinite(number):
        raise MeshFileError(name, f"header property '{key}' is {quoted(value)}, not a finite number; re-export it")
    return number


def write_ucd(path, vertices_mm, faces) -> None:
    """Write a triangulated surface (mm) as AVS UCD ASCII, laid out like a TomTec frame.

    A count line ``n m 0 0 0``, node lines ``id x y z`` with 0-based ids, then cell lines
    ``id 1 tri a b c``; no data blocks.

    Parameters and errors as :func:`.obj.write_obj` (17 significant digits).
    """
    vertices, faces = checked_cells(vertices_mm, faces, 3, "faces")
    with open(output_path(path), "w", encoding="ascii") as f:
        f.write(f"{len(vertices)} {len(faces)} 0 0 0\n")
        np.savetxt(f, np.column_stack([np.arange(len(vertices)), vertices]), fmt="%d %.17g %.17g %.17g")
        np.savetxt(f, np.column_stack([np.arange(len(faces)), faces]), fmt="%d 1 tri %d %d %d")
