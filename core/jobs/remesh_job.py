"""What ``rvparc remesh`` runs: a surface remeshed at one or more edge lengths, and its regional volumes before
and after (the paper's remeshing table, §3.4).

The surface is read and prepared as for ``parcellate`` (repaired, landmarks chosen). What is remeshed is
the surface as the user's pipeline made it: a surface whose valves were open is remeshed open (its rims
kept where they were) and capped again by the same repair; a closed surface (TomTec's, valves closed by
faces) is remeshed whole, its valve faces (a preset's, a landmarks file's ``valve_vertices``) remeshed as
their own group, the borders between valve and myocardium kept, so that the remeshed surface has its valves
where the original had them. The landmarks are carried by closest point
(:func:`.landmark_transfer.transfer_landmarks`); where the original valve sets held their cap centres
(automatic detection), the remeshed ones get theirs.
Both surfaces are parcellated as by ``rvparc parcellate`` (:func:`.cycle.parcellate_surface`) and the regional
volumes compared.

Writes, per edge length X: ``<stem>_remeshed_<X>mm.<ext>`` (the input's format, UCD for a TomTec zip; an
STL's vertices numbered as an STL reader rebuilds them) and ``.vtk``, ``<stem>_remeshed_<X>mm_landmarks.json``
(vertex indices of those files, with the remeshed valve faces' vertices as ``valve_vertices``); and
``remesh.json``, ``remesh.csv`` and ``remesh.md`` (the table, with the paper's figures beside ours).
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError
from ..inputs.prepare import LandmarkSpec, PreparedSurface, prepare_surface
from ..io import read_mesh, require_file, write_surface, written_suffix
from ..landmarks import LANDMARK_NAMES, Landmarks, remap_landmarks
from ..mesh.remesh import DEFAULT_ITERATIONS, RemeshError, RemeshResult, remesh
from ..mesh.topology import compact, first_occurrence_order
from ..outputs.results import json_finite, write_table
from ..parcellation.clipping import REGIONS
from ..parcellation.cycle import parcellate_surface
from ..parcellation.single_frame import Parcellation
from ..progress import teller
from ..reproducibility.landmark_transfer import transfer_landmarks

__all__ = ["REMESH_TABLES", "PAPER_REMESHING", "RemeshedSurface", "open_surface", "remesh_prepared", "prepare_file",
           "remesh_outputs", "run_remesh", "remesh_markdown"]

REMESH_TABLES = ["remesh.json", "remesh.csv", "remesh.md"]
PAPER_REMESHING = {"geodesic": {"outflow": (0.3, 0.8), "inlet": (0.55, 0.8), "apical": (0.36, 0.9)},
                   "registration": {"outflow": (0.7, 1.9), "inlet": (1.28, 1.9), "apical": (2.04, 5.2)}}
"""The paper's remeshing table (mean absolute regional volume differences, original vs remeshed, over its
population): region -> (ml, %), for the geodesic method and the registration approach."""


@dataclass(frozen=True)
class RemeshedSurface:
    """One remeshing of a prepared surface.

    Attributes
    ----------
    result : RemeshResult
        The remeshed surface as written (open if the input was open) and its figures.
    landmarks : Landmarks
        The carried landmarks, in ``result``'s numbering (what the landmarks file holds).
    prepared : PreparedSurface
        ``result`` prepared for the parcellation (capped again if open), with the carried landmarks (and
        the new cap centres where the original sets held theirs) and the remeshed valve faces.
    valve_faces : (m,) bool array or None
        Which of ``result``'s faces are valve (the original's valve faces remeshed as a group); None when
        the surface given to the remeshing had none (an open one: its valves are holes).
    """

    result: RemeshResult
    landmarks: Landmarks
    prepared: PreparedSurface
    valve_faces: np.ndarray | None = None


def open_surface(prepared: PreparedSurface) -> tuple[np.ndarray, np.ndarray, Landmarks, np.ndarray]:
    """The prepared surface without the caps its repair added: (vertices (n, 3) mm, faces (m, 3), landmarks,
    valve (m,) bool: the faces marked valve that are left, a closed surface's preset valves).

    A surface that was closed is returned whole. Landmarks lose the cap centres (they are not vertices of
    the open surface).
    """
    repair = prepared.repair
    if not repair.holes:
        return prepared.vertices_mm, prepared.faces, prepared.landmarks, np.asarray(prepared.valve_faces, bool)
    kept = ~repair.valve_faces
    used, faces = compact(prepared.faces[kept])
    index = np.full(len(prepared.vertices_mm), -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    sets = {name: index[getattr(prepared.landmarks, name)] for name in LANDMARK_NAMES}
    return (prepared.vertices_mm[used], faces, Landmarks(**{k: v[v >= 0] for k, v in sets.items()}),
            np.asarray(prepared.valve_faces, bool)[kept])


def _with_cap_centres(prepared: PreparedSurface, original: PreparedSurface) -> PreparedSurface:
    """Add each cap centre to the valve set that holds its whole rim, if the original's sets held theirs."""
    held = [any(h.centre_vertex in getattr(original.landmarks, k) for k in LANDMARK_NAMES)
            for h in original.repair.holes]
    if not any(held) or not prepared.repair.holes:
        return prepared
    sets = {k: np.asarray(getattr(prepared.landmarks, k)) for k in LANDMARK_NAMES}
    for hole in prepared.repair.holes:
        for name in ("tricuspid", "pulmonary"):
            if np.isin(hole.loop_vertices, sets[name]).all():
                sets[name] = np.union1d(sets[name], [hole.centre_vertex])
    from dataclasses import replace

    return replace(prepared, landmarks=Landmarks(**sets))


def remesh_prepared(prepared: PreparedSurface, edge_mm: float, iterations: int = DEFAULT_ITERATIONS) -> RemeshedSurface:
    """Remesh a prepared surface (open if its valves were open), carry its landmarks, prepare the result.

    Raises
    ------
    RVParcellationError
        An edge length that makes no sense, or landmarks that cannot be carried.
    """
    vertices, faces, landmarks, valve = open_surface(prepared)
    groups = valve if valve.any() else None  # the valve faces remeshed apart, their rims kept
    result = remesh(vertices, faces, edge_mm, iterations, face_groups=groups)
    if result.self_intersections:
        raise RemeshError(f"remeshed to {edge_mm:g} mm edges, the surface crosses itself ({result.self_intersections} "
                          "pairs of faces): two sheets of it lie closer than about an edge; give a smaller edge length")
    carried = transfer_landmarks(landmarks, vertices, result.vertices_mm, faces, result.faces)
    new_valve = None if groups is None else np.asarray(result.face_groups, bool)
    again = prepare_surface(result.vertices_mm, result.faces, carried, valve_faces=new_valve)
    return RemeshedSurface(result, carried, _with_cap_centres(again, prepared), new_valve)


def prepare_file(mesh, landmarks: LandmarkSpec = "auto") -> tuple[str, PreparedSurface]:
    """(name, prepared surface) of one surface file (not a sequence).

    Raises
    ------
    OptionError
        A TomTec zip (a sequence): give one frame's file.
    """
    mesh = require_file(mesh)
    if mesh.name.lower().endswith(".zip"):
        raise OptionError(f"{mesh.name} is a sequence: remeshing takes one surface file (VTK, OBJ, PLY, STL, UCD)")
    data = read_mesh(mesh)
    return mesh.name.split(".")[0], prepare_surface(data.vertices_mm, data.faces, landmarks)


def _tag(edge_mm: float) -> str:
    return f"{edge_mm:g}mm"


def remesh_outputs(mesh, edges_mm: list[float]) -> list[str]:
    """The names ``run_remesh`` writes for ``mesh`` at these edge lengths."""
    mesh = Path(mesh)
    suffix = written_suffix(mesh)
    names = list(REMESH_TABLES)
    for edge in edges_mm:
        stem = f"{mesh.name.split('.')[0]}_remeshed_{_tag(edge)}"
        names += sorted({stem + suffix, stem + ".vtk"}) + [stem + "_landmarks.json"]
    return names


def _volumes(parcel: Parcellation) -> dict:
    volumes = {r: parcel.volumes_ml[r] for r in REGIONS}
    volumes["total"] = sum(volumes.values())
    return volumes


def _differences(original: dict, remeshed: dict) -> dict:
    return {r: {"original_ml": original[r], "remeshed_ml": remeshed[r], "difference_ml": remeshed[r] - original[r],
                "difference_percent": 100.0 * (remeshed[r] / original[r] - 1.0)} for r in original}


def _check_edges(edges_mm) -> list[float]:
    edges = [float(e) for e in edges_mm]
    if not edges:
        raise OptionError("give at least one edge length (--edge-mm X)")
    bad = [e for e in edges if not (np.isfinite(e) and e > 0)]
    if bad:
        raise RemeshError(f"the target edge length {bad[0]:g} mm makes no sense: give lengths > 0 mm (an RV "
                          "surface: 1-5 mm)")
    if len({_tag(e) for e in edges}) != len(edges):  # the tag names each remeshing's files
        raise OptionError(f"--edge-mm {' '.join(repr(e) for e in edges)}: the edge lengths repeat (to 6 significant "
                          "digits, which name each remeshing's files)")
    return edges


@dataclass(frozen=True)
class RemeshJob:
    """A finished ``rvparc remesh``.

    Attributes
    ----------
    document : dict
        remesh.json's content: the original's figures and, per edge length, the remeshing's figures and
        regional volume differences (``"remeshings": {"<X>mm": {...}}``).
    surfaces : dict
        Edge length (mm) -> the remeshed surface with its carried landmarks.
    """

    document: dict
    surfaces: dict

    @property
    def markdown(self) -> str:
        """The printed tables."""
        return remesh_markdown(self.document)


def run_remesh(mesh, edges_mm: list[float], folder=None, landmarks: LandmarkSpec = "auto",
               iterations: int = DEFAULT_ITERATIONS, progress: Callable[[str], None] | None = None) -> RemeshJob:
    """Remesh a surface at each edge length, parcellate both, write the files (module docstring).

    Returns
    -------
    RemeshJob

    Raises
    ------
    RVParcellationError
        Any problem with the input, the landmarks or an edge length, in one line.
    """
    say = teller(progress)
    edges = _check_edges(edges_mm)
    name, prepared = prepare_file(mesh, landmarks)
    for line in prepared.report:
        say(f"{name}: {line}")
    vertices, faces, _, _ = open_surface(prepared)
    remeshed_surfaces = {}
    for edge in edges:  # every remeshing before any parcellation: a refused edge length costs nothing
        remeshed_surfaces[edge] = remesh_prepared(prepared, edge, iterations)
        r = remeshed_surfaces[edge].result
        say(f"{name}: remeshed at {edge:g} mm: {len(r.vertices_mm)} vertices, median edge "
            f"{r.edge_length_mm['median']:.2f} mm, {r.timings_s['total']:.1f} s")
    state = "open" if prepared.repair.holes else "closed"
    say(f"{name}: parcellating the original ({len(vertices)} vertices, {state}) and each remeshing")
    original = _volumes(parcellate_surface(prepared.vertices_mm, prepared.faces, prepared.landmarks))
    document = {"subject": name, "original": {"vertices": int(len(vertices)), "faces": int(len(faces)),
                                              "volumes_ml": original},
                "remeshings": {}, "paper": PAPER_REMESHING, "report": prepared.report}
    for edge, remeshed in remeshed_surfaces.items():
        r = remeshed.result
        volumes = _volumes(parcellate_surface(remeshed.prepared.vertices_mm, remeshed.prepared.faces,
                                              remeshed.prepared.landmarks))
        document["remeshings"][_tag(edge)] = {**r.document(), "volumes_ml": volumes,
                                              "differences": _differences(original, volumes),
                                              "landmark_sizes": {k: int(np.size(getattr(remeshed.landmarks, k)))
                                                                 for k in LANDMARK_NAMES}}
    document["files"] = remesh_outputs(mesh, edges)
    document = json_finite(document)
    if folder is not None:
        _write(Path(folder), Path(mesh), document, remeshed_surfaces)
    return RemeshJob(document, remeshed_surfaces)


def _write(folder: Path, mesh: Path, document: dict, remeshed_surfaces: dict) -> None:
    from ..landmarks import save_landmarks_json

    suffix = written_suffix(mesh)
    for edge, remeshed in remeshed_surfaces.items():
        stem = f"{document['subject']}_remeshed_{_tag(edge)}"
        v, f, landmarks = remeshed.result.vertices_mm, remeshed.result.faces, remeshed.landmarks
        valve = None if remeshed.valve_faces is None else np.unique(f[remeshed.valve_faces])
        if suffix == ".stl":  # STL keeps no numbering: number as its reader will, so the landmarks fit
            used, f = first_occurrence_order(f)
            new_index = np.full(len(v), -1, dtype=np.int64)
            new_index[used] = np.arange(len(used))
            v, landmarks = v[used], remap_landmarks(landmarks, new_index)
            valve = None if valve is None else np.sort(new_index[valve])
        for ext in {suffix, ".vtk"}:
            write_surface(folder / (stem + ext), v, f)
        save_landmarks_json(folder / f"{stem}_landmarks.json", landmarks, len(v), valve_vertices=valve)
    (folder / "remesh.json").write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    _write_csv(folder / "remesh.csv", document)
    (folder / "remesh.md").write_text(remesh_markdown(document))


def _write_csv(path: Path, document: dict) -> None:
    columns = ["edge_mm", "vertices", "median_edge_mm", "max_distance_mm",
               *(f"{r}_{k}" for r in (*REGIONS, "total") for k in ("original_ml", "remeshed_ml", "difference_ml",
                                                                 "difference_percent"))]
    rows = []
    for m in document["remeshings"].values():
        row = {"edge_mm": m["target_edge_mm"], "vertices": m["vertices"],
               "median_edge_mm": m["edge_length_mm"]["median"], "max_distance_mm": m["max_distance_mm"]}
        row.update({f"{r}_{k}": v for r, d in m["differences"].items() for k, v in d.items()})
        rows.append(row)
    write_table(path, rows, columns)


def remesh_markdown(document: dict) -> str:
    """The remeshing table: regional volumes original vs each remeshing, ours beside the paper's."""
    tags = list(document["remeshings"])
    o = document["original"]
    lines = [f"# Remeshing robustness: {document['subject']} ({o['vertices']} vertices)", "",
             "| region | original (ml) | " + " | ".join(f"{t}: ml (difference)" for t in tags)
             + " | paper, geodesic: mean abs difference | paper, registration |",
             "|---|---|" + "---|" * len(tags) + "---|---|"]
    for region in (*REGIONS, "total"):
        cells = []
        for t in tags:
            d = document["remeshings"][t]["differences"][region]
            cells.append(f"{d['remeshed_ml']:.2f} ({d['difference_ml']:+.2f} ml, {d['difference_percent']:+.2f}%)")
        paper = [PAPER_REMESHING[m].get(region) for m in ("geodesic", "registration")]
        shown = [f"{p[0]:g} ml ({p[1]:g}%)" if p else "–" for p in paper]
        lines.append(f"| {region} | {o['volumes_ml'][region]:.2f} | " + " | ".join(cells)
                     + f" | {shown[0]} | {shown[1]} |")
    lines += ["", "| remeshing | vertices | median edge (mm) | edges within [0.5, 1.5] L | smallest angle (deg) | "
              "max distance to the original (mm) | seconds |", "|---|---|---|---|---|---|---|"]
    for t in tags:
        m = document["remeshings"][t]
        lines.append(f"| {t} | {m['vertices']} | {m['edge_length_mm']['median']:.2f} | "
                     f"{100 * m['edge_length_mm']['within_half']:.1f}% | {m['min_angle_deg']['output']['min']:.1f} | "
                     f"{m['max_distance_mm']:.3f} | {m['timings_s']['total']:.1f} |")
    return "\n".join(lines) + "\n"
