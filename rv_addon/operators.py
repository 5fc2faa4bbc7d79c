"""The Parcellate operator: active mesh + landmark vertex groups -> core -> region objects and volumes."""
from __future__ import annotations

import bpy

from . import mesh_bridge, results


class RV_PARCELLATION_OT_parcellate(bpy.types.Operator):
    """Split the active right-ventricle surface into inlet, RVOT and apical volumes"""

    bl_idname = "rv_parcellation.parcellate"
    bl_label = "Parcellate"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Make the right-ventricle surface mesh the active object")
            return False
        if obj.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode first")
            return False
        return True

    def execute(self, context):
        source = context.active_object
        try:
            from ..core.parcellation import parcellate
        except ImportError as error:
            self.report(
                {"ERROR"},
                f"rv_parcellation cannot load its dependencies ({error}): install the extension from its "
                "built zip, which carries the scipy, scikit-fem, pygeodesic and pytetwild wheels",
            )
            return {"CANCELLED"}
        try:
            landmarks = mesh_bridge.landmarks_from_vertex_groups(source)
            vertices_mm, faces = mesh_bridge.surface_from_object(source)
            result = parcellate(vertices_mm, faces, landmarks)
        except ValueError as error:  # core's and the bridge's errors: bad mesh or landmarks
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        results.write_regions(source, result, context.scene)
        results.store_volumes(source, result, len(vertices_mm))
        volumes = ", ".join(
            f"{results.REGION_LABELS[r]} {v:.1f} ml" for r, v in result.volumes_ml.items()
        )
        self.report({"INFO"}, f"{source.name}: {volumes} ({sum(result.timings_s.values()):.1f} s)")
        return {"FINISHED"}


CLASSES = (RV_PARCELLATION_OT_parcellate,)
