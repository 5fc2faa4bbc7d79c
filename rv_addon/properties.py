"""What the tool stores on an object, as property groups (never loose custom properties keyed by name).

``Object.rv_beat`` (:class:`RV_PARCELLATION_PG_beat`): the frames of a heartbeat held as shape keys of
one mesh object (written by the importer, read by the cycle, strain and report operators). Frame ``i`` is
the shape key ``frames[i].key_name`` at scene frame ``frames[i].scene_frame``; ``ed`` and ``es`` are frame
positions (0-based) or -1 when unknown.
"""
from __future__ import annotations

import bpy
from bpy.props import CollectionProperty, FloatProperty, IntProperty, PointerProperty, StringProperty


class RV_PARCELLATION_PG_beat_frame(bpy.types.PropertyGroup):
    key_name: StringProperty(name="Shape key", description="The shape key holding this frame")
    time_ms: FloatProperty(name="Time", description="Time of the frame in the beat (ms); NaN when the file "
                           "gives none", default=float("nan"))
    scene_frame: IntProperty(name="Scene frame", description="The timeline frame the frame is keyed at")
    source: StringProperty(name="Source", description="The file (or zip member) the frame was read from")


class RV_PARCELLATION_PG_beat(bpy.types.PropertyGroup):
    frames: CollectionProperty(type=RV_PARCELLATION_PG_beat_frame)
    ed: IntProperty(name="ED frame", description="End-diastolic frame (0-based position, -1: unknown)",
                    default=-1, min=-1)
    es: IntProperty(name="ES frame", description="End-systolic frame (0-based position, -1: unknown)",
                    default=-1, min=-1)
    source: StringProperty(name="Source", description="What the beat was imported from")
    tomtec_report: StringProperty(name="TomTec report", description="TomTec's own EDV, ESV, EF and volume curve "
                                  "from the export's report (JSON, written by the import; empty: none)")
    import_notes: StringProperty(name="Import notes", description="What the import said (where ED, ES and the "
                                 "landmarks came from), one line each; the cycle's report starts with them")

    def key_names(self) -> list[str]:
        return [frame.key_name for frame in self.frames]


CLASSES = (RV_PARCELLATION_PG_beat_frame, RV_PARCELLATION_PG_beat)


def register_extras():
    bpy.types.Object.rv_beat = PointerProperty(type=RV_PARCELLATION_PG_beat)


def unregister_extras():
    if hasattr(bpy.types.Object, "rv_beat"):
        del bpy.types.Object.rv_beat
