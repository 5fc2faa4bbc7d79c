"""The extension's preferences (Edit > Preferences > Add-ons > RV Parcellation): what users set once.

- ``allow_large``: surfaces past core's size limit (:mod:`rv_parcellation.core.mesh.cost`, 60k vertices)
  are refused with their time and memory estimate unless this is on, as ``rvparc --allow-large`` on the
  command line. Every operator runs under it (:func:`.running.run_reported`).
- ``distance_method``: the surface distances of Parcellate, Parcellate Cycle and (its default) Distance
  Maps: exact geodesics (the method) or the heat method (``rvparc --distances heat``).
- ``mesh_edge_length``: fTetWild's edge length for Parcellate Cycle's ED volume mesh, a fraction of the
  surface's bounding-box diagonal (``rvparc cycle --edge-length``); the mesh is then refined until the
  estimated regional error is below 0.2%, so a larger value is faster, not less accurate, until the
  refinement has to make up for it.
- ``report_folder``: where Export Report's file browser opens.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty

from ..core.parcellation.mesh_settings import BEAT_MESH, EDGE_LENGTH_RANGE

ADDON = __package__.rpartition(".")[0]  # the extension's module: bl_ext.<repository>.rv_parcellation
HOW_TO_ALLOW = "turn on 'Allow large surfaces' in the extension's preferences (Edit > Preferences > Add-ons)"


class RV_PARCELLATION_AP_preferences(bpy.types.AddonPreferences):
    """What every operator of the extension takes into account"""

    bl_idname = ADDON

    allow_large: BoolProperty(
        name="Allow large surfaces",
        description="Work on surfaces past the size limit (60,000 vertices) instead of refusing them with their "
                    "time and memory estimate; remeshing them coarser is usually the better choice",
        default=False)

    distance_method: EnumProperty(
        name="Distances", default="geodesic",
        description="The surface distances of Parcellate and Parcellate Cycle, and Distance Maps' default",
        items=(("geodesic", "Exact Geodesics", "Exact polyhedral geodesics (the method; rvparc's default)"),
               ("heat", "Heat Method", "The heat method: faster on large surfaces, smooth (rvparc --distances heat)")))
    mesh_edge_length: FloatProperty(
        name="Mesh Edge Length", default=BEAT_MESH.edge_length_fraction, min=EDGE_LENGTH_RANGE[0],
        max=EDGE_LENGTH_RANGE[1], precision=3, step=0.5,
        description="fTetWild's edge length for Parcellate Cycle's volume mesh, as a fraction of the surface's "
                    "bounding-box diagonal (rvparc cycle --edge-length); the mesh is then refined until the estimated "
                    "regional error is below 0.2%")
    report_folder: StringProperty(
        name="Report Folder", subtype="DIR_PATH", default="",
        description="Where Export Report's file browser opens (empty: where Blender opens it)")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "allow_large")
        layout.prop(self, "distance_method")
        layout.prop(self, "mesh_edge_length")
        layout.prop(self, "report_folder")


def _preference(name: str, fallback):
    """A preference's value; ``fallback`` when the extension's preferences cannot be read (not registered)."""
    addon = bpy.context.preferences.addons.get(ADDON)
    return fallback if addon is None else getattr(addon.preferences, name, fallback)


def allow_large() -> bool:
    """Whether surfaces past the size limit are allowed (default no)."""
    return bool(_preference("allow_large", False))


def distance_method() -> str:
    """'geodesic' (default) or 'heat'."""
    return str(_preference("distance_method", "geodesic"))


def mesh_edge_length() -> float:
    """Parcellate Cycle's edge length, a fraction of the bounding-box diagonal (default rvparc's)."""
    return float(_preference("mesh_edge_length", BEAT_MESH.edge_length_fraction))


def report_folder() -> str:
    """Where Export Report's file browser opens; '' for Blender's own choice."""
    return str(_preference("report_folder", ""))


CLASSES = (RV_PARCELLATION_AP_preferences,)
