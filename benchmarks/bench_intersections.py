"""Speed and memory of the self-intersection search (core/mesh/intersections.py), printed as medians.

    python benchmarks/bench_intersections.py [--repeats 15] [--skip-large]

Targets: <= 15 ms for the 938-vertex TomTec mesh, <= 30 ms at ~2k vertices, <= 1.5 s at 40k vertices
(80k faces). The shared TomTec mesh needs ../shared/data beside the repository (skipped otherwise). The
40k-vertex cases run in a child process, so that its peak resident memory is their own; the extra memory
of the search itself is measured with tracemalloc (numpy reports its buffers to it).
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_phantom
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.mesh.intersections import find_self_intersections
from rv_parcellation.core.mesh.repair import repair_surface

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"


def timed(vertices, faces, repeats: int, **kwargs) -> dict:
    """Median, min and max wall time (s) over ``repeats`` calls, the result of the last, and the peak extra
    memory (MB, tracemalloc) of one more call."""
    find_self_intersections(vertices, faces, **kwargs)  # warm-up
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = find_self_intersections(vertices, faces, **kwargs)
        walls.append(time.perf_counter() - start)
    tracemalloc.start()
    find_self_intersections(vertices, faces, **kwargs)
    peak_mb = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return {"median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls), "count": result.count,
            "complete": result.complete, "extra_mb": peak_mb, "vertices": len(vertices), "faces": len(faces)}


def line(name: str, r: dict, repeats: int) -> str:
    return (f"{name} ({r['vertices']} vertices, {r['faces']} faces): median {1e3 * r['median_s']:.1f} ms over "
            f"{repeats} (min {1e3 * r['min_s']:.1f}, max {1e3 * r['max_s']:.1f}); {r['count']} crossing pairs"
            f"{'' if r['complete'] else ' (stopped early)'}; extra memory {r['extra_mb']:.1f} MB")


def with_giant_triangle(vertices, faces, size: float):
    """The surface plus one triangle ``size`` times as large, through its centre."""
    centre, extent = vertices.mean(axis=0), np.ptp(vertices, axis=0).max()
    giant = centre + size * extent * np.array([[-1.0, -1.0, -0.3], [1.1, -0.2, 0.4], [-0.1, 1.2, -0.1]])
    return np.vstack([vertices, giant]), np.vstack([faces, len(vertices) + np.arange(3)])


def fan_capped(phantom):
    """The phantom with its valve faces removed and the holes capped by fans (repair's caps)."""
    repaired = repair_surface(phantom.ed_vertices_mm, phantom.faces[~phantom.valve_faces])
    return repaired.vertices_mm, repaired.faces


def small_figures(repeats: int) -> None:
    if SHARED.is_dir():
        for frame in ("ed", "es"):
            mesh = read_mesh(SHARED / f"synthetic_{frame}.vtk")
            print(line(f"shared TomTec {frame.upper()}", timed(mesh.vertices_mm, mesh.faces, repeats), repeats))
    else:
        print(f"shared TomTec data not found at {SHARED}: TomTec figures skipped")
    phantom = make_phantom()
    print(line("phantom ED (make_phantom())", timed(phantom.ed_vertices_mm, phantom.faces, repeats), repeats))
    larger = make_phantom(resolution=42)
    print(line("phantom ED (resolution=42)", timed(larger.ed_vertices_mm, larger.faces, repeats), repeats))
    print(line("phantom, fan-capped valve holes", timed(*fan_capped(phantom), repeats), repeats))
    pushed = phantom.ed_vertices_mm.copy()
    k = int(np.argmax(pushed[:, 1]))
    pushed[k, 1] = pushed[:, 1].min() - 5.0
    print(line("phantom, one vertex pulled through the far wall", timed(pushed, phantom.faces, repeats), repeats))
    print(line("  the same with max_pairs=1", timed(pushed, phantom.faces, repeats, max_pairs=1), repeats))


def large_case(repeats: int) -> dict:
    """Run in a child process: the 40k-vertex subdivided phantom and hostile variants of it."""
    phantom = subdivide_phantom(make_phantom(resolution=46), levels=2)  # 40,738 vertices
    v, f = phantom.ed_vertices_mm, phantom.faces
    rng = np.random.default_rng(0)
    cases = {
        "40k subdivided phantom ED": (v, f, {}),
        "40k subdivided phantom ES": (phantom.es_vertices_mm, f, {}),
        "40k, fan-capped valve holes": (*fan_capped(phantom), {}),
        "40k + one giant triangle (3 x the mesh)": (*with_giant_triangle(v, f, 3.0), {}),
        "40k + one giant triangle (1e6 x the mesh)": (*with_giant_triangle(v, f, 1e6), {}),
        "40k, all vertices at one point": (np.zeros_like(v), f, {}),
        "40k crumpled into a 1 mm ball, max_pairs=1": (rng.normal(size=v.shape), f, {"max_pairs": 1}),
        "40k crumpled into a 1 mm ball (work budget)": (rng.normal(size=v.shape), f, {}),
    }
    out = {}
    for name, (vertices, faces, kwargs) in cases.items():
        out[name] = timed(vertices, faces, repeats if "crumpled" not in name else 1, **kwargs)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--skip-large", action="store_true")
    parser.add_argument("--large-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.large_child:
        print(json.dumps(large_case(args.repeats)))
        return
    small_figures(args.repeats)
    if not args.skip_large:
        large_repeats = max(1, args.repeats // 3)
        out = subprocess.run([sys.executable, __file__, "--large-child", "--repeats", str(large_repeats)],
                             capture_output=True, text=True, check=True)
        results = json.loads(out.stdout.strip().splitlines()[-1])
        peak = results.pop("peak_rss_mb")
        for name, r in results.items():
            print(line(name, r, large_repeats if "crumpled" not in name else 1))
        print(f"40k child process: peak resident memory {peak:.0f} MB (Python, numpy, the phantoms and the search)")


if __name__ == "__main__":
    main()
