"""The Parcellate operator: active mesh + landmarks -> core's surface preparation -> parcellation.

The surface is prepared by core's :func:`prepare_surface`, exactly as the command line prepares a file:
the same repairs (seams merged, windings fixed, open valves capped), reported the same way. Landmarks
come from the vertex groups rv_apex, rv_tricuspid and rv_pulmonary, or, when the object has none of
them, are found automatically (two open valve holes, or a known topology). The object itself is not
changed; the regions are new objects.
"""
from __future__ import annotations

import traceback

import bpy

from . import mesh_bridge, results

DEPENDENCIES_MISSING = ("rv_parcellation cannot load its dependencies ({error}): install the extension from its "
                        "built zip, which carries the scipy, pygeodesic and pytetwild wheels")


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
            from ..core.errors import RVParcellationError
            from ..core.parcellation import parcellate
            from ..core.prepare import prepare_surface
        except ImportError as error:
            self.report({"ERROR"}, DEPENDENCIES_MISSING.format(error=error))
            return {"CANCELLED"}
        try:
            landmarks = mesh_bridge.landmarks_from_vertex_groups(source)
            vertices_mm, faces = mesh_bridge.surface_from_object(source)
            prepared = prepare_surface(vertices_mm, faces, "auto" if landmarks is None else landmarks)
            result = parcellate(prepared.vertices_mm, prepared.faces, prepared.landmarks)
            results.write_regions(source, result, context.scene)  # all or nothing
            results.store_volumes(source, result, len(vertices_mm), prepared.report)
        except RVParcellationError as error:  # the mesh or its landmarks: the user can fix it
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        except Exception as error:  # a bug in rv-parcellation: say so, keep the traceback  # noqa: BLE001
            traceback.print_exc()
            self.report({"ERROR"}, f"internal error (a bug in rv-parcellation; please report it): "
                                   f"{type(error).__name__}: {error} (traceback in the system console)")
            return {"CANCELLED"}
        for line in prepared.report:
            self.report({"WARNING"} if line.startswith("warning:") else {"INFO"}, line)
        volumes = ", ".join(
            f"{results.REGION_LABELS[r]} {v:.1f} ml" for r, v in result.volumes_ml.items()
        )
        self.report({"INFO"}, f"{source.name}: {volumes} ({sum(result.timings_s.values()):.1f} s)")
        return {"FINISHED"}


CLASSES = (RV_PARCELLATION_OT_parcellate,)
