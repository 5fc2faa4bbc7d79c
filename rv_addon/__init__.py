"""Blender user interface of rv_parcellation: one operator (Parcellate) and one sidebar panel (tab "RV").

Thin by design: :mod:`.mesh_bridge` moves data between Blender meshes and core arrays,
:mod:`.results` writes region objects and custom properties, :mod:`.operators` and :mod:`.panel`
are the UI. The numerics are all in :mod:`rv_parcellation.core`.
"""
from __future__ import annotations

import bpy

from . import operators, panel

CLASSES = operators.CLASSES + panel.CLASSES


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
