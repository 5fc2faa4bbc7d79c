"""Readings of the paper's remodelling, one by one, over a folder of ED frames (issue 19, item 1).

    python benchmarks/bench_remodel_readings.py FOLDER [--readings a,b,...] [-j 2]

FOLDER holds surfaces (OBJ, VTK, STL, PLY) that ``--landmarks auto`` fits, e.g. the ED frames of real
TomTec exports. Each reading changes one thing against METHOD.md §8 and runs the six local cases at the
paper's +5 ml; the table gives, per case, the meshes that reached +5 ml, the mean largest imposed strain
and strain error over them (the paper's (largest strain, +5 ml) pairs are the calibration), and the
largest valve stretch. The readings:

- ``method``: METHOD.md §8 as the code does it (valve faces at weight 100);
- ``gaussian_sd``: g = exp(−d²/(2ω²)), ω = 15 mm a standard deviation (a case file's ``omega_mm`` 21.21);
- ``no_valve_factor``: h = 1 (the valves only through ε = 0 on the valve faces);
- ``valve_centre``: d_t and d_p from the valve's centre (the valve vertex nearest its ring's centroid)
  instead of its ring; the valve's whole area gives the ring's distances outside the valve faces, so it
  is the same as ``method``;
- ``length_cm``, ``length_tenth_mm``: lengths in cm (0.1 mm), i.e. the energy's λ1 against λ2 scaled by
  0.01 (100): the surface, ω and the target scaled, the figures dimensionless;
- ``reference_edge_angles``: the frames' relative rotations R_ij kept from the reference instead of their
  edge angles θ read off the strained triangles (ψ kept in both);
- ``valve_weight_1``: the paper's weight 1 for the valve faces (only the gauge face held).

Readings combine with ``+`` (``gaussian_sd+valve_weight_1``).

Two readings are not options of the code (``reference_edge_angles`` replaces ``growth.with_strain``, and
the lengths scale ``growth.VOLUME_TOLERANCE_ML`` with the volume); the script sets them for its own run.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from rv_parcellation.core.errors import SurfaceError
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.parcellation.geodesics import SurfaceDistances, geodesic_distance_mm, landmark_distances
from rv_parcellation.core.remodelling import growth
from rv_parcellation.core.remodelling.cases import load_case
from rv_parcellation.core.remodelling.validation import strain_reconstruction_error
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame

LOCAL_CASES = ("apex_circumferential", "apex_longitudinal", "inlet_circumferential", "inlet_longitudinal",
               "rvot_circumferential", "rvot_longitudinal")
READINGS = ("method", "gaussian_sd", "no_valve_factor", "valve_centre", "length_cm", "length_tenth_mm",
            "reference_edge_angles", "valve_weight_1")
LENGTH_SCALE = {"length_cm": 0.1, "length_tenth_mm": 10.0}
SUFFIXES = (".obj", ".vtk", ".stl", ".ply")


def _reference_edge_angles(description, strain_local):
    """:func:`.local_description.with_strain` with the reference's R_ij kept (θ not read off again)."""
    stretch = np.eye(2) + np.asarray(strain_local, dtype=np.float64)
    return replace(description, coords_mm=np.einsum("mab,mib->mia", stretch, description.coords_mm))


def _from_valve_centres(v, f, landmarks, valve_faces, apex_mm) -> SurfaceDistances:
    valve_vertices = np.unique(f[valve_faces])
    columns = []
    for ring in (landmarks.tricuspid, landmarks.pulmonary):
        centre = valve_vertices[np.argmin(np.linalg.norm(v[valve_vertices] - v[ring].mean(axis=0), axis=1))]
        columns.append(geodesic_distance_mm(v, f, np.array([centre])))
    return SurfaceDistances(columns[0], columns[1], apex_mm)


def _case(name: str, parts: set[str], scale: float):
    case = load_case(name)
    if "gaussian_sd" in parts:
        case = replace(case, omega_mm=case.omega_mm * np.sqrt(2.0))
    if "no_valve_factor" in parts:
        case = replace(case, omega_valves_mm=1e-9)
    if "valve_weight_1" in parts:
        case = replace(case, valve_weight=1.0)
    return replace(case, omega_mm=case.omega_mm * scale, omega_valves_mm=case.omega_valves_mm * scale)


def run_surface(job: tuple[str, tuple[str, ...]]) -> list[dict]:
    """Every reading's six local cases on one surface: one row each."""
    path, readings = job
    mesh = read_mesh(path)
    prepared = prepare_surface(mesh.vertices_mm, mesh.faces, "auto")
    v, f, landmarks, valve = prepared.vertices_mm, prepared.faces, prepared.landmarks, prepared.valve_faces
    frame = anatomical_frame(v, f, landmarks, valve)
    distances = landmark_distances(v, f, landmarks)
    rows = []
    for reading in readings:
        parts = set(reading.split("+"))
        scale = float(np.prod([LENGTH_SCALE.get(part, 1.0) for part in parts]))
        held = (growth.with_strain, growth.VOLUME_TOLERANCE_ML)
        if "reference_edge_angles" in parts:
            growth.with_strain = _reference_edge_angles
        growth.VOLUME_TOLERANCE_ML *= scale ** 3
        reading_distances = (_from_valve_centres(v, f, landmarks, valve, distances.apex_mm)
                             if "valve_centre" in parts else distances)
        reading_distances = SurfaceDistances(*(scale * c for c in reading_distances.as_columns().T))
        try:
            for name in LOCAL_CASES:
                clock = time.perf_counter()
                row = {"surface": Path(path).stem, "reading": reading, "case": name}
                try:
                    result = growth.remodel(scale * v, f, landmarks, _case(name, parts, scale), valve,
                                            target_ml=5.0 * scale ** 3, distances=reading_distances, frame=frame)
                    _, relative, largest = strain_reconstruction_error(scale * v, result, f, frame)
                    row.update(reached=True, largest_strain=largest, strain_error_percent=relative,
                               valve_stretch=result.max_valve_stretch)
                except SurfaceError as error:
                    row.update(reached=False, why=str(error))
                row["seconds"] = time.perf_counter() - clock
                rows.append(row)
        finally:
            growth.with_strain, growth.VOLUME_TOLERANCE_ML = held
    return rows


def table(rows: list[dict], readings: tuple[str, ...]) -> str:
    """The markdown table: per reading and case, reached / largest strain / strain error / valves."""
    lines = ["| reading | " + " | ".join(LOCAL_CASES) + " |", "|---" * (len(LOCAL_CASES) + 1) + "|"]
    for reading in readings:
        cells = []
        for name in LOCAL_CASES:
            mine = [r for r in rows if r["reading"] == reading and r["case"] == name]
            reached = [r for r in mine if r["reached"]]
            cell = f"{len(reached)}/{len(mine)}"
            if reached:
                cell += (f": {statistics.mean(r['largest_strain'] for r in reached):.3f}, "
                         f"{statistics.mean(r['strain_error_percent'] for r in reached):.2f}%, "
                         f"{max(r['valve_stretch'] for r in reached):.4f}")
            cells.append(cell)
        lines.append(f"| {reading} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--readings", default=",".join(READINGS))
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write every row here")
    args = parser.parse_args()
    readings = tuple(args.readings.split(","))
    unknown = {part for reading in readings for part in reading.split("+")} - set(READINGS)
    if unknown:
        raise SystemExit(f"unknown readings {sorted(unknown)}: use {', '.join(READINGS)}")
    paths = sorted(str(p) for p in args.folder.iterdir() if p.suffix.lower() in SUFFIXES)
    if not paths:
        raise SystemExit(f"no surfaces in {args.folder}")
    clock = time.perf_counter()
    with Pool(args.j) as pool:
        rows = [row for rows in pool.map(run_surface, [(p, readings) for p in paths], chunksize=1) for row in rows]
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    print(f"{len(paths)} surfaces, {time.perf_counter() - clock:.0f} s; per case: reached, mean largest imposed "
          "strain, mean strain error (% of max), largest valve abs(stretch - 1)")
    print(table(rows, readings))


if __name__ == "__main__":
    main()
