"""Parcellate cycle: every frame of ``Object.rv_beat`` parcellated on the ED distances and volume mesh carried.

The frames (shape keys, world space) go to one core call, :func:`core.sidebar.beat_measures.measure_beat`:
prepared as ``rvparc cycle`` prepares a file's (the ED frame repaired once for all), parcellated on one
carried volume mesh, with the strain of every frame against ED. The results go to ``Object.rv_cycle``
(:mod:`.cycle_properties`): per-frame volumes and strain, ED, ES and EF; the volumes are keyframed at
each frame's scene frame (the graph editor plots them; Cycle sub-panel: ED, ES and EF per region).

The regions on the surface: the FACE attribute ``rv_cycle_region`` (0 inlet, 1 RVOT, 2 apical, -1 none) and
the colour attribute ``rv_cycle_regions`` (valves grey). Written once, they are right on every frame:
every frame is parcellated with the ED distances carried by vertex correspondence, so the split of
the surface is the same on every frame and the shape keys carry it along; no frame-change handler is
needed (only the cut surfaces inside the cavity move, and those are in the volumes).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import bpy
import numpy as np
from bpy.props import BoolProperty

from . import beat_bridge, geometry_source, kept_beats, mesh_bridge, preferences, shape_keys
from .background import LongOperator, LongWork, not_busy, unchanged_object
from .cycle_properties import ERROR_FIELDS, VOLUME_FIELDS
from .panel import BeatSubPanel
from .results import REGION_LABELS, REGIONS
from .running import report_lines, ui

REGION_ATTRIBUTE = "rv_cycle_region"
REGION_COLOURS = "rv_cycle_regions"
KEY_GROUP = "RV cycle volumes"
DATA_PATH = "rv_cycle.{field}"


@dataclass(frozen=True)
class CycleOutcome:
    """What the cycle computed, ready to be written on the object (nothing written yet)."""

    rows: list[dict]
    ed: int
    es: int
    ef_percent: dict[str, float]
    report: list[str]
    polygon_regions: np.ndarray
    polygon_rgba: np.ndarray
    seconds: float


def read_beat(obj: bpy.types.Object) -> dict:
    """What :func:`core.sidebar.beat_measures.measure_beat` needs, read from ``obj`` (arrays and names; the
    core call can then run on a worker thread).

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh with ``rv_beat`` (two or more frames as shape keys) and landmark vertex groups (or none:
        found automatically on the ED frame).
    """
    _, faces = mesh_bridge.surface_from_object(obj)
    beat = obj.rv_beat
    sources = [frame.source for frame in beat.frames]  # the files, as rvparc cycle names the frames
    return dict(frames_mm=beat_bridge.beat_frames(obj), faces=faces, landmarks=mesh_bridge.landmark_spec(obj),
                ed=beat_bridge.marked_frame(obj, "ed"), es=beat_bridge.marked_frame(obj, "es"),
                times_ms=beat_bridge.beat_times_ms(obj), names=tuple(sources if all(sources) else beat.key_names()),
                name=obj.name, valve_faces=mesh_bridge.valve_triangles(obj), tomtec_report=beat.tomtec_report,
                notes=tuple(beat.import_notes.splitlines()))


def cycle_outcome(obj: bpy.types.Object, beat: dict, measured, seconds: float) -> CycleOutcome:
    """The measured beat as the object shows it (the regions per polygon; nothing written yet)."""
    cycle = measured.cycle
    polygon_regions, rgba = beat_bridge.polygon_regions(obj, measured.face_regions, measured.beat.surface.repair,
                                                        measured.beat.sequence.valve_faces,
                                                        beat["frames_mm"][cycle.ed])
    return CycleOutcome(measured.rows, cycle.ed, cycle.es, cycle.ejection_fraction_percent, measured.report,
                        polygon_regions, rgba, seconds)


def _float(value) -> float:
    return float("nan") if value is None else float(value)


def store_cycle(obj: bpy.types.Object, outcome: CycleOutcome) -> None:
    """Write the outcome into ``obj.rv_cycle`` (one entry per beat frame, in order)."""
    stored = obj.rv_cycle
    stored.frames.clear()
    for row, beat_frame in zip(outcome.rows, obj.rv_beat.frames):
        frame = stored.frames.add()
        frame.frame, frame.key_name, frame.scene_frame = row["frame"], beat_frame.key_name, beat_frame.scene_frame
        frame.time_ms = _float(row["time_ms"])
        for field in (*VOLUME_FIELDS, "enclosed_ml", *ERROR_FIELDS):
            setattr(frame, field, _float(row[field]))
        frame.mesh = row["mesh"]
        turned_over = row["turned_over_tetrahedra"]
        frame.turned_over_tetrahedra = -1 if turned_over is None else turned_over
        frame.crosses_itself = bool(row["crosses_itself"])
        for column in (c for c in row if c.startswith("strain_")):
            item = frame.strain.add()
            item.name, item.value = column, _float(row[column])
    stored.ed, stored.es = outcome.ed, outcome.es
    for region in (*REGIONS, "total"):
        setattr(stored, f"ef_{region}", outcome.ef_percent[region])
    stored.n_vertices = len(obj.data.vertices)
    stored.report = "\n".join(outcome.report)


def volume_fcurve(obj: bpy.types.Object, field: str):
    """The F-curve of the keyframed cycle value ``field`` ('inlet_ml', ...), or None."""
    path = DATA_PATH.format(field=field)
    return next((fcurve for fcurve in shape_keys.fcurves_of(obj) if fcurve.data_path == path), None)


def keyframe_volumes(obj: bpy.types.Object) -> int:
    """Replace the keyframes of ``rv_cycle``'s current volumes by one per stored frame; the number of keys."""
    curves = shape_keys.fcurves_of(obj)
    for fcurve in [f for f in curves if f.data_path.startswith("rv_cycle.")]:
        curves.remove(fcurve)
    stored, n_keys = obj.rv_cycle, 0
    for frame in stored.frames:
        for field in VOLUME_FIELDS:
            value = getattr(frame, field)
            if math.isnan(value):  # a frame left out: the curve skips it
                continue
            setattr(stored, field, value)
            obj.keyframe_insert(DATA_PATH.format(field=field), frame=frame.scene_frame, group=KEY_GROUP)
            n_keys += 1
    for field in VOLUME_FIELDS:
        shape_keys.make_linear(obj, DATA_PATH.format(field=field))
    return n_keys


class RV_PARCELLATION_OT_parcellate_cycle(LongOperator, bpy.types.Operator):
    """Parcellate every frame of the beat (its shape keys) on the ED distances and volume mesh carried"""

    bl_idname = "rv_parcellation.parcellate_cycle"
    bl_label = "Parcellate Cycle"
    bl_options = {"REGISTER", "UNDO"}

    keyframe: BoolProperty(name="Keyframe volumes", default=True,
                           description="Key each region's volume at each frame's scene frame (graph editor)")
    show_regions: BoolProperty(name="Show regions", default=True,
                               description="Solid shading shows the region colours (attribute rv_cycle_regions)")

    @classmethod
    def poll(cls, context):
        return beat_bridge.poll_beat(cls, context) and not_busy(cls, context)

    def prepare(self, context) -> LongWork:
        """Read the beat (this thread); the work parcellates it (core) and writes it on the object."""
        from ..core.sidebar.beat_measures import measure_beat

        obj, start = context.active_object, time.perf_counter()
        beat, name, n_vertices = read_beat(obj), obj.name, len(obj.data.vertices)
        method, edge_length = preferences.distance_method(), preferences.mesh_edge_length()

        def apply(context, measured) -> None:
            target = unchanged_object(name, n_vertices, "Parcellate Cycle")
            self._write(context, target, cycle_outcome(target, beat, measured, time.perf_counter() - start))
            kept_beats.keep(target, measured)  # Export Report writes rvparc cycle's files from it

        return LongWork(ui("Cycle of {name}", name=name),
                        lambda progress: measure_beat(**beat, progress=progress, distance_method=method,
                                                      edge_length_fraction=edge_length),
                        apply, steps=len(beat["frames_mm"]), owner=name)

    def _write(self, context, obj, outcome: CycleOutcome) -> None:
        store_cycle(obj, outcome)
        n_keys = keyframe_volumes(obj) if self.keyframe else 0
        beat_bridge.write_face_attribute(obj, REGION_ATTRIBUTE, outcome.polygon_regions)
        beat_bridge.write_face_colours(obj, REGION_COLOURS, outcome.polygon_rgba)
        if self.show_regions:
            beat_bridge.show_colour_attributes(context)
        report_lines(self, outcome.report)
        ef = ", ".join(f"{REGION_LABELS.get(r, 'total')} {outcome.ef_percent[r]:.1f}%" for r in (*REGIONS, "total"))
        notes = [f"{n_keys} keyframes"] + [n for n in [geometry_source.modifiers_note(obj)] if n]
        self.report({"INFO"}, f"{obj.name}: {len(outcome.rows)} frames (shape keys of the beat), ED frame "
                              f"{outcome.ed}, ES frame {outcome.es}: EF {ef} ({outcome.seconds:.1f} s; "
                              f"{', '.join(notes)})")


class RV_PARCELLATION_PT_cycle(BeatSubPanel, bpy.types.Panel):
    """Cycle sub-panel: the button, ED, ES and EF per region (shown for a beat of two or more frames)."""

    bl_label = "Cycle"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.label(text=ui("{n} frames", n=beat_bridge.beat_frame_count(obj)), icon="SHAPEKEY_DATA")
        layout.operator(RV_PARCELLATION_OT_parcellate_cycle.bl_idname, icon="TIME")
        stored = obj.rv_cycle
        if len(stored.frames) == 0:
            return
        if stored.n_vertices != len(obj.data.vertices) or len(stored.frames) != len(obj.rv_beat.frames):
            layout.label(text="Mesh or beat changed since: run again", icon="ERROR")
        grid = layout.box().grid_flow(row_major=True, columns=len(REGIONS) + 2, even_columns=True, align=True)
        for heading in ("", *(REGION_LABELS[r] for r in REGIONS), "Total"):
            grid.label(text=heading)
        for what, k in (("ED", stored.ed), ("ES", stored.es)):
            frame = stored.frames[k]
            grid.label(text=ui("{what} ({k})", what=what, k=k))
            for field in VOLUME_FIELDS:
                grid.label(text=ui("{v:.1f} ml", v=getattr(frame, field)))
        grid.label(text="EF")
        for region in (*REGIONS, "total"):
            grid.label(text=ui("{v:.1f} %", v=stored.ef_percent(region)))
        row = layout.row()
        row.label(text=ui("Now: {v:.1f} ml", v=stored.total_ml), icon="PREVIEW_RANGE")
        row.label(text=ui("frame {k}", k=beat_bridge.frame_at(obj, context.scene.frame_current)))


CLASSES = (RV_PARCELLATION_OT_parcellate_cycle, RV_PARCELLATION_PT_cycle)
