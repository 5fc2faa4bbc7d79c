"""A beat held as shape keys (``Object.rv_beat``) <-> core arrays; face values -> mesh attributes.

Frame ``i`` of the beat is the shape key ``rv_beat.frames[i].key_name`` (world-space mm, as
:mod:`.shape_keys` reads it). Per-face results come back from core on the prepared surface's faces and
are written on the mesh's polygons (FACE domain) through the polygon -> prepared face map of
:func:`core.sidebar.face_transfer.polygon_faces`; colours go to a CORNER colour attribute (flat per polygon),
which Solid shading shows with Color: Attribute.
"""
from __future__ import annotations

import math

import bpy
import numpy as np

from ..core.errors import FrameError
from . import mesh_bridge, shape_keys
from .running import poll_active_mesh


def beat_frame_count(obj: bpy.types.Object | None) -> int:
    """Number of frames of the object's beat (0 for anything but a mesh with ``rv_beat``)."""
    if obj is None or obj.type != "MESH" or not hasattr(obj, "rv_beat"):
        return 0
    return len(obj.rv_beat.frames)


def frame_vertices(obj: bpy.types.Object, k: int) -> np.ndarray:
    """(n, 3) world-space vertices (mm) of frame ``k`` of the beat (FrameError: its shape key is gone)."""
    key_name = obj.rv_beat.frames[k].key_name
    if key_name not in shape_keys.key_names(obj):
        raise FrameError(f"frame {k} of '{obj.name}' is shape key '{key_name}', which it does not have "
                         "(renamed or deleted): import the beat again or fix the key's name")
    return shape_keys.key_vertices(obj, key_name)


def beat_frames(obj: bpy.types.Object) -> np.ndarray:
    """(F, n, 3) world-space vertices (mm) of every frame of the beat (FrameError: a frame has no key)."""
    return np.stack([frame_vertices(obj, k) for k in range(len(obj.rv_beat.frames))])


def beat_times_ms(obj: bpy.types.Object) -> np.ndarray | None:
    """(F,) frame times (ms), or None when any frame has none (NaN)."""
    times = [frame.time_ms for frame in obj.rv_beat.frames]
    return None if any(math.isnan(t) for t in times) else np.array(times, dtype=np.float64)


def marked_frame(obj: bpy.types.Object, which: str) -> int | None:
    """``rv_beat.ed`` or ``.es`` ('ed', 'es') as a frame position, None when it is not marked (-1)."""
    value = getattr(obj.rv_beat, which)
    return value if 0 <= value < len(obj.rv_beat.frames) else None


def frame_at(obj: bpy.types.Object, scene_frame: int) -> int:
    """The beat frame shown at ``scene_frame``: the last one keyed at or before it (the first before any)."""
    keyed = [frame.scene_frame for frame in obj.rv_beat.frames]
    before = [k for k, f in enumerate(keyed) if f <= scene_frame]
    return max(before, key=lambda k: keyed[k]) if before else min(range(len(keyed)), key=lambda k: keyed[k])


def triangle_polygons(obj: bpy.types.Object) -> np.ndarray:
    """(t,) the polygon of each of the mesh's loop triangles (the triangles core was given)."""
    mesh = obj.data
    mesh.calc_loop_triangles()
    polygon = np.empty(len(mesh.loop_triangles), dtype=np.int32)
    mesh.loop_triangles.foreach_get("polygon_index", polygon)
    return polygon.astype(np.int64)


def polygon_face_map(obj: bpy.types.Object, face_map: np.ndarray, vertices_mm: np.ndarray) -> np.ndarray:
    """(polygons,) the prepared face standing for each polygon (core.sidebar.face_transfer.polygon_faces)."""
    from ..core.sidebar.face_transfer import polygon_faces

    _, triangles = mesh_bridge.surface_from_object(obj)
    return polygon_faces(face_map, triangle_polygons(obj), vertices_mm, triangles, len(obj.data.polygons))


def _replaced(mesh: bpy.types.Mesh, name: str, kind: str, domain: str):
    """The attribute ``name`` of this type and domain, made anew if missing or of another kind (the kinds
    :func:`.mesh_bridge.write_attribute` does not write: FLOAT_VECTOR, BYTE_COLOR)."""
    existing = mesh.attributes.get(name)
    if existing is not None and (existing.data_type != kind or existing.domain != domain):
        mesh.attributes.remove(existing)
        existing = None
    return existing if existing is not None else mesh.attributes.new(name, kind, domain)


def write_face_attribute(obj: bpy.types.Object, name: str, values: np.ndarray) -> None:
    """Per-polygon values as a FACE attribute: (p,) ints -> INT, (p,) floats -> FLOAT, (p, 3) -> FLOAT_VECTOR."""
    values = np.asarray(values)
    if values.ndim == 2:
        _replaced(obj.data, name, "FLOAT_VECTOR", "FACE").data.foreach_set("vector", values.astype(np.float32).ravel())
    else:
        kind = "INT" if np.issubdtype(values.dtype, np.integer) else "FLOAT"
        mesh_bridge.write_attribute(obj.data, name, kind, "FACE", values)


def read_face_attribute(obj: bpy.types.Object, name: str) -> np.ndarray:
    """A FACE attribute written by :func:`write_face_attribute`, as an array ((p,) or (p, 3))."""
    attribute = obj.data.attributes[name]
    if attribute.data_type != "FLOAT_VECTOR":
        return mesh_bridge.read_attribute(obj.data, name)
    out = np.empty(len(attribute.data) * 3, dtype=np.float32)
    attribute.data.foreach_get("vector", out)
    return out.reshape(-1, 3)


def polygon_regions(obj: bpy.types.Object, face_regions: np.ndarray, repair, valve_faces: np.ndarray,
                    input_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(region of each polygon, its sRGBA colour; valves grey): the prepared faces' regions moved onto the
    object's polygons through the repair's face map (``input_mm``: the vertices the repair was made on)."""
    from ..core.sidebar.face_transfer import NO_FACE, region_rgba, take_faces

    polygons = polygon_face_map(obj, repair.face_map, input_mm)
    regions = take_faces(face_regions, polygons, NO_FACE)
    return regions, region_rgba(regions, take_faces(valve_faces, polygons, True))


def write_face_colours(obj: bpy.types.Object, name: str, polygon_rgba: np.ndarray) -> None:
    """(p, 4) sRGB colours (0..1), one per polygon, as the CORNER colour attribute ``name``, made active."""
    mesh = obj.data
    totals = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    attribute = _replaced(mesh, name, "BYTE_COLOR", "CORNER")
    corner = np.repeat(np.asarray(polygon_rgba, dtype=np.float32), totals, axis=0)  # loops in polygon order
    attribute.data.foreach_set("color_srgb", corner.ravel())
    mesh.color_attributes.active_color = mesh.color_attributes[name]


def show_colour_attributes(context) -> None:
    """Solid shading of the current screen's 3D viewports, and the scene's Workbench render (F12), show
    colour attributes (no screen: the render only)."""
    scene = getattr(context, "scene", None)
    if scene is not None:
        scene.display.shading.color_type = "VERTEX"  # a Workbench render showed the surface grey
    screen = getattr(context, "screen", None)
    for area in [] if screen is None else screen.areas:
        if area.type == "VIEW_3D":
            for space in area.spaces:
                if space.type == "VIEW_3D" and space.shading.type == "SOLID":
                    space.shading.color_type = "VERTEX"  # shown as "Attribute"


def poll_beat(cls, context) -> bool:
    """An operator's poll: an active mesh in Object Mode holding a beat of two or more frames; else say so."""
    if not poll_active_mesh(cls, context):
        return False
    if beat_frame_count(context.active_object) < 2:
        cls.poll_message_set("The object holds no beat of two or more frames: import one as shape keys")
        return False
    return True
