"""The extension's preferences (Edit > Preferences > Add-ons > RV Parcellation).

``allow_large``: surfaces past core's size limit (:mod:`rv_parcellation.core.mesh.cost`, 60k vertices) are
refused with their time and memory estimate unless this is on, as ``rvparc --allow-large`` on the
command line. Every operator runs under it (:func:`.running.run_reported`).
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty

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

    def draw(self, context):
        self.layout.prop(self, "allow_large")


def allow_large() -> bool:
    """The preference, False when the extension's preferences cannot be read (not registered)."""
    addon = bpy.context.preferences.addons.get(ADDON)
    return bool(addon is not None and getattr(addon.preferences, "allow_large", False))


CLASSES = (RV_PARCELLATION_AP_preferences,)
