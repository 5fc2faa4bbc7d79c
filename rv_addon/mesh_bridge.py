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


_LANDMARK_WORDS = ("apex", "apical", "tricuspid", "pulmonary", "tv", "pv", "rvot", "valve")


def _looks_like_landmark(name: str) -> bool:
    """A vertex group name that reads as a landmark (Apex, TV, PV, 'tricuspid valve', ...)."""
    words = name.lower().replace("_", " ").replace("-", " ").replace(".", " ").split()
    return any(word in _LANDMARK_WORDS for word in words)


def landmarks_from_vertex_groups(obj: bpy.types.Object):
    """core Landmarks from the vertex groups rv_apex, rv_tricuspid, rv_pulmonary (weight > 0 counts).

    None when the object has none of the three groups (the landmarks are then found automatically).
    LandmarkGroupError names a group that is missing or has no vertices, and how to make it; core's
    LandmarkError a vertex that is in two of the groups.
    """
    from ..core.landmarks import Landmarks, validate_landmarks

    if len(missing_vertex_groups(obj)) == len(VERTEX_GROUPS):
        look_alike = [g.name for g in obj.vertex_groups if _looks_like_landmark(g.name)]
        if look_alike:  # the user's own names: refused, not silently replaced by automatic landmarks
            names = ", ".join(f"'{n}'" for n in look_alike)
            raise LandmarkGroupError(
                f"'{obj.name}' has vertex groups {names} but none named {', '.join(VERTEX_GROUPS.values())}: "
                "rename them (Object Data > Vertex Groups, double-click a name) so that they are used, or "
                "remove them to find the landmarks automatically")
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
    mesh = new_triangle_mesh(name, vertices_mm, faces)
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    return obj


# --- landmark groups, attributes, replacing a mesh (import, landmark tools, repair, distance maps) ------

VALVE_ATTRIBUTE = "rv_valve"
"""Boolean face attribute: True on valve faces (caps added by the repair, or marked by a preset)."""
FACE_SET_ATTRIBUTE = ".sculpt_face_set"
"""Blender's face sets (Sculpt Mode shows them): 1 myocardium, 2 valve."""
_VALUE_FIELD = {"FLOAT": "value", "INT": "value", "BOOLEAN": "value", "FLOAT_COLOR": "color"}


def landmark_members(obj: bpy.types.Object) -> dict[str, np.ndarray]:
    """Vertex indices (sorted int64) of each landmark group (weight > 0), by landmark name; empty if missing.

    Read from the object's mesh data: in Edit Mode, as of the last switch to Object Mode.
    """
    index_to_name = {obj.vertex_groups[group].index: name for name, group in VERTEX_GROUPS.items()
                     if group in obj.vertex_groups}
    members: dict[str, list[int]] = {name: [] for name in VERTEX_GROUPS}
    if index_to_name:
        for vertex in obj.data.vertices:
            for element in vertex.groups:
                name = index_to_name.get(element.group)
                if name is not None and element.weight > 0.0:
                    members[name].append(vertex.index)
    return {name: np.array(indices, dtype=np.int64) for name, indices in members.items()}


def replace_group_members(obj: bpy.types.Object, group_name: str, indices) -> bpy.types.VertexGroup:
    """Make ``group_name`` hold exactly ``indices`` (weight 1), made if missing; Object Mode only."""
    group = obj.vertex_groups.get(group_name) or obj.vertex_groups.new(name=group_name)
    group.remove(list(range(len(obj.data.vertices))))
    group.add([int(i) for i in indices], 1.0, "REPLACE")
    return group


def write_landmark_groups(obj: bpy.types.Object, landmarks) -> None:
    """The three landmark groups hold exactly core Landmarks ``landmarks`` (object vertex numbering)."""
    for name, group in VERTEX_GROUPS.items():
        replace_group_members(obj, group, getattr(landmarks, name))


def write_attribute(mesh: bpy.types.Mesh, name: str, data_type: str, domain: str, values) -> bpy.types.Attribute:
    """Attribute ``name`` of ``data_type`` on ``domain`` holding ``values`` (one item, or RGBA row, each).

    An attribute of that name but another type or domain is replaced (the caller owns the name).
    """
    attribute = mesh.attributes.get(name)
    if attribute is not None and (attribute.data_type != data_type or attribute.domain != domain):
        mesh.attributes.remove(attribute)
        attribute = None
    if attribute is None:
        attribute = mesh.attributes.new(name, data_type, domain)
    dtype = {"FLOAT": np.float32, "FLOAT_COLOR": np.float32, "INT": np.int32, "BOOLEAN": bool}[data_type]
    attribute.data.foreach_set(_VALUE_FIELD[data_type], np.asarray(values, dtype=dtype).ravel())
    return attribute


def read_attribute(mesh: bpy.types.Mesh, name: str) -> np.ndarray:
    """The values of attribute ``name`` ((k,) or (k, 4) for colours); KeyError if it does not exist."""
    attribute = mesh.attributes[name]
    width = 4 if attribute.data_type == "FLOAT_COLOR" else 1
    dtype = {"INT": np.int32, "BOOLEAN": bool}.get(attribute.data_type, np.float32)
    values = np.empty(len(attribute.data) * width, dtype=dtype)
    attribute.data.foreach_get(_VALUE_FIELD[attribute.data_type], values)
    return values.reshape(-1, 4) if width == 4 else values


def write_valve_faces(mesh: bpy.types.Mesh, valve_faces) -> None:
    """Valve faces as the boolean face attribute :data:`VALVE_ATTRIBUTE` and as face sets (2 valve, 1 wall)."""
    valve_faces = np.asarray(valve_faces, dtype=bool)
    write_attribute(mesh, VALVE_ATTRIBUTE, "BOOLEAN", "FACE", valve_faces)
    write_attribute(mesh, FACE_SET_ATTRIBUTE, "INT", "FACE", np.where(valve_faces, 2, 1))


def world_to_local(obj: bpy.types.Object, vertices_mm: np.ndarray, faces: np.ndarray):
    """(local vertices, faces) of a world-space surface for ``obj``'s mesh: the inverse of surface_from_object."""
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    inverse = np.linalg.inv(matrix)
    local = np.asarray(vertices_mm, dtype=np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
    faces = np.asarray(faces)
    return local, faces[:, [0, 2, 1]] if np.linalg.det(matrix[:3, :3]) < 0 else faces


def new_triangle_mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Mesh:
    """A new mesh datablock of these vertices (mesh coordinates) and triangles."""
    mesh = bpy.data.meshes.new(name)
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int32)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update()
    mesh.validate()
    return mesh


def valve_triangles(obj: bpy.types.Object) -> np.ndarray | None:
    """(m,) bool per triangle of :func:`surface_from_object`: on a face of :data:`VALVE_ATTRIBUTE`; None if absent."""
    mesh = obj.data
    attribute = mesh.attributes.get(VALVE_ATTRIBUTE)
    if attribute is None or attribute.domain != "FACE" or attribute.data_type != "BOOLEAN":
        return None
    mesh.calc_loop_triangles()
    polygon = np.empty(len(mesh.loop_triangles), dtype=np.int32)
    mesh.loop_triangles.foreach_get("polygon_index", polygon)
    return read_attribute(mesh, VALVE_ATTRIBUTE)[polygon]


def landmark_spec(obj: bpy.types.Object):
    """The landmarks for core: the object's vertex groups (core Landmarks), or 'auto' when it has none."""
    landmarks = landmarks_from_vertex_groups(obj)
    return "auto" if landmarks is None else landmarks


def prepared_surface(obj: bpy.types.Object, vertices_mm: np.ndarray, faces: np.ndarray):
    """core's :func:`~rv_parcellation.core.inputs.prepare.prepare_surface` of one of the object's surfaces.

    Landmarks from the vertex groups (else found automatically); the valve faces are the repair's and
    the preset's plus the faces the mesh marks :data:`VALVE_ATTRIBUTE` (the caps of an earlier import or
    repair, which a closed surface with landmark groups would otherwise lose).

    Parameters
    ----------
    obj : bpy.types.Object
        The mesh object (its vertex groups and face attributes).
    vertices_mm : (n, 3) float array
        One of its surfaces (basis, a shape key or the mix), world space, mm.
    faces : (m, 3) int array
        Its triangles (:func:`surface_from_object`).
    """
    from ..core.inputs.prepare import prepare_surface

    return prepare_surface(vertices_mm, faces, landmark_spec(obj), valve_faces=valve_triangles(obj))
