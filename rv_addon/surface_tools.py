"""Repair the active surface as the command line does, and show its distance maps; their sub-panels.

Repair: core's :func:`~rv_parcellation.core.inputs.prepare.prepare_surface` (the command line's preparation, with its
report): seams welded, windings made consistent and outward, open valves capped into faces marked
``rv_valve`` (and face set 2). As a new object (default) or in place (undoable); shape keys are carried
through the repair (cap centres recomputed per key), landmark groups follow the repair's vertex map.

Distance maps: core's :func:`~rv_parcellation.core.sidebar.distance_maps.distance_maps` (the surface prepared as for
parcellating, distances carried back to the mesh's vertices) as float point attributes ``d_t``, ``d_p``,
``d_a`` (mm), the nearest region as int point attribute ``rv_region`` (0 inlet, 1 RVOT, 2 apical) and the
colour attribute ``rv_regions`` (region colours, darkened on iso-distance lines and region borders), made
the active colour attribute so Solid shading with Attribute colour shows it.
"""
from __future__ import annotations

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty

from . import beat_bridge, geometry_source, mesh_bridge, preferences, shape_keys
from .panel import SubPanel
from .results import REGION_COLOURS, REGION_LABELS
from .running import MAP_LINES_KEY, poll_active_mesh, progress, report_lines, run_reported, ui

DISTANCE_ATTRIBUTES = {"tricuspid": "d_t", "pulmonary": "d_p", "apex": "d_a"}
REGION_ATTRIBUTE = "rv_region"
COLOUR_ATTRIBUTE = "rv_regions"
REPAIR_MODES = (
    ("NEW", "New Object", "Make a repaired copy; the object stays as it is"),
    ("IN_PLACE", "In Place", "Replace the object's mesh by the repaired one (undoable)"),
)


# --- repair ----------------------------------------------------------------------------------------------

def prepare_object(obj):
    """core's PreparedSurface of the object (landmarks from its groups, else automatic), and extra report lines.

    Without landmark groups and when none can be found automatically, the surface is still repaired
    (``landmarks`` None) and a warning says why there are none.
    """
    from ..core.errors import LandmarkError
    from ..core.inputs.prepare import prepare_surface
    from ..core.mesh.repair import repair_surface

    vertices_mm, faces = mesh_bridge.surface_from_object(obj)
    landmarks = mesh_bridge.landmarks_from_vertex_groups(obj)
    try:
        return prepare_surface(vertices_mm, faces, "auto" if landmarks is None else landmarks), []
    except LandmarkError as error:
        if landmarks is not None:
            raise
        repaired = repair_surface(vertices_mm, faces)
        return repaired, [f"warning: no landmarks ({error})"]


def _shape_key_state(obj) -> list[tuple[str, dict]]:
    """(name, settings) of each non-basis shape key, in order."""
    blocks = obj.data.shape_keys.key_blocks[1:] if obj.data.shape_keys is not None else []
    return [(block.name, {"value": block.value, "slider_min": block.slider_min, "slider_max": block.slider_max,
                          "mute": block.mute}) for block in blocks]


def _carried_keys(obj, repair) -> list[tuple[str, dict, object]]:
    """Each non-basis shape key's (name, settings, world vertices carried through ``repair``)."""
    from ..core.mesh.repair import carry_frame_mm

    return [(name, settings, carry_frame_mm(repair, shape_keys.key_vertices(obj, name), f"shape key {name}"))
            for name, settings in _shape_key_state(obj)]


def _other_groups(obj) -> dict[str, dict[int, float]]:
    """Members and weights of the vertex groups that are not landmark groups."""
    landmark_groups = set(mesh_bridge.VERTEX_GROUPS.values())
    index_to_name = {g.index: g.name for g in obj.vertex_groups if g.name not in landmark_groups}
    groups = {name: {} for name in index_to_name.values()}
    for vertex in obj.data.vertices:
        for element in vertex.groups:
            if element.group in index_to_name:
                groups[index_to_name[element.group]][vertex.index] = element.weight
    return groups


def _write_groups(obj, groups: dict[str, dict[int, float]], vertex_map) -> None:
    for name, weights in groups.items():
        group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        for index, weight in weights.items():
            if vertex_map[index] >= 0:
                group.add([int(vertex_map[index])], weight, "REPLACE")


def _copy_key_animation(source_key, target_key) -> None:
    animation = getattr(source_key, "animation_data", None)
    if animation is None or animation.action is None:
        return
    target = target_key.animation_data_create()
    target.action = animation.action
    if getattr(animation, "action_slot", None) is not None:
        target.action_slot = animation.action_slot


def _copy_beat(source, target) -> None:
    """``Object.rv_beat`` of ``source`` onto ``target`` (same shape key names: the keys were carried)."""
    beat, copy = source.rv_beat, target.rv_beat
    copy.frames.clear()
    for frame in beat.frames:
        item = copy.frames.add()
        for name in ("key_name", "time_ms", "scene_frame", "source"):
            setattr(item, name, getattr(frame, name))
    copy.ed, copy.es, copy.source = beat.ed, beat.es, beat.source


def apply_repair(operator, context, obj, in_place: bool) -> bpy.types.Object:
    """Repair ``obj`` (as the command line would), into a new object or in place; report; return the result.

    The result's valve faces are the repair's (caps, a preset's) and those the object marked already.
    """
    from ..core.inputs.prepare import valve_faces_after_repair

    prepared, extra = prepare_object(obj)
    repair = getattr(prepared, "repair", prepared)
    carried, groups = _carried_keys(obj, repair), _other_groups(obj)
    input_valve = mesh_bridge.valve_triangles(obj)
    old_key = obj.data.shape_keys
    if in_place:
        old_mesh = obj.data
        local, faces = mesh_bridge.world_to_local(obj, repair.vertices_mm, repair.faces)
        target = obj
        target.data = mesh_bridge.new_triangle_mesh(old_mesh.name, local, faces)
        for material in old_mesh.materials:
            target.data.materials.append(material)
    else:
        collection = obj.users_collection[0] if obj.users_collection else context.collection
        target = mesh_bridge.mesh_object_from_arrays(ui("{name} repaired", name=obj.name), repair.vertices_mm,
                                                     repair.faces, collection)
    mesh_bridge.write_valve_faces(target.data, valve_faces_after_repair(prepared.valve_faces, input_valve,
                                                                        repair.face_map))
    if hasattr(prepared, "landmarks"):
        mesh_bridge.write_landmark_groups(target, prepared.landmarks)
    _write_groups(target, groups, repair.vertex_map)
    for name, settings, vertices_mm in carried:
        block = shape_keys.set_key_vertices(target, name, vertices_mm)
        for setting, value in settings.items():
            setattr(block, setting, value)
    if old_key is not None and target.data.shape_keys is not None:
        _copy_key_animation(old_key, target.data.shape_keys)
    if not in_place:
        _copy_beat(obj, target)
    if in_place and old_mesh.users == 0:
        name = old_mesh.name
        bpy.data.meshes.remove(old_mesh)
        target.data.name = name
    report_lines(operator, prepared.report + extra)
    return target


class RV_PARCELLATION_OT_repair_surface(bpy.types.Operator):
    """Repair the active surface as the command line does: weld seams, fix windings, cap open valves"""

    bl_idname = "rv_parcellation.repair_surface"
    bl_label = "Repair Surface"
    bl_options = {"REGISTER", "UNDO"}

    mode: EnumProperty(name="Result", items=REPAIR_MODES, default="NEW",
                       description="A repaired copy, or the object's own mesh replaced")

    @classmethod
    def poll(cls, context):
        return poll_active_mesh(cls, context)

    def execute(self, context):
        return run_reported(self, lambda: self.repair(context))

    def repair(self, context):
        obj = context.active_object
        used = geometry_source.describe(obj)  # before an in-place repair replaces the mesh
        with progress(context, 1):
            target = apply_repair(self, context, obj, self.mode == "IN_PLACE")
        if target is not obj:
            obj.select_set(False)
            target.select_set(True)
            context.view_layer.objects.active = target
        self.report({"INFO"}, ui("{name}: {n} vertices, {m} faces, {v} of them valve ({used})", name=target.name,
                                 n=len(target.data.vertices), m=len(target.data.polygons),
                                 v=int(mesh_bridge.read_attribute(target.data, mesh_bridge.VALVE_ATTRIBUTE).sum()),
                                 used=used))


# --- distance maps -------------------------------------------------------------------------------------

def write_distance_maps(mesh: bpy.types.Mesh, maps, colours) -> None:
    """The maps as point attributes d_t, d_p, d_a, rv_region and the active colour attribute rv_regions."""
    for name, attribute in DISTANCE_ATTRIBUTES.items():
        mesh_bridge.write_attribute(mesh, attribute, "FLOAT", "POINT", getattr(maps, f"{name}_mm"))
    mesh_bridge.write_attribute(mesh, REGION_ATTRIBUTE, "INT", "POINT", maps.nearest)
    mesh_bridge.write_attribute(mesh, COLOUR_ATTRIBUTE, "FLOAT_COLOR", "POINT", colours)
    mesh.color_attributes.active_color_name = COLOUR_ATTRIBUTE
    mesh.update()


def write_map_lines(context, obj: bpy.types.Object, lines) -> bpy.types.Object:
    """The lines as a child object of loose edges, '<name> map lines', drawn crisp over the surface; an
    earlier one of this surface is replaced (its mesh too)."""
    name = f"{obj.name} map lines"
    for old in [o for o in bpy.data.objects if o.get(MAP_LINES_KEY) == obj.name]:
        mesh = old.data
        bpy.data.objects.remove(old)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(lines.points_mm))
    mesh.vertices.foreach_set("co", lines.points_mm.astype(np.float32).ravel())
    mesh.edges.add(len(lines.kind))
    mesh.edges.foreach_set("vertices", lines.edges.astype(np.int32).ravel())
    mesh_bridge.write_attribute(mesh, "rv_line_kind", "INT", "EDGE", lines.kind)
    mesh.update()
    line_object = bpy.data.objects.new(name, mesh)
    line_object[MAP_LINES_KEY] = obj.name
    (obj.users_collection[0] if obj.users_collection else context.scene.collection).objects.link(line_object)
    line_object.parent = obj  # world coordinates now; it follows the surface from here on
    line_object.matrix_parent_inverse = obj.matrix_world.inverted()
    line_object.hide_select = True
    return line_object


class RV_PARCELLATION_OT_distance_maps(bpy.types.Operator):
    """Geodesic distances to the tricuspid, pulmonary and apex landmarks as attributes, coloured by nearest region"""

    bl_idname = "rv_parcellation.distance_maps"
    bl_label = "Distance Maps"
    bl_options = {"REGISTER", "UNDO"}

    method: EnumProperty(name="Distances", default="geodesic", description="How the surface distances are computed",
                         items=(("geodesic", "Exact Geodesics", "Exact polyhedral geodesics (the method)"),
                                ("heat", "Heat Method", "The heat method (the paper's smooth alternative)")))
    iso_spacing_mm: FloatProperty(name="Iso-line Spacing", default=10.0, min=0.0, soft_max=50.0, unit="LENGTH",
                                  description="Distance between iso-distance lines (mm; 0: none)")
    show: BoolProperty(name="Show in Viewport", default=True,
                       description="Switch Solid shading of the 3D Viewports to attribute colours")

    @classmethod
    def poll(cls, context):
        if not poll_active_mesh(cls, context):
            return False
        if mesh_bridge.missing_vertex_groups(context.active_object):
            cls.poll_message_set("Needs the landmark groups rv_apex, rv_tricuspid and rv_pulmonary (Landmarks panel)")
            return False
        return True

    def invoke(self, context, event):
        self.method = preferences.distance_method()  # the preference is the default; the redo panel changes it
        return self.execute(context)

    def execute(self, context):
        return run_reported(self, lambda: self.compute(context))

    def compute(self, context):
        from ..core.sidebar.distance_maps import surface_maps

        obj = context.active_object
        with progress(context, 2) as step:
            landmarks = mesh_bridge.landmarks_from_vertex_groups(obj)
            vertices_mm, faces = mesh_bridge.surface_from_object(obj)
            shown = surface_maps(vertices_mm, faces, landmarks, REGION_COLOURS, self.method, self.iso_spacing_mm)
            step(1)
            maps = shown.maps
            write_distance_maps(obj.data, maps, shown.colours)
            lines = write_map_lines(context, obj, shown.lines)
        if self.show:
            beat_bridge.show_colour_attributes(context)
        report_lines(self, maps.report)
        shares = ", ".join(f"{REGION_LABELS[region]} {100.0 * (maps.nearest == k).mean():.0f}%"
                           for k, region in enumerate(REGION_COLOURS))
        self.report({"INFO"}, ui("{name}: d_t, d_p, d_a up to {most:.1f} mm ({used}); nearest region: {shares}; "
                                 "iso-lines and borders in '{lines}'", name=obj.name,
                                 most=float(np.nanmax(maps.as_columns())), used=geometry_source.describe(obj),
                                 shares=shares, lines=lines.name))


# --- sub-panels ----------------------------------------------------------------------------------------

class RV_PARCELLATION_PT_repair(SubPanel, bpy.types.Panel):
    """Repair sub-panel: repair as a new object or in place; the valve faces the mesh has."""

    bl_label = "Repair"

    def draw(self, context):
        layout = self.layout
        row = layout.row(align=True)
        row.operator(RV_PARCELLATION_OT_repair_surface.bl_idname, text=ui("Repair"), icon="TOOL_SETTINGS").mode = "NEW"
        row.operator(RV_PARCELLATION_OT_repair_surface.bl_idname, text=ui("In Place")).mode = "IN_PLACE"
        mesh = context.active_object.data
        if mesh_bridge.VALVE_ATTRIBUTE in mesh.attributes:
            n_valve = int(mesh_bridge.read_attribute(mesh, mesh_bridge.VALVE_ATTRIBUTE).sum())
            layout.label(text=ui("{n} valve faces (rv_valve)", n=n_valve), icon="FACESEL")


class RV_PARCELLATION_PT_distance_maps(SubPanel, bpy.types.Panel):
    """Distance maps sub-panel (with the three landmark groups): the button and the largest distances."""

    bl_label = "Distance Maps"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and not mesh_bridge.missing_vertex_groups(context.active_object)

    def draw(self, context):
        layout = self.layout
        layout.operator(RV_PARCELLATION_OT_distance_maps.bl_idname, icon="DRIVER_DISTANCE")
        mesh = context.active_object.data
        if not all(name in mesh.attributes for name in DISTANCE_ATTRIBUTES.values()):
            return
        column = layout.box().column(align=True)
        for name, attribute in DISTANCE_ATTRIBUTES.items():
            row = column.row()
            row.label(text=ui("{attribute} (to {landmark})", attribute=attribute, landmark=name))
            row.label(text=ui("max {most:.1f} mm", most=float(mesh_bridge.read_attribute(mesh, attribute).max())))
        column.label(text=ui("Solid shading > Attribute shows rv_regions"), icon="INFO")


CLASSES = (RV_PARCELLATION_OT_repair_surface, RV_PARCELLATION_OT_distance_maps, RV_PARCELLATION_PT_repair,
           RV_PARCELLATION_PT_distance_maps)
