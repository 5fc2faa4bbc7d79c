"""Remodel by strain: one of the paper's nine cases (or a case file) grown to a target volume, as a new shape key.

The chosen shape of the object (its basis by default, a shape key, or the current mix; modifiers never
applied: :mod:`.geometry_source`) is prepared as the command line prepares a file,
remodelled by :func:`rv_parcellation.core.sidebar.remodel_regions.remodel_with_regions` (the validation's steps:
parcellate, remodel, parcellate again) and written as a NEW shape key (an existing key is never
overwritten; relative to the shape key it was made from, so its value 0 -> 1 grows the remodelling out of
that shape), its value keyed 0 -> 1 over a few seconds by default. What it changed per region is kept in
``Object.rv_remodel`` (:class:`RV_PARCELLATION_PG_remodel`), one entry per remodelled key, and shown in
the Remodel sub-panel.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty

from ..core.remodelling.case_names import PAPER_CASES
from . import geometry_source, mesh_bridge, results, shape_keys
from .background import LongOperator, LongWork, not_busy, unchanged_object
from .panel import SubPanel
from .running import report_lines, ui

CASE_FILE = "FILE"
KEY_PREFIX = "Remodel"
DELTAS = (*results.REGIONS, "total")


def _case_items():
    presets = [(name, name.replace("_", " ").capitalize(), f"The paper's case {name} "
                "(presets/remodelling)") for name in PAPER_CASES]
    return presets + [(CASE_FILE, "Case file", "Your own case file (JSON, as rvparc remodel --preset FILE.json)")]


class RV_PARCELLATION_PG_remodel_result(bpy.types.PropertyGroup):
    """One remodelled shape key and what it changed (volumes in ml)."""

    key_name: StringProperty(name="Shape key", description="The shape key holding the remodelled surface")
    case: StringProperty(name="Case", description="The remodelling case")
    method: StringProperty(name="Method", description="The reconstruction: log or linear (affine for global "
                           "cases)")
    target_ml: FloatProperty(name="Target", description="The volume change asked for (ml)")
    scale: FloatProperty(name="Lambda", description="The strain scale found (dimensionless)")
    volume_before_ml: FloatProperty(name="Before", description="Enclosed volume of the reference (ml)")
    volume_after_ml: FloatProperty(name="After", description="Enclosed volume of the remodelled surface (ml)")
    delta_inlet_ml: FloatProperty(name="Inlet", description="Change of the inlet volume (ml)")
    delta_outflow_ml: FloatProperty(name="RVOT", description="Change of the outflow (RVOT) volume (ml)")
    delta_apical_ml: FloatProperty(name="Apical", description="Change of the apical volume (ml)")
    delta_total_ml: FloatProperty(name="Total", description="Change of the three regions' sum (ml)")
    accuracy_percent: FloatProperty(name="Accuracy", description="Share of the change in the expected region(s) "
                                    "(the paper's parcellation accuracy, %)")

    def delta_ml(self, region: str) -> float:
        """The change of ``region`` (one of core's REGIONS, or 'total'), ml."""
        return getattr(self, f"delta_{region}_ml")


class RV_PARCELLATION_PG_remodel(bpy.types.PropertyGroup):
    """The object's remodelled shape keys (``Object.rv_remodel``)."""

    results: CollectionProperty(type=RV_PARCELLATION_PG_remodel_result)

    def shown(self, active_key: str | None):
        """The entry of the active shape key if it is a remodelled one, else the latest; None if none."""
        by_key = {entry.key_name: entry for entry in self.results}
        if active_key in by_key:
            return by_key[active_key]
        return self.results[-1] if len(self.results) else None


def _is_surface(obj) -> bool:
    return obj is not None and obj.type == "MESH" and obj.get(results.SOURCE_KEY) is None


class RV_PARCELLATION_OT_remodel(LongOperator, bpy.types.Operator):
    """Grow the surface by a prescribed strain until its volume rises by the target: a new shape key"""

    bl_idname = "rv_parcellation.remodel"
    bl_label = "Remodel by Strain"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Case", items=_case_items(), default=PAPER_CASES[0],
                         description="Where and along which direction the surface is stretched")
    case_file: StringProperty(name="Case file", subtype="FILE_PATH",
                              description="A remodelling case file (.json), used when Case is 'Case file'")
    target: EnumProperty(name="Target", default="CASE", description="The volume change to reach", items=(
        ("CASE", "Case's own", "The case's target (the paper's: +5 ml local, +10% global)"),
        ("ML", "Millilitres", "A change of Target value ml"),
        ("PERCENT", "Percent", "A change of Target value % of the enclosed volume")))
    target_value: FloatProperty(name="Target value", default=5.0, description="The change (ml or %)")
    method: EnumProperty(name="Reconstruction", default="log", description="How the strained surface is rebuilt",
                         items=(("log", "Log-domain", "Frames rotate with the surface (the paper's; default)"),
                                ("linear", "Linear", "Faster, but shrinks bent surfaces")))
    geometry: geometry_source.geometry_property("remodel")
    shape_key: geometry_source.shape_key_property("remodel")
    animate: BoolProperty(name="Animate", default=True,
                          description="Key the new shape key's value 0 -> 1 from the current frame")
    seconds: FloatProperty(name="Duration", default=3.0, min=0.1, soft_max=30.0, unit="TIME_ABSOLUTE",
                           description="How long the animation takes (seconds of the scene's frame rate)")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if not _is_surface(obj):
            cls.poll_message_set("Make the right-ventricle surface mesh (not a region) the active object")
            return False
        if obj.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode first")
            return False
        if not obj.data.polygons:
            cls.poll_message_set("The active mesh has no faces")
            return False
        return not_busy(cls, context)

    def invoke(self, context, event):
        self._interactive = True  # after the dialog, execute runs the work modal (Esc cancels)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "preset")
        if self.preset == CASE_FILE:
            layout.prop(self, "case_file")
        layout.prop(self, "target")
        if self.target != "CASE":
            layout.prop(self, "target_value")
        layout.prop(self, "method")
        if context.active_object.data.shape_keys is not None:
            layout.prop(self, "geometry")
            if self.geometry == geometry_source.SHAPE_KEY:
                layout.prop_search(self, "shape_key", context.active_object.data.shape_keys, "key_blocks")
        layout.prop(self, "animate")
        if self.animate:
            layout.prop(self, "seconds")

    def _case(self):
        from ..core.errors import OptionError
        from ..core.sidebar.remodel_regions import case_with_target

        if self.preset == CASE_FILE and not self.case_file:
            raise OptionError("choose a case file (.json) or one of the paper's cases")
        source = bpy.path.abspath(self.case_file) if self.preset == CASE_FILE else self.preset
        value = {"ML": {"target_ml": self.target_value}, "PERCENT": {"target_percent": self.target_value}}
        return case_with_target(source, **value.get(self.target, {}))

    def prepare(self, context) -> LongWork:
        """Read and prepare the surface (this thread); the work remodels it (core) and writes the new key."""
        from ..core.sidebar.remodel_regions import remodel_with_regions

        obj = context.active_object
        case = self._case()
        source_key = geometry_source.source_key_name(obj, self.geometry, self.shape_key)
        vertices_mm, faces = geometry_source.surface(obj, self.geometry, self.shape_key)
        used = geometry_source.describe(obj, self.geometry, self.shape_key)
        prepared = mesh_bridge.prepared_surface(obj, vertices_mm, faces)
        name, n_vertices, method = obj.name, len(obj.data.vertices), self.method

        def apply(context, remodelled) -> None:
            target = unchanged_object(name, n_vertices, "Remodel")
            key = shape_keys.set_key_vertices(target, shape_keys.unique_key_name(target, f"{KEY_PREFIX} {case.name}"),
                                              remodelled.input_vertices_mm)
            if source_key is not None:  # the value 0 -> 1 grows the remodelling out of the shape it started from
                key.relative_key = target.data.shape_keys.key_blocks[source_key]
            self._show(context, target, key)
            entry = _store(target, key.name, remodelled, method)
            report_lines(self, prepared.report)
            self.report({"INFO"}, ui("{name}: {used}; remodelled into shape key '{key}': {before:.2f} -> {after:.2f} "
                                     "ml ({total:+.2f} ml in the regions)", name=name, used=used, key=key.name,
                                     before=entry.volume_before_ml, after=entry.volume_after_ml,
                                     total=entry.delta_total_ml))

        return LongWork(ui("Remodel of {name} ({case})", name=name, case=case.name),
                        lambda progress: remodel_with_regions(vertices_mm, prepared, case, method, progress=progress),
                        apply, steps=None, owner=name)

    def _show(self, context, obj, key) -> None:
        """Key the value 0 -> 1 from the current frame, within the scene's range (a beat's timeline is not
        stretched: the animation ends at the scene's end at the latest), or set it to 1."""
        obj.active_shape_key_index = obj.data.shape_keys.key_blocks.find(key.name)
        if not self.animate:
            key.value = 1.0
            return
        scene = context.scene
        start = scene.frame_current if scene.frame_start <= scene.frame_current < scene.frame_end else scene.frame_start
        end = min(start + max(1, round(self.seconds * scene.render.fps / scene.render.fps_base)), scene.frame_end)
        if end <= start:  # a range of one frame: nothing to animate over
            key.value = 1.0
            return
        for frame, value in ((start, 0.0), (end, 1.0)):
            key.value = value
            key.keyframe_insert("value", frame=frame)
        self.report({"INFO"}, ui("remodelling keyed from frame {start} to {end}", start=start, end=end))


def _store(obj, key_name: str, remodelled, method: str) -> RV_PARCELLATION_PG_remodel_result:
    """Record the remodelled key's figures in ``obj.rv_remodel``."""
    outcome, result = remodelled.outcome, remodelled.outcome.result
    entry = obj.rv_remodel.results.add()
    entry.key_name, entry.case = key_name, result.case.name
    entry.method = method if result.case.kind == "local" else "affine"
    entry.target_ml, entry.scale = result.target_ml, result.scale
    entry.volume_before_ml, entry.volume_after_ml = result.volume_before_ml, result.volume_after_ml
    for region in DELTAS:
        setattr(entry, f"delta_{region}_ml", outcome.delta_ml[region])
    entry.accuracy_percent = outcome.accuracy_percent
    return entry


class RV_PARCELLATION_PT_remodel(SubPanel, bpy.types.Panel):
    """Remodel sub-panel: the button and the volume change per region of the shown remodelled key."""

    bl_label = "Remodel"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return _is_surface(context.active_object)

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.operator(RV_PARCELLATION_OT_remodel.bl_idname, icon="MOD_CAST")
        active = obj.active_shape_key.name if obj.active_shape_key else None
        entry = obj.rv_remodel.shown(active)
        if entry is None:
            return
        box = layout.box()
        box.label(text=ui("'{key}': {case}", key=entry.key_name, case=entry.case), icon="SHAPEKEY_DATA")
        col = box.column(align=True)
        for region in DELTAS:
            row = col.row()
            row.label(text=results.REGION_LABELS.get(region, ui("Total")))
            row.label(text=ui("{delta:+.2f} ml", delta=entry.delta_ml(region)))
        box.label(text=ui("Volume {before:.2f} -> {after:.2f} ml (target {target:+.2f})", before=entry.volume_before_ml,
                          after=entry.volume_after_ml, target=entry.target_ml))
        box.label(text=ui("Accuracy {accuracy:.1f}%", accuracy=entry.accuracy_percent))
        if entry.key_name not in shape_keys.key_names(obj):
            box.label(text=ui("Shape key '{key}' no longer exists", key=entry.key_name), icon="ERROR")


CLASSES = (RV_PARCELLATION_PG_remodel_result, RV_PARCELLATION_PG_remodel, RV_PARCELLATION_OT_remodel,
           RV_PARCELLATION_PT_remodel)


def register_extras():
    bpy.types.Object.rv_remodel = PointerProperty(type=RV_PARCELLATION_PG_remodel)


def unregister_extras():
    if hasattr(bpy.types.Object, "rv_remodel"):
        del bpy.types.Object.rv_remodel
