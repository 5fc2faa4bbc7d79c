"""Speed, memory and convergence figures of the parcellation (the issue's targets), printed as medians.

    python benchmarks/bench_pipeline.py [--repeats 7] [--skip-large]

Needs ../shared/data beside the repository for the TomTec figures (skipped otherwise). The 40k-vertex
case runs in a child process so that its peak resident memory is its own.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.landmarks import landmarks_preset
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.cycle import parcellate_ed_es
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import (
    CONVERGED_MESH,
    REFINED_REFERENCE_MESH,
    forget_meshes,
    tetrahedralise,
)

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"
REFERENCE_ML = {"ed": (11.99, 7.16, 4.68), "es": (26.87, 12.37, 11.83)}


def median_stages(results) -> str:
    stages = results[0].timings_s
    return ", ".join(f"{s} {statistics.median(r.timings_s[s] for r in results):.3f}" for s in stages)


def vols(result) -> np.ndarray:
    return np.array([result.volumes_ml[r] for r in REGIONS])


def tomtec_figures(repeats: int) -> None:
    ed, es = (read_mesh(SHARED / f"synthetic_{f}.vtk") for f in ("ed", "es"))
    landmarks = landmarks_preset("tomtec_rv_938", n_vertices=len(ed.vertices_mm))
    singles, walls = [], []
    for _ in range(repeats):  # each with fTetWild's own run, not the mesh the last one kept
        forget_meshes()
        start = time.perf_counter()
        singles.append(parcellate(ed.vertices_mm, ed.faces, landmarks))
        walls.append(time.perf_counter() - start)
    print(f"single frame (shared ED, 938 vertices): median {statistics.median(walls):.3f} s wall over {repeats} "
          f"(min {min(walls):.3f}, max {max(walls):.3f}); stages: {median_stages(singles)}")
    pairs, pair_walls = [], []
    for _ in range(repeats):
        forget_meshes()
        start = time.perf_counter()
        pairs.append(parcellate_ed_es(ed.vertices_mm, es.vertices_mm, ed.faces, landmarks))
        pair_walls.append(time.perf_counter() - start)
    print(f"ED+ES pair: median {statistics.median(pair_walls):.3f} s wall; "
          f"ES stages: {median_stages([p.es for p in pairs])}")
    for frame in ("ed", "es"):
        v = np.array([vols(getattr(p, frame)) for p in pairs])
        err = 100 * (np.median(v, axis=0) / REFERENCE_ML[frame] - 1)
        spread = 100 * (v.max(axis=0) - v.min(axis=0)) / np.median(v, axis=0)
        print(f"{frame}: median regional volumes {np.round(np.median(v, axis=0), 3).tolist()} ml vs reference "
              f"{list(REFERENCE_ML[frame])}: {np.round(err, 2).tolist()} %; "
              f"run-to-run spread {np.round(spread, 4).tolist()} %")
    # The converged references (benchmarks/bench_accuracy.py has them on more surfaces).
    coarse_v = np.median([vols(r) for r in singles], axis=0)
    for settings, label in ((REFINED_REFERENCE_MESH, "refined reference"), (CONVERGED_MESH, "quarter-edge reference")):
        mesh = tetrahedralise(ed.vertices_mm, ed.faces, settings)
        fine_v = vols(parcellate(ed.vertices_mm, ed.faces, landmarks, volume_mesh=mesh))
        print(f"vs the {label} ({len(mesh.tets)} vs {len(singles[0].volume_mesh.tets)} tetrahedra): regional "
              f"change {np.round(100 * (coarse_v / fine_v - 1), 3).tolist()} %")


def large_case() -> dict:
    """Run in a child process: the 40k-vertex subdivided phantom, wall time and peak memory."""
    from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_phantom

    phantom = subdivide_phantom(make_phantom(resolution=46), levels=2)  # 40,738 vertices
    vertices, faces = phantom.ed_vertices_mm, phantom.faces
    start = time.perf_counter()
    result = parcellate(vertices, faces, phantom.landmarks)
    wall = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"vertices": len(vertices), "wall_s": wall, "peak_mb": peak_mb,
            "stages": result.timings_s, "tets": len(result.volume_mesh.tets)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--skip-large", action="store_true")
    parser.add_argument("--large-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.large_child:
        print(json.dumps(large_case()))
        return
    if SHARED.is_dir():
        tomtec_figures(args.repeats)
    else:
        print(f"shared TomTec data not found at {SHARED}: TomTec figures skipped")
    if not args.skip_large:
        out = subprocess.run([sys.executable, __file__, "--large-child"], capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items())
        print(f"40k surface (subdivided phantom, {r['vertices']} vertices, {r['tets']} tetrahedra): "
              f"{r['wall_s']:.1f} s wall, peak memory {r['peak_mb']:.0f} MB; stages: {stages}")


if __name__ == "__main__":
    main()
