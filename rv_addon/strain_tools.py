"""Directions and strain of one beat frame against ED, as face attributes with a colour display.

As ``rvparc strain`` does, in one core call (:func:`core.sidebar.beat_measures.frame_strain`): the ED frame
is prepared once (repair, landmarks), the other frame carried through the same repair, and the regional
strain gives the anatomical frame of ED and the per-face strain. Written on the mesh's polygons (FACE domain):
``rv_l``, ``rv_c`` (unit longitudinal and circumferential directions of ED, FLOAT_VECTOR), ``rv_strain_ll``,
``rv_strain_cc``, ``rv_strain_area`` (small strain U − I, dimensionless; NaN where there is no direction),
and the colour attribute ``rv_strain_colour`` of the chosen component on a symmetric blue-white-red
scale (valves and faces without a direction grey). The regional means go to ``Object.rv_strain`` and
the Strain sub-panel.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty

from . import beat_bridge, mesh_bridge
from .cycle_properties import STRAIN_COMPONENTS, STRAIN_REGIONS
from .panel import BeatSubPanel
from .results import REGION_LABELS
from .running import report_lines, run_reported, ui

CURRENT, CHOSEN = "CURRENT", "CHOSEN"
ATTRIBUTES = {"rv_strain_ll": "longitudinal", "rv_strain_cc": "circumferential", "rv_strain_area": "area"}
DIRECTIONS = {"rv_l": "longitudinal", "rv_c": "circumferential"}
COLOURS = "rv_strain_colour"
SYMBOLS = {"longitudinal": "ε_ll", "circumferential": "ε_cc", "area": "Area"}
COMPONENT_ITEMS = tuple((c.upper(), SYMBOLS[c], f"Colour by the {c} strain") for c in STRAIN_COMPONENTS)


@dataclass(frozen=True)
class StrainOutcome:
    """The strain of one frame against ED, per polygon and per region (nothing written yet)."""

    reference: int
    deformed: int
    polygon_values: dict[str, np.ndarray]
    polygon_rgba: np.ndarray
    colour_limit: float
    means: dict[str, dict[str, float]]
    report: list[str]


def reference_frame(obj: bpy.types.Object) -> int | None:
    """The ED frame strain is measured against: ``rv_beat.ed``, else the cycle's ED, else None."""
    marked = beat_bridge.marked_frame(obj, "ed")
    if marked is not None:
        return marked
    cycle_ed = obj.rv_cycle.ed
    return cycle_ed if 0 <= cycle_ed < len(obj.rv_beat.frames) else None


def compute_strain(obj: bpy.types.Object, deformed: int, component: str, limit: float = 0.0) -> StrainOutcome:
    """The strain of beat frame ``deformed`` against ED (core only; Blender's data is not changed).

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh with ``rv_beat`` (frames as shape keys, ED marked) and landmark vertex groups (or none).
    deformed : int
        The frame (position in the beat).
    component : str
        'longitudinal', 'circumferential' or 'area': what the colours show.
    limit : float
        ± this strain is full blue / red; 0: the 98th percentile of |strain| on the myocardium.
    """
    from ..core.sidebar.beat_measures import frame_strain
    from ..core.sidebar.face_transfer import diverging_rgba, symmetric_limit, take_faces

    reference = reference_frame(obj)
    reference_mm = beat_bridge.frame_vertices(obj, reference)
    _, faces = mesh_bridge.surface_from_object(obj)
    measured = frame_strain(reference_mm, beat_bridge.frame_vertices(obj, deformed), faces,
                            mesh_bridge.landmark_spec(obj), mesh_bridge.valve_triangles(obj), f"frame {deformed}")
    prepared, result = measured.prepared, measured.result
    polygons = beat_bridge.polygon_face_map(obj, prepared.repair.face_map, reference_mm)
    small = result.field.components("small")
    values = {name: take_faces(small[c], polygons, np.nan) for name, c in ATTRIBUTES.items()}
    values.update({name: take_faces(getattr(result.frame, c), polygons, np.nan) for name, c in DIRECTIONS.items()})
    shown = next(name for name, c in ATTRIBUTES.items() if c == component)
    grey = take_faces(~result.frame.myocardial, polygons, True)
    limit = limit if limit > 0 else symmetric_limit(values[shown][~grey])
    means = {c: result.mean_strain["small"][c] for c in STRAIN_COMPONENTS}
    return StrainOutcome(reference, deformed, values, diverging_rgba(values[shown], limit, grey), limit, means,
                         prepared.warnings)


def store_strain(obj: bpy.types.Object, outcome: StrainOutcome, component: str) -> None:
    """Face attributes, the colour attribute (made active) and ``obj.rv_strain``."""
    for name, values in outcome.polygon_values.items():
        beat_bridge.write_face_attribute(obj, name, values)
    beat_bridge.write_face_colours(obj, COLOURS, outcome.polygon_rgba)
    stored = obj.rv_strain
    stored.reference, stored.deformed = outcome.reference, outcome.deformed
    stored.component, stored.colour_limit = component, outcome.colour_limit
    for c in STRAIN_COMPONENTS:
        setattr(stored, c, [outcome.means[c][r] for r in STRAIN_REGIONS])


class RV_PARCELLATION_OT_strain(bpy.types.Operator):
    """Longitudinal and circumferential directions and strain of a beat frame against ED, as face attributes"""

    bl_idname = "rv_parcellation.strain"
    bl_label = "Directions and Strain"
    bl_options = {"REGISTER", "UNDO"}

    frame_choice: EnumProperty(name="Frame", default=CURRENT, items=(
        (CURRENT, "Current frame", "The beat frame shown at the timeline's current frame"),
        (CHOSEN, "Chosen frame", "The beat frame given by its position"),
    ))
    frame: IntProperty(name="Frame number", description="Position of the frame in the beat (0-based)", min=0)
    component: EnumProperty(name="Colour", items=COMPONENT_ITEMS, default="CIRCUMFERENTIAL",
                            description="The strain component the colours show")
    colour_range_percent: FloatProperty(name="Colour range", min=0.0, soft_max=50.0, default=0.0, subtype="NONE",
                                        description="± this strain (%) is full blue / red; 0: automatic (the 98th "
                                        "percentile of |strain| on the myocardium)")

    @classmethod
    def poll(cls, context):
        if not beat_bridge.poll_beat(cls, context):
            return False
        if reference_frame(context.active_object) is None:
            cls.poll_message_set("Mark the beat's ED frame (or run Parcellate Cycle) first: strain is against ED")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        return run_reported(self, lambda: self._run(context, obj))

    def _deformed(self, context, obj) -> int:
        if self.frame_choice == CURRENT:
            return beat_bridge.frame_at(obj, context.scene.frame_current)
        if self.frame >= len(obj.rv_beat.frames):
            from ..core.errors import FrameError

            raise FrameError(f"frame {self.frame}: the beat has frames 0..{len(obj.rv_beat.frames) - 1}")
        return self.frame

    def _run(self, context, obj) -> None:
        component = self.component.lower()
        deformed = self._deformed(context, obj)
        if deformed == reference_frame(obj):
            from ..core.errors import FrameError

            raise FrameError(f"frame {deformed} is the reference (ED): strain against itself is zero everywhere; "
                             "choose another frame (the map shown is kept)")
        outcome = compute_strain(obj, deformed, component, self.colour_range_percent / 100.0)
        store_strain(obj, outcome, component)
        beat_bridge.show_colour_attributes(context)
        report_lines(self, outcome.report)
        means = ", ".join(f"{SYMBOLS[c]} {100 * outcome.means[c]['whole']:+.1f}%" for c in STRAIN_COMPONENTS)
        self.report({"INFO"}, f"{obj.name}: frame {outcome.deformed} against ED (frame {outcome.reference}): "
                              f"{means} (myocardium); colours: {SYMBOLS[component]} ±{100 * outcome.colour_limit:.1f}%")


def _percent(value: float) -> str:
    return "–" if value != value else ui("{v:+.1f} %", v=100.0 * value)  # NaN: no myocardium there


class RV_PARCELLATION_PT_strain(BeatSubPanel, bpy.types.Panel):
    """Strain sub-panel: the button and the regional means of the frame shown (for a beat with ED)."""

    bl_label = "Strain"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.operator(RV_PARCELLATION_OT_strain.bl_idname, icon="FORCE_HARMONIC")
        stored = obj.rv_strain
        if stored.deformed < 0:
            return
        layout.label(text=ui("Frame {k} against ED (frame {ed}), U − I", k=stored.deformed, ed=stored.reference))
        grid = layout.box().grid_flow(row_major=True, columns=len(STRAIN_REGIONS) + 1, even_columns=True, align=True)
        for heading in ("", *(REGION_LABELS.get(r, "Whole") for r in STRAIN_REGIONS)):
            grid.label(text=heading)
        for component in STRAIN_COMPONENTS:
            grid.label(text=SYMBOLS[component])
            for value in getattr(stored, component):
                grid.label(text=_percent(value))
        layout.label(text=ui("Colours: {what} ±{v:.1f} %", what=SYMBOLS.get(stored.component, ""),
                             v=100.0 * stored.colour_limit), icon="COLOR")


CLASSES = (RV_PARCELLATION_OT_strain, RV_PARCELLATION_PT_strain)
