#!/usr/bin/env python3
"""Fuzz the mesh readers: every mutated file must read, or be refused with the project's error.

    python tools/fuzz_readers.py --count 20000 --seed 1      # a long run, spread over all formats
    python tools/fuzz_readers.py --count 500 --formats obj,ply_ascii
    python tools/fuzz_readers.py --replay ply_ascii:1:123    # read one generated file again, in this process

Each format starts from small valid files (a 10 mm cube of quads and triangles with point and cell data, written
with the project's writers or by hand; a TomTec zip of a header and two frames). File ``i`` of a format gets its
own generator, ``numpy.random.default_rng([seed, format number, i])``, which picks a seed file and one or more
mutations: byte flips, truncation, duplicated / removed / swapped lines, numbers replaced by hostile values
(1e20, 2**64, 1e400, -1, NaN, inf, text), header counts changed (x 1e12, -1, 0, +1), inserted garbage; for zips
also a member mutated and re-zipped, members renamed, the raw zip bytes flipped or truncated, the compression
method patched to an unknown value, the encryption flag set, and a member replaced by a zip bomb.

All files are read in ONE worker process (this script with ``--worker``) under a memory cap (RLIMIT_AS, 2 GiB)
and a per-file alarm (15 s); neither exists on Windows, where the parent's watchdog still stops a worker that
goes silent. Per file the worker reports OK, refused (an RVParcellationError with a one-line message), or an
offender: another exception (type, message, traceback), a hang, MemoryError, or a message that is not one
short line, with the format, seed, index and mutations that reproduce it. The offending files are kept. A file
whose bytes equal an earlier one of its format (each kind of zip bomb is built once, and short files recur) gets
that file's verdict without being read again: the readers are deterministic.

The test suite runs the same engine (tests/test_fuzz_readers.py imports this file).
"""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import queue
import re
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HANG_SECONDS = 15
MEMORY_CAP = 2 << 30
MAX_MESSAGE = 1000  # a longer refusal (or one on several lines) is an offender: messages quote at most 100
# characters of a value, which repr() may escape to 400 (\x00), and a message may quote two values

# --- seed files --------------------------------------------------------------------------------------------

CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]) * 10.0 + 0.1
QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
TRIS = np.stack([QUADS[:, [0, 1, 2]], QUADS[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
MIXED = [list(q) for q in QUADS[:3]] + TRIS[6:].tolist()  # 3 quads and 6 triangles: a closed cube


def _be(values, code: str) -> bytes:
    return np.asarray(values, dtype=">" + code).tobytes()


def _written(write, *args, **kwargs) -> bytes:
    """The bytes a project writer produces (written to a temporary folder)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "seed"
        write(path, *args, **kwargs)
        return path.read_bytes()


def _vtk_ascii() -> list[bytes]:
    from rv_parcellation.core.io import write_vtk_polydata
    rng = np.random.default_rng(0)
    data = _written(write_vtk_polydata, CUBE, TRIS, {"distance mm": rng.random(8), "label": np.arange(8) % 3,
                                                     "frame": rng.random((8, 3))}, {"region": np.arange(12) % 4})
    extra = ("NORMALS n float\n" + "0 0 1\n" * 12 + "LOOKUP_TABLE lut 2\n0 0 0 1\n1 1 1 1\n"
             + "COLOR_SCALARS c 3\n" + "0.5 0.5 0.5\n" * 12 + "TEXTURE_COORDINATES t 2 float\n" + "0 1\n" * 12
             + "METADATA\nINFORMATION 0\n\n")
    return [data + extra.encode()]


def _vtk_binary_51() -> list[bytes]:
    offsets = np.concatenate([[0], np.cumsum([len(f) for f in MIXED])])
    conn = [i for f in MIXED for i in f]
    return [b"# vtk DataFile Version 5.1\nvtk output\nBINARY\nDATASET POLYDATA\nPOINTS 8 float\n" + _be(CUBE, "f4")
            + b"\nMETADATA\nINFORMATION 1\nNAME L2_NORM_RANGE LOCATION vtkDataArray\nDATA 2 0 1\n\n"
            + f"POLYGONS {len(offsets)} {len(conn)}\nOFFSETS vtktypeint64\n".encode() + _be(offsets, "i8")
            + b"\nCONNECTIVITY vtktypeint64\n" + _be(conn, "i8")
            + b"\nPOINT_DATA 8\nSCALARS weight double 1\nLOOKUP_TABLE default\n" + _be(np.arange(8) / 8, "f8")
            + f"\nCELL_DATA {len(MIXED)}\nFIELD FieldData 1\nregion 1 {len(MIXED)} int\n".encode()
            + _be(np.arange(len(MIXED)), "i4") + b"\n"]


def _vtk_binary_4x() -> list[bytes]:
    strip = QUADS[5][[0, 1, 3, 2]]
    polys = np.column_stack([np.full(5, 4), QUADS[:5]])
    return [b"# vtk DataFile Version 4.2\nhand made\nBINARY\nDATASET POLYDATA\nPOINTS 8 float\n" + _be(CUBE, "f4")
            + b"\nVERTICES 1 2\n" + _be([1, 0], "i4") + b"\nPOLYGONS 5 25\n" + _be(polys, "i4")
            + b"\nTRIANGLE_STRIPS 1 5\n" + _be([4, *strip], "i4")
            + b"\nPOINT_DATA 8\nSCALARS weight double 1\nLOOKUP_TABLE default\n" + _be(np.arange(8) / 8, "f8")
            + b"\nNORMALS n float\n" + _be(np.tile([0, 0, 1], 8), "f4")
            + b"\nCOLOR_SCALARS c 4\n" + _be(np.arange(32) % 256, "u1")
            + b"\nLOOKUP_TABLE lut 2\n" + _be(np.arange(8), "u1")
            + b"\nCELL_DATA 7\nFIELD FieldData 3\nface%20id 1 7 int\n" + _be([99, 0, 1, 2, 3, 4, 5], "i4")
            + b"\nNULL_ARRAY\nnormal 3 7 double\n" + _be(np.zeros(21), "f8") + b"\n"]


def _obj() -> list[bytes]:
    from rv_parcellation.core.io import write_obj
    forms = ["{}", "{}/1", "{}//1", "{}/1/1"]
    lines = ["# cube", "mtllib c.mtl", "o cube"] + [f"v {x} {y} {z}" for x, y, z in CUBE] + ["vt 0 0", "vn 0 0 1"]
    lines += ["g side", "usemtl m", "s off", "l 1 2"]
    for k, face in enumerate(MIXED):  # 1-based and negative indices, in every v/vt/vn form
        idx = np.array(face) + 1 if k % 2 else np.array(face) - 8
        lines.append("f " + " ".join(forms[k % 4].format(i) for i in idx))
    return [_written(write_obj, CUBE, TRIS), ("\n".join(lines) + "\n").encode()]


def _ply(fmt: str) -> bytes:
    """The cube with float x,y,z plus uchar/float vertex properties, quads and triangles (ushort counts, uint
    indices) with an int flag, and a trailing 'edge' element."""
    head = (f"ply\nformat {fmt} 1.0\ncomment hand made\nobj_info none\nelement vertex 8\nproperty float x\n"
            "property float y\nproperty float z\nproperty uchar red\nproperty float quality\n"
            f"element face {len(MIXED)}\nproperty list ushort uint vertex_indices\nproperty int flag\n"
            "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n").encode()
    if fmt == "ascii":
        body = "".join(f"{x} {y} {z} {10 * i} {i / 2}\n" for i, (x, y, z) in enumerate(CUBE.astype(np.float32)))
        body += "".join(f"{len(f)} {' '.join(map(str, f))} {k}\n" for k, f in enumerate(MIXED)) + "0 1\n"
        return head + body.encode()
    body = b"".join(struct.pack("<fffBf", *p, 10 * i, i / 2) for i, p in enumerate(CUBE))
    body += b"".join(struct.pack(f"<H{len(f)}Ii", len(f), *f, k) for k, f in enumerate(MIXED))
    return head + body + struct.pack("<ii", 0, 1)


def _ply_ascii() -> list[bytes]:
    from rv_parcellation.core.io import write_ply
    return [_ply("ascii"), _written(write_ply, CUBE, TRIS, binary=False)]


def _ply_binary() -> list[bytes]:
    from rv_parcellation.core.io import write_ply
    return [_ply("binary_little_endian"), _written(write_ply, CUBE, TRIS, binary=True)]


def _stl_ascii() -> list[bytes]:
    facets = "".join("facet normal 0 0 0\n outer loop\n" + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in CUBE[t])
                     + " endloop\nendfacet\n" for t in TRIS)
    return [f"solid cube\n{facets}endsolid cube\n".encode()]


def _stl_binary() -> list[bytes]:
    rows = b"".join(struct.pack("<3f", 0, 0, 0) + CUBE[t].astype("<f4").tobytes() + b"\0\0" for t in TRIS)
    return [b"solid cube, exported by a CAD tool".ljust(80, b" ") + struct.pack("<I", len(TRIS)) + rows]


def ucd_text(ids, faces, shift: float = 0.0, newline: str = "\r\n") -> str:
    """A TomTec-style UCD of the cube: node i has id ids[i]; a comment, tabs, node and cell data blocks."""
    cells = [f"{k + 7} 1 {'tri' if len(f) == 3 else 'quad'} {' '.join(str(ids[i]) for i in f)}"
             for k, f in enumerate(faces)]
    rows = ["# a comment", f"8 {len(faces)} 2 1 0"]
    rows += [f"{ids[r]}\t{CUBE[r, 0] + shift}\t{CUBE[r, 1]}\t{CUBE[r, 2]}" for r in range(8)] + cells
    rows += ["2 1 1", "wall_motion, mm", "region, none"] + [f"{ids[r]} {r * 0.25} {r % 3}" for r in range(8)[::-1]]
    rows += ["1 1", "area, mm2"] + [f"{k + 7} {k * 1.5}" for k in range(len(faces))]
    return newline.join(rows) + newline


def _ucd() -> list[bytes]:
    return [ucd_text(np.arange(8), TRIS).encode(), ucd_text(np.arange(8)[::-1] + 1, MIXED, newline="\n").encode()]


HEADER = ("# General\nNumber of frames\t2\nAverage RR Duration\t900\nEnddiastole time\t0\nEndsystole time\t290\n"
          "Heart rate\t66\n# Timestamps\n0\n300\n")


def tomtec_members(shift: float = 0.0) -> dict[str, bytes]:
    ids = np.arange(100, 108)
    return {"p_header.txt": HEADER.encode(), "p_00.ucd": ucd_text(ids, TRIS).encode(),
            "p_01.ucd": ucd_text(ids, TRIS, shift=0.5 + shift).encode()}


def zipped(members: dict[str, bytes], method=zipfile.ZIP_DEFLATED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buffer.getvalue()


def _tomtec() -> list[bytes]:
    return [zipped(tomtec_members()), zipped(tomtec_members(), zipfile.ZIP_STORED)]


FORMATS = {  # name: (file suffix, seed files)
    "vtk_ascii": (".vtk", _vtk_ascii), "vtk_binary_51": (".vtk", _vtk_binary_51),
    "vtk_binary_4x": (".vtk", _vtk_binary_4x), "obj": (".obj", _obj), "ply_ascii": (".ply", _ply_ascii),
    "ply_binary": (".ply", _ply_binary), "stl_ascii": (".stl", _stl_ascii), "stl_binary": (".stl", _stl_binary),
    "ucd": (".ucd", _ucd), "tomtec_zip": (".UCD.data.zip", _tomtec),
}

# --- mutations ---------------------------------------------------------------------------------------------

_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_INTEGER = re.compile(rb"(?<![\w.+-])\d{1,18}(?![\w.])")
HOSTILE = [b"1e20", b"-1e20", str(2**64).encode(), str(2**63).encode(), b"1e400", b"-1e400", b"-1", b"0", b"-0",
           b"nan", b"NaN", b"inf", b"-inf", b"x", b"", b"1.5", b"0x10", b"1e-400", b"9" * 30, b"9" * 5000,
           b"\x00", b"\xff\xfe", b"+", b"-", b"1_0", b"--1", b"1e", b"e5"]


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _flip(data, rng):
    if not data:
        return data, "flip (empty)"
    out = bytearray(data)
    where = sorted(int(x) for x in rng.integers(0, len(out), int(rng.integers(1, 9))))
    for i in where:
        out[i] = int(rng.integers(0, 256))
    return bytes(out), f"flip bytes at {where}"


def _truncate(data, rng):
    cut = int(rng.integers(0, len(data) + 1))
    return data[:cut], f"truncate at {cut}"


def _line_op(data, rng):
    lines = _lines(data)
    i, j = (int(x) for x in rng.integers(0, len(lines), 2))
    op = ("duplicate", "remove", "swap", "repeat x1000")[int(rng.integers(4))]
    if op == "duplicate":
        lines.insert(i, lines[i])
    elif op == "remove":
        del lines[i]
    elif op == "swap":
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines[i:i + 1] = [lines[i]] * 1000
    return b"\n".join(lines), f"{op} line {i + 1}" + (f" and {j + 1}" if op == "swap" else "")


def _number(data, rng):
    matches = list(_NUMBER.finditer(data))
    if not matches:
        return _garbage(data, rng)
    m = matches[int(rng.integers(len(matches)))]
    new = HOSTILE[int(rng.integers(len(HOSTILE)))]
    return data[:m.start()] + new + data[m.end():], f"number {m[0][:20]!r} at {m.start()} -> {new[:20]!r}"


def _count(data, rng):
    """Change an integer on a keyword line (VTK sections, PLY elements) or on one of the first lines (UCD)."""
    candidates, start = [], 0
    for k, line in enumerate(_lines(data)[:2000]):
        if k < 3 or line[:1].isalpha():
            candidates += [(start + m.start(), start + m.end()) for m in _INTEGER.finditer(line)]
        start += len(line) + 1
    if not candidates:
        return _number(data, rng)
    a, b = candidates[int(rng.integers(len(candidates)))]
    value = int(data[a:b])
    new = [value * 10**12, -1, 0, value + 1, value - 1, 2**63, 2**64, value * 1000][int(rng.integers(8))]
    return data[:a] + str(new).encode() + data[b:], f"count {value} at {a} -> {new}"


def _garbage(data, rng):
    n = int(rng.choice([1, 4, 17, 300, 5000]))
    text = rng.random() < 0.5
    junk = (bytes(rng.choice(list(b" 0123456789.-+eE\n\tabcxyz"), n)) if text
            else rng.integers(0, 256, n, dtype=np.uint8).tobytes())
    at = int(rng.integers(0, len(data) + 1))
    return data[:at] + junk + data[at:], f"insert {n} {'text' if text else 'random'} bytes at {at}"


def _block(data, rng):
    """Repeat or zero a random byte range."""
    if not data:
        return data, "block (empty)"
    a = int(rng.integers(0, len(data)))
    b = min(len(data), a + int(rng.integers(1, 200)))
    if rng.random() < 0.5:
        return data[:b] + data[a:b] * 50 + data[b:], f"repeat bytes {a}:{b} x50"
    return data[:a] + b"\0" * (b - a) + data[b:], f"zero bytes {a}:{b}"


BYTE_OPS = [_flip, _truncate, _line_op, _number, _number, _count, _count, _garbage, _block]


def mutate_bytes(data: bytes, rng) -> tuple[bytes, list[str]]:
    """One to three of the generic mutations."""
    steps = []
    for _ in range(int(rng.choice([1, 1, 1, 2, 3]))):
        data, what = BYTE_OPS[int(rng.integers(len(BYTE_OPS)))](data, rng)
        steps.append(what)
    return data, steps


def _headers(data: bytes, offsets: dict[bytes, int], patch) -> bytes:
    """Patch every local (PK\\3\\4) and central (PK\\1\\2) zip header; offsets: signature -> field offset."""
    out = bytearray(data)
    for signature, offset in offsets.items():
        i = out.find(signature)
        while 0 <= i <= len(out) - offset - 2:
            patch(out, i + offset)
            i = out.find(signature, i + 4)
    return bytes(out)


def _zip_method(data, rng):
    value = int(rng.choice([1, 6, 9, 13, 97, 99, 0xFFFF]))
    which = {b"PK\x03\x04": 8, b"PK\x01\x02": 10}
    if rng.random() < 0.3:  # only one of the two headers
        which = dict([list(which.items())[int(rng.integers(2))]])

    def patch(out, at):
        out[at:at + 2] = struct.pack("<H", value)
    return _headers(data, which, patch), [f"compression method -> {value} in {sorted(k.hex() for k in which)}"]


def _zip_encrypt(data, rng):
    def patch(out, at):
        out[at] |= 1
    return _headers(data, {b"PK\x03\x04": 6, b"PK\x01\x02": 8}, patch), ["encryption flag set"]


def _zip_member(data, rng):
    members = tomtec_members(float(rng.integers(0, 3)))
    name = list(members)[int(rng.integers(len(members)))]
    members[name], steps = mutate_bytes(members[name], rng)
    return zipped(members), [f"member {name}: " + "; ".join(steps)]


def _zip_rename(data, rng):
    members = tomtec_members()
    name = list(members)[int(rng.integers(len(members)))]
    new = [name.upper(), "p_1.ucd", "p_00.ucd", "x/p_02.ucd", "../../p_03.ucd", "p_" + "9" * 40 + ".ucd",
           "q_header.txt", "p_0x.ucd", name + "/", "é_00.ucd", "p_00.UCD"][int(rng.integers(11))]
    members[new] = members.pop(name) if new != name else members[name]
    return zipped(members), [f"rename {name} -> {new}"]


_BOMBS: dict[str, bytes] = {}


def _bomb_member(kind: str) -> bytes:
    """A zip whose frame 01 inflates far beyond any frame (built once per process, streamed: no 200 MB buffer)."""
    if kind not in _BOMBS:
        chunk = {"zeros": b"\0" * (1 << 20), "newlines": b"\n" * (1 << 20), "spaces": b" " * (1 << 20)}[kind]
        size = {"zeros": 200, "newlines": 100, "spaces": 63}[kind]  # MiB; 'spaces' stays under the 64 MiB cap
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
            members = tomtec_members()
            for name in ("p_header.txt", "p_00.ucd"):
                z.writestr(name, members[name])
            with z.open("p_01.ucd", "w", force_zip64=True) as f:
                f.write(members["p_01.ucd"])
                for _ in range(size):
                    f.write(chunk)
        _BOMBS[kind] = buffer.getvalue()
    return _BOMBS[kind]


def _zip_bomb(data, rng):
    kind = ("zeros", "newlines", "spaces")[int(rng.integers(3))]
    return _bomb_member(kind), [f"frame p_01.ucd replaced by a {kind} bomb"]


def _zip_raw(data, rng):
    return mutate_bytes(data, rng)


ZIP_OPS = [(_zip_member, 45), (_zip_raw, 30), (_zip_rename, 8), (_zip_method, 7), (_zip_encrypt, 5), (_zip_bomb, 5)]


def mutate(fmt: str, seed_files: list[bytes], rng) -> tuple[bytes, list[str]]:
    """A mutated file of a format: a seed file picked by rng, then its mutations (described)."""
    k = int(rng.integers(len(seed_files)))
    if fmt != "tomtec_zip":
        data, steps = mutate_bytes(seed_files[k], rng)
        return data, [f"seed {k}"] + steps
    weights = np.array([w for _, w in ZIP_OPS], float)
    op = ZIP_OPS[int(rng.choice(len(ZIP_OPS), p=weights / weights.sum()))][0]
    data, steps = op(seed_files[k], rng)
    return data, [f"seed {k}"] + steps


def file_rng(seed: int, fmt: str, index: int):
    return np.random.default_rng([seed, list(FORMATS).index(fmt), index])


# --- the worker --------------------------------------------------------------------------------------------

class Hang(BaseException):
    """Raised by the per-file alarm (a BaseException, so no reader's except clause catches it)."""


def _limit(memory: int) -> bool:
    """Cap the address space; False where the resource module is missing (Windows)."""
    try:
        import resource
    except ImportError:
        return False
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = memory if hard == resource.RLIM_INFINITY else min(memory, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    return True


def _alarm(seconds: float) -> None:
    import signal
    if hasattr(signal, "setitimer"):
        signal.setitimer(signal.ITIMER_REAL, seconds)


def _on_alarm(signum, frame):
    raise Hang()


def _peak_rss() -> int:
    """The worker's peak resident memory in bytes (0 where unknown)."""
    try:
        import resource
    except ImportError:
        return 0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024


def read_one(fmt: str, path: Path, hang: float) -> dict:
    """Read one file; its status ('ok', 'refused', 'offender'), message (and traceback) and seconds."""
    from rv_parcellation.core.errors import RVParcellationError
    from rv_parcellation.core.io import read_mesh, read_tomtec_zip
    reader = read_tomtec_zip if fmt == "tomtec_zip" else read_mesh
    start = time.perf_counter()
    out = {"status": "ok"}
    _alarm(hang)
    try:
        reader(path)
    except Hang:
        out = {"status": "offender", "error": f"hang: still reading after {hang:g} s"}
    except RVParcellationError as e:
        message = str(e)
        out = {"status": "refused", "error": message}
        if "\n" in message or len(message) > MAX_MESSAGE:
            out = {"status": "offender", "error": f"refusal of {len(message)} characters (not one short line): "
                                                  f"{message[:300]!r}"}
    except BaseException as e:  # everything else is what the fuzzer looks for
        if isinstance(e, KeyboardInterrupt):
            raise
        out = {"status": "offender", "error": f"{type(e).__name__}: {str(e)[:500]}",
               "traceback": traceback.format_exc(limit=12)}
    finally:
        _alarm(0)
    out["seconds"] = time.perf_counter() - start
    return out


def worker(job: dict, emit) -> None:
    """Generate and read the files of a job; emit(record) per file, then a final record with the peak RSS.

    The worker process caps its own address space at ``job["memory"]`` bytes and takes SIGALRM; a job with
    ``"memory": None`` (run inside another process, a test's) caps nothing and puts SIGALRM's handler back.
    """
    import signal
    capped = job["memory"] is not None and _limit(job["memory"])
    previous = signal.signal(signal.SIGALRM, _on_alarm) if hasattr(signal, "SIGALRM") else None
    try:
        _read_mutations(job, emit)
    finally:
        if previous is not None and job["memory"] is None:
            signal.signal(signal.SIGALRM, previous)
    emit({"done": True, "peak_rss": _peak_rss(), "memory_capped": capped})


def _read_mutations(job: dict, emit) -> None:
    """The files of a job, generated and read (or given the verdict of identical bytes read before)."""
    folder = Path(job["folder"])
    verdicts: dict[tuple[str, bytes], dict] = {}  # (format, digest of the bytes): what reading them gave
    for fmt, count in job["counts"].items():
        suffix, seeds = FORMATS[fmt]
        seed_files = seeds()
        for index in range(count):
            data, steps = mutate(fmt, seed_files, file_rng(job["seed"], fmt, index))
            record = {"format": fmt, "index": index, "mutation": steps, "size": len(data)}
            seen = (fmt, hashlib.sha256(data).digest())
            if seen in verdicts:  # the same bytes again (a zip bomb is built once): the readers are deterministic
                emit({**record, **verdicts[seen], "repeat": True})
                continue
            path = folder / f"{fmt}_{index}{suffix}"
            path.write_bytes(data)
            record.update(read_one(fmt, path, job["hang"]))
            if record["status"] == "offender":
                record["path"] = str(path)
            else:
                path.unlink()
                verdicts[seen] = {k: record[k] for k in ("status", "error", "seconds") if k in record}
            emit(record)


def _worker_main() -> None:
    job = json.loads(sys.stdin.read())
    out = sys.stdout

    def emit(record):
        out.write(json.dumps(record) + "\n")
        out.flush()
    worker(job, emit)


# --- the parent: run a worker, gather its reports ----------------------------------------------------------

@dataclass
class FormatStats:
    files: int = 0
    ok: int = 0
    refused: int = 0
    offenders: int = 0
    slowest: float = 0.0
    slowest_file: str = ""


@dataclass
class Summary:
    seed: int
    stats: dict[str, FormatStats] = field(default_factory=dict)
    offenders: list[dict] = field(default_factory=list)
    peak_rss: int = 0
    memory_capped: bool = False
    seconds: float = 0.0
    repeats: int = 0  # files identical to an earlier one of their format, given its verdict without a reading

    @property
    def files(self) -> int:
        return sum(s.files for s in self.stats.values())

    def add(self, record: dict) -> None:
        s = self.stats.setdefault(record["format"], FormatStats())
        s.files += 1
        self.repeats += bool(record.get("repeat"))
        key = record["status"] if record["status"] in ("ok", "refused") else "offenders"
        setattr(s, key, getattr(s, key) + 1)
        if record["seconds"] > s.slowest:
            s.slowest, s.slowest_file = record["seconds"], f"{record['format']}:{self.seed}:{record['index']}"
        if record["status"] == "offender":
            self.offenders.append(record)

    def report(self) -> str:
        columns = ("format", "files", "ok", "refused", "offenders", "slowest s")
        lines = ["{:15s} {:>6s} {:>6s} {:>8s} {:>9s} {:>9s}  slowest file".format(*columns)]
        for fmt, s in self.stats.items():
            lines.append(f"{fmt:15s} {s.files:6d} {s.ok:6d} {s.refused:8d} {s.offenders:9d} {s.slowest:9.3f}  "
                         f"{s.slowest_file}")
        cap = "" if self.memory_capped else " (no memory cap on this platform)"
        lines.append(f"{self.files} files in {self.seconds:.1f} s; worker peak RSS {self.peak_rss / 2**20:.0f} MiB"
                     f"{cap}; {len(self.offenders)} offenders; {self.repeats} files identical to an earlier one "
                     "not read again")
        if self.peak_rss > MEMORY_CAP:
            lines.append(f"FLAG: the worker's peak RSS is over {MEMORY_CAP >> 30} GiB")
        for r in self.offenders:
            lines.append(f"OFFENDER {r['format']}:{self.seed}:{r['index']} ({'; '.join(r['mutation'])}): {r['error']}")
            if r.get("traceback"):
                lines.append("    " + r["traceback"].rstrip().replace("\n", "\n    "))
            if r.get("path"):
                lines.append(f"    file kept: {r['path']}; replay: python tools/fuzz_readers.py --replay "
                             f"{r['format']}:{self.seed}:{r['index']}")
        return "\n".join(lines)


def spread(count: int, formats) -> dict[str, int]:
    """count files over the formats, as evenly as possible."""
    formats = list(formats)
    return {f: count // len(formats) + (k < count % len(formats)) for k, f in enumerate(formats)}


def run(count: int, seed: int, folder, formats=None, hang: float = HANG_SECONDS, memory: int = MEMORY_CAP,
        echo=None) -> Summary:
    """Fuzz count files (spread over formats, default all) in one worker process; files go to folder.

    Parameters
    ----------
    count, seed : int
        How many files in all, and the run's seed (file i of a format uses ``file_rng(seed, format, i)``).
    folder : path
        Where the mutated files are written (offenders are kept there).
    formats : iterable of str, optional
        Names from FORMATS.
    hang, memory : float, int
        The per-file alarm (s) and the worker's address-space cap (bytes).
    echo : callable, optional
        Called with a progress line every 1000 files.
    """
    job = {"counts": spread(count, formats or FORMATS), "seed": seed, "folder": str(folder), "hang": hang,
           "memory": memory}
    summary, start = Summary(seed), time.perf_counter()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    proc.stdin.write(json.dumps(job))
    proc.stdin.close()
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout] + [lines.put(None)], daemon=True).start()
    done, last = False, None
    while True:
        try:
            line = lines.get(timeout=hang + 60)  # the watchdog: an alarm cannot stop a hang inside C code
        except queue.Empty:
            proc.kill()
            _lost(summary, last, f"the worker went silent for {hang + 60:g} s (a hang the alarm could not stop)")
            break
        if line is None:
            break
        record = json.loads(line)
        if record.get("done"):
            done, summary.peak_rss, summary.memory_capped = True, record["peak_rss"], record["memory_capped"]
            continue
        summary.add(record)
        last = record
        if echo and summary.files % 1000 == 0:
            echo(f"... {summary.files} files, {len(summary.offenders)} offenders")
    proc.wait()
    if not done and proc.returncode is not None:
        _lost(summary, last, f"the worker exited with code {proc.returncode}: {proc.stderr.read()[-2000:]}")
    summary.seconds = time.perf_counter() - start
    return summary


def _lost(summary: Summary, last: dict | None, why: str) -> None:
    """Record that the worker stopped (crashed or hung) on the file after ``last``."""
    after = f"after {last['format']}:{summary.seed}:{last['index']}" if last else "before the first file"
    summary.offenders.append({"format": "worker", "index": -1, "mutation": [after], "error": why})


def replay(spec: str, folder) -> None:
    """Generate file FORMAT:SEED:INDEX again and read it in this process (tracebacks shown as they are)."""
    fmt, seed, index = spec.split(":")
    suffix, seeds = FORMATS[fmt]
    data, steps = mutate(fmt, seeds(), file_rng(int(seed), fmt, int(index)))
    path = Path(folder) / f"{fmt}_{index}{suffix}"
    path.write_bytes(data)
    print(f"{path} ({len(data)} bytes): {'; '.join(steps)}")
    from rv_parcellation.core.io import read_mesh, read_tomtec_zip
    result = (read_tomtec_zip if fmt == "tomtec_zip" else read_mesh)(path)
    print("read OK:", type(result).__name__)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=20000, help="files in all, spread over the formats")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--formats", help=f"comma-separated, of {', '.join(FORMATS)} (default: all)")
    p.add_argument("--folder", help="where to write the files (default: a temporary folder; offenders are kept)")
    p.add_argument("--hang", type=float, default=HANG_SECONDS, help="per-file time limit, s")
    p.add_argument("--replay", metavar="FORMAT:SEED:INDEX", help="read one generated file in this process")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        _worker_main()
        return 0
    folder = Path(args.folder or tempfile.mkdtemp(prefix="fuzz_readers_"))
    folder.mkdir(parents=True, exist_ok=True)
    if args.replay:
        replay(args.replay, folder)
        return 0
    formats = args.formats.split(",") if args.formats else None
    summary = run(args.count, args.seed, folder, formats, args.hang, echo=print)
    print(summary.report())
    print(f"files: {folder}")
    return 1 if summary.offenders else 0


if __name__ == "__main__":
    sys.exit(main())
