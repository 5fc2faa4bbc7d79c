"""Command line: ``rvparc parcellate MESH [ES_MESH]`` and ``rvparc demo``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .clipping import REGIONS
from .ejection import parcellate_ed_es
from .parcellation import parcellate
from .results import format_table, outputs_for, write_outputs


class UserError(Exception):
    """A problem with the user's input: printed as one line, exit status 2."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rvparc",
        description="Volumetric parcellation of the right ventricle into inlet, outflow (RVOT) and apical "
                    "regions: regional volumes (ml) and ejection fractions (%).")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = commands.add_parser(
        "parcellate", help="parcellate a surface (VTK, OBJ, PLY, STL, UCD), an ED/ES pair or a TomTec zip",
        description="Parcellate an RV endocardial surface in mm. With ES_MESH (same mesh tracked to end-systole) "
                    "or a TomTec *.UCD.data.zip (ED and ES frames from its header) it also gives regional EF.")
    p.add_argument("mesh", type=Path, help="ED surface, or a TomTec *.UCD.data.zip")
    p.add_argument("es_mesh", type=Path, nargs="?", help="ES surface in vertex correspondence with MESH")
    p.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec",
                   help="landmark JSON file, 'tomtec' (938-vertex TomTec topology) or 'auto' (default: two open "
                        "valve holes are detected; a surface with a preset's topology, e.g. TomTec's, uses that preset)")
    _add_output_options(p)
    d = commands.add_parser("demo", help="run the whole method on a generated phantom ventricle (no data needed)",
                            description="Parcellate the built-in phantom RV at ED and ES and print the table.")
    _add_output_options(d)
    return parser


def _add_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, metavar="DIR", help="write volumes.csv, result.json and region meshes here")
    p.add_argument("--overwrite", action="store_true", help="replace result files already in DIR")


def _run(frames_mm: dict, faces, landmarks, name: str, report: list[str], out: Path | None, overwrite: bool,
         times_ms: dict | None = None, valve_faces=None) -> str:
    """Parcellate ED (and ES), write the outputs, return the table."""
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
    table = format_table(results, beat)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        summary = {"subject": name, "regions": list(REGIONS), "report": report,
                   "landmarks": {k: getattr(landmarks, k) for k in ("apex", "tricuspid", "pulmonary")},
                   "ejection_fraction_percent": beat.ejection_fraction_percent if beat else None,
                   "timings_s": {f: r.timings_s for f, r in results.items()}}
        written = write_outputs(out, results, frames_mm, faces, summary, times_ms, valve_faces)
        table += (f"\nwrote {len(written)} files to {out} (pictures: *_regions.png, inlet blue, RVOT orange, "
                  "apical green, valves grey)")
    return table


def _check_out(args) -> None:
    """Refuse before any work if --out already holds results and --overwrite was not given."""
    if args.out is None or args.overwrite:
        return
    existing = [p.name for p in outputs_for(args.out, ("ed", "es")) if p.exists()]
    if existing:
        more = "…" if len(existing) > 3 else ""
        raise UserError(f"{args.out} already holds results ({', '.join(existing[:3])}{more}): "
                        "choose another --out or add --overwrite")


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _parcellate_command(args) -> str:
    from .subject import load_subject

    subject = load_subject(args.mesh, args.es_mesh, args.landmarks)
    for line in subject.report:
        _progress(f"{subject.name}: {line}")
    frames = {"ed": subject.ed_vertices_mm}
    if subject.es_vertices_mm is not None:
        frames["es"] = subject.es_vertices_mm
    times = {"ed": subject.ed_time_ms, "es": subject.es_time_ms}
    return _run(frames, subject.faces, subject.landmarks, subject.name, subject.report, args.out, args.overwrite, times,
                subject.valve_faces)


def _demo_command(args) -> str:
    from .phantom import make_phantom

    phantom = make_phantom()
    frames = {"ed": phantom.ed_vertices_mm, "es": phantom.es_vertices_mm}
    report = [f"phantom RV: {len(phantom.ed_vertices_mm)} vertices, {len(phantom.faces)} faces"]
    _progress(report[0])
    return _run(frames, phantom.faces, phantom.landmarks, "phantom", report, args.out, args.overwrite,
                valve_faces=phantom.valve_faces)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rvparc``; returns the exit status (0 success, 2 bad input)."""
    args = _parser().parse_args(argv)
    command = {"parcellate": _parcellate_command, "demo": _demo_command}[args.command]
    try:
        _check_out(args)
        print(command(args))
    except (UserError, ValueError, OSError) as error:  # user errors: one line, no traceback
        print(f"rvparc: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
