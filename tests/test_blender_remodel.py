"""Remodel by strain in Blender (rv_addon/remodel_tools.py): a new shape key, its volume and regional change.

The shared TomTec mesh (938 vertices, ../shared/data) with its landmark file as vertex groups, moved off the
origin so that world space counts; the targets are +1 ml, as in tests/test_remodelling.py.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest
from support.blender import (
    DEV_MODULE,
    active_empty,
    disable,
    draw_panel,
    enable,
    make_active,
    mesh_object,
    skip_without_bpy,
)

skip_without_bpy()

LOCATION = (12.0, -5.0, 3.0)
REMODEL_PANEL = "RV_PARCELLATION_PT_remodel"


@pytest.fixture
def tomtec(blender, dev_addon, shared_data):
    """The TomTec ED surface as the active object, with rv_apex / rv_tricuspid / rv_pulmonary groups."""
    from rv_parcellation.core.io import read_mesh
    from rv_parcellation.core.landmarks import read_landmarks_json

    folder = shared_data / "tomtec_synthetic"
    mesh = read_mesh(folder / "synthetic_ed.vtk")
    landmarks = read_landmarks_json(folder / "landmarks.json", vertices_mm=mesh.vertices_mm).landmarks
    groups = {f"rv_{name}": getattr(landmarks, name) for name in ("apex", "tricuspid", "pulmonary")}
    obj = mesh_object(blender.bpy, "RV", mesh.vertices_mm, mesh.faces, groups)
    obj.location = LOCATION
    blender.bpy.context.view_layer.update()
    make_active(blender.bpy, obj)
    return obj


def _core_remodel(obj, preset: str, target_ml: float):
    """What core's remodel gives for the object's world-space basis, landmarks and this case and target."""
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.landmarks import Landmarks
    from rv_parcellation.core.remodelling.cases import load_case
    from rv_parcellation.core.remodelling.growth import remodel

    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    vertices, faces = bridge.surface_from_object(obj)
    given = bridge.landmarks_from_vertex_groups(obj)
    prepared = prepare_surface(vertices, faces, Landmarks(given.apex, given.tricuspid, given.pulmonary))
    assert len(prepared.vertices_mm) == len(vertices)  # a clean closed surface: the repair keeps the numbering
    result = remodel(prepared.vertices_mm, prepared.faces, prepared.landmarks, load_case(preset),
                     prepared.valve_faces, target_ml=target_ml)
    return vertices, faces, result


def _key_vertices(obj, name):
    return importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys").key_vertices(obj, name)


@pytest.mark.parametrize("preset", ["global_scaling", "rvot_circumferential"])
def test_remodel_adds_a_key_whose_volume_rises_by_the_target(blender, tomtec, preset):
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml

    bpy = blender.bpy
    assert bpy.ops.rv_parcellation.remodel(preset=preset, target="ML", target_value=1.0) == {"FINISHED"}
    name = f"Remodel {preset}"
    assert [k.name for k in tomtec.data.shape_keys.key_blocks] == ["Basis", name]
    assert tomtec.active_shape_key.name == name

    basis, faces, reference = _core_remodel(tomtec, preset, 1.0)
    remodelled = _key_vertices(tomtec, name)
    gain = enclosed_volume_ml(remodelled, faces) - enclosed_volume_ml(basis, faces)
    assert abs(gain - 1.0) <= 0.01, gain
    np.testing.assert_allclose(remodelled, reference.vertices_mm, rtol=0, atol=1e-4)  # float32 in the key
    assert np.abs(remodelled - basis).max() > 0.05  # it did move

    entry = tomtec.rv_remodel.results[-1]
    assert (entry.key_name, entry.case) == (name, preset)
    assert entry.target_ml == pytest.approx(1.0)
    # (the same code on the same surface, read back from Blender: the reconstruction settles the volume to
    # about 1e-5 ml, the search to 0.01 ml)
    assert entry.volume_after_ml - entry.volume_before_ml == pytest.approx(reference.volume_after_ml
                                                                           - reference.volume_before_ml, abs=1e-5)
    deltas = {r: entry.delta_ml(r) for r in ("inlet", "outflow", "apical")}
    assert entry.delta_total_ml == pytest.approx(sum(deltas.values()), abs=1e-5)
    assert entry.delta_total_ml == pytest.approx(1.0, abs=0.05)  # the volume meshes differ from the surface a little
    if preset == "rvot_circumferential":
        assert max(deltas, key=deltas.get) == "outflow"
    else:
        assert entry.accuracy_percent > 99.0  # in proportion to the regions

    # The value is keyed 0 -> 1 over three seconds from the current frame.
    scene = bpy.context.scene
    points = _keyframes(tomtec.data.shape_keys, name)
    fps = scene.render.fps / scene.render.fps_base
    assert points == [(scene.frame_current, 0.0), (scene.frame_current + round(3 * fps), 1.0)]


def _keyframes(key, name):
    """(frame, value) of the shape key ``name``'s F-curve (a layered action in Blender 4.4+, else legacy)."""
    action, path = key.animation_data.action, f'key_blocks["{name}"].value'
    if hasattr(action, "layers") and action.layers:
        bags = [bag for layer in action.layers for strip in layer.strips for bag in strip.channelbags]
    else:
        bags = [action]
    curve = next(c for c in (bag.fcurves.find(path) for bag in bags) if c is not None)
    return [tuple(p.co) for p in curve.keyframe_points]


def test_a_second_remodel_makes_another_key_and_leaves_the_first(blender, tomtec):
    bpy = blender.bpy
    assert bpy.ops.rv_parcellation.remodel(preset="global_scaling", target="PERCENT", target_value=4.0,
                                           animate=False) == {"FINISHED"}
    first = _key_vertices(tomtec, "Remodel global_scaling")
    assert tomtec.data.shape_keys.key_blocks["Remodel global_scaling"].value == 1.0
    assert bpy.ops.rv_parcellation.remodel(preset="global_scaling", target="ML", target_value=1.0,
                                           animate=False) == {"FINISHED"}
    names = [k.name for k in tomtec.data.shape_keys.key_blocks]
    assert names == ["Basis", "Remodel global_scaling", "Remodel global_scaling.001"]
    np.testing.assert_array_equal(_key_vertices(tomtec, "Remodel global_scaling"), first)
    entries = tomtec.rv_remodel.results
    assert [e.key_name for e in entries] == names[1:]
    assert entries[0].target_ml == pytest.approx(0.04 * entries[0].volume_before_ml)

    # The panel shows the active key's entry: each region's change and the total.
    panel = getattr(bpy.types, REMODEL_PANEL)
    assert panel.bl_parent_id == "RV_PARCELLATION_PT_panel" and panel.poll(bpy.context)
    tomtec.active_shape_key_index = 1
    labels = [text for kind, text, _ in draw_panel(bpy, panel) if kind == "label"]
    assert "'Remodel global_scaling': global_scaling" in labels
    assert f"{entries[0].delta_outflow_ml:+.2f} ml" in labels and f"{entries[0].delta_total_ml:+.2f} ml" in labels
    assert ("operator", "rv_parcellation.remodel", "MOD_CAST") in draw_panel(bpy, panel)


def test_a_bad_case_file_is_reported_and_nothing_is_added(blender, tomtec, tmp_path):
    bpy = blender.bpy
    (tmp_path / "bad.json").write_text('{"kind": "local", "landmark": "apex", "direction": "radial", "target_ml": 1}')
    for path, message in ((tmp_path / "bad.json", "'direction'"), (tmp_path / "none.json", "no remodelling preset"),
                          ("", "choose a case file")):
        with pytest.raises(RuntimeError, match=message):
            bpy.ops.rv_parcellation.remodel(preset="FILE", case_file=str(path))
        assert tomtec.data.shape_keys is None and len(tomtec.rv_remodel.results) == 0


def test_remodel_polls_for_a_surface_in_object_mode_and_unregisters(blender, dev_addon):
    bpy = blender.bpy
    active_empty(bpy)
    assert not bpy.ops.rv_parcellation.remodel.poll()
    assert not getattr(bpy.types, REMODEL_PANEL).poll(bpy.context)
    operator = bpy.types.RV_PARCELLATION_OT_remodel
    assert {"REGISTER", "UNDO"} <= set(operator.bl_options)

    module = importlib.import_module(f"{DEV_MODULE}.rv_addon.remodel_tools")
    disable(bpy, DEV_MODULE)
    assert not hasattr(bpy.types.Object, "rv_remodel")
    for cls in module.CLASSES:
        assert not cls.is_registered, cls.__name__
    enable(bpy, DEV_MODULE)
    assert hasattr(bpy.types.Object, "rv_remodel") and bpy.types.RV_PARCELLATION_OT_remodel.is_registered


def test_remodel_of_a_shape_key_grows_out_of_that_key(blender, tomtec):
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml

    bpy = blender.bpy
    keys = importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys")
    basis = _key_vertices_or_mesh(tomtec)
    centre = basis.mean(axis=0)
    keys.set_key_vertices(tomtec, "bigger", centre + 1.05 * (basis - centre))  # another frame, 5% larger
    bigger = _key_vertices(tomtec, "bigger")
    assert bpy.ops.rv_parcellation.remodel(preset="global_scaling", target="ML", target_value=1.0,
                                           geometry="SHAPE_KEY", shape_key="bigger") == {"FINISHED"}
    block = tomtec.data.shape_keys.key_blocks["Remodel global_scaling"]
    assert block.relative_key.name == "bigger"
    faces = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge").surface_from_object(tomtec)[1]
    remodelled = _key_vertices(tomtec, block.name)
    assert enclosed_volume_ml(remodelled, faces) - enclosed_volume_ml(bigger, faces) == pytest.approx(1.0, abs=0.01)
    entry = tomtec.rv_remodel.results[-1]
    assert entry.volume_before_ml == pytest.approx(enclosed_volume_ml(bigger, faces), rel=1e-5)
    with pytest.raises(RuntimeError, match="no shape key 'missing'"):
        bpy.ops.rv_parcellation.remodel(preset="global_scaling", geometry="SHAPE_KEY", shape_key="missing")
    assert len(tomtec.rv_remodel.results) == 1


def _key_vertices_or_mesh(obj):
    return importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge").surface_from_object(obj)[0]


def test_the_remodelling_animation_fits_a_beats_timeline_and_leaves_its_end(blender, tomtec):
    """A beat of 25 frames: the remodelling is keyed within it, the scene's end stays (it was moved to 73)."""
    bpy = blender.bpy
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end, scene.frame_current = 1, 25, 1
    assert bpy.ops.rv_parcellation.remodel(preset="global_scaling", target="ML", target_value=1.0) == {"FINISHED"}
    assert scene.frame_end == 25
    assert _keyframes(tomtec.data.shape_keys, "Remodel global_scaling") == [(1.0, 0.0), (25.0, 1.0)]
