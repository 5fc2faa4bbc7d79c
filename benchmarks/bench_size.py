"""What a surface's size costs: time and peak memory of `rvparc parcellate` against its vertex count.

    python benchmarks/bench_size.py [--sizes 2700 10000 20000 40000] [--distances geodesic]

Each size is the phantom meshed finer (split 1 to 4 beyond 10k vertices), parcellated by the command line
in a child process (whole process, so the peak resident memory is its own). Prints one row per size and
the power laws fitted to them: the figures behind ``core/mesh/cost.py``'s estimate and limit.
"""
from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.mesh.surface_meshing import subdivide_midpoint


def surface_of(vertices: int):
    """The phantom with about ``vertices`` vertices: meshed up to 10k, then split 1 to 4 (faces of 4x)."""
    splits = max(0, int(np.ceil(np.log(vertices / 10_000) / np.log(4) - 0.2)))
    target = vertices / 4 ** splits
    phantom = make_phantom(resolution=max(12, int(round(np.sqrt(target / 1.13)))))
    v, f = phantom.ed_vertices_mm, phantom.faces
    for _ in range(splits):
        v, f = subdivide_midpoint(v, f)[:2]
    return v, f, phantom.landmarks


def run_size(vertices: int, distances: str, folder: Path) -> tuple[int, float, float]:
    v, f, landmarks = surface_of(vertices)
    mesh, lm = folder / f"s{vertices}.vtk", folder / f"s{vertices}.json"
    write_vtk_polydata(mesh, v, f)
    save_landmarks_json(lm, landmarks)
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "rv_parcellation.core.cli", "parcellate", str(mesh), "--landmarks",
                           str(lm), "--distances", distances, "--allow-large"], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return len(v), seconds, max(peak, before) / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2700, 10000, 20000, 40000])
    parser.add_argument("--distances", choices=("geodesic", "heat"), default="geodesic")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        print(f"{'vertices':>9} {'time (s)':>9} {'peak (MB)':>10}   (distances: {args.distances})")
        for size in sorted(args.sizes):
            rows.append(run_size(size, args.distances, Path(folder)))
            print(f"{rows[-1][0]:>9} {rows[-1][1]:>9.1f} {rows[-1][2]:>10.0f}", flush=True)
    n, t, m = (np.array(c, dtype=float) for c in zip(*rows))
    if len(rows) >= 2:
        big = n >= np.median(n)  # the laws of the larger sizes (the small ones are start-up)
        slope_t, icept_t = np.polyfit(np.log(n[big]), np.log(t[big]), 1)
        print(f"time ~ {np.exp(icept_t) * 1e4 ** slope_t:.1f} s x (vertices / 10k)^{slope_t:.2f}")
        print(f"memory: {m.max():.0f} MB peak at {int(n[m.argmax()])} vertices; "
              f"{(m[-1] - m[0]) / (n[-1] - n[0]) * 1000:.1f} MB per 1000 vertices")


if __name__ == "__main__":
    main()
