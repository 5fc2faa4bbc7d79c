"""Parcellate any shape key, and the whole beat (rv_addon/operators.py, cycle_tools.py, cycle_properties.py).

Beats are made here as the importer makes them (tests/support/beat.py). Every number is compared with
core run on the same frames and, since fTetWild is not deterministic, on the same volume meshes.
"""
from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from support.beat import VolumeMeshReplay, as_blender_floats, beat_object, reference_landmarks
from support.blender import (
    DEV_MODULE,
    DirectCall,
    disable,
    draw_panel,
    enable,
    landmark_groups,
    make_active,
    mesh_object,
    relative,
    skip_without_bpy,
    uv_sphere_with_sets,
)

skip_without_bpy()

CYCLE_PANEL = "RV_PARCELLATION_PT_cycle"


def _addon(name):
    return importlib.import_module(f"{DEV_MODULE}.rv_addon.{name}")


def _execute(bpy, idname_class, **properties):
    """An operator's execute with a stand-in for self (its reports are kept): (result, reports)."""
    call = DirectCall(getattr(bpy.types, idname_class), **properties)
    return call.execute(bpy.context), call.reports


# --- Parcellate: which geometry --------------------------------------------------------------------

def _keyed_sphere(bpy):
    """A sphere whose key 'big' (value 0) is the sphere scaled by 1.2, key 'other' at value 0.5, one modifier."""
    vertices, faces, sets = uv_sphere_with_sets(n_lon=18, n_lat=10)
    obj = mesh_object(bpy, "keyed", vertices, faces, landmark_groups(sets))
    obj.location = (4.0, -2.0, 1.0)
    bpy.context.view_layer.update()
    shape_keys = _addon("shape_keys")
    matrix = np.array(obj.matrix_world)
    world_basis = as_blender_floats(vertices) @ matrix[:3, :3].T + matrix[:3, 3]
    obj.shape_key_add(name="Basis", from_mix=False)
    shape_keys.set_key_vertices(obj, "big", 1.2 * (world_basis - matrix[:3, 3]) + matrix[:3, 3]).value = 0.0
    other = shape_keys.set_key_vertices(obj, "other", world_basis + [0.0, 0.0, 3.0])
    other.value = 0.5
    obj.modifiers.new("smooth", "SUBSURF")
    make_active(bpy, obj)
    return obj, world_basis


def test_parcellate_uses_the_chosen_shape_key_and_says_what_it_left_out(blender, dev_addon, monkeypatch):
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.parcellation.cycle import parcellate_surface

    bpy = blender.bpy
    obj, world_basis = _keyed_sphere(bpy)
    geometry = _addon("geometry_source")
    np.testing.assert_allclose(geometry.vertices(obj, "BASIS"), world_basis, atol=1e-5)
    centre = np.array(obj.matrix_world)[:3, 3]
    np.testing.assert_allclose(geometry.vertices(obj, "SHAPE_KEY", "big"), 1.2 * (world_basis - centre) + centre,
                               atol=1e-4)
    np.testing.assert_allclose(geometry.vertices(obj, "MIX"), world_basis + [0, 0, 1.5], atol=1e-4)
    assert [k.name for k in obj.data.shape_keys.key_blocks] == ["Basis", "big", "other"]  # the temporary key went

    replay = VolumeMeshReplay(monkeypatch)
    operator = bpy.types.RV_PARCELLATION_OT_parcellate
    reports = []
    stub = type("Stub", (), {"report": lambda self, kind, message: reports.append(message), "geometry": "SHAPE_KEY",
                             "shape_key": "big"})()
    assert operator.execute(stub, bpy.context) == {"FINISHED"}
    assert reports[-1].endswith("used shape key 'big', 1 other shape key not used, 1 modifier not applied)")
    vertices_mm, faces = geometry.surface(obj, "SHAPE_KEY", "big")
    landmarks = reference_landmarks(obj)
    prepared = prepare_surface(vertices_mm, faces, landmarks)
    reference = parcellate_surface(prepared.vertices_mm, prepared.faces, prepared.landmarks)
    stored = obj["rv_volumes_ml"].to_dict()
    for region, volume in reference.volumes_ml.items():
        assert relative(stored[region], volume) <= 1e-9, region
    # 1.2 times the sphere: 1.728 times its volume (the sphere's own regions are about a third each)
    basis_total = reference.volume_mesh_volume_ml / 1.728
    assert 0.9 < basis_total / (4 / 3 * math.pi * 30.0**3 / 1000) < 1.0

    assert geometry.describe(obj, "BASIS") == ("used the basis 'Basis', 2 other shape keys not used, "
                                               "1 modifier not applied")
    assert geometry.describe(obj, "MIX") == "used the current shape-key mix, 1 modifier not applied"
    obj.modifiers["smooth"].show_viewport = obj.modifiers["smooth"].show_render = False
    obj.active_shape_key_index = 2
    assert geometry.describe(obj, "SHAPE_KEY", "") == "used shape key 'other', 1 other shape key not used"
    assert replay.made  # the operator's own volume mesh was made (and not replayed)


def test_a_missing_shape_key_is_refused_and_nothing_changes(blender, dev_addon):
    bpy = blender.bpy
    obj, _ = _keyed_sphere(bpy)
    operator = bpy.types.RV_PARCELLATION_OT_parcellate
    reports = []
    stub = type("Stub", (), {"report": lambda self, kind, message: reports.append((set(kind), message)),
                             "geometry": "SHAPE_KEY", "shape_key": "nope"})()
    assert operator.execute(stub, bpy.context) == {"CANCELLED"}
    assert reports == [({"ERROR"}, "'keyed' has no shape key 'nope' (its shape keys: 'Basis', 'big', 'other')")]
    assert "rv_volumes_ml" not in obj and "keyed regions" not in bpy.data.collections
    assert bpy.ops.rv_parcellation.parcellate(geometry="MIX") == {"FINISHED"}


# --- Parcellate cycle --------------------------------------------------------------------------------

def _reference_cycle(obj, sequence_faces, landmarks, ed, es, times):
    """core's parcellate_cycle and cycle_strain on the frames the object holds (pip-installed core)."""
    from rv_parcellation.core.jobs.cycle_job import cycle_rows, cycle_strain
    from rv_parcellation.core.parcellation.cycle import parcellate_cycle
    from rv_parcellation.core.sidebar.beat_preparation import prepare_beat

    frames = _addon("beat_bridge").beat_frames(obj)
    _, faces = _addon("mesh_bridge").surface_from_object(obj)
    sequence = prepare_beat(frames, faces, landmarks, ed=ed, es=es, times_ms=times).sequence
    np.testing.assert_array_equal(sequence.faces, sequence_faces)
    cycle = parcellate_cycle(sequence.frames_mm, sequence.faces, sequence.landmarks, sequence.ed, sequence.es,
                             sequence.times_ms)
    return sequence, cycle, cycle_rows(cycle, cycle_strain(sequence, cycle))


def _assert_rows_match(rows, reference_rows):
    assert [r["frame"] for r in rows] == [r["frame"] for r in reference_rows]
    for row, expected in zip(rows, reference_rows):
        assert list(row) == list(expected)  # the columns of volumes.csv, in its order
        assert row["mesh"] == expected["mesh"]
        for column, value in expected.items():
            if column in ("frame", "mesh"):
                continue
            if value is None:
                assert row[column] is None, column
            elif column.startswith("strain_"):
                assert abs(row[column] - value) <= 1e-7 + 1e-6 * abs(value), column
            else:
                assert abs(row[column] - value) <= 1e-6 * abs(value), (row["frame"], column)


def _assert_keyframes_follow(bpy, obj):
    cycle_tools, stored = _addon("cycle_tools"), obj.rv_cycle
    for field in ("inlet_ml", "outflow_ml", "apical_ml", "total_ml"):
        fcurve = cycle_tools.volume_fcurve(obj, field)
        assert fcurve is not None and len(fcurve.keyframe_points) == len(stored.frames), field
        for frame in stored.frames:
            assert fcurve.evaluate(frame.scene_frame) == getattr(frame, field), (field, frame.frame)
    for frame in stored.frames:
        bpy.context.scene.frame_set(frame.scene_frame)
        assert stored.inlet_ml == frame.inlet_ml and stored.total_ml == frame.total_ml


def _assert_ejection_fractions(stored):
    ed, es = stored.frames[stored.ed], stored.frames[stored.es]
    for region in ("inlet", "outflow", "apical", "total"):
        volume_ed, volume_es = getattr(ed, f"{region}_ml"), getattr(es, f"{region}_ml")
        assert relative(stored.ef_percent(region), 100.0 * (volume_ed - volume_es) / volume_ed) <= 1e-5, region


def test_cycle_of_the_tomtec_beat_equals_core_on_the_same_frames(blender, dev_addon, monkeypatch, shared_data):
    from rv_parcellation.core.inputs.sequence import load_sequence
    from rv_parcellation.core.parcellation.triangle_split import region_area_fractions
    from rv_parcellation.core.sidebar.face_transfer import face_regions

    bpy = blender.bpy
    sequence = load_sequence(shared_data / "tomtec_synthetic" / "synthetic.UCD.data.zip")
    sets = {k: getattr(sequence.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = beat_object(bpy, "tomtec", sequence.frames_mm, sequence.faces, sets, sequence.times_ms,
                      ed=sequence.ed, es=sequence.es, first_scene_frame=1, spacing=10)
    replay = VolumeMeshReplay(monkeypatch)
    reports = []
    cls = bpy.types.RV_PARCELLATION_OT_parcellate_cycle
    assert cls.poll(bpy.context)
    result, reports = _execute(bpy, "RV_PARCELLATION_OT_parcellate_cycle", keyframe=True, show_regions=True)
    assert result == {"FINISHED"}, reports
    assert not any("meshed afresh" in message for _, message in reports)  # the beat's mesh carries ES too
    assert reports[-1][1].startswith("tomtec: 2 frames (shape keys of the beat), ED frame 0, ES frame 1: EF Inlet")

    landmarks = reference_landmarks(obj)
    reference_sequence, cycle, reference_rows = _reference_cycle(obj, sequence.faces, landmarks, sequence.ed,
                                                                 sequence.es, sequence.times_ms)
    assert replay.replayed == len(replay.made) == 1  # the ED mesh, carried to ES
    rows = _addon("cycle_properties").cycle_rows(obj)
    _assert_rows_match(rows, reference_rows)
    assert [r["time_ms"] for r in rows] == [0.0, 350.0]
    stored = obj.rv_cycle
    assert (stored.ed, stored.es) == (0, 1)
    for region, ef in cycle.ejection_fraction_percent.items():
        assert relative(stored.ef_percent(region), ef) <= 1e-6, region
    _assert_ejection_fractions(stored)
    _assert_keyframes_follow(bpy, obj)

    # The surface's regions: the ED split, one face attribute valid on every frame; colours per polygon.
    beat_bridge = _addon("beat_bridge")
    expected = face_regions(region_area_fractions(cycle.ed_parcellation.distances.as_columns(),
                                                  reference_sequence.faces))
    regions = beat_bridge.read_face_attribute(obj, "rv_cycle_region")
    np.testing.assert_array_equal(regions, expected)
    assert set(np.unique(regions)) == {0, 1, 2}
    colours = obj.data.color_attributes["rv_cycle_regions"]
    assert obj.data.color_attributes.active_color.name == "rv_cycle_regions" and colours.domain == "CORNER"
    rgb = np.empty(len(colours.data) * 4, dtype=np.float32)
    colours.data.foreach_get("color_srgb", rgb)
    distinct = {tuple(np.round(c[:3] * 255).astype(int)) for c in rgb.reshape(-1, 4)}
    assert {(40, 90, 230), (240, 110, 20), (40, 180, 60)} <= distinct

    lines = draw_panel(bpy, getattr(bpy.types, CYCLE_PANEL))
    texts = [text for kind, text, _ in lines if kind == "label"]
    assert ("operator", "rv_parcellation.parcellate_cycle", "TIME") in lines
    assert "ED (0)" in texts and "ES (1)" in texts and "EF" in texts
    assert f"{stored.ef_inlet:.1f} %" in texts and f"{stored.frames[0].total_ml:.1f} ml" in texts


def test_cycle_of_a_moving_phantom_in_world_space_chooses_ed_and_es_by_volume(blender, dev_addon, monkeypatch):
    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    frames, _ = phantom_sequence(phantom, n_frames=5)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = beat_object(bpy, "phantom beat", frames, phantom.faces, sets, times_ms=None, ed=-1, es=-1)
    obj.location, obj.rotation_euler = (10.0, 0.0, -4.0), (0.2, 0.4, -0.1)
    bpy.context.view_layer.update()
    replay = VolumeMeshReplay(monkeypatch)
    result, reports = _execute(bpy, "RV_PARCELLATION_OT_parcellate_cycle", keyframe=True, show_regions=False)
    assert result == {"FINISHED"}, reports
    landmarks = reference_landmarks(obj)
    sequence, cycle, reference_rows = _reference_cycle(obj, phantom.faces, landmarks, None, None, None)
    assert replay.replayed == len(replay.made)
    assert (obj.rv_cycle.ed, obj.rv_cycle.es) == (sequence.ed, sequence.es) == (0, 2)  # largest, smallest volume
    assert any("largest volume" in message for _, message in reports)
    rows = _addon("cycle_properties").cycle_rows(obj)
    _assert_rows_match(rows, reference_rows)
    assert all(r["time_ms"] is None for r in rows) and {r["mesh"] for r in rows} <= {"ED", "carried", "fresh"}
    _assert_ejection_fractions(obj.rv_cycle)
    _assert_keyframes_follow(bpy, obj)
    # the phantom's ES is smaller in every region
    assert all(obj.rv_cycle.ef_percent(r) > 0 for r in ("inlet", "outflow", "apical", "total"))

    # Run again: the stored frames and the keyframes are replaced, not added to.
    assert bpy.ops.rv_parcellation.parcellate_cycle(show_regions=False) == {"FINISHED"}
    assert len(obj.rv_cycle.frames) == 5
    _assert_keyframes_follow(bpy, obj)


def test_a_beat_whose_shape_key_is_gone_is_refused_and_nothing_is_written(blender, dev_addon):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = beat_object(bpy, "broken beat", np.stack([vertices, 0.9 * vertices]), faces, sets, ed=0, es=1)
    obj.data.shape_keys.key_blocks["frame 01"].name = "renamed"
    result, reports = _execute(bpy, "RV_PARCELLATION_OT_parcellate_cycle", keyframe=True, show_regions=True)
    assert result == {"CANCELLED"} and reports[0][0] == {"ERROR"}
    assert "frame 1 of 'broken beat' is shape key 'frame 01', which it does not have" in reports[0][1]
    assert len(obj.rv_cycle.frames) == 0 and "rv_cycle_region" not in obj.data.attributes
    assert obj.animation_data is None


def test_cycle_polls_and_panel_appear_only_for_a_beat(blender, dev_addon):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = beat_object(bpy, "one frame", vertices[None], faces, sets, ed=0)
    panel = getattr(bpy.types, CYCLE_PANEL)
    assert panel.bl_parent_id == "RV_PARCELLATION_PT_panel"
    assert not bpy.ops.rv_parcellation.parcellate_cycle.poll() and not panel.poll(bpy.context)
    item = obj.rv_beat.frames.add()
    item.key_name = "frame 00"
    assert bpy.ops.rv_parcellation.parcellate_cycle.poll() and panel.poll(bpy.context)
    lines = draw_panel(bpy, panel)
    assert ("label", "2 frames", "SHAPEKEY_DATA") in lines and not any(t == "EF" for _, t, _ in lines)
    plain = mesh_object(bpy, "plain", vertices, faces, {})
    make_active(bpy, plain)
    assert not bpy.ops.rv_parcellation.parcellate_cycle.poll() and not panel.poll(bpy.context)
    assert {"REGISTER", "UNDO"} <= set(bpy.types.RV_PARCELLATION_OT_parcellate_cycle.bl_options)


def test_disable_removes_the_cycle_property_groups_and_classes(blender, dev_addon):
    bpy = blender.bpy
    module = _addon("cycle_properties")
    classes = (*module.CLASSES, *_addon("cycle_tools").CLASSES)
    handlers_before = {name: list(getattr(bpy.app.handlers, name)) for name in ("frame_change_post",
                                                                                 "depsgraph_update_post")}
    disable(bpy, DEV_MODULE)
    try:
        assert not hasattr(bpy.types.Object, "rv_cycle") and not hasattr(bpy.types.Object, "rv_strain")
        for cls in classes:
            assert not cls.is_registered, cls.__name__
        assert "parcellate_cycle" not in dir(bpy.ops.rv_parcellation)
        for name, before in handlers_before.items():
            ours = [h for h in getattr(bpy.app.handlers, name) if DEV_MODULE in getattr(h, "__module__", "")]
            assert ours == [] and len(getattr(bpy.app.handlers, name)) <= len(before), name
    finally:
        enable(bpy, DEV_MODULE)
    assert hasattr(bpy.types.Object, "rv_cycle") and hasattr(bpy.ops.rv_parcellation, "parcellate_cycle")


def test_parcellate_panel_offers_the_active_shape_key_and_the_mix(blender, dev_addon):
    bpy = blender.bpy
    obj, _ = _keyed_sphere(bpy)
    panel = bpy.types.RV_PARCELLATION_PT_parcellate
    obj.active_shape_key_index = 0
    lines = [line for line in draw_panel(bpy, panel) if line[0] == "operator"]
    assert lines == [("operator", "rv_parcellation.parcellate", "MOD_EXPLODE"),
                     ("operator", "rv_parcellation.parcellate", "MOD_MESHDEFORM")]
    obj.active_shape_key_index = 1
    lines = [line for line in draw_panel(bpy, panel) if line[0] == "operator"]
    assert ("operator", "rv_parcellation.parcellate", "SHAPEKEY_DATA") in lines and len(lines) == 3


def test_an_imported_beat_gives_the_command_lines_volumes_csv(blender, dev_addon, monkeypatch, shared_data, tmp_path):
    import csv

    from rv_parcellation.core.cli import main

    bpy = blender.bpy
    if "import_beat" not in dir(bpy.ops.rv_parcellation):
        pytest.skip("the importer (rv_parcellation.import_beat) is not there yet")
    zip_path = shared_data / "tomtec_synthetic" / "synthetic.UCD.data.zip"
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(zip_path)) == {"FINISHED"}
    obj = bpy.context.active_object
    assert len(obj.rv_beat.frames) == 2
    replay = VolumeMeshReplay(monkeypatch)
    assert bpy.ops.rv_parcellation.parcellate_cycle() == {"FINISHED"}
    assert main(["cycle", str(zip_path), "--out", str(tmp_path / "out")]) == 0
    assert replay.replayed == len(replay.made)
    with open(tmp_path / "out" / "volumes.csv") as f:
        written = list(csv.DictReader(f))
    rows = _addon("cycle_properties").cycle_rows(obj)
    assert [str(r["frame"]) for r in rows] == [r["frame"] for r in written]
    for row, line in zip(rows, written):
        assert list(row) == list(line) and row["mesh"] == line["mesh"]
        for column in ("inlet_ml", "outflow_ml", "apical_ml", "total_ml", "enclosed_ml"):
            assert relative(row[column], float(line[column])) <= 1e-6, (row["frame"], column)
        for column in (c for c in line if c.startswith("strain_")):  # Blender's single-precision frames
            assert abs(row[column] - float(line[column])) <= 1e-6, (row["frame"], column)


def test_the_mesh_edge_length_preference_reaches_the_cycles_volume_mesh(blender, dev_addon, tmp_path):
    """Preferences had no mesh setting: Parcellate Cycle always meshed at rvparc cycle's default edge length.
    *Mesh Edge Length* is now what the beat's volume mesh is made with (as rvparc cycle --edge-length), and
    the report's result.json records it."""
    import json

    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence

    bpy = blender.bpy
    preferences = bpy.context.preferences.addons[DEV_MODULE].preferences
    assert preferences.mesh_edge_length == pytest.approx(0.05)
    phantom = make_phantom(resolution=16)
    frames, _ = phantom_sequence(phantom, n_frames=3)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    levels = {}
    for edge_length in (0.05, 0.1):
        obj = beat_object(bpy, f"edge {edge_length}", frames, phantom.faces, sets, times_ms=None, ed=-1, es=-1)
        preferences.mesh_edge_length = edge_length
        try:
            result, reports = _execute(bpy, "RV_PARCELLATION_OT_parcellate_cycle", keyframe=False, show_regions=False)
        finally:
            preferences.mesh_edge_length = 0.05
        assert result == {"FINISHED"}, reports
        measured = _addon("kept_beats").kept(obj)
        assert measured.mesh_settings.edge_length_fraction == pytest.approx(edge_length)
        levels[edge_length] = measured.cycle.mesh_levels[0]
        folder = tmp_path / f"report {edge_length}"
        assert bpy.ops.rv_parcellation.export_report(directory=str(folder)) == {"FINISHED"}
        recorded = json.loads((folder / "result.json").read_text())["mesh_settings"]["edge_length_fraction"]
        assert recorded == pytest.approx(edge_length)
    # a coarser first mesh (then refined to the same target): about 1,190 against 1,650 tetrahedra
    assert levels[0.1] < 0.85 * levels[0.05]


def test_a_tomtec_obj_export_imported_and_cycled_reports_tomtecs_figures_as_the_command_line(blender, dev_addon,
                                                                                             tmp_path):
    """Blender's report after Import and Parcellate Cycle of a TomTec OBJ export had no TomTec comparison
    (result.json's tomtec_report null), said ED, ES and the landmarks were 'given', named the frames by
    their shape keys and wrote single-precision times (204.8800048828125); found on a real export."""
    import csv
    import json

    from support.shapes import write_tomtec_obj_export

    from rv_parcellation.core.cli import main
    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
    from rv_parcellation.core.landmarks import save_landmarks_json

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, 5)
    times = np.round(times + 0.88, 2)  # times with decimals no single-precision float holds exactly
    folder = write_tomtec_obj_export(tmp_path / "Subject 3", as_blender_floats(frames), phantom.faces, times,
                                     ed_ms=times[0], es_ms=times[2], stem="Subject 3")
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    assert bpy.ops.rv_parcellation.import_beat(directory=str(folder), landmarks="FILE",
                                               landmarks_file=str(tmp_path / "lm.json")) == {"FINISHED"}
    result, reports = _execute(bpy, "RV_PARCELLATION_OT_parcellate_cycle", keyframe=False, show_regions=False)
    assert result == {"FINISHED"}, reports
    assert any(message.startswith("TomTec's report: EDV") for _, message in reports)
    assert bpy.ops.rv_parcellation.export_report(directory=str(tmp_path / "blender")) == {"FINISHED"}
    assert main(["cycle", str(folder), "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "cli")]) == 0
    ours, theirs = (json.loads((tmp_path / side / "result.json").read_text()) for side in ("blender", "cli"))
    assert ours["tomtec_report"]["tomtec"] == theirs["tomtec_report"]["tomtec"]
    for key, value in theirs["tomtec_report"]["ours"].items():  # two fTetWild runs: within their estimates
        assert ours["tomtec_report"]["ours"][key] == pytest.approx(value, rel=2e-3), key
    assert ours["frame_names"] == theirs["frame_names"] == [f"Subject 3_{k:03d}.obj" for k in range(5)]
    assert ours["report"][0].startswith("import: TomTec export: 5 frames")
    assert any(line.startswith("import: ED = frame 0") and "TomTec's volume curve" in line for line in ours["report"])
    with open(tmp_path / "blender" / "volumes.csv", newline="") as table:
        assert [float(row["time_ms"]) for row in csv.DictReader(table)] == list(times)
    assert ours["mesh_settings"]["edge_length_fraction"] == 0.05
