"""Accuracy of the default volume mesh against a converged one, on regular and irregular surfaces.

    python benchmarks/bench_accuracy.py [--settings default,...] [--surfaces NAME|NAME] [--frames ed,es]
                                        [--reference refined|converged]

For every surface of the test set (the shared TomTec frames when ../shared/data is there, the phantom,
and the phantom triangulated as real files are: anisotropic, jittered, fan-capped valves, open in two
patches) it parcellates once with a converged reference (:data:`REFINED_REFERENCE_MESH` by default, or
:data:`CONVERGED_MESH`: a quarter of fTetWild's default edge length, fully optimised) and once per
candidate setting, and prints the regional volume
differences (%) and the time of each. The accuracy target: every regional volume within 0.3%.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rv_parcellation.core.inputs.phantom import irregular_variants, make_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import (
    CONVERGED_MESH,
    DEFAULT_MESH,
    REFINED_REFERENCE_MESH,
    MeshSettings,
    forget_meshes,
)

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"
TARGET_PERCENT = 0.3
CANDIDATES = {
    "default": DEFAULT_MESH,
    "landed unoptimised": MeshSettings(optimize=False, max_edge_fraction=None),
    "always optimised": replace(DEFAULT_MESH, optimize=True),
    "never optimised": replace(DEFAULT_MESH, optimize=False),
    "optimised 10 passes": MeshSettings(optimize=True, max_iterations=10, max_edge_fraction=None),
}
REFERENCES = {"refined": REFINED_REFERENCE_MESH, "converged": CONVERGED_MESH}


def accuracy_surfaces(frames=("ed",)) -> dict:
    """name -> (vertices_mm, faces, landmarks) of the prepared test surfaces (repaired, landmarks found)."""
    raw = {}
    if SHARED.is_dir():
        landmarks = json.loads((SHARED / "landmarks.json").read_text())
        for frame in frames:
            mesh = read_mesh(SHARED / f"synthetic_{frame}.vtk")
            raw[f"TomTec {frame.upper()}"] = (mesh.vertices_mm, mesh.faces, "tomtec")
            keep = np.ones(len(mesh.faces), dtype=bool)
            keep[landmarks["valve_faces"]] = False
            raw[f"TomTec {frame.upper()}, fan-capped valves"] = (mesh.vertices_mm, mesh.faces[keep], "auto")
    phantom = make_phantom()
    raw.update(irregular_variants(phantom))
    if "es" in frames:
        raw["phantom ES"] = (phantom.es_vertices_mm, phantom.faces, phantom.landmarks)
    prepared = {}
    for name, (vertices, faces, spec) in raw.items():
        surface = prepare_surface(vertices, faces, spec)
        prepared[name] = (surface.vertices_mm, surface.faces, surface.landmarks)
    return prepared


def regional_ml(vertices, faces, landmarks, settings) -> tuple[np.ndarray, float, int]:
    """(regional volumes (3,) ml, seconds, tetrahedra) on a mesh of fTetWild's own (not one kept from a
    candidate of the same options)."""
    forget_meshes()
    start = time.perf_counter()
    result = parcellate(vertices, faces, landmarks, mesh_settings=settings)
    return (np.array([result.volumes_ml[r] for r in REGIONS]), time.perf_counter() - start,
            len(result.volume_mesh.tets))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", default=",".join(CANDIDATES), help="candidates, comma-separated")
    parser.add_argument("--surfaces", default="", help="names, separated by | (default: all)")
    parser.add_argument("--frames", default="ed,es")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--reference", choices=sorted(REFERENCES), default="refined",
                        help="refined: half the edge length, fully optimised, refined once (default); converged: a "
                             "quarter of the edge length, fully optimised (slow)")
    args = parser.parse_args()
    surfaces = accuracy_surfaces(tuple(args.frames.split(",")))
    wanted = [s for s in args.surfaces.split("|") if s] or list(surfaces)
    figures = {}
    for name in wanted:
        vertices, faces, landmarks = surfaces[name]
        reference, seconds, tets = regional_ml(vertices, faces, landmarks, REFERENCES[args.reference])
        print(f"{name} ({len(vertices)} vertices): {args.reference} {np.round(reference, 3).tolist()} ml, "
              f"{tets} tetrahedra, {seconds:.1f} s", flush=True)
        figures[name] = {"reference_ml": reference.tolist(), "reference_tets": tets}
        for label in args.settings.split(","):
            volumes, seconds, tets = regional_ml(vertices, faces, landmarks, CANDIDATES[label])
            error = 100 * (volumes / reference - 1)
            flag = "ok" if np.abs(error).max() <= TARGET_PERCENT else "OVER"
            print(f"  {label:20s} {np.round(error, 3).tolist()} % (max {np.abs(error).max():.3f}, {flag}), "
                  f"{tets} tetrahedra, {seconds:.2f} s", flush=True)
            figures[name][label] = {"error_percent": error.tolist(), "seconds": seconds, "tets": tets}
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
