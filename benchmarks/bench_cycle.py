"""Whole-process figures of the beat and the cohort (the targets of the whole-beat issue), as medians.

    python benchmarks/bench_cycle.py [--repeats 3] [--skip-cohort] [--skip-large]

Every figure is the wall time of a fresh ``rvparc`` process (imports included), in one run so that they
compare: a 25-frame phantom beat of ~2k vertices (``rvparc cycle``) against one frame of it (``rvparc
parcellate``), one shared TomTec frame, ``rvparc --help``, a cohort of 8 phantom subjects with ``-j 1``
and ``-j 2``, and, in this process, the 40k-vertex frame and its region picture.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support.shapes import write_tomtec_zip  # noqa: E402

from rv_parcellation.core.inputs.phantom import PhantomShape, make_phantom, phantom_sequence  # noqa: E402
from rv_parcellation.core.io import write_vtk_polydata  # noqa: E402
from rv_parcellation.core.landmarks import save_landmarks_json  # noqa: E402

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"
RVPARC = [sys.executable, "-m", "rv_parcellation.core.cli"]


def wall(command: list[str], repeats: int) -> tuple[float, list[float]]:
    """Median wall time (s) of a command over ``repeats`` fresh processes (each must succeed)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        times.append(time.perf_counter() - start)
        if done.returncode not in (0,):
            raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    return statistics.median(times), times


def beat_figures(folder: Path, repeats: int) -> None:
    phantom = make_phantom(resolution=42)  # 2,098 vertices
    frames, times = phantom_sequence(phantom, 25)
    zip_path = write_tomtec_zip(folder / "beat.UCD.data.zip", frames, phantom.faces, times, ed_ms=0,
                                es_ms=times[10], stem="beat")
    write_vtk_polydata(folder / "ed.vtk", frames[0], phantom.faces)
    save_landmarks_json(folder / "lm.json", phantom.landmarks)
    one, _ = wall(RVPARC + ["parcellate", str(folder / "ed.vtk"), "--landmarks", str(folder / "lm.json")], repeats)
    beat, _ = wall(RVPARC + ["cycle", str(zip_path), "--landmarks", str(folder / "lm.json"), "--out",
                             str(folder / "cycle"), "--overwrite"], repeats)
    print(f"25-frame beat, {len(phantom.ed_vertices_mm)} vertices, rvparc cycle (with its files): {beat:.2f} s; "
          f"one frame, rvparc parcellate: {one:.2f} s; ratio {beat / one:.2f} (targets: <= 10 s, <= 3x)", flush=True)
    if SHARED.is_dir():
        tomtec, _ = wall(RVPARC + ["parcellate", str(SHARED / "synthetic_ed.vtk")], repeats)
        print(f"one TomTec frame, rvparc parcellate: {tomtec:.2f} s (target <= 1.5 s)", flush=True)
    helped, _ = wall(RVPARC + ["--help"], max(repeats, 5))
    print(f"rvparc --help: {helped:.3f} s (target <= 0.2 s)", flush=True)


def cohort_figures(folder: Path, repeats: int) -> None:
    rows = ["subject,input,landmarks"]
    for k in range(8):
        shape = PhantomShape(half_width_mm=34.0 + k, half_length_mm=44.0 + 0.5 * k)
        phantom = make_phantom(resolution=30, shape=shape)
        frames, times = phantom_sequence(phantom, 10)
        write_tomtec_zip(folder / f"p{k}.UCD.data.zip", frames, phantom.faces, times, ed_ms=0, es_ms=times[4],
                         stem=f"p{k}")
        save_landmarks_json(folder / f"p{k}.json", phantom.landmarks)
        rows.append(f"p{k},p{k}.UCD.data.zip,p{k}.json")
    (folder / "cohort.csv").write_text("\n".join(rows) + "\n")
    figures = {}
    for jobs in (1, 2):
        figures[jobs], _ = wall(RVPARC + ["batch", str(folder / "cohort.csv"), "--out", str(folder / f"out{jobs}"),
                                          "--force", "-j", str(jobs)], repeats)
    print(f"8 subjects x 10 frames: -j 1 {figures[1]:.1f} s, -j 2 {figures[2]:.1f} s, throughput x"
          f"{figures[1] / figures[2]:.2f} (target >= 1.7)", flush=True)


def large_figures(repeats: int) -> None:
    from rv_parcellation.core.inputs.phantom import subdivide_phantom
    from rv_parcellation.core.outputs.figure import render_regions
    from rv_parcellation.core.parcellation.single_frame import parcellate

    phantom = subdivide_phantom(make_phantom(resolution=46), levels=2)
    v, f = phantom.ed_vertices_mm, phantom.faces
    import resource

    start = time.perf_counter()
    result = parcellate(v, f, phantom.landmarks)
    seconds = time.perf_counter() - start
    stages = ", ".join(f"{k} {s:.2f}" for k, s in result.timings_s.items())
    peaks = [resource.getrusage(who).ru_maxrss / 1024 for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    print(f"40k frame ({len(v)} vertices, {len(result.volume_mesh.tets)} tetrahedra): {seconds:.1f} s ({stages}; "
          "the exact geodesics in a child process beside fTetWild) (target <= 20 s); peak memory "
          f"{peaks[0]:.0f} MB here, {peaks[1]:.0f} MB in the child (target <= 700 MB)", flush=True)
    pictures = []
    for _ in range(repeats):
        start = time.perf_counter()
        render_regions(v, f, result.distances.as_columns(), phantom.valve_faces)
        pictures.append(time.perf_counter() - start)
    print(f"40k region picture: {statistics.median(pictures):.2f} s (target <= 0.5 s)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-cohort", action="store_true")
    parser.add_argument("--skip-large", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        beat_figures(Path(scratch), args.repeats)
        if not args.skip_cohort:
            cohort_figures(Path(scratch), args.repeats)
    if not args.skip_large:
        large_figures(args.repeats)


if __name__ == "__main__":
    main()
