"""The log-domain reconstruction's solver against the one the issue and the authors' published code use.

    python benchmarks/bench_reconstruction_solvers.py [--repeats 1]

The remodelling issue asks for scipy's L-BFGS; ``reconstruction.reconstruct_log`` uses Levenberg–Marquardt
(Gauss–Newton) steps instead. The authors' published code (gbernardino/rvmep) minimises the same energy with
scipy's L-BFGS-B at its default tolerances, from the reference vertices and identity frames. This script
runs both on the inlet circumferential case (the one whose strain error is farthest from the paper's) at
the λ the volume search finds, and prints per surface: wall time (median), iterations, energy, the volume
gained and the strain reconstruction error (% of the largest imposed strain). Equal energies and errors
show that the error belongs to the energy, not to the solver.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from timing import median_s

from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation.geodesics import landmark_distances
from rv_parcellation.core.remodelling.cases import load_case
from rv_parcellation.core.remodelling.growth import imposed_strain, remodel, strain_weight
from rv_parcellation.core.remodelling.local_description import describe, face_frames, with_strain
from rv_parcellation.core.remodelling.reconstruction import _edge_vectors, _log_energy_and_gradient, reconstruct_log
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
from rv_parcellation.core.strain.surface_strain import strain_between

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"
CASE = "inlet_circumferential"


def surfaces() -> dict:
    """name -> (vertices, faces, landmarks, valve faces, target ml)."""
    out = {}
    if SHARED.is_dir():
        mesh = read_mesh(SHARED / "synthetic_ed.vtk")
        s = prepare_surface(mesh.vertices_mm, mesh.faces)
        out["TomTec ED (938 vertices)"] = (s.vertices_mm, s.faces, s.landmarks, s.valve_faces, 1.0)
    p = make_phantom()
    out[f"phantom ({len(p.ed_vertices_mm)} vertices)"] = (p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces, 2.0)
    return out


def lbfgs_defaults(description, reference_mm: np.ndarray) -> tuple[np.ndarray, float, int]:
    """scipy L-BFGS-B at its default tolerances from the reference vertices and identity frames, no gauge
    held (the authors' setting): (vertices, energy, iterations)."""
    n = len(reference_mm)
    z0 = np.concatenate([reference_mm.ravel(), np.zeros(3 * len(description.faces))])
    tails, heads, d = _edge_vectors(description)
    result = minimize(_log_energy_and_gradient, z0, jac=True, method="L-BFGS-B",
                      args=(description, tails, heads, d, -1, -1, n))
    return result.x[:3 * n].reshape(n, 3), float(result.fun), int(result.nit)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    case = load_case(CASE)
    for name, (v, f, lm, valve, target) in surfaces().items():
        frame = anatomical_frame(v, f, lm, valve)
        scale = remodel(v, f, lm, case, valve, target_ml=target, frame=frame).scale
        weight = strain_weight(landmark_distances(v, f, lm), f, case, frame)
        reference = describe(v, f)
        strained = with_strain(reference, imposed_strain(reference, face_frames(v, f), frame.circumferential, weight,
                                                         scale))
        imposed = scale * weight
        ok = frame.myocardial
        print(f"{name}: {CASE} at λ = {scale:.4f} (+{target:g} ml), largest imposed strain "
              f"{100 * imposed[ok].max():.2f}% (valve faces weigh 1 here, as in the authors' code)", flush=True)
        anchor = int(np.argmin(weight))
        runs = {
            "Gauss-Newton (reconstruct_log)": lambda d=strained, x=v, a=anchor: _gauss_newton_run(d, x, a),
            "L-BFGS-B, scipy defaults, identity frames": lambda d=strained, x=v: lbfgs_defaults(d, x),
        }
        for label, run in runs.items():
            start = time.perf_counter()
            vertices, energy, iterations = run()
            seconds = time.perf_counter() - start
            if args.repeats > 1:
                seconds = median_s(run, args.repeats, warm_up=False)
            obtained = strain_between(v, vertices, f, frame).components("small")["circumferential"]
            error = 100 * np.abs(obtained[ok] - imposed[ok]).mean() / imposed[ok].max()
            print(f"  {label}: {seconds:.1f} s, {iterations} iterations, energy {energy:.6f}, "
                  f"volume {enclosed_volume_ml(vertices, f) - enclosed_volume_ml(v, f):+.3f} ml, "
                  f"strain error {error:.2f}% of the largest", flush=True)


def _gauss_newton_run(description, reference_mm, anchor):
    result = reconstruct_log(description, reference_mm, anchor, tolerance=1e-10)
    return result.vertices_mm, result.energy, result.iterations


if __name__ == "__main__":
    main()
