"""Move data between Blender meshes and the core arrays; no numerics beyond the object transform.

Units: one Blender unit is taken as one millimetre (STL/OBJ exports of echocardiography and CT
segmentations are in mm and import 1:1); the scene's unit settings are not consulted.

Vertex numbering: the surface is the object's own mesh data (``obj.data``), without modifiers, so
vertex ``i`` of the arrays is ``mesh.vertices[i]`` and the vertex groups index it directly. Vertices
are in world space (``obj.matrix_world`` applied), faces are ``mesh.loop_triangles``.
"""
from __future__ import annotations

import bpy
import numpy as np

from ..core.errors import LandmarkError

# Landmark set (core's Landmarks field) -> vertex group that holds it.
VERTEX_GROUPS = {"apex": "rv_apex", "tricuspid": "rv_tricuspid", "pulmonary": "rv_pulmonary"}
_WHAT = {"apex": "the apex", "tricuspid": "the tricuspid valve", "pulmonary": "the pulmonary valve"}
_HOW = "select its vertices in Edit Mode, press Ctrl+G > Assign to New Group and rename the group"


class LandmarkGroupError(LandmarkError):
    """A landmark vertex group is missing or empty; the message says which and how to make it."""


def surface_from_object(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    """World-space vertices (n, 3) float64 in mm and triangles (m, 3) int64 of a mesh object.

    Polygons are triangulated by Blender (``loop_triangles``). A mirroring transform (negative
    determinant) reverses the winding, so the faces are reordered to keep the surface's orientation.
    """
    mesh = obj.data
    mesh.calc_loop_triangles()
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    vertices = co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    faces = tris.reshape(-1, 3).astype(np.int64)
    if np.linalg.det(matrix[:3, :3]) < 0:
        faces = faces[:, [0, 2, 1]]
    return vertices, faces


def missing_vertex_groups(obj: bpy.types.Object) -> list[str]:
    """Names of the landmark vertex groups the object does not have."""
    return [group for group in VERTEX_GROUPS.values() if group not in obj.vertex_groups]


def landmarks_from_vertex_groups(obj: bpy.types.Object):
    """core Landmarks from the vertex groups rv_apex, rv_tricuspid, rv_pulmonary (weight > 0 counts).

    None when the object has none of the three groups (the landmarks are then found automatically).
    LandmarkGroupError names a group that is missing or has no vertices, and how to make it; core's
    LandmarkError a vertex that is in two of the groups.
    """
    from ..core.landmarks import Landmarks, validate_landmarks

    if len(missing_vertex_groups(obj)) == len(VERTEX_GROUPS):
        return None
    for name, group in VERTEX_GROUPS.items():
        if group not in obj.vertex_groups:
            raise LandmarkGroupError(
                f"'{obj.name}' has no vertex group '{group}' ({_WHAT[name]}): {_HOW} to '{group}'"
            )
    index_to_name = {obj.vertex_groups[group].index: name for name, group in VERTEX_GROUPS.items()}
    members: dict[str, list[int]] = {name: [] for name in VERTEX_GROUPS}
    for vertex in obj.data.vertices:
        for element in vertex.groups:
            name = index_to_name.get(element.group)
            if name is not None and element.weight > 0.0:
                members[name].append(vertex.index)
    for name, group in VERTEX_GROUPS.items():
        if not members[name]:
            raise LandmarkGroupError(
                f"vertex group '{group}' of '{obj.name}' has no vertices: select the vertices of "
                f"{_WHAT[name]} in Edit Mode, pick '{group}' in Object Data > Vertex Groups and press Assign"
            )
    landmarks = Landmarks(**{name: np.array(members[name], dtype=np.int64) for name in VERTEX_GROUPS})
    validate_landmarks(landmarks, len(obj.data.vertices))  # e.g. a vertex in two groups
    return landmarks


def mesh_object_from_arrays(
    name: str, vertices_mm: np.ndarray, faces: np.ndarray, collection: bpy.types.Collection
) -> bpy.types.Object:
    """A new object (identity transform, so world = mesh coordinates) with a new triangle mesh."""
    mesh = bpy.data.meshes.new(name)
    vertices_mm = np.asarray(vertices_mm, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int32)
    mesh.vertices.add(len(vertices_mm))
    mesh.vertices.foreach_set("co", vertices_mm.ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update()
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    return obj
