"""Figures of synthetic remodelling (the targets of the remodelling issue), in this process.

    python benchmarks/bench_remodel.py [--repeats 3] [--skip-validate] [--skip-large]

- one local case (rvot_longitudinal, +5 ml, the regula falsi included) on the shared 938-vertex TomTec
  frame with +1 ml (+5 ml is out of reach of that 24 ml ventricle) and on a 1.5k-vertex phantom with
  +5 ml: median wall time (target <= 10 s on the 938-vertex mesh);
- one reconstruction of each variant on the phantom (linear, log-domain), and the linear variant's
  shrinkage (smallest det f_t, the volume it loses);
- ``validate`` (the nine cases with their parcellations) on the TomTec frame and a ~2k-vertex phantom
  (targets <= 120 s and <= 300 s);
- one log-domain reconstruction at ~6k and ~12k vertices with the process's peak memory, and the
  refusal at 40k vertices (beyond ``reconstruction.VERTEX_LIMIT``).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from timing import median_s

from rv_parcellation.core.errors import RVParcellationError
from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation.geodesics import landmark_distances
from rv_parcellation.core.remodelling.cases import PAPER_CASES, load_case
from rv_parcellation.core.remodelling.growth import imposed_strain, remodel, strain_weight
from rv_parcellation.core.remodelling.local_description import describe, face_frames, with_strain
from rv_parcellation.core.remodelling.reconstruction import reconstruct_linear, reconstruct_log
from rv_parcellation.core.remodelling.validation import validate_cases
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tomtec_synthetic"


def surfaces() -> dict:
    out = {}
    if SHARED.is_dir():
        mesh = read_mesh(SHARED / "synthetic_ed.vtk")
        s = prepare_surface(mesh.vertices_mm, mesh.faces, str(SHARED / "landmarks.json"))
        out["TomTec ED (938 vertices)"] = (s.vertices_mm, s.faces, s.landmarks, s.valve_faces, 1.0)
    p = make_phantom()
    out[f"phantom ({len(p.ed_vertices_mm)} vertices)"] = (p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces, 5.0)
    return out


def local_case(repeats: int) -> None:
    case = load_case("rvot_longitudinal")
    for name, (v, f, lm, valve, target) in surfaces().items():
        def run(v=v, f=f, lm=lm, valve=valve, target=target):
            return remodel(v, f, lm, case, valve, target_ml=target)

        seconds = median_s(run, repeats, warm_up=False)
        result = run()
        print(f"{name}: rvot_longitudinal +{target:g} ml: {seconds:.1f} s, {result.iterations} reconstructions "
              f"(target <= 10 s on the 938-vertex mesh)", flush=True)


def shrinkage() -> None:
    p = make_phantom()
    v, f, lm, valve = p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces
    frame = anatomical_frame(v, f, lm, valve)
    case = load_case("apex_circumferential")
    weight = strain_weight(landmark_distances(v, f, lm), f, case, frame)
    d = describe(v, f)
    anchor = int(np.argmin(weight))
    for scale in (0.0, 0.2, 0.5):
        strained = with_strain(d, imposed_strain(d, face_frames(v, f), frame.circumferential, weight, scale))
        linear = reconstruct_linear(strained, v, anchor)
        log = reconstruct_log(strained, v, anchor)
        smallest_det = np.linalg.det(linear.frames).min()
        print(f"phantom apex_circumferential λ = {scale}: linear {linear.seconds:.2f} s, volume "
              f"{enclosed_volume_ml(linear.vertices_mm, f):.1f} ml, smallest det f {smallest_det:.3f}; "
              f"log-domain {log.seconds:.2f} s ({log.iterations} steps), volume "
              f"{enclosed_volume_ml(log.vertices_mm, f):.1f} ml (reference {enclosed_volume_ml(v, f):.1f} ml)",
              flush=True)


def validate_figures() -> None:
    cases = [load_case(c) for c in PAPER_CASES]
    two_k = make_phantom(resolution=42)
    runs = dict(surfaces())
    runs[f"phantom ({len(two_k.ed_vertices_mm)} vertices)"] = (two_k.ed_vertices_mm, two_k.faces, two_k.landmarks,
                                                               two_k.valve_faces, 5.0)
    for name, (v, f, lm, valve, target) in runs.items():
        start = time.perf_counter()
        _, outcomes = validate_cases(v, f, lm, cases, valve, local_target_ml=target)
        ran = sum(o.error is None for o in outcomes)
        print(f"{name}: validate, nine cases at +{target:g} ml / +10%: {time.perf_counter() - start:.0f} s "
              f"({ran} ran; targets <= 120 s at 938 vertices, <= 300 s at ~2k)", flush=True)


def memory_large() -> None:
    """One log-domain reconstruction at ~6k and ~12k vertices (peak memory of the process), and the refusal
    at 40k (beyond the limit)."""
    import resource

    from rv_parcellation.core.remodelling.reconstruction import VERTEX_LIMIT

    for resolution, levels in ((36, 1), (50, 1), (46, 2)):
        p = subdivide_phantom(make_phantom(resolution=resolution), levels)
        v, f, lm, valve = p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces
        if len(v) > VERTEX_LIMIT:
            try:
                reconstruct_log(describe(v, f), v)
            except RVParcellationError as error:
                print(f"{len(v)} vertices: refused at once: {error}", flush=True)
            continue
        frame = anatomical_frame(v, f, lm, valve)
        weight = strain_weight(landmark_distances(v, f, lm), f, load_case("rvot_longitudinal"), frame)
        d = describe(v, f)
        strained = with_strain(d, imposed_strain(d, face_frames(v, f), frame.longitudinal, weight, 0.2))
        start = time.perf_counter()
        result = reconstruct_log(strained, v, int(np.argmin(weight)), tolerance=1e-7)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{len(v)} vertices: one log-domain reconstruction {time.perf_counter() - start:.1f} s, "
              f"{result.iterations} steps, process peak {peak:.0f} MB so far", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-validate", action="store_true")
    parser.add_argument("--skip-large", action="store_true")
    args = parser.parse_args()
    local_case(args.repeats)
    shrinkage()
    if not args.skip_validate:
        validate_figures()
    if not args.skip_large:
        memory_large()


if __name__ == "__main__":
    main()
