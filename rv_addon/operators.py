"""The Parcellate operator: a geometry of the active mesh + landmarks -> core's surface preparation -> parcellation.

The geometry is the basis (default), a named shape key or the current shape-key mix
(:mod:`.geometry_source`); the report says which was used and what was not (other shape keys,
modifiers). The surface is prepared by core's :func:`.inputs.prepare.prepare_surface`, exactly as the command line
prepares a file: the same repairs (seams merged, windings fixed, open valves capped), reported the same
way. Landmarks come from the vertex groups rv_apex, rv_tricuspid and rv_pulmonary, or, when the object
has none of them, are found automatically (two open valve holes, or a known topology). The object's
geometry is not changed: it gets the region of each polygon (face attribute ``rv_parcellate_region``) and
its colour (``rv_parcellate_regions``, shown in Solid shading), so it shows its regions itself, over the
beat too (they are carried by correspondence). The exact regions (triangles cut along the borders) are
new objects, in a collection hidden when it is made: shown, they would lie on the source and flicker
through it.
"""
from __future__ import annotations

import bpy

from . import beat_bridge, geometry_source, mesh_bridge, preferences, results
from .running import poll_active_mesh, report_lines, run_reported

REGION_ATTRIBUTE = "rv_parcellate_region"
REGION_COLOURS = "rv_parcellate_regions"


class RV_PARCELLATION_OT_parcellate(bpy.types.Operator):
    """Split the active right-ventricle surface into inlet, RVOT and apical volumes"""

    bl_idname = "rv_parcellation.parcellate"
    bl_label = "Parcellate"
    bl_options = {"REGISTER", "UNDO"}

    geometry: geometry_source.geometry_property("parcellate")
    shape_key: geometry_source.shape_key_property("parcellate")

    @classmethod
    def poll(cls, context):
        return poll_active_mesh(cls, context)

    def execute(self, context):
        source = context.active_object
        return run_reported(self, lambda: parcellate_object(self, source, context.scene, self.geometry,
                                                            self.shape_key))


def parcellate_object(operator, source: bpy.types.Object, scene: bpy.types.Scene, geometry: str,
                      key_name: str = "") -> None:
    """Parcellate ``geometry`` of ``source``, write its region objects and volumes, report on ``operator``.

    Parameters
    ----------
    operator : bpy.types.Operator
        Receives the report: the preparation's lines, then the volumes and the geometry used.
    source : bpy.types.Object
        The mesh object (landmark vertex groups, or none for automatic landmarks).
    scene : bpy.types.Scene
        Where the region collection is linked.
    geometry, key_name : str
        See :mod:`.geometry_source`.
    """
    from ..core.sidebar.beat_measures import measure_surface

    used = geometry_source.describe(source, geometry, key_name)
    vertices_mm, faces = geometry_source.surface(source, geometry, key_name)
    prepared = mesh_bridge.prepared_surface(source, vertices_mm, faces)
    method = preferences.distance_method()
    measured = measure_surface(prepared, source.name, method)
    result = measured.result
    results.write_regions(source, result, scene)  # all or nothing; its collection hidden when made
    results.store_volumes(source, result, len(vertices_mm), prepared.report, method)
    # the source shows its regions itself (over the beat too: they are carried by correspondence), so that no
    # region object lies on it and flickers through it
    regions, rgba = beat_bridge.polygon_regions(source, measured.face_regions, prepared.repair, prepared.valve_faces,
                                                vertices_mm)
    beat_bridge.write_face_attribute(source, REGION_ATTRIBUTE, regions)
    beat_bridge.write_face_colours(source, REGION_COLOURS, rgba)
    beat_bridge.show_colour_attributes(bpy.context)
    report_lines(operator, prepared.report)
    volumes = ", ".join(f"{results.REGION_LABELS[r]} {v:.1f} ml" for r, v in result.volumes_ml.items())
    heat = "; heat-method distances (preferences)" if method == "heat" else ""
    operator.report({"INFO"}, f"{source.name}: {volumes} ({sum(result.timings_s.values()):.1f} s; {used}{heat})")


CLASSES = (RV_PARCELLATION_OT_parcellate,)
