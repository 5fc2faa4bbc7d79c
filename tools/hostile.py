#!/usr/bin/env python3
"""Hostile command lines: every `rvparc` command against inputs a new user might give it.

    python tools/hostile.py                 # every case, one child process each
    python tools/hostile.py --only strain   # the cases whose name contains 'strain'
    python tools/hostile.py --list

The contract each case must keep: exit 0 (a valid input, a right answer), 2 (the input is at fault: one
line naming the problem and the fix) or 3 (batch: some subjects failed), as the case expects; never 1
or a signal; no traceback; nothing written in the working folder but ``--out``; no staging folder or lock
left; the inputs unchanged. Some cases also check the answer (the reference taken first, files left alone).

Each case runs in a fresh working folder, with its inputs in a folder of their own. The test suite runs
the fast ones in process (tests/test_hostile_cli.py imports this file).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
from rv_parcellation.core.io import write_obj, write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.mesh.surface_meshing import subdivide_midpoint

COMMANDS = ("parcellate", "cycle", "strain", "remodel", "validate", "compare", "remesh", "reproducibility",
            "template", "batch", "demo")


@dataclass
class Case:
    """One command line: its arguments (``{in}`` is the inputs' folder, ``{out}`` the output folder),
    the exit statuses allowed, and an optional check of what it wrote (raises AssertionError)."""

    name: str
    argv: list[str]
    allowed: tuple[int, ...] = (2,)
    check: Callable[[Path, Path, str], None] | None = None
    fast: bool = True
    concurrent: bool = False
    expect_text: str = ""
    tags: list[str] = field(default_factory=list)
    seconds: float = 0.0


def make_inputs(folder: Path, huge: bool = True) -> None:
    """The inputs every case draws from (a phantom beat and its hostile variants; ``huge``: a 160k-vertex
    surface too, a few seconds to write)."""
    phantom = make_phantom(resolution=20)
    v, f = phantom.ed_vertices_mm, phantom.faces
    write_vtk_polydata(folder / "ed.vtk", v, f)
    write_vtk_polydata(folder / "es.vtk", phantom.es_vertices_mm, f)
    save_landmarks_json(folder / "lm.json", phantom.landmarks)
    stretched = v.copy()
    stretched[:, 2] = v[:, 2].mean() + 1.1 * (v[:, 2] - v[:, 2].mean())
    for name, vertices in {"pre.obj": v, "post.obj": stretched, "z_reference.vtk": v,
                           "a_deformed.vtk": stretched}.items():
        (write_obj if name.endswith(".obj") else write_vtk_polydata)(folder / name, vertices, f)
    write_vtk_polydata(folder / "mirrored.vtk", v * [-1.0, 1.0, 1.0], f)
    write_vtk_polydata(folder / "point.vtk", np.repeat(v.mean(axis=0, keepdims=True), len(v), axis=0), f)
    flat = v.copy()
    flat[:, 2] = 0.0
    write_vtk_polydata(folder / "flat.vtk", flat, f)
    pushed = v.copy()
    pushed[0] = 2 * v.mean(axis=0) - v[0] + (v.mean(axis=0) - v[0]) * 2.0  # one vertex through the far wall
    frames, _ = phantom_sequence(phantom, 6)
    for kind, middle in {"collapsed": np.repeat(v.mean(axis=0, keepdims=True), len(v), axis=0), "flat": flat,
                         "pushed": pushed, "good": frames[3]}.items():
        beat = folder / f"beat_{kind}"
        beat.mkdir()
        for k, frame in enumerate(frames):
            write_vtk_polydata(beat / f"f{k:02d}.vtk", middle if k == 3 else frame, f)
    superscript = folder / "beat_superscript"
    superscript.mkdir()
    for k, frame in enumerate(frames):
        write_vtk_polydata(superscript / (f"f1{'²' if k == 1 else ''}{k}.vtk"), frame, f)
    other = make_phantom(resolution=24)
    write_vtk_polydata(folder / "other_topology.vtk", other.ed_vertices_mm, other.faces)
    mixed = folder / "beat_mixed"
    mixed.mkdir()
    write_vtk_polydata(mixed / "f00.vtk", v, f)
    write_vtk_polydata(mixed / "f01.vtk", other.ed_vertices_mm, other.faces)
    points = "\n".join(" ".join(repr(float(x)) for x in p) for p in v).split("\n")
    points[5] = "nan nan nan"
    triangles = "\n".join(f"3 {a} {b} {c}" for a, b, c in f)
    (folder / "nan.vtk").write_text("# vtk DataFile Version 3.0\nnan\nASCII\nDATASET POLYDATA\n"
                                    f"POINTS {len(v)} double\n" + "\n".join(points)
                                    + f"\nPOLYGONS {len(f)} {4 * len(f)}\n{triangles}\n")
    far = v.copy()
    far[5] = 1e300
    write_vtk_polydata(folder / "far_vertex.vtk", far, f)
    (folder / "empty.vtk").write_bytes(b"")
    (folder / "garbage.vtk").write_bytes(os.urandom(2000))
    json.dump({"apex": [10_000], "tricuspid": [1], "pulmonary": [2]}, open(folder / "lm_out_of_range.json", "w"))
    header = "subject,input,landmarks,ed,es\n"
    (folder / "extra_fields.csv").write_text(header + "s1,ed.vtk;es.vtk,lm.json,,,surplus,more\n")
    (folder / "empty_manifest.csv").write_text(header)
    (folder / "good_manifest.csv").write_text(header + "s1,ed.vtk;es.vtk,lm.json,,\n")
    (folder / "repro_extra.csv").write_text("subject,a,b\ns1,ed.vtk,es.vtk,surplus\n")
    (folder / "repro_missing.csv").write_text("subject,a\ns1,ed.vtk\n")
    if not huge:
        return
    big = make_phantom(resolution=96)  # 10k vertices, split once: 40k, and again: 160k
    bv, bf = big.ed_vertices_mm, big.faces
    for _ in range(2):
        bv, bf = subdivide_midpoint(bv, bf)[:2]
    write_vtk_polydata(folder / "huge.vtk", bv, bf)
    save_landmarks_json(folder / "huge_lm.json", big.landmarks)


def _strain_reads_as_stretch(inputs: Path, out: Path, stdout: str) -> None:
    names = json.loads((out / "strain.json").read_text())["frame_names"]
    assert names in (["pre.obj", "post.obj"], ["z_reference.vtk", "a_deformed.vtk"]), names


def _subject_folder_untouched(inputs: Path, out: Path, stdout: str) -> None:
    assert sorted(p.name for p in (inputs / "mine").iterdir()) == ["precious.txt"]
    assert (inputs / "summary_elsewhere.csv").read_text() == "mine"


def _batch_with_links(inputs: Path, out: Path) -> None:
    (out / "subjects").mkdir(parents=True)
    (inputs / "mine").mkdir(exist_ok=True)
    (inputs / "mine" / "precious.txt").write_text("mine")
    os.symlink(inputs / "mine", out / "subjects" / "s1")
    (inputs / "summary_elsewhere.csv").write_text("mine")
    os.symlink(inputs / "summary_elsewhere.csv", out / "cohort_summary.csv")


def cases() -> list[Case]:
    """Every case (the issue's and a set of our own for every command)."""
    lm = ["--landmarks", "{in}/lm.json"]
    out = ["--out", "{out}"]
    c = [Case(f"{command} --help", [command, "--help"], (0,)) for command in COMMANDS]
    c += [
        # the cases
        Case("strain pre.obj post.obj: the first is the reference", ["strain", "{in}/pre.obj", "{in}/post.obj", *lm,
             *out], (0,), _strain_reads_as_stretch),
        Case("strain z_reference a_deformed", ["strain", "{in}/z_reference.vtk", "{in}/a_deformed.vtk", *lm, *out],
             (0,), _strain_reads_as_stretch),
        Case("strain against a mirrored frame", ["strain", "{in}/ed.vtk", "{in}/mirrored.vtk", *lm, *out]),
        Case("template of a surface and its mirror", ["template", "{in}/ed.vtk", "{in}/mirrored.vtk", *lm, *out]),
        Case("compare B of another topology with A's landmark numbers",
             ["compare", "{in}/ed.vtk", "{in}/other_topology.vtk", *lm]),
        Case("validate --local-target-ml nan", ["validate", "{in}/ed.vtk", *lm, "--local-target-ml", "nan", *out]),
        Case("validate --local-target-ml 0", ["validate", "{in}/ed.vtk", *lm, "--local-target-ml", "0", *out]),
        Case("remodel --target-percent 1e300", ["remodel", "{in}/ed.vtk", "--preset", "apex_circumferential", *lm,
                                                "--target-percent", "1e300", *out]),
        Case("remesh --edge-mm 3 3.0000001", ["remesh", "{in}/ed.vtk", *lm, "--edge-mm", "3", "3.0000001", *out]),
        Case("parcellate with ES collapsed to a point", ["parcellate", "{in}/ed.vtk", "{in}/point.vtk", *lm, *out]),
        Case("cycle with a middle frame collapsed", ["cycle", "{in}/beat_collapsed", *lm, *out], (0, 2)),
        Case("cycle with a middle frame flat", ["cycle", "{in}/beat_flat", *lm, *out], (0, 2)),
        Case("cycle with one vertex pushed through", ["cycle", "{in}/beat_pushed", *lm, *out], (0, 2)),
        Case("compare --es-a collapsed", ["compare", "{in}/ed.vtk", "{in}/es.vtk", "--es-a", "{in}/point.vtk",
                                          "--es-b", "{in}/es.vtk", *lm]),
        Case("batch --dask 'not an address'", ["batch", "{in}/good_manifest.csv", "--dask", "not an address", *out]),
        Case("batch: a row with more fields than the header", ["batch", "{in}/extra_fields.csv", *out]),
        Case("reproducibility: a row with more fields", ["reproducibility", "{in}/repro_extra.csv", *out]),
        Case("cycle: a superscript digit in a frame name", ["cycle", "{in}/beat_superscript", *lm, *out], (0,)),
        Case("batch: links planted in its folder", ["batch", "{in}/good_manifest.csv", *out], (3,),
             _subject_folder_untouched, tags=["links"]),
        Case("two runs into one new --out at once", ["parcellate", "{in}/ed.vtk", *lm, *out], (0, 2),
             concurrent=True),
        Case("a 160k-vertex surface", ["parcellate", "{in}/huge.vtk", "--landmarks", "{in}/huge_lm.json"],
             expect_text="--allow-large"),
        Case("remesh to the smallest edge", ["remesh", "{in}/ed.vtk", *lm, "--edge-mm", "0.05", *out]),
        # our own, of the same kinds
        Case("parcellate --out is a file", ["parcellate", "{in}/ed.vtk", *lm, "--out", "{in}/lm.json"]),
        Case("parcellate an empty file", ["parcellate", "{in}/empty.vtk"]),
        Case("parcellate random bytes", ["parcellate", "{in}/garbage.vtk"]),
        Case("parcellate a NaN vertex", ["parcellate", "{in}/nan.vtk", *lm]),
        Case("parcellate a 1e300 vertex", ["parcellate", "{in}/far_vertex.vtk", *lm]),
        Case("parcellate landmarks out of range", ["parcellate", "{in}/ed.vtk", "--landmarks",
                                                   "{in}/lm_out_of_range.json"]),
        Case("parcellate a missing landmarks file", ["parcellate", "{in}/ed.vtk", "--landmarks", "{in}/nope.json"]),
        Case("parcellate a missing mesh", ["parcellate", "{in}/nope.vtk"]),
        Case("parcellate a folder as the mesh", ["parcellate", "{in}/beat_good"]),
        Case("parcellate ED and a mirrored ES", ["parcellate", "{in}/ed.vtk", "{in}/mirrored.vtk", *lm]),
        Case("parcellate ED and an ES of another topology", ["parcellate", "{in}/ed.vtk", "{in}/other_topology.vtk",
                                                             *lm]),
        Case("parcellate --edge-length -1", ["parcellate", "{in}/ed.vtk", *lm, "--edge-length", "-1"]),
        Case("cycle of one frame", ["cycle", "{in}/ed.vtk", *lm, *out]),
        Case("cycle of frames of two topologies", ["cycle", "{in}/beat_mixed", *lm, *out]),
        Case("cycle --ed 99", ["cycle", "{in}/beat_good", *lm, "--ed", "99", *out]),
        Case("cycle --ed 1 --es 1", ["cycle", "{in}/beat_good", *lm, "--ed", "1", "--es", "1", *out]),
        Case("strain of a file with itself", ["strain", "{in}/ed.vtk", "{in}/ed.vtk", *lm]),
        Case("strain --reference 5 of two files", ["strain", "{in}/ed.vtk", "{in}/es.vtk", *lm, "--reference", "5"]),
        Case("strain against a collapsed frame", ["strain", "{in}/ed.vtk", "{in}/point.vtk", *lm]),
        Case("remodel an unknown preset", ["remodel", "{in}/ed.vtk", "--preset", "no_such_case", *lm, *out]),
        Case("remodel --target-ml inf", ["remodel", "{in}/ed.vtk", "--preset", "apex_circumferential", *lm,
                                         "--target-ml", "inf", *out]),
        Case("remodel a mirrored surface (a valid RV: the repair turns it outward)",
             ["remodel", "{in}/mirrored.vtk", "--preset", "apex_circumferential", *lm, *out], (0,)),
        Case("validate --cases nonsense", ["validate", "{in}/ed.vtk", *lm, "--cases", "nonsense", *out]),
        Case("validate a collapsed surface", ["validate", "{in}/point.vtk", *lm, *out]),
        Case("compare A with itself --remesh 0", ["compare", "{in}/ed.vtk", "--remesh", "0", *lm]),
        Case("compare a flat B", ["compare", "{in}/ed.vtk", "{in}/flat.vtk", *lm]),
        Case("remesh --edge-mm nan", ["remesh", "{in}/ed.vtk", *lm, "--edge-mm", "nan", *out]),
        Case("remesh a TomTec-less folder", ["remesh", "{in}/beat_good", *lm, "--edge-mm", "2", *out]),
        Case("reproducibility: missing columns", ["reproducibility", "{in}/repro_missing.csv", *out]),
        Case("template of one flat surface", ["template", "{in}/ed.vtk", "{in}/flat.vtk", *lm, *out]),
        Case("template of two topologies", ["template", "{in}/ed.vtk", "{in}/other_topology.vtk", *lm, *out]),
        Case("parcellate --template that is no template", ["parcellate", "{in}/ed.vtk", "--template", "{in}/es.vtk",
                                                          *lm]),
        Case("batch of an empty manifest", ["batch", "{in}/empty_manifest.csv", *out]),
        Case("batch -j 0", ["batch", "{in}/good_manifest.csv", "-j", "0", *out]),
        Case("batch of a missing manifest", ["batch", "{in}/nope.csv", *out]),
        Case("demo --out is a file", ["demo", "--out", "{in}/lm.json"]),
    ]
    return c


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and not p.is_symlink()}


def _command(case: Case, inputs: Path, out: Path) -> list[str]:
    return [a.replace("{in}", str(inputs)).replace("{out}", str(out)) for a in case.argv]


def clean_after(inputs: Path) -> None:
    """Remove what a case put among the inputs (the links case's own folder and file)."""
    for extra in ("mine", "summary_elsewhere.csv"):
        if (inputs / extra).is_dir():
            shutil.rmtree(inputs / extra, ignore_errors=True)
        else:
            (inputs / extra).unlink(missing_ok=True)


def run_case(case: Case, inputs: Path, work: Path, timeout_s: float = 600.0) -> str | None:
    """Run one case in a child process from ``work``; None if it kept the contract, else what it broke."""
    out = work / "out"
    if "links" in case.tags:
        _batch_with_links(inputs, out)
    before = _digest(inputs)
    argv = [sys.executable, "-m", "rv_parcellation.core.cli", *_command(case, inputs, out)]
    start = time.perf_counter()
    processes = [subprocess.Popen(argv, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(2 if case.concurrent else 1)]
    results = []
    for process in processes:
        try:
            stdout, stderr = process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGKILL)
            return f"hung for more than {timeout_s:.0f} s"
        results.append((process.returncode, stdout, stderr))
    seconds = time.perf_counter() - start
    problems = []
    for status, stdout, stderr in results:
        if status not in case.allowed:
            problems.append(f"exit {status} (allowed {case.allowed}): {stderr.strip().splitlines()[-1:] or ''}")
        if "Traceback" in stderr:
            problems.append("a traceback")
        errors = [line for line in stderr.splitlines() if re.match(r"rvparc( \w+)?: error: ", line)]
        if status == 2 and len(errors) != 1:
            problems.append("not one 'rvparc: error' line")  # argparse's usage lines come before its one
        if case.expect_text and case.expect_text not in stderr + stdout:
            problems.append(f"does not say {case.expect_text!r}")
    if case.concurrent and sorted(s for s, _, _ in results) != [0, 2]:
        problems.append(f"two runs into one --out ended {[s for s, _, _ in results]}, not one done and one refused")
    stray = [p.name for p in work.iterdir() if p.name != "out"]
    if stray:
        problems.append(f"wrote outside --out: {stray}")
    left = [str(p.relative_to(work)) for p in work.rglob(".rvparc*")]
    if left:
        problems.append(f"left behind: {left}")
    if _digest(inputs) != before:
        problems.append("changed its inputs")
    if case.check is not None and not problems:
        try:
            case.check(inputs, out, results[0][1])
        except (AssertionError, OSError, ValueError, KeyError) as error:
            problems.append(f"wrong answer: {error}")
    case.seconds = seconds
    return "; ".join(problems) or None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="run the cases whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the cases")
    args = parser.parse_args()
    chosen = [c for c in cases() if args.only in c.name or args.only in c.argv[:1]]
    if args.list:
        print("\n".join(c.name for c in chosen))
        return 0
    with tempfile.TemporaryDirectory(prefix="rvparc-hostile-") as root:
        inputs = Path(root) / "inputs"
        inputs.mkdir()
        make_inputs(inputs)
        broken = 0
        for k, case in enumerate(chosen):
            work = Path(root) / f"work{k}"
            work.mkdir()
            problem = run_case(case, inputs, work)
            broken += problem is not None
            print(f"{'BROKE' if problem else 'ok   '} {case.seconds:6.1f} s  {case.name}"
                  + (f": {problem}" if problem else ""), flush=True)
            shutil.rmtree(work, ignore_errors=True)
            clean_after(inputs)
    print(f"{len(chosen) - broken} of {len(chosen)} cases kept the contract")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
