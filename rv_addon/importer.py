"""Import a beat (File > Import > RV Beat, or drop files on the viewport): one object, its frames as shape keys.

Core's :func:`~rv_parcellation.core.inputs.sequence.load_sequence` reads a TomTec ``*.UCD.data.zip``, a folder or a
selection of frame files in vertex correspondence, or one file; it repairs the ED surface once (seams
merged, windings fixed, open valves capped) and carries every frame onto that repaired topology, chooses ED
and ES and finds the landmarks. The object made here is that repaired topology: its basis is the ED frame,
then one relative shape key per frame, each keyed 1 at its scene frame and 0 at its neighbours'
(:func:`~rv_parcellation.core.sidebar.beat_timeline.beat_timeline`), so the timeline plays the beat. The valve faces
are the face attribute ``rv_valve`` (and face set 2), the landmarks the vertex groups rv_apex, rv_tricuspid
and rv_pulmonary, the frames ``Object.rv_beat``. An existing object is never replaced: the new one gets a
name of its own.
"""
from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import mesh_bridge, shape_keys
from .panel import SubPanel
from .running import progress, report_lines, run_reported, ui

EXTENSIONS = (".zip", ".vtk", ".obj", ".ply", ".stl", ".ucd")
LANDMARK_CHOICES = (
    ("AUTO", "Automatic", "Two open valve holes are the valves; a preset's topology (TomTec's) uses that preset"),
    ("TOMTEC", "TomTec preset", "The 938-vertex TomTec RV topology's landmarks"),
    ("FILE", "Landmarks file", "A landmarks JSON file (apex, tricuspid, pulmonary vertex indices or points)"),
)
SPACING_CHOICES = (
    ("TIMES", "Frame times", "Each frame at the scene frame of its time in the beat (one frame apart if none)"),
    ("ONE_APART", "One frame apart", "Consecutive scene frames"),
)


def scene_at_default_units(scene: bpy.types.Scene) -> bool:
    """Whether the scene's length units are still Blender's default (metric, scale 1, metres)."""
    units = scene.unit_settings
    return units.system == "METRIC" and units.scale_length == 1.0 and units.length_unit == "METERS"


def set_millimetres(scene: bpy.types.Scene) -> None:
    """One Blender unit shown as 1 mm."""
    scene.unit_settings.scale_length = 0.001
    scene.unit_settings.length_unit = "MILLIMETERS"


def es_frame(prepared) -> int:
    """The ES frame position, -1 for a single frame (core then gives ES = ED)."""
    return prepared.es if prepared.es != prepared.ed else -1


def _fill_beat(obj, prepared, keys, timeline, source: str) -> None:
    beat = obj.rv_beat
    beat.frames.clear()
    for position, (block, scene_frame) in enumerate(zip(keys, timeline.scene_frames)):
        frame = beat.frames.add()
        frame.key_name = block.name
        frame.time_ms = math.nan if prepared.times_ms is None else float(prepared.times_ms[position])
        frame.scene_frame = int(scene_frame)
        frame.source = prepared.names[position]
    beat.ed = prepared.ed
    beat.es = es_frame(prepared)
    beat.source = source
    beat.tomtec_report = "" if prepared.reference is None else prepared.reference.to_json()
    beat.import_notes = "\n".join(prepared.report)


def build_beat_object(collection, prepared, key_names, timeline, source: str) -> bpy.types.Object:
    """The beat's object in ``collection``: ED basis, one keyed shape key per frame, valves, landmark groups.

    All or nothing: if anything fails, the object and its mesh are removed and the error raised.
    """
    obj = mesh_bridge.mesh_object_from_arrays(prepared.name, prepared.frames_mm[prepared.ed], prepared.faces,
                                              collection)
    try:
        mesh_bridge.write_valve_faces(obj.data, prepared.valve_faces)
        mesh_bridge.write_landmark_groups(obj, prepared.landmarks)
        keys = shape_keys.add_frame_keys(obj, key_names, prepared.frames_mm)
        for block, keyframes in zip(keys, timeline.keyframes):
            shape_keys.key_values(block, keyframes)
        _fill_beat(obj, prepared, keys, timeline, source)
    except BaseException:
        _remove_object(obj)
        raise
    return obj


def _remove_object(obj: bpy.types.Object) -> None:
    """Delete a half-built object, its mesh (and shape keys) and the action keying them."""
    mesh = obj.data
    animation = mesh.shape_keys.animation_data if mesh.shape_keys is not None else None
    action = animation.action if animation is not None else None
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


class RV_PARCELLATION_OT_import_beat(bpy.types.Operator, ImportHelper):
    """Import a beat (TomTec zip, folder or selection of frames, or one file) as one object, a shape key per frame"""

    bl_idname = "rv_parcellation.import_beat"
    bl_label = "Import RV Beat"
    bl_options = {"REGISTER", "UNDO", "PRESET"}

    filter_glob: StringProperty(default=";".join(f"*{ext}" for ext in EXTENSIONS), options={"HIDDEN"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    landmarks: EnumProperty(name="Landmarks", items=LANDMARK_CHOICES, default="AUTO",
                            description="Where the landmark vertex groups come from")
    landmarks_file: StringProperty(name="Landmarks File", subtype="FILE_PATH",
                                   description="The landmarks JSON file (with Landmarks: Landmarks file)")
    spacing: EnumProperty(name="Timing", items=SPACING_CHOICES, default="TIMES",
                          description="Where the frames sit on the scene's timeline")
    set_frame_range: BoolProperty(name="Set Frame Range", default=True,
                                  description="Make the scene's frame range the beat's")
    use_millimetres: BoolProperty(name="Millimetre Units", default=True,
                                  description="Show lengths in mm (1 Blender unit = 1 mm) if the scene is still "
                                              "at Blender's default units")

    def inputs(self):
        """What to read: the selected files, the one file, or the folder."""
        names = [item.name for item in self.files if item.name]
        if len(names) > 1:
            return [Path(self.directory, name) for name in names]
        if names and self.directory:
            return Path(self.directory, names[0])
        return Path(self.filepath or self.directory)

    def landmark_spec(self):
        return {"AUTO": "auto", "TOMTEC": "tomtec", "FILE": self.landmarks_file}[self.landmarks]

    def invoke(self, context, event):
        return self.invoke_popup(context)  # dropped files: the options dialog; else the file browser

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "landmarks")
        if self.landmarks == "FILE":
            layout.prop(self, "landmarks_file")
        layout.prop(self, "spacing")
        layout.prop(self, "set_frame_range")
        layout.prop(self, "use_millimetres")

    def execute(self, context):
        return run_reported(self, lambda: self.import_beat(context))

    def import_beat(self, context):
        from ..core.inputs.sequence import load_sequence
        from ..core.sidebar.beat_timeline import beat_timeline, frame_key_names

        scene = context.scene
        inputs = self.inputs()
        with progress(context, 3) as step:
            prepared = load_sequence(inputs, self.landmark_spec())
            step(1)
            fps = scene.render.fps / scene.render.fps_base
            timeline = beat_timeline(len(prepared.frames_mm), prepared.times_ms, fps, scene.frame_start,
                                     self.spacing.lower())
            key_names = frame_key_names(prepared.names, prepared.ed, es_frame(prepared))
            step(2)
            source = str(inputs[0].parent) if isinstance(inputs, list) else str(inputs)
            obj = build_beat_object(context.collection, prepared, key_names, timeline, source)
        self.select_only(context, obj)
        report_lines(self, prepared.report + timeline.report)
        self.adjust_scene(scene, timeline)
        self.frame_camera(context, obj, prepared)
        scene.frame_current = int(timeline.scene_frames[prepared.ed])  # the viewport shows ED
        beat = obj.rv_beat
        if beat.es < 0:
            self.report({"INFO"}, ui("{name}: one frame, as shape key {ed}", name=obj.name,
                                     ed=beat.frames[beat.ed].key_name))
        else:
            self.report({"INFO"}, ui("{name}: {n} frames as shape keys, ED {ed}, ES {es}", name=obj.name,
                                     n=len(beat.frames), ed=beat.frames[beat.ed].key_name,
                                     es=beat.frames[beat.es].key_name))

    @staticmethod
    def select_only(context, obj) -> None:
        """``obj`` the one selected, active object, in Object Mode (an object left in Edit Mode is taken out)."""
        if context.mode != "OBJECT" and context.view_layer.objects.active is not None:
            bpy.ops.object.mode_set(mode="OBJECT")
        for other in context.view_layer.objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj

    def frame_camera(self, context, obj, prepared) -> None:
        """A scene camera that sees the object (F12 rendered an empty frame): made if there is none, moved
        only if the object is out of its view, then looking as the region figures do from the side that shows
        the three regions best; the open 3D views' clip ranges fit a mm-scale object."""
        from bpy_extras.object_utils import world_to_camera_view
        from mathutils import Matrix, Vector

        from ..core.sidebar.framing import sees_box, surface_camera

        scene = context.scene
        corners = np.array([obj.matrix_world @ Vector(c) for c in obj.bound_box])
        camera = scene.camera
        if camera is not None and camera.type == "CAMERA":
            view = np.array([world_to_camera_view(scene, camera, Vector(c)) for c in corners])
            depth_ok = view[:, 2].max() < camera.data.clip_end and view[:, 2].min() > camera.data.clip_start
            if sees_box(view) and depth_ok:
                return
        else:
            data = bpy.data.cameras.new("RV Camera")
            camera = bpy.data.objects.new("RV Camera", data)
            scene.collection.objects.link(camera)
            scene.camera = camera
        # the new object sits at the origin unrotated: its mesh coordinates are the scene's
        framing = surface_camera(prepared.frames_mm[prepared.ed], prepared.faces, prepared.landmarks,
                                 self.narrower_field_of_view(scene, camera.data))
        back, up = Vector(framing.location_mm) - Vector(framing.target_mm), Vector(framing.up)
        back.normalize()
        camera.location = Vector(framing.location_mm)
        camera.rotation_euler = Matrix((up.cross(back), up, back)).transposed().to_euler()  # looks along -Z
        camera.data.clip_start, camera.data.clip_end = framing.clip_start_mm, framing.clip_end_mm
        for area in (context.screen.areas if context.screen else []):
            if area.type == "VIEW_3D":
                area.spaces.active.clip_start = framing.clip_start_mm
                area.spaces.active.clip_end = max(area.spaces.active.clip_end, framing.clip_end_mm)
        self.report({"INFO"}, ui("camera '{name}' placed to frame {obj} (F12 renders it)", name=camera.name,
                                 obj=obj.name))

    @staticmethod
    def narrower_field_of_view(scene, data) -> float:
        """The camera's field of view across the render's shorter side (radians): angle_x and angle_y are
        the sensor's, not the render's (a 16:9 render with sensor fit AUTO sees less than angle_y)."""
        from ..core.sidebar.framing import narrower_field_of_view

        render = scene.render
        width, height = render.resolution_x * render.pixel_aspect_x, render.resolution_y * render.pixel_aspect_y
        fit = data.sensor_fit if data.sensor_fit != "AUTO" else ("HORIZONTAL" if width >= height else "VERTICAL")
        angle, fitted = (data.angle_x, width) if fit == "HORIZONTAL" else (data.angle_y, height)
        return narrower_field_of_view(angle, fitted, width, height)

    def adjust_scene(self, scene, timeline) -> None:
        """The frame range (if asked), and mm units if the scene is at its default (said in the report)."""
        first, last = int(timeline.scene_frames[0]), int(timeline.scene_frames[-1])
        if self.set_frame_range and last > first:
            scene.frame_start, scene.frame_end = first, last
            self.report({"INFO"}, ui("scene frame range set to the beat: {first}..{last}", first=first, last=last))
        if self.use_millimetres and scene_at_default_units(scene):
            set_millimetres(scene)
            self.report({"INFO"}, ui("scene units set to millimetres (1 Blender unit = 1 mm; unit scale 0.001)"))
        elif abs(scene.unit_settings.scale_length - 0.001) > 1e-9:
            self.report({"INFO"}, ui("scene units left as they are (unit scale {scale:g}): the mesh is in mm, one "
                                     "Blender unit per mm", scale=scene.unit_settings.scale_length))


class RV_PARCELLATION_FH_import_beat(bpy.types.FileHandler):
    """Drop TomTec zips or frame files on the 3D Viewport to import them as one beat."""

    bl_idname = "RV_PARCELLATION_FH_import_beat"
    bl_label = "RV Beat"
    bl_import_operator = RV_PARCELLATION_OT_import_beat.bl_idname
    bl_file_extensions = ";".join(EXTENSIONS)

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


class RV_PARCELLATION_PT_import(SubPanel, bpy.types.Panel):
    """Import sub-panel: the import button, and the active object's beat (frames, ED, ES)."""

    bl_label = "Import"

    @classmethod
    def poll(cls, context):
        return True  # importing needs no active object

    def draw(self, context):
        layout = self.layout
        layout.operator(RV_PARCELLATION_OT_import_beat.bl_idname, text="Import Beat", icon="IMPORT")
        obj = context.active_object
        beat = getattr(obj, "rv_beat", None)
        if beat is None or not beat.frames:
            return
        box = layout.box()
        box.label(text=ui("{n} frames from {source}", n=len(beat.frames), source=Path(beat.source).name),
                  icon="SHAPEKEY_DATA")
        for what, position in (("ED", beat.ed), ("ES", beat.es)):
            if 0 <= position < len(beat.frames):
                frame = beat.frames[position]
                time = "" if math.isnan(frame.time_ms) else ui(", {t:g} ms", t=frame.time_ms)
                box.label(text=ui("{what}: {key} (frame {frame}{time})", what=what, key=frame.key_name,
                                  frame=frame.scene_frame, time=time))


def menu_import(self, context):
    self.layout.operator(RV_PARCELLATION_OT_import_beat.bl_idname,
                         text="RV Beat (TomTec zip, frames: .vtk .obj .ply .stl .ucd)")


CLASSES = (RV_PARCELLATION_OT_import_beat, RV_PARCELLATION_FH_import_beat, RV_PARCELLATION_PT_import)


def register_extras():
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister_extras():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
