"""Landmarks found on a mesh as the user has it, as vertices of that mesh (not of its repair).

:func:`.prepare.prepare_surface` with 'auto' finds the landmarks of a surface with two open valve holes
(or a preset's topology) in the repaired numbering. A front end that writes them into the user's mesh
needs them as the mesh's own vertices: every input vertex that the repair maps to a landmark vertex. A
mesh that is already closed, its valve orifices capped by faces marked as valve (an imported, repaired
beat), is opened along those caps first: the holes are then detected as usual, and each valve set also
takes the vertices of the cap that closed its hole (as the repair's cap centre would be).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import LandmarkError
from ..landmarks import Landmarks, validate_landmarks
from .distance_maps import landmarks_in_input_numbering

__all__ = ["FoundLandmarks", "find_landmarks"]


@dataclass(frozen=True)
class FoundLandmarks:
    """Landmarks as vertex indices of the input mesh, and how they were found (report lines)."""

    landmarks: Landmarks
    report: list[str] = field(default_factory=list)


def _cap_vertex_sets(faces: np.ndarray, valve_faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """The vertices of each connected patch of valve faces (patches joined through shared vertices)."""
    caps = faces[valve_faces]
    rows = np.repeat(np.arange(len(caps)), 3)
    graph = coo_matrix((np.ones(rows.size), (rows, caps.ravel())), shape=(len(caps), n_vertices)).tocsr()
    face_graph = graph @ graph.T
    n_patches, label = connected_components(face_graph, directed=False)
    return [np.unique(caps[label == k]) for k in range(n_patches)]


def _with_caps(landmarks: Landmarks, caps: list[np.ndarray]) -> Landmarks:
    sets = {"apex": landmarks.apex}
    for name in ("tricuspid", "pulmonary"):
        members = getattr(landmarks, name)
        touching = [cap for cap in caps if np.intersect1d(cap, members).size]
        sets[name] = np.unique(np.concatenate([members, *touching])).astype(np.int64)
    return Landmarks(**sets)


def find_landmarks(vertices_mm: np.ndarray, faces: np.ndarray, valve_faces: np.ndarray | None = None) -> FoundLandmarks:
    """Apex, tricuspid and pulmonary vertices of a mesh, found automatically, in the mesh's numbering.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The mesh's vertices (mm).
    faces : (m, 3) int array
        Its triangles, 0-based.
    valve_faces : (m,) bool array, optional
        Faces that cap the valve orifices (e.g. the ``rv_valve`` face attribute of an imported beat). Used
        when the mesh itself gives no landmarks (closed, and not a preset's topology).

    Returns
    -------
    FoundLandmarks
        The three sets as input vertex indices; the report says how (repairs of the detection's surface
        included) and which repair-added vertices could not be kept.

    Raises
    ------
    LandmarkError
        Neither two open valve holes, nor two valve caps, nor a preset's topology; or sets that touch.
    SurfaceError
        A surface that cannot be repaired.
    """
    from ..inputs.prepare import prepare_surface

    faces = np.asarray(faces, dtype=np.int64)
    try:
        prepared = prepare_surface(vertices_mm, faces, "auto")
    except LandmarkError:
        if valve_faces is None or not np.any(valve_faces):
            raise
        valve_faces = np.asarray(valve_faces, dtype=bool)
        opened = prepare_surface(vertices_mm, faces[~valve_faces], "auto")
        found, _ = landmarks_in_input_numbering(opened.landmarks, opened.repair.vertex_map)  # caps replace centres
        caps = _cap_vertex_sets(faces, valve_faces, len(vertices_mm))
        landmarks = _with_caps(found, caps)
        validate_landmarks(landmarks, len(vertices_mm))
        report = [f"the mesh is closed: opened along its {int(valve_faces.sum())} valve faces ({len(caps)} caps) "
                  "to find the valves"] + opened.report
        report.append("tricuspid and pulmonary: their annulus vertices and the vertices of the cap that closes them")
        return FoundLandmarks(landmarks, report)
    landmarks, lost = landmarks_in_input_numbering(prepared.landmarks, prepared.repair.vertex_map)
    validate_landmarks(landmarks, len(vertices_mm))
    return FoundLandmarks(landmarks, prepared.report + lost)
