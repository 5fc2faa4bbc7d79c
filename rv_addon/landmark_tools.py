"""Landmark vertex groups rv_apex, rv_tricuspid, rv_pulmonary: assign the selection, detect, clear; their sub-panel.

Assigning (Edit Mode) replaces that one group's members with the selected vertices; the other groups are
not touched. Detecting (core's :func:`~rv_parcellation.core.sidebar.mesh_landmarks.find_landmarks`: two open valve
holes, the valve caps of an imported beat, or a preset's topology; the apex farthest from both valves)
replaces the three groups, after asking when they hold vertices. Clearing removes the groups.
"""
from __future__ import annotations

import bpy
from bpy.props import EnumProperty

from . import geometry_source, mesh_bridge
from .panel import SubPanel
from .running import poll_active_mesh, report_lines, run_reported, ui

LANDMARK_ITEMS = (
    ("apex", "Apex", "The apex group (rv_apex)"),
    ("tricuspid", "Tricuspid", "The tricuspid valve group (rv_tricuspid)"),
    ("pulmonary", "Pulmonary", "The pulmonary valve group (rv_pulmonary)"),
)
CLEAR_ITEMS = LANDMARK_ITEMS + (("ALL", "All", "The three landmark groups"),)


def _active_mesh(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "MESH" else None


def _edit_mode_members(obj) -> dict[str, list[int]]:
    """Landmark group members as the edit mesh holds them (the mesh data is stale in Edit Mode)."""
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    layer = bm.verts.layers.deform.active
    indices = {name: obj.vertex_groups[group].index for name, group in mesh_bridge.VERTEX_GROUPS.items()
               if group in obj.vertex_groups}
    members = {name: [] for name in mesh_bridge.VERTEX_GROUPS}
    if layer is not None:
        for vertex in bm.verts:
            weights = vertex[layer]
            for name, index in indices.items():
                if weights.get(index, 0.0) > 0.0:
                    members[name].append(vertex.index)
    return members


def group_members(obj) -> dict[str, set[int]]:
    """Each landmark group's vertex indices (landmark name -> set), from the edit mesh in Edit Mode."""
    if obj.mode == "EDIT":
        return {name: set(indices) for name, indices in _edit_mode_members(obj).items()}
    return {name: set(indices.tolist()) for name, indices in mesh_bridge.landmark_members(obj).items()}


def overlapping(members: dict[str, set[int]]) -> set[int]:
    """Vertices in two or more of the groups."""
    names = list(members)
    return {v for i, a in enumerate(names) for b in names[i + 1:] for v in members[a] & members[b]}


class RV_PARCELLATION_OT_assign_landmark(bpy.types.Operator):
    """Make the selected vertices the members of a landmark group (its previous members are replaced)"""

    bl_idname = "rv_parcellation.assign_landmark"
    bl_label = "Assign Selection to Landmark"
    bl_options = {"REGISTER", "UNDO"}

    landmark: EnumProperty(name="Landmark", items=LANDMARK_ITEMS, default="apex",
                           description="The landmark group that gets the selected vertices")

    @classmethod
    def poll(cls, context):
        return poll_active_mesh(cls, context, "EDIT")

    @classmethod
    def description(cls, context, properties):
        return ui("Replace the members of {group} with the selected vertices",
                  group=mesh_bridge.VERTEX_GROUPS[properties.landmark])

    def execute(self, context):
        import bmesh

        obj = context.active_object
        name = mesh_bridge.VERTEX_GROUPS[self.landmark]
        bm = bmesh.from_edit_mesh(obj.data)
        selected = [vertex for vertex in bm.verts if vertex.select]
        if not selected:
            self.report({"ERROR"}, ui("no vertices are selected: select the vertices of {group} first", group=name))
            return {"CANCELLED"}
        group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        layer = bm.verts.layers.deform.verify()
        for vertex in bm.verts:
            weights = vertex[layer]
            if vertex.select:
                weights[group.index] = 1.0
            elif group.index in weights:
                del weights[group.index]
        bmesh.update_edit_mesh(obj.data, loop_triangles=False, destructive=False)
        shared = overlapping(group_members(obj))
        self.report({"INFO"}, ui("{group}: {n} vertices", group=name, n=len(selected)))
        if shared:
            self.report({"WARNING"}, ui("{n} vertices are in two landmark groups: each vertex may belong to one only",
                                        n=len(shared)))
        return {"FINISHED"}


class RV_PARCELLATION_OT_detect_landmarks(bpy.types.Operator):
    """Find the apex and the tricuspid and pulmonary valves (open holes, valve caps or a known topology)"""

    bl_idname = "rv_parcellation.detect_landmarks"
    bl_label = "Detect Landmarks"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_active_mesh(cls, context)

    def invoke(self, context, event):
        if any(group_members(context.active_object).values()):  # the groups are the user's: ask first
            return context.window_manager.invoke_confirm(self, event, message=ui(
                "Replace the vertices of rv_apex, rv_tricuspid and rv_pulmonary?"))
        return self.execute(context)

    def execute(self, context):
        return run_reported(self, lambda: self.detect(context.active_object))

    def detect(self, obj):
        from ..core.sidebar.mesh_landmarks import find_landmarks

        vertices_mm, faces = mesh_bridge.surface_from_object(obj)
        found = find_landmarks(vertices_mm, faces, mesh_bridge.valve_triangles(obj))
        mesh_bridge.write_landmark_groups(obj, found.landmarks)
        report_lines(self, found.report)
        counts = ", ".join(f"{group} {getattr(found.landmarks, name).size}"
                           for name, group in mesh_bridge.VERTEX_GROUPS.items())
        self.report({"INFO"}, ui("{name}: landmarks {counts} ({used})", name=obj.name, counts=counts,
                                 used=geometry_source.describe(obj)))


class RV_PARCELLATION_OT_clear_landmarks(bpy.types.Operator):
    """Remove a landmark vertex group (or all three)"""

    bl_idname = "rv_parcellation.clear_landmarks"
    bl_label = "Clear Landmarks"
    bl_options = {"REGISTER", "UNDO"}

    landmark: EnumProperty(name="Landmark", items=CLEAR_ITEMS, default="ALL",
                           description="The landmark group to remove")

    @classmethod
    def poll(cls, context):
        if not poll_active_mesh(cls, context, None):
            return False
        if len(mesh_bridge.missing_vertex_groups(context.active_object)) == len(mesh_bridge.VERTEX_GROUPS):
            cls.poll_message_set("The object has no landmark groups")
            return False
        return True

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        obj = context.active_object
        names = list(mesh_bridge.VERTEX_GROUPS) if self.landmark == "ALL" else [self.landmark]
        removed = [mesh_bridge.VERTEX_GROUPS[name] for name in names
                   if mesh_bridge.VERTEX_GROUPS[name] in obj.vertex_groups]
        for group in removed:
            obj.vertex_groups.remove(obj.vertex_groups[group])
        self.report({"INFO"}, ui("removed {groups}", groups=", ".join(removed) or "nothing"))
        return {"FINISHED"}


class RV_PARCELLATION_PT_landmarks(SubPanel, bpy.types.Panel):
    """Landmarks sub-panel: each group's vertex count, overlaps, and the assign / detect / clear buttons."""

    bl_label = "Landmarks"

    @classmethod
    def poll(cls, context):
        return _active_mesh(context) is not None

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        members = group_members(obj)
        box = layout.box()
        box.label(text=ui("Landmark vertex groups"))
        for name, group in mesh_bridge.VERTEX_GROUPS.items():
            row = box.row()
            row.label(text=group, icon="CHECKMARK" if members[name] else "ERROR")
            row.label(text=ui("{n} vertices", n=len(members[name])))
        shared = overlapping(members)
        if shared:
            box.label(text=ui("{n} vertices in two groups", n=len(shared)), icon="ERROR")
        if obj.mode == "EDIT":
            column = layout.column(align=True)
            for name, label, _ in LANDMARK_ITEMS:
                column.operator(RV_PARCELLATION_OT_assign_landmark.bl_idname, text=ui("Assign to {what}", what=label),
                                icon="VERTEXSEL").landmark = name
            return
        if not all(members.values()):
            box.label(text=ui("Edit Mode: select vertices, then assign (or Ctrl+G)"), icon="INFO")
        row = layout.row(align=True)
        row.operator(RV_PARCELLATION_OT_detect_landmarks.bl_idname, icon="VIEWZOOM")
        row.operator(RV_PARCELLATION_OT_clear_landmarks.bl_idname, text=ui("Clear"), icon="X").landmark = "ALL"


CLASSES = (RV_PARCELLATION_OT_assign_landmark, RV_PARCELLATION_OT_detect_landmarks,
           RV_PARCELLATION_OT_clear_landmarks, RV_PARCELLATION_PT_landmarks)
