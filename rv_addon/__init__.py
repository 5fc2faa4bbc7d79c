"""Blender user interface of rv_parcellation: operators, property groups and the sidebar (3D Viewport > N > RV).

Thin by design: :mod:`.mesh_bridge` and :mod:`.shape_keys` move data between Blender meshes and core
arrays, :mod:`.results` writes region objects, :mod:`.properties` holds what the tool stores on an object;
the other modules are operators and their sub-panels. The numerics are all in :mod:`rv_parcellation.core`,
imported inside the operators' ``execute`` so that enabling the extension stays fast.

Every UI module has ``CLASSES`` (its property groups, operators and panels) and may have ``register_extras()`` /
``unregister_extras()`` for what is not a class (pointer properties, menu entries, handlers, the
command-line command). :data:`MODULES` lists them in order: property groups first; the sub-panels
appear in the sidebar in this order.
"""
from __future__ import annotations

import importlib

import bpy

MODULES = ("preferences", "properties", "cycle_properties", "importer", "landmark_tools", "surface_tools",
           "operators", "panel", "cycle_tools", "strain_tools", "remodel_tools", "report", "cli_command")


def _modules():
    return [importlib.import_module(f".{name}", __package__) for name in MODULES]


def _registration_order(classes) -> tuple:
    """Property groups, operators and handlers first, then the parent panel, then the sub-panels.

    Blender refuses a sub-panel whose parent is not registered yet, and shows sub-panels in the order
    they were registered: module order, so Import, Landmarks, Repair, Distance maps, Parcellate, Cycle,
    Strain, Remodel, Report.
    """
    panels = [cls for cls in classes if issubclass(cls, bpy.types.Panel)]
    others = [cls for cls in classes if cls not in panels]
    parents = [cls for cls in panels if not getattr(cls, "bl_parent_id", "")]
    return tuple(others + parents + [cls for cls in panels if cls not in parents])


CLASSES = _registration_order([cls for module in _modules() for cls in module.CLASSES])


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    for module in _modules():
        if hasattr(module, "register_extras"):
            module.register_extras()


def unregister():
    for module in reversed(_modules()):
        if hasattr(module, "unregister_extras"):
            module.unregister_extras()
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
