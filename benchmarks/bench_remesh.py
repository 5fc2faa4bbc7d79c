"""Figures of the isotropic remesher (core/mesh/remesh.py), in this process.

    python benchmarks/bench_remesh.py [--repeats 3] [--skip-large]

- the ~2k-vertex phantom (subdivided once: ~6k vertices in, remeshed to ~2k) and the 1.5k-vertex phantom
  remeshed to ~2k vertices (target: a few seconds);
- the phantom subdivided twice (~25k vertices) remeshed to ~40k vertices (target: under a minute);
- the shared TomTec frame (938 vertices) at 2 and 3 mm.

Each line: median wall time, vertices out, edge length median and spread, smallest angle, the largest
distance to the original, and the seconds per stage of the last run.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from timing import median_s

from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_phantom
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.mesh.remesh import estimated_vertices, remesh
from rv_parcellation.core.mesh.volume import surface_area_mm2

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"


def edge_for(vertices_mm: np.ndarray, faces: np.ndarray, n_vertices: int) -> float:
    """The target edge (mm) that gives about ``n_vertices`` on this surface."""
    area = surface_area_mm2(vertices_mm, faces)
    return float(np.sqrt(estimated_vertices(area, 1.0) / n_vertices))  # vertices scale as 1 / edge²


def bench(name: str, vertices_mm: np.ndarray, faces: np.ndarray, edge_mm: float, repeats: int) -> None:
    seconds = median_s(lambda: remesh(vertices_mm, faces, edge_mm), repeats, warm_up=False)
    r = remesh(vertices_mm, faces, edge_mm)
    e = r.edge_length_mm
    stages = ", ".join(f"{k} {v:.1f}" for k, v in r.timings_s.items() if k != "total")
    print(f"{name}: {len(vertices_mm)} -> {len(r.vertices_mm)} vertices at {edge_mm:.2f} mm: {seconds:.1f} s "
          f"(median of {repeats}); edges median {e['median']:.2f} mm, p05-p95 {e['p05']:.2f}-{e['p95']:.2f}, "
          f"{100 * e['within_half']:.1f}% within [0.5, 1.5] L; smallest angle {r.min_angle_deg['input']['min']:.1f} -> "
          f"{r.min_angle_deg['output']['min']:.1f} deg; max distance {r.max_distance_mm:.2f} mm; stages (s): {stages}",
          flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-large", action="store_true", help="skip the ~40k-vertex remeshing")
    args = parser.parse_args()
    phantom = make_phantom()
    v, f = phantom.ed_vertices_mm, phantom.faces
    bench("phantom", v, f, edge_for(v, f, 2000), args.repeats)
    fine = subdivide_phantom(phantom, 1)
    bench("phantom subdivided once", fine.ed_vertices_mm, fine.faces, edge_for(v, f, 2000), args.repeats)
    if SHARED.is_dir():
        mesh = read_mesh(SHARED / "synthetic_ed.vtk")
        for edge in (2.0, 3.0):
            bench("TomTec ED", mesh.vertices_mm, mesh.faces, edge, args.repeats)
    if not args.skip_large:
        large = subdivide_phantom(phantom, 2)
        bench("phantom subdivided twice", large.ed_vertices_mm, large.faces, edge_for(v, f, 40000),
              max(1, args.repeats // 2))


if __name__ == "__main__":
    main()
