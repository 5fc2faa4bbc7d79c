"""Sidebar panel (3D Viewport > N > RV): landmark groups, the Parcellate button and the volumes."""
from __future__ import annotations

import bpy

from . import mesh_bridge, results
from .operators import RV_PARCELLATION_OT_parcellate


class RV_PARCELLATION_PT_panel(bpy.types.Panel):
    bl_label = "RV Parcellation"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "RV"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            layout.label(text="Select the RV surface mesh", icon="INFO")
            return
        if obj.get(results.SOURCE_KEY) is not None:
            layout.label(text=f"Region of '{obj[results.SOURCE_KEY]}'", icon="INFO")

        box = layout.box()
        box.label(text="Landmark vertex groups")
        missing = set(mesh_bridge.missing_vertex_groups(obj))
        for group in mesh_bridge.VERTEX_GROUPS.values():
            box.label(text=group, icon="ERROR" if group in missing else "CHECKMARK")
        if missing:
            box.label(text="Edit Mode: select vertices, Ctrl+G")

        layout.operator(RV_PARCELLATION_OT_parcellate.bl_idname, icon="MOD_EXPLODE")

        stored = results.stored_volumes(obj)
        if stored is None:
            return
        volumes, summary = stored
        box = layout.box()
        box.label(text="Volumes")
        col = box.column(align=True)
        for region, label in results.REGION_LABELS.items():
            if region in volumes:
                row = col.row()
                row.label(text=label)
                row.label(text=f"{volumes[region]:.2f} ml")
        for label, key, unit in (
            ("Total", "total_ml", "ml"),
            ("Enclosed", "enclosed_volume_ml", "ml"),
        ):
            row = col.row()
            row.label(text=label)
            row.label(text=f"{summary[key]:.2f} {unit}")
        row = col.row()
        row.label(text="Difference")
        row.label(text=f"{100.0 * summary['relative_volume_difference']:+.3f} %")
        if summary.get("n_vertices") != len(obj.data.vertices):
            box.label(text="Mesh changed since: run again", icon="ERROR")


CLASSES = (RV_PARCELLATION_PT_panel,)
