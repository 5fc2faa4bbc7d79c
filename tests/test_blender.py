"""The Blender extension (rv_addon, blender_manifest.toml, tools/build_extension.py) under bpy, headless.

The session's ``blender`` fixture and the test objects are in tests/support/blender.py (shared by every
tests/test_blender*.py file).
"""
from __future__ import annotations

import csv
import importlib
import importlib.util
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from support.blender import (
    DEV_MODULE,
    INSTALLED_MODULE,
    OPERATOR_CLASS,
    PANEL_CLASS,
    ROOT,
    DirectCall,
    active_empty,
    disable,
    draw_panel,
    enable,
    execute_directly,
    landmark_groups,
    make_active,
    mesh_arrays,
    mesh_object,
    relative,
    replay_first_volume_mesh,
    rv_surface,
    skip_without_bpy,
    uv_sphere_with_sets,
)

skip_without_bpy()


# --- (1) enable from the source folder --------------------------------------------------------------

def test_extension_enables_from_the_source_folder(blender, dev_addon):
    bpy = blender.bpy
    assert dev_addon.__name__ == DEV_MODULE
    assert Path(dev_addon.__file__).resolve() == (ROOT / "__init__.py").resolve()
    operator = getattr(bpy.types, OPERATOR_CLASS)
    panel = getattr(bpy.types, PANEL_CLASS)
    assert operator.bl_idname == "rv_parcellation.parcellate" and operator.is_registered
    assert panel.is_registered and panel.bl_space_type == "VIEW_3D" and panel.bl_region_type == "UI"
    assert panel.bl_category == "RV"
    assert hasattr(bpy.ops.rv_parcellation, "parcellate")
    # The add-on imports core relatively: the extension's own copy, not the pip-installed package.
    assert f"{DEV_MODULE}.rv_addon.operators" in sys.modules


# --- (2) Parcellate: regions, materials, volumes ---------------------------------------------------

@pytest.mark.parametrize("kind", ["sphere", "phantom"])
def test_parcellate_adds_region_objects_and_stores_core_volumes(blender, dev_addon, monkeypatch, kind):
    from rv_parcellation.core.landmarks import Landmarks
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml
    from rv_parcellation.core.parcellation.clipping import REGION_LABELS, REGIONS
    from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh

    bpy = blender.bpy
    vertices, faces, sets = rv_surface(kind)
    name = f"RV {kind}"
    source = mesh_object(bpy, name, vertices, faces, landmark_groups(sets))
    source.location = (12.0, -5.0, 3.0)
    source.rotation_euler = (0.3, -0.2, 0.9)
    bpy.context.view_layer.update()
    make_active(bpy, source)

    # fTetWild is not deterministic between runs: record the volume mesh the operator's core call
    # makes, so that core can be run again on the very same tetrahedra.
    ext_cycle = importlib.import_module(f"{DEV_MODULE}.core.parcellation.cycle")
    made = []
    tetrahedralise = ext_cycle.tetrahedralise
    monkeypatch.setattr(ext_cycle, "tetrahedralise",
                        lambda *args, **kwargs: made.append(tetrahedralise(*args, **kwargs)) or made[-1])

    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    assert len(made) == 1

    # The arrays the operator gave core: world-space vertices, triangles, landmarks from the groups.
    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    world_mm, tris = bridge.surface_from_object(source)
    matrix = np.array(source.matrix_world)
    expected = vertices.astype(np.float32).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    np.testing.assert_allclose(world_mm, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(tris, faces)
    landmarks = bridge.landmarks_from_vertex_groups(source)
    for landmark, indices in sets.items():
        np.testing.assert_array_equal(np.sort(getattr(landmarks, landmark)), np.sort(indices))

    import rv_parcellation.core.parcellation.cycle as core_cycle

    monkeypatch.setattr(core_cycle, "tetrahedralise",
                        lambda *args, **kwargs: VolumeMesh(made[0].points_mm, made[0].tets))
    reference = core_cycle.parcellate_surface(world_mm, tris, Landmarks(landmarks.apex, landmarks.tricuspid,
                                                                        landmarks.pulmonary))
    stored = source["rv_volumes_ml"].to_dict()
    summary = source["rv_parcellation"].to_dict()
    assert sorted(stored) == sorted(REGIONS)
    for region in REGIONS:
        assert relative(stored[region], reference.volumes_ml[region]) <= 1e-9, region
    assert relative(summary["total_ml"], reference.volume_mesh_volume_ml) <= 1e-9
    assert relative(summary["enclosed_volume_ml"], reference.enclosed_volume_ml) <= 1e-9
    assert abs(summary["relative_volume_difference"] - reference.relative_volume_difference) <= 1e-12
    assert relative(sum(stored.values()), summary["total_ml"]) <= 1e-9
    assert summary["n_vertices"] == len(vertices)
    if kind == "sphere":
        for region in REGIONS:
            assert relative(stored[region], summary["total_ml"] / 3) < 0.05, region

    # Three region objects in "<object> regions", in world space, fixed materials and colours.
    results = importlib.import_module(f"{DEV_MODULE}.rv_addon.results")
    collection = bpy.data.collections[f"{name} regions"]
    assert collection.name in bpy.context.scene.collection.children
    names = {region: f"{name} {REGION_LABELS[region]}" for region in REGIONS}
    assert sorted(o.name for o in collection.objects) == sorted(names.values())
    for region, object_name in names.items():
        obj = collection.objects[object_name]
        assert obj.type == "MESH" and obj.get("rv_region") == region
        assert np.allclose(np.array(obj.matrix_world), np.eye(4))
        assert [m.name for m in obj.data.materials] == [f"RV {REGION_LABELS[region]}"]
        np.testing.assert_allclose(obj.data.materials[0].diffuse_color, results.REGION_COLOURS[region], atol=1e-6)
        # Each stored volume is the volume its region object encloses, to what cleaning it moved (slivers
        # split away, a few tetrahedra added at pinches: core.mesh.manifold; coordinates float32).
        assert relative(enclosed_volume_ml(*mesh_arrays(obj)), stored[region]) <= 1e-3, region
    np.testing.assert_allclose(results.REGION_COLOURS["inlet"][:3], (0.10, 0.30, 0.90))

    # Running again replaces the outputs, never the source; nothing accumulates.
    counts = (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.materials), len(bpy.data.collections))
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    assert len(made) == 2
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.materials), len(bpy.data.collections)) == counts
    assert sorted(o.name for o in collection.objects) == sorted(names.values())
    assert bpy.data.objects.get(name) is source and len(source.data.vertices) == len(vertices)
    assert set(g.name for g in source.vertex_groups) == set(landmark_groups(sets))


def test_the_source_shows_its_regions_and_no_region_object_lies_on_it(blender, dev_addon):
    """Before, the region objects were shown on the source, where they flickered through it (z-fighting) and,
    static, hid the beat playing under them; now the source is coloured by region and they are hidden."""
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.parcellation.triangle_split import region_area_fractions

    bpy = blender.bpy
    vertices, faces, sets = rv_surface("phantom")
    source = mesh_object(bpy, "RV shown", vertices, faces, landmark_groups(sets))
    make_active(bpy, source)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    collection = bpy.data.collections["RV shown regions"]
    assert collection.hide_viewport and collection.hide_render and len(collection.objects) == 3
    regions = np.empty(len(source.data.polygons), dtype=np.int32)
    source.data.attributes["rv_parcellate_region"].data.foreach_get("value", regions)
    assert source.data.color_attributes.active_color.name == "rv_parcellate_regions"
    # every polygon's region is the one holding most of its area in core's exact split of the same surface
    from rv_parcellation.core.landmarks import Landmarks

    prepared = prepare_surface(vertices.astype(np.float32).astype(np.float64), faces, Landmarks(**sets))
    from rv_parcellation.core.parcellation.cycle import parcellate_surface

    exact = region_area_fractions(parcellate_surface(prepared.vertices_mm, prepared.faces,
                                                     prepared.landmarks).distances.as_columns(), prepared.faces)
    clear = exact.max(axis=1) > 0.6  # faces split near a border may go either way between two fTetWild runs
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(regions[clear], exact.argmax(axis=1)[clear])
    # shown again by the user, the collection stays shown when Parcellate runs again
    collection.hide_viewport = False
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    assert not bpy.data.collections["RV shown regions"].hide_viewport


def test_mirrored_object_keeps_the_surface_outward(blender, dev_addon):
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml

    bpy = blender.bpy
    vertices, faces, _ = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "mirrored", vertices, faces, {})
    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    plain = enclosed_volume_ml(*bridge.surface_from_object(obj))
    obj.scale = (-2.0, 1.0, 1.0)
    bpy.context.view_layer.update()
    assert plain > 0
    assert relative(enclosed_volume_ml(*bridge.surface_from_object(obj)), 2 * plain) <= 1e-6


def test_panel_shows_landmark_groups_and_stored_volumes(blender, dev_addon):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    groups = landmark_groups(sets)
    del groups["rv_apex"]
    obj = mesh_object(bpy, "panel", vertices, faces, groups)
    make_active(bpy, obj)
    parent = getattr(bpy.types, PANEL_CLASS)
    assert draw_panel(bpy, parent) == [("label", "panel", "MESH_DATA")]
    panel = bpy.types.RV_PARCELLATION_PT_parcellate
    assert panel.bl_parent_id == PANEL_CLASS and panel.poll(bpy.context)

    def draw():
        return draw_panel(bpy, panel)

    lines = draw()
    assert not any(kind == "label" and text.startswith("rv_") for kind, text, _ in lines)  # see Landmarks
    landmarks_panel = bpy.types.RV_PARCELLATION_PT_landmarks
    assert landmarks_panel.bl_parent_id == PANEL_CLASS and landmarks_panel.poll(bpy.context)
    landmark_lines = draw_panel(bpy, landmarks_panel)
    assert ("label", "rv_apex", "ERROR") in landmark_lines and ("label", "rv_tricuspid", "CHECKMARK") in landmark_lines
    assert any("Ctrl+G" in line[1] for line in landmark_lines)
    assert ("operator", "rv_parcellation.parcellate", "MOD_EXPLODE") in lines
    assert not any(line[1] == "Inlet" for line in lines)  # no volumes yet

    results = importlib.import_module(f"{DEV_MODULE}.rv_addon.results")
    fake = SimpleNamespace(volumes_ml={"inlet": 40.0, "outflow": 25.5, "apical": 20.25},
                           volume_mesh_volume_ml=85.75, enclosed_volume_ml=86.0,
                           relative_volume_difference=-0.25 / 86.0, timings_s={"all": 1.0}, error_ml={})
    results.store_volumes(obj, fake, len(vertices))
    texts = [line[1] for line in draw()]
    for label, value in (("Inlet", "40.00 ml"), ("RVOT", "25.50 ml"), ("Apical", "20.25 ml"),
                         ("Total", "85.75 ml"), ("Enclosed", "86.00 ml"), ("Difference", "-0.291 %")):
        assert texts[texts.index(label) + 1] == value, label
    assert "Mesh changed since: run again" not in texts


# --- (3) errors ------------------------------------------------------------------------------------

def _state(bpy):
    return (sorted(bpy.data.objects.keys()), sorted(bpy.data.meshes.keys()), sorted(bpy.data.collections.keys()))


def _execute_directly(bpy):
    """Call the operator's execute with a stand-in for self: its return value and its reports."""
    reports = []
    stub = SimpleNamespace(report=lambda kind, message: reports.append((set(kind), message)), geometry="BASIS",
                           shape_key="")
    return getattr(bpy.types, OPERATOR_CLASS).execute(stub, bpy.context), reports


def test_missing_vertex_group_cancels_and_says_how_to_make_it(blender, dev_addon):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    groups = landmark_groups(sets)
    del groups["rv_pulmonary"]
    obj = mesh_object(bpy, "no pulmonary", vertices, faces, groups)
    make_active(bpy, obj)
    before = _state(bpy)

    with pytest.raises(RuntimeError, match="rv_pulmonary") as raised:
        bpy.ops.rv_parcellation.parcellate()
    assert "Ctrl+G" in str(raised.value)
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"}
    assert len(reports) == 1 and reports[0][0] == {"ERROR"}
    assert "'rv_pulmonary'" in reports[0][1] and "Ctrl+G" in reports[0][1]
    assert _state(bpy) == before
    assert "rv_volumes_ml" not in obj

    # A group that exists but has no vertices is named too.
    obj.vertex_groups.new(name="rv_pulmonary")
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and "'rv_pulmonary'" in reports[0][1] and "no vertices" in reports[0][1]
    assert _state(bpy) == before

    # A vertex in two landmark groups is refused by core's landmark validation.
    obj.vertex_groups["rv_pulmonary"].add([int(sets["apex"][0])], 1.0, "REPLACE")
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and "share vertices" in reports[0][1]
    assert _state(bpy) == before


def test_renamed_landmark_groups_are_refused_not_replaced_by_automatic_landmarks(blender, dev_addon):
    """Groups named Apex, TV, PV (not rv_apex, ...) were ignored without a word and automatic landmarks used."""
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    groups = {renamed: members for renamed, members in zip(("Apex", "TV", "PV"), landmark_groups(sets).values())}
    obj = mesh_object(bpy, "renamed groups", vertices, faces, groups)
    make_active(bpy, obj)
    before = _state(bpy)
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and "'Apex', 'TV', 'PV'" in reports[0][1] and "rename them" in reports[0][1]
    assert _state(bpy) == before


def test_core_error_is_reported_and_cancels(blender, dev_addon):
    bpy = blender.bpy
    # Two separate closed surfaces: refused before any numerics, with what to do.
    v1, f1, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    v2, f2, _ = uv_sphere_with_sets(radius_mm=5.0, n_lon=12, n_lat=6)
    vertices = np.vstack([v1, v2 + [100.0, 0.0, 0.0]])
    faces = np.vstack([f1, f2 + len(v1)])
    obj = mesh_object(bpy, "two pieces", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    before = _state(bpy)
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"}
    assert reports and reports[0][0] == {"ERROR"} and "2 separate components" in reports[0][1]
    assert "keep the largest" in reports[0][1]
    assert _state(bpy) == before and "rv_volumes_ml" not in obj


def test_a_large_surface_is_refused_with_where_to_allow_it_and_the_preference_allows_it(blender, dev_addon,
                                                                                         monkeypatch):
    """Blender users could not act on the refusal: it said "add --allow-large", a command-line flag."""
    bpy = blender.bpy
    cost = importlib.import_module(f"{DEV_MODULE}.core.mesh.cost")
    monkeypatch.setattr(cost, "LARGE_SURFACE_VERTICES", 50)  # the sphere's 62 vertices are "large" now
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "large", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    preferences = bpy.context.preferences.addons[DEV_MODULE].preferences
    assert preferences.allow_large is False
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and reports[0][0] == {"ERROR"}
    assert "past the 50-vertex limit" in reports[0][1] and "--allow-large" not in reports[0][1]
    assert "'Allow large surfaces' in the extension's preferences" in reports[0][1]
    assert "rv_volumes_ml" not in obj
    preferences.allow_large = True
    try:
        assert _execute_directly(bpy)[0] == {"FINISHED"} and "rv_volumes_ml" in obj
    finally:
        preferences.allow_large = False


def test_a_bug_is_reported_as_one_and_leaves_the_scene_unchanged(blender, dev_addon, monkeypatch):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "bug", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    ext_measures = importlib.import_module(f"{DEV_MODULE}.core.sidebar.beat_measures")

    def broken(*args, **kwargs):
        raise TypeError("a programming error")

    monkeypatch.setattr(ext_measures, "parcellate_surface", broken)
    before = _state(bpy)
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and reports[0][0] == {"ERROR"}
    assert reports[0][1].startswith("internal error (a bug in rv-parcellation")
    assert "TypeError: a programming error" in reports[0][1]
    assert _state(bpy) == before and "rv_volumes_ml" not in obj


def test_a_failure_while_writing_regions_keeps_the_previous_ones(blender, dev_addon, monkeypatch):
    bpy = blender.bpy
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "half written", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    before = _state(bpy)
    volumes = obj["rv_volumes_ml"].to_dict()
    ext_results = importlib.import_module(f"{DEV_MODULE}.rv_addon.results")
    made, original = [], ext_results.region_material

    def material_then_fail(region):
        made.append(region)
        if len(made) == 2:
            raise RuntimeError("disk full")
        return original(region)

    monkeypatch.setattr(ext_results, "region_material", material_then_fail)
    result, reports = _execute_directly(bpy)
    assert result == {"CANCELLED"} and "RuntimeError: disk full" in reports[0][1]
    assert _state(bpy) == before and obj["rv_volumes_ml"].to_dict() == volumes


def test_open_two_patch_surface_gets_the_command_lines_repair_and_volumes(blender, dev_addon, monkeypatch, tmp_path,
                                                                       capsys):
    from rv_parcellation.core.cli import main
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.io import write_obj

    bpy = blender.bpy
    vertices, faces = open_two_patch_export(make_phantom())
    vertices = vertices.astype(np.float32).astype(np.float64)  # what a Blender mesh holds
    obj = mesh_object(bpy, "open", vertices, faces, {})  # no landmark groups: found automatically
    make_active(bpy, obj)
    # Both runs tetrahedralise the same surface; fTetWild is not deterministic, so the first volume mesh
    # is replayed for the second run.
    meshes = replay_first_volume_mesh(monkeypatch)
    result, reports = _execute_directly(bpy)
    assert result == {"FINISHED"}, reports
    blender_report = [message for _, message in reports[:-1]]
    assert any(line.startswith("capped an open boundary loop") for line in blender_report)
    assert any(line.startswith("merged") for line in blender_report)
    assert any("wound against their neighbours" in line for line in blender_report)
    path = tmp_path / "open.obj"
    write_obj(path, vertices, faces)
    assert main(["parcellate", str(path), "--out", str(tmp_path / "out")]) == 0
    cli_report = json.loads((tmp_path / "out" / "result.json").read_text())["report"]
    assert cli_report == blender_report
    rows = {r["frame"]: r for r in csv.DictReader(open(tmp_path / "out" / "volumes.csv"))}
    stored = obj["rv_volumes_ml"].to_dict()
    for region in ("inlet", "outflow", "apical"):
        assert relative(stored[region], float(rows["ed"][f"{region}_ml"])) < 1e-9, region
    assert len(meshes) == 1


def test_operator_polls_only_for_a_mesh_in_object_mode(blender, dev_addon):
    bpy = blender.bpy
    active_empty(bpy)
    assert not bpy.ops.rv_parcellation.parcellate.poll()


# --- (4) undo --------------------------------------------------------------------------------------

def test_operator_is_undoable(blender, dev_addon):
    # Blender has no undo stack in background mode, so the flag is what can be checked here.
    operator = getattr(blender.bpy.types, OPERATOR_CLASS)
    assert {"REGISTER", "UNDO"} <= set(operator.bl_options)


# --- (5) unregister --------------------------------------------------------------------------------

OBJECT_PROPERTIES = ("rv_beat", "rv_cycle", "rv_strain", "rv_remodel")
SUB_PANELS = ("Import", "Landmarks", "Repair", "Distance Maps", "Parcellate", "Cycle", "Strain", "Remodel", "Report")


def test_disable_unregisters_every_class(blender, dev_addon):
    bpy = blender.bpy
    classes = dev_addon.rv_addon.CLASSES
    disable(bpy, DEV_MODULE)
    for cls in classes:
        assert not cls.is_registered, cls.__name__
    assert not hasattr(bpy.types, OPERATOR_CLASS) and not hasattr(bpy.types, PANEL_CLASS)
    assert [name for name in dir(bpy.ops.rv_parcellation) if not name.startswith("_")] == []
    assert [name for name in OBJECT_PROPERTIES if hasattr(bpy.types.Object, name)] == []
    assert not [name for name in dir(bpy.types) if name.startswith("RV_PARCELLATION_")]
    # Enabling again works (register after unregister is clean).
    enable(bpy, DEV_MODULE)
    assert hasattr(bpy.types, OPERATOR_CLASS) and hasattr(bpy.ops.rv_parcellation, "parcellate")
    assert all(hasattr(bpy.types.Object, name) for name in OBJECT_PROPERTIES)


def test_sub_panels_follow_the_workflow_after_their_parent(blender, dev_addon):
    panels = [cls for cls in dev_addon.rv_addon.CLASSES if issubclass(cls, blender.bpy.types.Panel)]
    assert panels[0].__name__ == PANEL_CLASS and not getattr(panels[0], "bl_parent_id", "")
    assert all(cls.bl_parent_id == PANEL_CLASS and cls.bl_category == "RV" for cls in panels[1:])
    assert [cls.bl_label for cls in panels[1:]] == list(SUB_PANELS)
    classes = dev_addon.rv_addon.CLASSES
    assert classes.index(panels[0]) > max(classes.index(cls) for cls in classes if cls not in panels)


# --- (6) the built zip -----------------------------------------------------------------------------

def _build_tool():
    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "tools" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _this_python() -> str:
    return f"{sys.version_info[0]}.{sys.version_info[1]}"


def test_manifest_wheels_cover_every_platform_without_numpy(blender):
    tool = _build_tool()
    manifest = tool.read_manifest()
    assert manifest["blender_version_min"] == "4.2.0" and manifest["type"] == "add-on"
    assert "blender_version_max" not in manifest  # each package gets its own (tools/build_extension.py)
    assert len(manifest["tagline"]) <= 64 and manifest["tagline"][-1].isalnum()
    reason = manifest["permissions"]["files"]  # import and export read and write files
    assert isinstance(reason, str) and 0 < len(reason) <= 64 and reason[-1].isalnum()
    assert "linux-x64" in manifest["platforms"]
    # Blender 4.2-5.0 run CPython 3.11, 5.1 and later 3.13: the ranges follow on from each other.
    assert list(tool.BLENDER_PYTHONS) == ["3.11", "3.13"]
    assert tool.BLENDER_PYTHONS["3.11"] == ("4.2.0", "5.1.0") and tool.BLENDER_PYTHONS["3.13"][0] == "5.1.0"
    used = []
    for platform in manifest["platforms"]:
        for python in tool.BLENDER_PYTHONS:
            wheels = tool.wheels_for(manifest, platform, python)  # raises unless each package is there once
            assert sorted(w.name for w in wheels) == sorted(tool.REQUIRED)
            tag = "cp" + python.replace(".", "")
            for w in wheels:  # built for this Python, or the stable ABI of an older 3.x
                assert w.python_tag == tag or (w.abi_tag == "abi3" and w.python_tag < tag), w.filename
                assert not any(w.serves(other) for other in tool.BLENDER_PYTHONS if other != python), w.filename
            used += [w.path for w in wheels]
    assert sorted(used) == sorted(manifest["wheels"])  # each wheel in exactly one package, none unused
    with pytest.raises(tool.BuildError, match="not one of Blender's"):
        tool.wheels_for(manifest, "linux-x64", "3.12")
    # Blender's own wheel filter (this Blender, this Python) picks the same wheels as the build tool.
    if _this_python() in tool.BLENDER_PYTHONS and tool.this_platform() in manifest["platforms"]:
        blender_filter = importlib.import_module("bl_pkg.bl_extension_ops")._extensions_wheel_filter_for_this_system
        expected = tool.wheels_for(manifest, tool.this_platform(), _this_python())
        assert blender_filter(manifest["wheels"]) == [w.path for w in expected]
    excluded = manifest["build"]["paths_exclude_pattern"]
    for pattern in ("/tests/", "/tools/", "/benchmarks/", "/wheels/", "__pycache__/", "*.egg-info/"):
        assert pattern in excluded


def test_package_manifest_narrows_platform_wheels_and_blender_versions(blender):
    tool = _build_tool()
    manifest = tool.read_manifest()
    text = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    import tomllib

    for python, (version_min, version_max) in tool.BLENDER_PYTHONS.items():
        wheels = tool.wheels_for(manifest, "windows-x64", python)
        narrowed = tomllib.loads(tool.package_manifest(text, "windows-x64", wheels,
                                                       tool.blender_versions(manifest, python)))
        assert narrowed["platforms"] == ["windows-x64"] and narrowed["wheels"] == [w.path for w in wheels]
        assert narrowed["blender_version_min"] == version_min
        assert narrowed.get("blender_version_max") == version_max
        assert {k: v for k, v in narrowed.items() if k not in ("platforms", "wheels", "blender_version_min",
                                                                 "blender_version_max")} == {
            k: v for k, v in manifest.items() if k not in ("platforms", "wheels", "blender_version_min")}
    name = tool.package_name(manifest, "macos-arm64", "3.13")
    assert name == f"rv_parcellation-{manifest['version']}-macos_arm64-py313.zip"


@pytest.mark.network
def test_built_zip_validates_and_installs_with_its_wheels(blender, tmp_path, package_index, capfd):
    bpy = blender.bpy
    tool = _build_tool()
    manifest = tool.read_manifest()
    platform, python = tool.this_platform(), _this_python()
    if platform not in manifest["platforms"]:
        pytest.skip(f"this machine ({platform}) is not a supported extension platform")
    if python not in tool.BLENDER_PYTHONS:
        pytest.skip(f"Python {python} is not one of Blender's ({', '.join(tool.BLENDER_PYTHONS)})")
    packages = {py: tool.wheels_for(manifest, platform, py) for py in tool.BLENDER_PYTHONS}
    offline = all((tool.WHEEL_DIR / w.filename).is_file() for wheels in packages.values() for w in wheels)
    if not offline:
        package_index()  # skips when the package index cannot be reached
    # Both Pythons' zips for this platform, built and validated with this bpy's blender_ext.py.
    command = [sys.executable, str(ROOT / "tools" / "build_extension.py"), "--platform", platform, "--python", "all",
               "--output-dir", str(tmp_path / "dist")] + (["--offline"] if offline else [])
    run = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    archives = {py: tmp_path / "dist" / tool.package_name(manifest, platform, py) for py in tool.BLENDER_PYTHONS}
    assert sorted(p.name for p in (tmp_path / "dist").iterdir()) == sorted(a.name for a in archives.values())
    import tomllib

    for py, archive in archives.items():
        assert f"built and validated: {archive}" in run.stdout
        validate = subprocess.run([sys.executable, str(tool.blender_ext_script()), "validate", str(archive)],
                                  capture_output=True, text=True)
        assert validate.returncode == 0, validate.stdout + validate.stderr
        with zipfile.ZipFile(archive) as zf:
            names = zf.namelist()
            packed = tomllib.loads(zf.read("blender_manifest.toml").decode())
        wheels = packages[py]
        assert packed["platforms"] == [platform] and packed["wheels"] == [w.path for w in wheels]
        version_min, version_max = tool.BLENDER_PYTHONS[py]
        assert packed["blender_version_min"] == version_min and packed.get("blender_version_max") == version_max
        assert packed["permissions"] == manifest["permissions"]
        packed_wheels = sorted(n for n in names if n.startswith("wheels/"))
        assert packed_wheels == sorted(f"wheels/{w.filename}" for w in wheels)
        for name in packed_wheels:  # only this Python's wheels: cp311, or cp313 / cp312-abi3
            wheel = tool.Wheel.parse("./" + name)
            assert wheel.serves(py) and not any(wheel.serves(o) for o in tool.BLENDER_PYTHONS if o != py), name
        assert not any(n.lower().startswith("wheels/numpy") for n in names)
        for required in ("__init__.py", "rv_addon/__init__.py", "rv_addon/operators.py",
                         "core/parcellation/single_frame.py"):
            assert required in names
        assert any(n.startswith("presets/") and n.endswith(".json") for n in names)
        for top in ("tests/", "tools/", "benchmarks/", ".git/", ".ci/", "dist/"):
            assert not any(n.startswith(top) for n in names), top
        assert not any("__pycache__" in n or ".egg-info" in n for n in names)

    extensions = Path(bpy.utils.user_resource("EXTENSIONS"))
    package_dir = extensions / "user_default" / "rv_parcellation"
    disable(bpy, DEV_MODULE)
    # The other Python's zip is refused by this Blender (its version range), and nothing is installed.
    for other, archive in archives.items():
        if other == python:
            continue
        capfd.readouterr()
        bpy.ops.extensions.package_install_files(filepath=str(archive), repo="user_default", enable_on_install=True)
        out = "".join(capfd.readouterr())
        assert not package_dir.exists() and bpy.context.preferences.addons.get(INSTALLED_MODULE) is None
        other_min, other_max = tool.BLENDER_PYTHONS[other]
        expected = (f"minimum supported version ({other_min})" if other > python
                    else f"less than the maximum version ({other_max})")
        assert expected in out, out

    # Install this Python's zip into the user repository like "Install from Disk", with its wheels, and enable it.
    result = bpy.ops.extensions.package_install_files(filepath=str(archives[python]), repo="user_default",
                                                      enable_on_install=True)
    assert result == {"FINISHED"}
    installed = enable(bpy, INSTALLED_MODULE)
    assert Path(installed.__file__).resolve() == (package_dir / "__init__.py").resolve()
    assert hasattr(bpy.types, OPERATOR_CLASS) and hasattr(bpy.ops.rv_parcellation, "parcellate")
    importlib.import_module(f"{INSTALLED_MODULE}.core.parcellation.single_frame")
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "installed", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    assert len(bpy.data.collections["installed regions"].objects) == 3
    assert f"{INSTALLED_MODULE}.rv_addon.operators" in sys.modules
    site = extensions / ".local" / "lib" / f"python{python}" / "site-packages"
    for wheel in packages[python]:  # exactly the bundled versions, unpacked by Blender
        assert (site / wheel.name).is_dir(), f"{wheel.name} was not installed from the extension's wheels"
        assert (site / f"{wheel.name}-{wheel.version}.dist-info").is_dir(), wheel.filename

    # In a fresh interpreter whose path starts with the extension's site-packages and repository
    # (as in Blender, which has no scipy of its own), the wheels import and run core.
    probe = f"""
import json, sys
sys.path[:0] = [{str(site)!r}, {str(package_dir.parent)!r}]
import numpy, scipy, pygeodesic, pytetwild
import rv_parcellation
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.landmarks import Landmarks
import numpy as np
n_lon, n_lat = 12, 6
theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]; phi = np.arange(n_lon) * 2 * np.pi / n_lon
t, p = np.meshgrid(theta, phi, indexing="ij")
v = 30 * np.vstack([[0, 0, 1], np.column_stack([np.sin(t).ravel() * np.cos(p).ravel(),
                    np.sin(t).ravel() * np.sin(p).ravel(), np.cos(t).ravel()]), [0, 0, -1]])
i = lambda a, b: 1 + a * n_lon + (b % n_lon)
f = [(0, i(0, j), i(0, j + 1)) for j in range(n_lon)]
f += [x for a in range(n_lat - 2) for j in range(n_lon)
      for x in ((i(a, j), i(a + 1, j), i(a + 1, j + 1)), (i(a, j), i(a + 1, j + 1), i(a, j + 1)))]
f += [(len(v) - 1, i(n_lat - 2, j + 1), i(n_lat - 2, j)) for j in range(n_lon)]
row = n_lat // 2 - 1
r = parcellate(v, np.array(f), Landmarks(*(np.array([i(row, k * n_lon // 3)]) for k in range(3))))
print(json.dumps({{"files": {{m.__name__: m.__file__ for m in (numpy, scipy, pygeodesic, pytetwild,
                                                            rv_parcellation)}},
                  "versions": {{m.__name__: getattr(m, "__version__", None) for m in (numpy, scipy)}},
                  "volumes": r.volumes_ml}}))
"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    for module in tool.REQUIRED:
        assert Path(report["files"][module]).is_relative_to(site), (module, report["files"][module])
    scipy_wheel = next(w for w in packages[python] if w.name == "scipy")
    assert report["versions"]["scipy"] == scipy_wheel.version
    assert Path(report["files"]["rv_parcellation"]).is_relative_to(package_dir)
    assert not Path(report["files"]["numpy"]).is_relative_to(site)  # Blender's numpy, not a bundled one
    assert all(v > 0 for v in report["volumes"].values())

    disable(bpy, INSTALLED_MODULE)
    assert not hasattr(bpy.types, OPERATOR_CLASS)


def test_prepared_surface_counts_the_faces_the_mesh_marks_as_valve(blender, dev_addon):
    bpy = blender.bpy
    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "marked", vertices, faces, landmark_groups(sets))
    world_mm, tris = bridge.surface_from_object(obj)
    assert not bridge.prepared_surface(obj, world_mm, tris).valve_faces.any()  # closed, no caps, no preset
    marked = np.zeros(len(faces), dtype=bool)
    marked[[0, 3, 7]] = True  # polygons are the triangles here
    bridge.write_valve_faces(obj.data, marked)
    prepared = bridge.prepared_surface(obj, world_mm, tris)
    np.testing.assert_array_equal(prepared.valve_faces, marked)


def test_run_reported_tells_a_missing_wheel_from_a_bug_and_a_user_error(blender, dev_addon, capsys):
    running = importlib.import_module(f"{DEV_MODULE}.rv_addon.running")
    errors = importlib.import_module(f"{DEV_MODULE}.core.errors")

    def outcome(error):
        reports = []
        operator = SimpleNamespace(report=lambda kind, text: reports.append((set(kind), text)))

        def work():
            raise error

        return running.run_reported(operator, work), reports

    cases = {
        "wheel": ImportError("No module named 'scipy.sparse'", name="scipy.sparse"),
        "own import": ImportError("cannot import name 'gone'", name="rv_parcellation.core.gone"),
        "user": errors.SurfaceError("the surface has 2 components: keep one"),
        "bug": KeyError("oops"),
    }
    results = {what: outcome(error) for what, error in cases.items()}
    assert all(status == {"CANCELLED"} and len(reports) == 1 for status, reports in results.values())
    assert "install the extension from its built zip" in results["wheel"][1][0][1]
    assert results["user"][1][0] == ({"ERROR"}, "the surface has 2 components: keep one")
    for what in ("own import", "bug"):
        assert results[what][1][0][1].startswith("internal error (a bug in rv-parcellation"), what
    assert "KeyError" in capsys.readouterr().err  # the traceback, for the bug report
    assert running.run_reported(SimpleNamespace(report=None), lambda: None) == {"FINISHED"}


def test_the_wheels_the_error_policy_knows_are_the_ones_the_build_bundles(blender, dev_addon):
    running = importlib.import_module(f"{DEV_MODULE}.rv_addon.running")
    assert sorted(running.WHEELS) == sorted(_build_tool().REQUIRED)


def test_a_region_object_offers_no_surface_tools(blender, dev_addon):
    """Parcellate, Repair and Detect Landmarks on a region Parcellate made were offered (and refused later)."""
    bpy = blender.bpy
    vertices, faces, sets = rv_surface("sphere")
    source = mesh_object(bpy, "RV source", vertices, faces, landmark_groups(sets))
    make_active(bpy, source)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    region = next(o for o in bpy.data.objects if o.get("rv_region") is not None)
    make_active(bpy, region)
    for name in ("RV_PARCELLATION_OT_parcellate", "RV_PARCELLATION_OT_repair_surface",
                 "RV_PARCELLATION_OT_detect_landmarks", "RV_PARCELLATION_OT_distance_maps"):
        assert not getattr(bpy.types, name).poll(bpy.context), name
    make_active(bpy, source)
    assert bpy.types.RV_PARCELLATION_OT_parcellate.poll(bpy.context)


def test_region_objects_are_manifold_without_slivers_by_bmeshs_checks(blender, dev_addon):
    """Region objects had 5-29 non-manifold edges and 43-506 faces under 0.001 mm² (the region's tetrahedra's
    boundary, cut along iso-surfaces). On the hard synthetic beat's ED frame (an open two-patch export with
    thin triangles, fan-capped by the repair): every edge and vertex manifold, hardly a sliver left."""
    import bmesh

    from rv_parcellation.core.inputs.phantom import hard_beat

    bpy = blender.bpy
    frames, faces, _, _ = hard_beat(n_frames=3)
    source = mesh_object(bpy, "hard ED", frames[0], faces, {})
    make_active(bpy, source)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    regions = [o for o in bpy.data.objects if o.get("rv_parcellation_source") == "hard ED"]
    assert sorted(o["rv_region"] for o in regions) == ["apical", "inlet", "outflow"]
    for obj in regions:
        bm = bmesh.new()
        bm.from_mesh(obj.data)
        try:
            areas = np.array([f.calc_area() for f in bm.faces])
            open_edges = [len(e.link_faces) for e in bm.edges if not e.is_manifold]
            # seen once under bpy 5.2.3 and not again in 140 headless runs of the same pipeline: say what it was
            assert not open_edges, (obj.name, f"{len(open_edges)} of {len(bm.edges)} edges on "
                                    f"{sorted(set(open_edges))} faces; {len(bm.verts)} vertices, {len(bm.faces)} faces")
            assert all(v.is_manifold for v in bm.verts), obj.name
            assert np.count_nonzero(areas < 1e-3 * np.median(areas)) <= 0.002 * len(areas), obj.name
            assert areas.min() > 0
            volume_ml = bm.calc_volume(signed=True) / 1000.0
        finally:
            bm.free()
        assert volume_ml == pytest.approx(source["rv_volumes_ml"][obj["rv_region"]], rel=1e-3), obj.name


def test_the_preferences_set_the_distance_method_and_the_report_folder(blender, dev_addon, monkeypatch, tmp_path):
    """Preferences had only 'Allow large surfaces': the distance method was always exact geodesics in the
    sidebar (rvparc has --distances heat) and Export Report's browser never opened where reports go."""
    from types import SimpleNamespace

    bpy = blender.bpy
    preferences = bpy.context.preferences.addons[DEV_MODULE].preferences
    single_frame = importlib.import_module(f"{DEV_MODULE}.core.parcellation.single_frame")
    asked, real = [], single_frame.surface_distances
    monkeypatch.setattr(single_frame, "surface_distances",
                        lambda *args, **kwargs: asked.append(args[3] if len(args) > 3 else kwargs.get("method"))
                        or real(*args, **kwargs))
    vertices, faces, sets = uv_sphere_with_sets(n_lon=18, n_lat=10)
    obj = mesh_object(bpy, "preferred", vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    preferences.distance_method = "heat"
    try:
        result, reports, messages = execute_directly(bpy, OPERATOR_CLASS, geometry="BASIS", shape_key="")
        assert result == {"FINISHED"}, reports
        assert asked == ["heat"] and messages[-1].endswith("heat-method distances (preferences))")
        assert obj["rv_parcellation"]["distances"] == "heat"
        call = DirectCall(bpy.types.RV_PARCELLATION_OT_distance_maps, method="geodesic", iso_spacing_mm=10.0,
                          show=False)
        assert call.invoke(bpy.context, None) == {"FINISHED"} and call.method == "heat"
    finally:
        preferences.distance_method = "geodesic"

    preferences.report_folder = str(tmp_path / "reports")
    try:
        opened = []
        context = SimpleNamespace(window_manager=SimpleNamespace(fileselect_add=opened.append))
        call = DirectCall(bpy.types.RV_PARCELLATION_OT_export_report, directory="")
        assert call.invoke(context, None) == {"RUNNING_MODAL"} and opened == [call]
        assert call.directory == str(tmp_path / "reports")
        chosen = DirectCall(bpy.types.RV_PARCELLATION_OT_export_report, directory=str(tmp_path / "mine"))
        chosen.invoke(context, None)
        assert chosen.directory == str(tmp_path / "mine")  # a folder already given is kept
    finally:
        preferences.report_folder = ""
