"""What ``rvparc compare A B`` runs: two surfaces of one RV read, prepared, parcellated and compared.

Writes ``compare.json`` (volumes, Dice, node-to-node and node-to-surface distances, regional volumes of
both and their differences, the regional EF of both and their differences when both have an ES frame, the
regions' meeting points and how far they moved), ``compare.vtk`` (surface
A with each vertex's distance to B as point data) and ``compare.png`` (A coloured by that distance).
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import LandmarkError, OptionError
from ..inputs.subject import Subject, load_subject
from ..io import require_file
from ..outputs.results import json_finite
from ..parcellation.clipping import REGIONS
from ..parcellation.cycle import parcellate_ed_es, parcellate_surface
from ..parcellation.single_frame import Parcellation
from ..progress import teller
from ..reproducibility.shape_difference import ShapeDifference, align_by_landmarks, meeting_points, shape_difference

__all__ = ["COMPARE_OUTPUTS", "CompareJob", "run_compare", "format_compare", "ed_parcellation_and_ef"]

COMPARE_OUTPUTS = ["compare.json", "compare.vtk", "compare.png"]


@dataclass(frozen=True)
class CompareJob:
    """A finished comparison: the two subjects, the shape difference and compare.json's content."""

    a: object
    b: object
    difference: ShapeDifference
    document: dict


def _meeting_displacement(points_a: np.ndarray, points_b: np.ndarray) -> list[float]:
    """For each meeting point of A, the distance to the nearest meeting point of B (mm)."""
    if not len(points_a) or not len(points_b):
        return []
    return [float(np.linalg.norm(points_b - p, axis=1).min()) for p in points_a]


def ed_parcellation_and_ef(subject: Subject) -> tuple[Parcellation, dict | None]:
    """The subject's ED parcellation, and its EF (%) per region and ``total`` when it has an ES frame."""
    if subject.es_vertices_mm is None:  # as rvparc parcellate measures it: refined until its estimate is met
        return parcellate_surface(subject.ed_vertices_mm, subject.faces, subject.landmarks), None
    beat = parcellate_ed_es(subject.ed_vertices_mm, subject.es_vertices_mm, subject.faces, subject.landmarks)
    return beat.ed, dict(beat.ejection_fraction_percent)


def _ef_differences(ef_a: dict | None, ef_b: dict | None) -> dict | None:
    """Per region and total: both EFs (%) and B − A in EF points; None unless both readings have one."""
    if ef_a is None or ef_b is None:
        return None
    return {k: {"a_percent": ef_a[k], "b_percent": ef_b[k], "difference_points": ef_b[k] - ef_a[k]} for k in ef_a}


def _remeshed_subject(mesh, landmarks, edge_mm: float) -> Subject:
    """Surface ``mesh`` prepared, remeshed to edges of ``edge_mm`` (its landmarks carried) and prepared again."""
    from .remesh_job import prepare_file, remesh_prepared

    name, prepared = prepare_file(mesh, landmarks)
    remeshed = remesh_prepared(prepared, edge_mm)
    p, r = remeshed.prepared, remeshed.result
    report = list(prepared.report) + [
        f"remeshed to {edge_mm:g} mm edges: {len(r.vertices_mm)} vertices (median edge "
        f"{r.edge_length_mm['median']:.2f} mm, at most {r.max_distance_mm:.2f} mm from the original); landmarks "
        "carried by closest point"]
    return Subject(f"{name} remeshed {edge_mm:g} mm", p.vertices_mm, None, p.faces, p.valve_faces, p.landmarks,
                   report=report + list(p.report))


def _check_shared_landmarks(landmarks, a: Subject, b: Subject, remesh_mm: float | None) -> None:
    """LandmarkError when one file of vertex numbers was given for two surfaces of different topologies."""
    from ..landmarks import names_vertices

    if remesh_mm is not None or not isinstance(landmarks, (str, Path)) or not str(landmarks).lower().endswith(".json"):
        return
    counts = [len(s.repair.vertex_map) if s.repair is not None else len(s.ed_vertices_mm) for s in (a, b)]
    if counts[0] != counts[1] and names_vertices(landmarks):
        raise LandmarkError(
            f"--landmarks {Path(landmarks).name} numbers vertices, but A ({counts[0]} vertices) and B "
            f"({counts[1]} vertices) are meshed differently, so its numbers name other places on B: "
            "give the sets as points (\"points_mm\") or use --landmarks auto")


def run_compare(mesh_a, mesh_b, folder=None, landmarks="auto",
                progress: Callable[[str], None] | None = None, align: bool = False,
                remesh_mm: float | None = None, es_a=None, es_b=None) -> CompareJob:
    """Compare surface B against surface A (module docstring); landmarks found on each by ``landmarks``.

    With ``align``, B is first moved rigidly onto A by its apex and valve centres (two acquisitions that
    do not share a coordinate frame); the shape figures are then of the aligned B.

    With ``remesh_mm``, B (A itself when ``mesh_b`` is None) is remeshed isotropically to that edge length
    first (:func:`.remesh_job.remesh_prepared`: open valve rims kept, landmarks carried by closest point),
    as the paper compared each surface with its remeshed self (§3.4). A is never remeshed.

    ``es_a`` and ``es_b`` are ES surfaces of the two readings (a TomTec zip brings its own): with an ES
    frame on both sides the regional EFs are compared too. The shape figures are of the ED surfaces.

    Raises
    ------
    RVParcellationError
        Any problem with either input, in one line.
    """
    say = teller(progress)
    if mesh_b is None:
        if remesh_mm is None:
            raise OptionError("give the second surface B (or --remesh EDGE_MM to compare A with its remeshed self)")
        mesh_b = mesh_a
    if remesh_mm is not None and es_b is not None:
        raise OptionError("--remesh remeshes one surface: give no ES surface for B with it")
    for mesh in (mesh_a, mesh_b, es_a, es_b):  # every path before any work
        if mesh is not None:
            require_file(mesh)
    subjects = []
    for k, (mesh, es_mesh) in enumerate(((mesh_a, es_a), (mesh_b, es_b))):
        subject = load_subject(mesh, es_mesh, landmarks=landmarks) if k == 0 or remesh_mm is None else \
            _remeshed_subject(mesh, landmarks, remesh_mm)
        for line in subject.report:
            say(f"{subject.name}: {line}")
        subjects.append(subject)
    a, b = subjects
    _check_shared_landmarks(landmarks, a, b, remesh_mm)
    if align:
        b = replace(b, ed_vertices_mm=align_by_landmarks(b.ed_vertices_mm, b.landmarks, a.ed_vertices_mm, a.landmarks))
        subjects = [a, b]
    say(f"comparing {b.name} against {a.name}{' (aligned by the landmarks)' if align else ''}")
    difference = shape_difference(a.ed_vertices_mm, a.faces, b.ed_vertices_mm, b.faces)
    (parcel_a, ef_a), (parcel_b, ef_b) = (ed_parcellation_and_ef(s) for s in subjects)
    parcels = [parcel_a, parcel_b]
    points = [meeting_points(s.ed_vertices_mm, s.faces, p.distances.as_columns()) for s, p in zip(subjects, parcels)]
    regional = {r: {"a_ml": parcels[0].volumes_ml[r], "b_ml": parcels[1].volumes_ml[r],
                    "difference_ml": parcels[1].volumes_ml[r] - parcels[0].volumes_ml[r],
                    "difference_percent": 100.0 * (parcels[1].volumes_ml[r] / parcels[0].volumes_ml[r] - 1.0)}
                for r in REGIONS}
    document = {"a": a.name, "b": b.name, "aligned": align, "remesh_mm": remesh_mm, **difference.document(),
                "regional_volumes": regional, "regional_ef": _ef_differences(ef_a, ef_b),
                "meeting_points_mm": {"a": points[0], "b": points[1],
                                      "displacement_mm": _meeting_displacement(points[0], points[1])},
                "report": {"a": a.report, "b": b.report}, "files": COMPARE_OUTPUTS}
    job = CompareJob(a, b, difference, json_finite(document))
    if folder is not None:
        _write(Path(folder), job)
    return job


def _write(folder: Path, job: CompareJob) -> None:
    from ..io import write_vtk_polydata
    from ..outputs.plots import plot_face_maps

    a = job.a
    (folder / "compare.json").write_text(json.dumps(job.document, indent=1, allow_nan=False) + "\n")
    write_vtk_polydata(folder / "compare.vtk", a.ed_vertices_mm, a.faces,
                       point_data={"distance_to_b_mm": job.difference.a_to_b_mm})
    per_face = job.difference.a_to_b_mm[a.faces].mean(axis=1)
    maps = {f"{a.name}: distance to {job.b.name}": per_face}
    plot_face_maps(folder / "compare.png", a.ed_vertices_mm, a.faces, maps, int(a.landmarks.apex[0]),
                   unit="distance (mm)")


def format_compare(job: CompareJob) -> str:
    """Plain text: the figures of compare.json."""
    d = job.document
    n2s = d["node_to_surface_mm"]
    lines = [f"{d['b']} against {d['a']}",
             f"volume: {d['volume_a_ml']:.2f} -> {d['volume_b_ml']:.2f} ml ({d['volume_difference_ml']:+.2f} ml, "
             f"{d['volume_difference_percent']:+.2f}%); Dice {d['dice']:.4f}",
             f"node to surface (mm): A->B mean {n2s['a_to_b_mean']:.3f} max {n2s['a_to_b_max']:.3f}; "
             f"B->A mean {n2s['b_to_a_mean']:.3f} max {n2s['b_to_a_max']:.3f}"]
    if d["node_to_node_mean_mm"] is not None:
        lines.append(f"node to node (mm): mean {d['node_to_node_mean_mm']:.3f}")
    for r in REGIONS:
        v = d["regional_volumes"][r]
        ef = "" if d["regional_ef"] is None else (
            f"; EF {d['regional_ef'][r]['a_percent']:.1f} -> {d['regional_ef'][r]['b_percent']:.1f}% "
            f"({d['regional_ef'][r]['difference_points']:+.1f} points)")
        lines.append(f"{r}: {v['a_ml']:.2f} -> {v['b_ml']:.2f} ml ({v['difference_percent']:+.2f}%){ef}")
    moved = d["meeting_points_mm"]["displacement_mm"]
    if moved:
        lines.append("regions' meeting point moved by " + ", ".join(f"{m:.2f}" for m in moved) + " mm")
    return "\n".join(lines)
