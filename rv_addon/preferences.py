"""The extension's preferences (Edit > Preferences > Add-ons > RV Parcellation): what users set once.

- ``allow_large``: surfaces past core's size limit (:mod:`rv_parcellation.core.mesh.cost`, 60k vertices)
  are refused with their time and memory estimate unless this is on, as ``rvparc --allow-large`` on the
  command line. Every operator runs under it (:func:`.running.run_reported`).
- ``distance_method``: the surface distances of Parcellate, Parcellate Cycle and (its default) Distance
  Maps: exact geodesics (the method) or the heat method (``rvparc --distances heat``).
- ``report_folder``: where Export Report's file browser opens.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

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
    report_folder: StringProperty(
        name="Report Folder", subtype="DIR_PATH", default="",
        description="Where Export Report's file browser opens (empty: where Blender opens it)")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "allow_large")
        layout.prop(self, "distance_method")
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


def report_folder() -> str:
    """Where Export Report's file browser opens; '' for Blender's own choice."""
    return str(_preference("report_folder", ""))


CLASSES = (RV_PARCELLATION_AP_preferences,)
