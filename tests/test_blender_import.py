"""The Import operator (rv_addon/importer.py) under bpy, headless: a beat as one object with keyed shape keys.

The session's ``blender`` fixture and the test objects are in tests/support/blender.py.
"""
from __future__ import annotations

import csv
import importlib
import json
from types import SimpleNamespace

import numpy as np
import pytest
from support.blender import (
    DEV_MODULE,
    TOMTEC_ZIP,
    as_float32,
    disable,
    draw_panel,
    enable,
    execute_directly,
    group_indices,
    key_coordinates,
    relative,
    replay_first_volume_mesh,
    skip_without_bpy,
)

skip_without_bpy()

OPERATOR = "RV_PARCELLATION_OT_import_beat"


IMPORT_DEFAULTS = dict(filepath="", directory="", files=[], landmarks="AUTO", landmarks_file="", spacing="TIMES",
                       set_frame_range=True, use_millimetres=True)


def import_directly(bpy, **properties):
    return execute_directly(bpy, OPERATOR, **{**IMPORT_DEFAULTS, **properties})


def evaluated_vertices(bpy, obj) -> np.ndarray:
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64)


def state(bpy):
    return (sorted(bpy.data.objects.keys()), sorted(bpy.data.meshes.keys()), sorted(bpy.data.actions.keys()))


# --- a TomTec zip ------------------------------------------------------------------------------------------

def test_tomtec_zip_imports_as_one_object_with_its_frames_as_keyed_shape_keys(blender, dev_addon, shared_data):
    from rv_parcellation.core.inputs.sequence import load_sequence
    from rv_parcellation.core.landmarks import landmarks_preset

    bpy = blender.bpy
    path = shared_data.joinpath(*TOMTEC_ZIP)
    result, reports, messages = import_directly(bpy, filepath=str(path))
    assert result == {"FINISHED"}, reports
    assert [o.name for o in bpy.data.objects if o.type == "MESH"] == ["synthetic"]
    obj = bpy.context.active_object
    assert obj.name == "synthetic" and obj.select_get()
    reference = load_sequence(path)
    assert len(obj.data.vertices) == 938 and len(obj.data.polygons) == 1872

    # Basis = ED, then one key per frame, each equal to core's frame (float32, as Blender stores them).
    keys = obj.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "synthetic_00 ED", "synthetic_01 ES"]
    np.testing.assert_allclose(key_coordinates(obj, "Basis"), as_float32(reference.frames_mm[0]), rtol=0, atol=1e-6)
    for position, key in enumerate(keys[1:]):
        np.testing.assert_allclose(key_coordinates(obj, key.name), as_float32(reference.frames_mm[position]),
                                   rtol=0, atol=1e-6)
        assert key.relative_key == keys[0]
    assert np.abs(reference.frames_mm[1] - reference.frames_mm[0]).max() > 1.0  # the frames differ

    # Object.rv_beat: frames at the header's times on the timeline (24 fps: 350 ms -> 8.4 -> 8 frames on).
    beat = obj.rv_beat
    assert [(f.key_name, f.time_ms, f.scene_frame, f.source) for f in beat.frames] == [
        ("synthetic_00 ED", 0.0, 1, "synthetic_00.ucd"), ("synthetic_01 ES", 350.0, 9, "synthetic_01.ucd")]
    assert (beat.ed, beat.es) == (0, 1) and beat.source == str(path)

    # The timeline plays the beat: ES at its frame, the linear blend in between.
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 9)
    for frame, es_weight in ((1, 0.0), (9, 1.0), (3, 0.25)):
        scene.frame_set(frame)
        assert keys["synthetic_01 ES"].value == pytest.approx(es_weight, abs=1e-6)
        assert keys["synthetic_00 ED"].value == pytest.approx(1.0 - es_weight, abs=1e-6)
        expected = (1 - es_weight) * reference.frames_mm[0] + es_weight * reference.frames_mm[1]
        np.testing.assert_allclose(evaluated_vertices(bpy, obj), expected, rtol=0, atol=1e-4)

    # Landmark groups from the preset (the zip needs no repair: the vertex map is the identity).
    preset = landmarks_preset("tomtec_rv_938", n_vertices=938)
    for name in ("apex", "tricuspid", "pulmonary"):
        np.testing.assert_array_equal(group_indices(obj, f"rv_{name}"), np.sort(getattr(preset, name)))
    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    valve = bridge.read_attribute(obj.data, "rv_valve")
    np.testing.assert_array_equal(valve, reference.valve_faces)
    assert valve.sum() == 171 and np.all(np.flatnonzero(valve) >= 1701)
    np.testing.assert_array_equal(bridge.read_attribute(obj.data, ".sculpt_face_set"), np.where(valve, 2, 1))

    # Reports: core's lines, the timeline's, the units'.
    assert messages[:len(reference.report)] == reference.report
    assert "2 frames at their times (0..350 ms) on scene frames 1..9 (24 fps)" in messages
    assert scene.unit_settings.length_unit == "MILLIMETERS" and scene.unit_settings.scale_length == pytest.approx(0.001)
    assert any(m.startswith("scene units set to millimetres") for m in messages)
    assert messages[-1] == "synthetic: 2 frames as shape keys, ED synthetic_00 ED, ES synthetic_01 ES"


def test_importing_again_never_replaces_an_object_and_keeps_user_units(blender, dev_addon, shared_data):
    bpy = blender.bpy
    path = str(shared_data.joinpath(*TOMTEC_ZIP))
    scene = bpy.context.scene
    scene.unit_settings.scale_length = 0.01  # the user's own units
    assert bpy.ops.rv_parcellation.import_beat(filepath=path) == {"FINISHED"}
    first = bpy.data.objects["synthetic"]
    first.location = (5.0, 0.0, 0.0)
    result, _, messages = import_directly(bpy, filepath=path, spacing="ONE_APART", set_frame_range=False)
    assert result == {"FINISHED"}
    assert sorted(o.name for o in bpy.data.objects if o.type == "MESH") == ["synthetic", "synthetic.001"]
    assert first.location[0] == 5.0 and len(first.data.shape_keys.key_blocks) == 3
    second = bpy.data.objects["synthetic.001"]
    assert [f.scene_frame for f in second.rv_beat.frames] == [1, 2]
    assert scene.unit_settings.scale_length == pytest.approx(0.01) and scene.unit_settings.length_unit == "METERS"
    assert any(m.startswith("scene units left as they are (unit scale 0.01)") for m in messages)


def test_two_selected_files_are_one_beat_with_ed_and_es_by_volume(blender, dev_addon, shared_data):
    from rv_parcellation.core.inputs.sequence import load_sequence

    bpy = blender.bpy
    folder = shared_data / "tomtec_synthetic"
    files = [{"name": "synthetic_ed.vtk"}, {"name": "synthetic_es.vtk"}]
    result, reports, messages = import_directly(bpy, directory=str(folder), files=[type("F", (), f) for f in files])
    assert result == {"FINISHED"}, reports
    obj = bpy.context.active_object
    assert obj.name == "synthetic_ed"  # core's name of the selection: the first file's stem
    reference = load_sequence([folder / "synthetic_ed.vtk", folder / "synthetic_es.vtk"])
    # The synthetic "es" frame is the larger (51.07 against 23.82 ml): it is ED by volume, and the basis.
    assert (obj.rv_beat.ed, obj.rv_beat.es) == (1, 0) == (reference.ed, reference.es)
    np.testing.assert_allclose(key_coordinates(obj, "Basis"), as_float32(reference.frames_mm[1]), rtol=0, atol=1e-6)
    assert [k.name for k in obj.data.shape_keys.key_blocks] == ["Basis", "synthetic_ed ES", "synthetic_es ED"]
    assert [f.scene_frame for f in obj.rv_beat.frames] == [1, 2]
    assert bpy.context.scene.frame_current == 2  # ED's frame is shown
    assert all(np.isnan(f.time_ms) for f in obj.rv_beat.frames)
    assert "the input gives no frame times: its 2 frames are keyed one scene frame apart" in messages
    assert any(m.startswith("ED = frame 1 (largest volume, 51.07 ml)") for m in messages)

    # One file: one frame, no ES.
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(folder / "synthetic_ed.vtk")) == {"FINISHED"}
    single = bpy.context.active_object
    assert single.name == "synthetic_ed.001" and len(single.rv_beat.frames) == 1
    assert (single.rv_beat.ed, single.rv_beat.es) == (0, -1)
    assert [k.name for k in single.data.shape_keys.key_blocks] == ["Basis", "synthetic_ed ED"]
    assert single.rv_beat.frames[0].scene_frame == 1


def test_a_file_that_cannot_be_read_is_reported_and_changes_nothing(blender, dev_addon, tmp_path):
    bpy = blender.bpy
    before = state(bpy)
    result, reports, _ = import_directly(bpy, filepath=str(tmp_path / "missing.vtk"))
    assert result == {"CANCELLED"} and reports[0][0] == {"ERROR"} and "missing.vtk" in reports[0][1]
    broken = tmp_path / "broken.obj"
    broken.write_text("v 1 2\nf 1 2 3\n")
    result, reports, _ = import_directly(bpy, filepath=str(broken))
    assert result == {"CANCELLED"} and len(reports) == 1 and "broken.obj" in reports[0][1]
    assert state(bpy) == before


def test_a_failure_while_building_the_object_leaves_nothing_behind(blender, dev_addon, shared_data, monkeypatch):
    bpy = blender.bpy
    shape_keys = importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys")
    calls = []

    def fail_on_second_frame(block, keyframes):
        calls.append(block.name)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return real(block, keyframes)

    real = shape_keys.key_values
    monkeypatch.setattr(shape_keys, "key_values", fail_on_second_frame)
    before = state(bpy)
    result, reports, _ = import_directly(bpy, filepath=str(shared_data.joinpath(*TOMTEC_ZIP)))
    assert result == {"CANCELLED"} and "RuntimeError: disk full" in reports[0][1]
    assert reports[0][1].startswith("internal error (a bug in rv-parcellation")
    assert state(bpy) == before and len(calls) == 2


# --- an open two-patch OBJ frame folder: repaired as the command line repairs it ---------------------------

def test_open_two_patch_obj_folder_imports_repaired_and_parcellates_as_the_command_line(
        blender, dev_addon, tmp_path, monkeypatch):
    from rv_parcellation.core.cli import main
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.io import write_obj

    bpy = blender.bpy
    phantom = make_phantom()
    folder = tmp_path / "frames"
    folder.mkdir()
    for position, frame in enumerate(("ed", "es")):
        vertices, faces = open_two_patch_export(phantom, frame)
        write_obj(folder / f"frame_{position}.obj", as_float32(vertices), faces)  # what Blender can hold

    result, reports, messages = import_directly(bpy, directory=str(folder))
    assert result == {"FINISHED"}, reports
    obj = bpy.context.active_object
    assert obj.name == "frames" and obj.rv_beat.ed == 0 and obj.rv_beat.es == 1  # the folder's name

    # The command line's preparation of the ED file: the same repair lines, the same repaired surface.
    ed_vertices, ed_faces = open_two_patch_export(phantom, "ed")
    cli_prepared = prepare_surface(as_float32(ed_vertices), ed_faces, "auto")
    assert any(line.startswith("capped an open boundary loop") for line in cli_prepared.report)
    assert any(line.startswith("merged") for line in cli_prepared.report)
    assert any("wound against their neighbours" in line for line in cli_prepared.report)
    assert messages[2:2 + len(cli_prepared.report)] == cli_prepared.report  # after the ED and ES lines
    assert len(obj.data.vertices) == len(cli_prepared.vertices_mm) < len(ed_vertices)
    np.testing.assert_allclose(key_coordinates(obj, "Basis"), as_float32(cli_prepared.vertices_mm), rtol=0, atol=1e-6)
    mesh_bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    _, faces = mesh_bridge.surface_from_object(obj)
    np.testing.assert_array_equal(faces, cli_prepared.faces)
    valve = mesh_bridge.read_attribute(obj.data, "rv_valve")
    np.testing.assert_array_equal(valve, cli_prepared.valve_faces)
    assert valve.sum() == sum(len(h.cap_faces) for h in cli_prepared.repair.holes) > 0
    for name in ("apex", "tricuspid", "pulmonary"):  # detected on the repair: in its numbering
        np.testing.assert_array_equal(group_indices(obj, f"rv_{name}"), np.sort(getattr(cli_prepared.landmarks, name)))

    # Parcellate (the ED basis) gives the command line's volumes on the same volume mesh.
    meshes = replay_first_volume_mesh(monkeypatch)
    bpy.context.scene.frame_set(obj.rv_beat.frames[0].scene_frame)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    assert main(["parcellate", str(folder / "frame_0.obj"), "--out", str(tmp_path / "out")]) == 0
    assert json.loads((tmp_path / "out" / "result.json").read_text())["report"] == cli_prepared.report
    rows = {r["frame"]: r for r in csv.DictReader(open(tmp_path / "out" / "volumes.csv"))}
    stored = obj["rv_volumes_ml"].to_dict()
    for region in ("inlet", "outflow", "apical"):
        # the same replayed tetrahedra, but not the same surface: Blender holds the repaired vertices (the cap
        # centres) in single precision (the basis is checked above to 1e-6 mm), and since the mesh's boundary
        # points are put on the surface the regions follow by 3e-6 to 1.4e-5, depending on the run's mesh;
        # 1e-4 of 28 ml is 3 microlitres
        assert relative(stored[region], float(rows["ed"][f"{region}_ml"])) < 1e-4, region
    assert len(meshes) == 1


def test_a_tomtec_obj_export_imports_with_its_times_and_tomtecs_ed_and_es(blender, dev_addon, tmp_path):
    from support.shapes import write_tomtec_obj_export

    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
    from rv_parcellation.core.inputs.sequence import load_sequence
    from rv_parcellation.core.landmarks import save_landmarks_json
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, 8)
    folder = write_tomtec_obj_export(tmp_path / "Subject 7", as_float32(frames), phantom.faces, times, ed_ms=154.5,
                                     es_ms=470.0, extra_times=4)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    every_frame = [SimpleNamespace(name=p.name) for p in sorted(folder.glob("*.obj"))]
    for selection in ({"directory": str(folder)}, {"directory": str(folder), "files": every_frame}):
        result, reports, messages = import_directly(bpy, landmarks="FILE", landmarks_file=str(tmp_path / "lm.json"),
                                                    **selection)
        assert result == {"FINISHED"}, reports
        reference = load_sequence(folder, phantom.landmarks)
        beat = bpy.context.active_object.rv_beat
        assert [f.time_ms for f in beat.frames] == pytest.approx(list(times))
        volumes = [enclosed_volume_ml(f, reference.faces) for f in reference.frames_mm]
        assert (beat.ed, beat.es) == (reference.ed, reference.es) == (int(np.argmax(volumes)), int(np.argmin(volumes)))
        assert any("TomTec's volume curve" in line for line in messages)


# --- menu, file handler, panel, unregister ----------------------------------------------------------------

def _menu_functions(bpy):
    return [getattr(f, "__name__", "") for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]


def test_file_menu_entry_and_file_handler_are_registered_and_removed_on_disable(blender, dev_addon):
    bpy = blender.bpy
    handler = bpy.types.RV_PARCELLATION_FH_import_beat
    assert handler.bl_import_operator == "rv_parcellation.import_beat"
    assert set(handler.bl_file_extensions.split(";")) == {".zip", ".vtk", ".obj", ".ply", ".stl", ".ucd"}
    assert "menu_import" in _menu_functions(bpy)
    importer = dev_addon.rv_addon.importer
    mine = list(importer.CLASSES)
    assert all(cls.is_registered for cls in mine)
    disable(bpy, DEV_MODULE)
    assert "menu_import" not in _menu_functions(bpy)
    assert not any(cls.is_registered for cls in mine)
    assert not hasattr(bpy.types, "RV_PARCELLATION_FH_import_beat") and not hasattr(bpy.types, OPERATOR)
    enable(bpy, DEV_MODULE)
    assert _menu_functions(bpy).count("menu_import") == 1 and hasattr(bpy.types, "RV_PARCELLATION_FH_import_beat")


def test_import_panel_shows_the_button_and_the_active_beat(blender, dev_addon, shared_data):
    bpy = blender.bpy
    panel = bpy.types.RV_PARCELLATION_PT_import
    assert panel.bl_parent_id == "RV_PARCELLATION_PT_panel"
    assert draw_panel(bpy, panel) == [("operator", "rv_parcellation.import_beat", "IMPORT")]
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    texts = [line[1] for line in draw_panel(bpy, panel)]
    assert texts[1:] == ["2 frames from synthetic.UCD.data.zip", "ED: synthetic_00 ED (frame 1, 0 ms)",
                         "ES: synthetic_01 ES (frame 9, 350 ms)"]


def test_operators_are_undoable(blender, dev_addon):
    for name in (OPERATOR,):
        assert {"REGISTER", "UNDO"} <= set(getattr(blender.bpy.types, name).bl_options)


def test_importing_from_edit_mode_leaves_no_object_in_edit_mode(blender, dev_addon, shared_data):
    bpy = blender.bpy
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    assert bpy.context.mode == "OBJECT" and cube.mode == "OBJECT"
    assert bpy.context.active_object.name == "synthetic" and not cube.select_get()


def test_after_import_the_scene_camera_sees_the_object_and_a_camera_that_does_is_left(blender, dev_addon,
                                                                                      shared_data):
    """F12 right after Import rendered an empty frame (no camera, or one 11 mm away with a 100 mm clip end)."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    bpy = blender.bpy
    scene = bpy.context.scene
    assert scene.camera is None  # the empty scene of the tests
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    obj, camera = bpy.context.active_object, scene.camera
    assert camera is not None and camera.name == "RV Camera"
    bpy.context.view_layer.update()
    view = np.array([world_to_camera_view(scene, camera, obj.matrix_world @ Vector(c)) for c in obj.bound_box])
    assert np.all((view[:, :2] >= 0) & (view[:, :2] <= 1))
    assert camera.data.clip_start < view[:, 2].min() and view[:, 2].max() < camera.data.clip_end
    placed = camera.matrix_world.copy()
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    assert camera.matrix_world == placed and len(bpy.data.cameras) == 1  # it sees the copy too: not moved
