"""Command line: ``rvparc parcellate MESH [ES_MESH]`` and ``rvparc demo``.

Exit status: 0 success; 2 bad input or options (one line on stderr, no traceback); 1 a bug in
rv-parcellation (one line on stderr, the traceback in ``rvparc_error.log`` in the output folder or the
temporary folder, or on stderr with ``--debug``); 130 interrupted. The numerical modules are imported
only by the command that needs them, so ``--help`` and argument errors are quick.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import sys
import tempfile
import traceback
from pathlib import Path

from .errors import RVParcellationError

ERROR_LOG = "rvparc_error.log"
REGIONS_NOTE = "pictures: *_regions.png, inlet blue, RVOT orange, apical green, valves grey"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rvparc",
        description="Volumetric parcellation of the right ventricle into inlet, outflow (RVOT) and apical "
                    "regions: regional volumes (ml) and ejection fractions (%).")
    parser.add_argument("--debug", action="store_true", help="on an internal error, print the traceback")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = commands.add_parser(
        "parcellate", help="parcellate a surface (VTK, OBJ, PLY, STL, UCD), an ED/ES pair or a TomTec zip",
        description="Parcellate an RV endocardial surface in mm. With ES_MESH (same mesh tracked to end-systole) "
                    "or a TomTec *.UCD.data.zip (ED and ES frames from its header) it also gives regional EF.")
    p.add_argument("mesh", type=Path, help="ED surface, or a TomTec *.UCD.data.zip")
    p.add_argument("es_mesh", type=Path, nargs="?", help="ES surface in vertex correspondence with MESH")
    p.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec",
                   help="landmark JSON file, 'tomtec' (938-vertex TomTec topology) or 'auto' (default: two open "
                        "valve holes are detected; a surface with a preset's topology, e.g. TomTec's, uses that "
                        "preset)")
    p.add_argument("--ed", type=int, metavar="N", help="ED frame of a TomTec zip (0-based; default: its header)")
    p.add_argument("--es", type=int, metavar="N", help="ES frame of a TomTec zip (0-based; default: its header)")
    _add_output_options(p)
    d = commands.add_parser("demo", help="run the whole method on a generated phantom ventricle (no data needed)",
                            description="Parcellate the built-in phantom RV at ED and ES and print the table.")
    _add_output_options(d)
    return parser


def _add_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, metavar="DIR", help="write volumes.csv, result.json and region meshes here")
    p.add_argument("--overwrite", action="store_true", help="replace result files already in DIR")


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _output_folder(args, frames: list[str]):
    """The output folder of a run, checked before any work: a context that discards it on failure (it
    gives None without --out)."""
    from .output_folder import OutputFolder
    from .results import output_names

    if args.out is None:
        return contextlib.nullcontext()
    return OutputFolder(args.out, output_names(frames), args.overwrite)


def _run(frames_mm: dict, faces, landmarks, name: str, report: list[str], folder, times_ms: dict | None = None,
         valve_faces=None) -> str:
    """Parcellate ED (and ES), write the outputs into ``folder`` (an OutputFolder or None), return the table."""
    from .clipping import REGIONS
    from .ejection import parcellate_ed_es
    from .parcellation import parcellate
    from .results import format_table, write_outputs

    times_ms = times_ms or {}
    _progress(f"{name}: parcellating {' and '.join(frames_mm)} ({len(frames_mm['ed'])} vertices)")

    def done(frame, result):
        stages = ", ".join(f"{stage} {s:.2f}" for stage, s in result.timings_s.items())
        _progress(f"{name}: {frame} done in {sum(result.timings_s.values()):.1f} s ({stages})")

    if "es" in frames_mm:
        beat = parcellate_ed_es(frames_mm["ed"], frames_mm["es"], faces, landmarks, progress=done)
        results = {"ed": beat.ed, "es": beat.es}
    else:
        beat, results = None, {"ed": parcellate(frames_mm["ed"], faces, landmarks)}
        done("ed", results["ed"])
    for line in beat.warnings if beat else []:
        _progress(f"{name}: {line}")
    table = format_table(results, beat)
    if folder is None:
        return table
    warnings = [line for line in report if line.startswith("warning:")] + (beat.warnings if beat else [])
    summary = {"subject": name, "regions": list(REGIONS), "report": report, "warnings": warnings,
               "landmarks": {k: getattr(landmarks, k) for k in ("apex", "tricuspid", "pulmonary")},
               "ejection_fraction_percent": beat.ejection_fraction_percent if beat else None,
               "timings_s": {f: r.timings_s for f, r in results.items()}}
    write_outputs(folder.staging, results, frames_mm, faces, summary, times_ms, valve_faces)
    written = folder.commit()
    return table + f"\nwrote {len(written)} files to {folder.target} ({REGIONS_NOTE})"


def _parcellate_command(args) -> str:
    from .subject import load_subject

    is_sequence = args.mesh.name.lower().endswith(".zip")
    with _output_folder(args, ["ed", "es"] if args.es_mesh is not None or is_sequence else ["ed"]) as folder:
        subject = load_subject(args.mesh, args.es_mesh, args.landmarks, ed=args.ed, es=args.es)
        for line in subject.report:
            _progress(f"{subject.name}: {line}")
        frames = {"ed": subject.ed_vertices_mm}
        if subject.es_vertices_mm is not None:
            frames["es"] = subject.es_vertices_mm
        times = {"ed": subject.ed_time_ms, "es": subject.es_time_ms}
        return _run(frames, subject.faces, subject.landmarks, subject.name, subject.report, folder, times,
                    subject.valve_faces)


def _demo_command(args) -> str:
    from .phantom import make_phantom

    with _output_folder(args, ["ed", "es"]) as folder:
        phantom = make_phantom()
        frames = {"ed": phantom.ed_vertices_mm, "es": phantom.es_vertices_mm}
        report = [f"phantom RV: {len(phantom.ed_vertices_mm)} vertices, {len(phantom.faces)} faces"]
        _progress(report[0])
        return _run(frames, phantom.faces, phantom.landmarks, "phantom", report, folder,
                    valve_faces=phantom.valve_faces)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _os_error_line(error: OSError) -> str:
    """'PATH: what happened' for a file error (the path is always named)."""
    what = error.strerror or _one_line(error)
    return f"{error.filename}: {what}" if error.filename else what


def _write_error_log(out: Path | None) -> Path | None:
    """Write the traceback being handled to ``out/rvparc_error.log`` (else a temporary file); its path."""
    text = (f"rvparc {datetime.datetime.now().isoformat(timespec='seconds')} {' '.join(sys.argv)}\n"
            f"{traceback.format_exc()}")
    folders = ([out] if out is not None else []) + [Path(tempfile.gettempdir())]
    for folder in folders:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            handle, name = tempfile.mkstemp(prefix="rvparc_error_", suffix=".log", dir=folder)
            with os.fdopen(handle, "w", encoding="utf-8") as log:
                log.write(text)
            if folder is out:  # a fixed name in the output folder (a link of that name is replaced, not followed)
                os.replace(name, out / ERROR_LOG)
                return out / ERROR_LOG
            return Path(name)
        except OSError:
            continue
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rvparc``; returns the exit status (module docstring)."""
    args = _parser().parse_args(argv)
    command = {"parcellate": _parcellate_command, "demo": _demo_command}[args.command]
    try:
        print(command(args))
    except RVParcellationError as error:  # the user's input: one line, no traceback
        print(f"rvparc: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"rvparc: error: {_os_error_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rvparc: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # anything else is a bug in rv-parcellation  # noqa: BLE001
        if args.debug:
            traceback.print_exc()
            where = "the traceback is above"
        else:
            log = _write_error_log(getattr(args, "out", None))
            where = f"traceback in {log}" if log else "run again with --debug for the traceback"
        kind = "ran out of memory" if isinstance(error, MemoryError) else f"{type(error).__name__}: {_one_line(error)}"
        print(f"rvparc: internal error (a bug in rv-parcellation; please report it): {kind}; {where}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
