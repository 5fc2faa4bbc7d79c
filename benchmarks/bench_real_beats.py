"""Real TomTec beats: frames carried, time per beat, TomTec's own figures, and accuracy against references.

    python benchmarks/bench_real_beats.py DATA [--subjects N] [--every K] [--no-reference] [--only NAME ...]

DATA is a folder of TomTec OBJ exports, one sub-folder per subject (``<name>_NNN.obj`` frames,
``<name>_header.txt``, ``<name>.txt``): for example the ``data/`` folder of the public repository
ThoraxcenterBME/right-ventricle-analysis at commit 644e5dd (no licence: use it locally, never commit it).

Per subject it prints the frames carried / meshed afresh / left out, the time of the beat (in this process,
imports excluded) and per frame, our EDV, ESV and EF against TomTec's report and against TomTec's curve
at our ED and ES frames, and the largest estimated regional error. Unless ``--no-reference``, the ED and
ES frames are also parcellated with the same distances on an independent, finer mesh: another fTetWild
run of the beat's settings refined twice where the beat's is refined once (:data:`REFERENCE_REFINEMENTS`:
8x the tetrahedra, about 320k, its boundary four times closer to the surface); cached under
``~/.cache/rv_parcellation/references``. The true regional error is set beside the printed estimate.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from rv_parcellation.core.errors import RVParcellationError
from rv_parcellation.core.inputs.sequence import load_sequence
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.cycle import parcellate_cycle
from rv_parcellation.core.parcellation.mesh_motion import carry_mesh
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import BEAT_MESH, forget_meshes, tetrahedralise

CACHE = Path.home() / ".cache" / "rv_parcellation" / "references"
REFERENCE_REFINEMENTS = 2
"""The reference: an independent fTetWild run of the beat's mesh settings, refined twice (the beat's once):
8x the tetrahedra, the boundary four times closer to the surface. (fTetWild's full optimisation at half
the edge length, tried first, took from 30 s to more than 18 minutes a frame.)"""


def reference_ml(vertices_mm, faces, distances) -> dict:
    """Regional volumes (ml) on the converged reference mesh, cached by the frame's bytes."""
    key = hashlib.sha256(np.ascontiguousarray(vertices_mm).tobytes() + np.ascontiguousarray(faces).tobytes()
                         + np.ascontiguousarray(distances.as_columns()).tobytes() + b"beat mesh refined twice"
                         ).hexdigest()[:24]
    path = CACHE / f"{key}.json"
    if path.is_file():
        return json.loads(path.read_text())
    forget_meshes()  # another fTetWild run, not the mesh the beat kept of this frame
    coarse = tetrahedralise(vertices_mm, faces, BEAT_MESH)
    _, levels = carry_mesh(coarse, vertices_mm, faces, REFERENCE_REFINEMENTS).levels(vertices_mm, faces)
    result = parcellate(vertices_mm, faces, distances=distances, volume_mesh=levels[-1], check_intersections=False)
    volumes = dict(result.volumes_ml, tetrahedra=len(levels[-1].tets),
                   mesh_vs_enclosed_percent=100 * (result.volume_mesh_volume_ml / result.enclosed_volume_ml - 1))
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(volumes))
    return volumes


def subject_folders(data: Path, only: list[str] | None) -> list[Path]:
    folders = sorted(p for p in data.iterdir() if p.is_dir() and any(p.glob("*_header.txt")))
    return [p for p in folders if not only or p.name in only]


def synthetic_beats() -> list[tuple[str, object]]:
    """(name, prepared sequence) of the generated beats: the hard beat on its fitted-like triangulation, and
    the phantom's 25-frame beat on its irregular triangulations (anisotropic, jittered, fan-capped, two
    patches), each variant's vertex moved as its nearest phantom vertex."""
    from scipy.spatial import cKDTree

    from rv_parcellation.core.inputs.phantom import hard_beat, irregular_variants, make_phantom, phantom_sequence
    from rv_parcellation.core.inputs.sequence import prepare_frames

    frames, faces, times, es = hard_beat()
    beats = [("hard beat", frames, faces, times, es, "auto")]
    phantom = make_phantom()
    beat, times = phantom_sequence(phantom, 25)
    motion = beat - phantom.ed_vertices_mm[None]  # (F, n, 3)
    for name, (vertices, faces, landmarks) in irregular_variants(phantom).items():
        nearest = cKDTree(phantom.ed_vertices_mm).query(vertices)[1]
        es = int(np.argmax(np.abs(motion).sum(axis=(1, 2))))
        beats.append((name, vertices[None] + motion[:, nearest], faces, times, es, landmarks))
    out = []
    for name, frames, faces, times, es, landmarks in beats:
        sequence, _ = prepare_frames(frames, faces, landmarks, 0, es, times_ms=times,
                                     names=tuple(str(k) for k in range(len(frames))), name=name, source="-")
        out.append((name, sequence))
    return out


def run_subject(folder, with_reference: bool) -> dict | None:
    try:
        seq = folder[1] if isinstance(folder, tuple) else load_sequence(folder)
        folder = Path(folder[0]) if isinstance(folder, tuple) else folder
        start = time.perf_counter()
        cycle = parcellate_cycle(seq.frames_mm, seq.faces, seq.landmarks, seq.ed, seq.es, seq.times_ms)
        beat_s = time.perf_counter() - start
    except RVParcellationError as error:
        print(f"{folder.name[:22]:22} refused: {error}", flush=True)
        return None
    kinds = [f.mesh for f in cycle.frames]
    ed, es = cycle.frames[cycle.ed], cycle.frames[cycle.es]
    row = {"subject": folder.name, "frames": len(kinds), "carried": kinds.count("carried") + 1,
           "fresh": kinds.count("fresh"), "failed": kinds.count("failed"), "beat_s": beat_s,
           "frame_s": statistics.median(sum(f.timings_s.values()) for f in cycle.frames if f.mesh == "carried"),
           "edv": ed.total_ml, "esv": es.total_ml, "ef": cycle.ejection_fraction_percent["total"],
           "tetrahedra": len(cycle.ed_parcellation.volume_mesh.tets), "ed_mesh_passes": cycle.ed_mesh_passes,
           "worst_estimate_percent": max(100 * f.error_ml[r] / f.volumes_ml[r] for f in cycle.frames if f.error_ml
                                         for r in REGIONS)}
    row["crossing_frames"] = [line for line in cycle.report if "intersects itself" in line]
    ref = seq.reference
    if ref is not None:
        row.update(tomtec_edv=ref.edv_ml, tomtec_esv=ref.esv_ml, tomtec_ef=ref.ef_percent,
                   curve_edv=ref.curve_at(seq.times_ms[cycle.ed]), curve_esv=ref.curve_at(seq.times_ms[cycle.es]))
    if with_reference:
        for label, frame in (("ed", ed), ("es", es)):
            truth = reference_ml(seq.frames_mm[frame.frame], seq.faces, cycle.ed_parcellation.distances)
            row[f"{label}_error_percent"] = {r: 100 * (frame.volumes_ml[r] / truth[r] - 1) for r in REGIONS}
            row[f"{label}_estimate_percent"] = {r: 100 * frame.error_ml[r] / frame.volumes_ml[r] for r in REGIONS}
    return row


def print_row(row: dict) -> None:
    line = (f"{row['subject'][:22]:22} {row['frames']:3d} frames: {row['carried']:3d} carried {row['fresh']:2d} fresh "
            f"{row['failed']:2d} out | beat {row['beat_s']:5.1f} s, {row['frame_s']:.2f} s/frame | "
            f"EDV {row['edv']:7.2f} ESV {row['esv']:7.2f} EF {row['ef']:5.2f}")
    if "tomtec_edv" in row:
        def off(ours, theirs):
            return f"{100 * (row[ours] / row[theirs] - 1):+.2f}%"

        line += (f" | TomTec {row['tomtec_edv']:7.2f} {row['tomtec_esv']:7.2f} {row['tomtec_ef']:5.2f}"
                 f" ({off('edv', 'tomtec_edv')} {off('esv', 'tomtec_esv')} {row['ef'] - row['tomtec_ef']:+.2f} pt;"
                 f" its curve at our frames {off('edv', 'curve_edv')} {off('esv', 'curve_esv')})")
    line += f" | worst estimate {row['worst_estimate_percent']:.2f}% | ED mesh {row['ed_mesh_passes']} pass(es)"
    if row["crossing_frames"]:
        line += f" | {len(row['crossing_frames'])} frames cross themselves: {row['crossing_frames'][0]}"
    if "ed_error_percent" in row:
        for label in ("ed", "es"):
            err, est = row[f"{label}_error_percent"], row[f"{label}_estimate_percent"]
            line += f" | {label.upper()} error/estimate " + " ".join(f"{err[r]:+.3f}/{est[r]:.3f}" for r in REGIONS)
    print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, nargs="?", default=Path("."))
    parser.add_argument("--subjects", type=int, default=None, help="at most this many subjects")
    parser.add_argument("--every", type=int, default=1, help="every K-th subject (a spread over the cohort)")
    parser.add_argument("--only", nargs="*", help="these subject folder names")
    parser.add_argument("--no-reference", action="store_true", help="skip the converged references")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument("--synthetic", action="store_true", help="the generated beats instead of DATA")
    args = parser.parse_args()
    if args.synthetic:
        folders = synthetic_beats()
    else:
        folders = subject_folders(args.data, args.only)[:: args.every][: args.subjects]
    if not folders:
        sys.exit(f"no TomTec subject folders (with a *_header.txt) in {args.data}")
    rows = []
    for folder in folders:
        if (row := run_subject(folder, not args.no_reference)) is not None:
            print_row(row)
            rows.append(row)
    if not rows:
        return
    frames = sum(r["frames"] for r in rows)
    beat_s, frame_s = (statistics.median(r[key] for r in rows) for key in ("beat_s", "frame_s"))
    print(f"\n{len(rows)} subjects, {frames} frames: {sum(r['fresh'] for r in rows)} meshed afresh, "
          f"{sum(r['failed'] for r in rows)} left out; median beat {beat_s:.1f} s, median frame {frame_s:.2f} s")
    tomtec = [r for r in rows if "tomtec_edv" in r]
    if tomtec:
        def worst(ours, theirs, relative=True):
            return max(abs(100 * (r[ours] / r[theirs] - 1)) if relative else abs(r[ours] - r[theirs]) for r in tomtec)
        print(f"against TomTec's report: EDV within {worst('edv', 'tomtec_edv'):.2f}%, ESV within "
              f"{worst('esv', 'tomtec_esv'):.2f}%, EF within {worst('ef', 'tomtec_ef', False):.2f} points; "
              f"against its curve at our frames: EDV within {worst('edv', 'curve_edv'):.3f}%, ESV within "
              f"{worst('esv', 'curve_esv'):.3f}%")
    if "ed_error_percent" in rows[0]:
        pairs = [(abs(r[f"{x}_error_percent"][g]), r[f"{x}_estimate_percent"][g]) for r in rows for x in ("ed", "es")
                 for g in REGIONS]
        print(f"regional error against the converged reference: largest {max(e for e, _ in pairs):.3f}%; the estimate "
              f"bounds it in {sum(e <= s for e, s in pairs)} of {len(pairs)} regions (largest estimate "
              f"{max(s for _, s in pairs):.3f}%)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
