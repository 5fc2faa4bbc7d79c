"""Landmark tools, Repair and Distance maps (rv_addon/landmark_tools.py, surface_tools.py) under bpy, headless."""
from __future__ import annotations

import importlib

import numpy as np
import pytest
from support.blender import (
    DEV_MODULE,
    disable,
    draw_panel,
    enable,
    landmark_groups,
    make_active,
    mesh_object,
    skip_without_bpy,
    uv_sphere_with_sets,
)

skip_without_bpy()

from support.blender import (  # noqa: E402  (after the skip: it imports bpy helpers)
    TOMTEC_ZIP,
    as_float32,
    execute_directly,
    group_indices,
    key_coordinates,
)

LANDMARKS = ("apex", "tricuspid", "pulmonary")
MY_OPERATORS = ("RV_PARCELLATION_OT_assign_landmark", "RV_PARCELLATION_OT_detect_landmarks",
                "RV_PARCELLATION_OT_clear_landmarks", "RV_PARCELLATION_OT_repair_surface",
                "RV_PARCELLATION_OT_distance_maps")
MY_PANELS = ("RV_PARCELLATION_PT_landmarks", "RV_PARCELLATION_PT_repair", "RV_PARCELLATION_PT_distance_maps")


def bridge():
    return importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")


def sphere_object(bpy, name="sphere"):
    vertices, faces, sets = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, name, vertices, faces, landmark_groups(sets))
    make_active(bpy, obj)
    return obj, sets


def select_in_edit_mode(obj, indices) -> None:
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    for vertex in bm.verts:
        vertex.select = vertex.index in set(int(i) for i in indices)
    bm.select_flush_mode()
    bmesh.update_edit_mesh(obj.data)


def open_two_patch_file(tmp_path, frame="ed"):
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.io import write_obj

    vertices, faces = open_two_patch_export(make_phantom(), frame)
    path = tmp_path / f"open_{frame}.obj"
    write_obj(path, as_float32(vertices), faces)
    return path, as_float32(vertices), faces


# --- landmarks -------------------------------------------------------------------------------------------

def test_assigning_the_selection_replaces_only_that_group(blender, dev_addon):
    bpy = blender.bpy
    obj, sets = sphere_object(bpy)
    assert not bpy.ops.rv_parcellation.assign_landmark.poll()  # Object Mode
    bpy.ops.object.mode_set(mode="EDIT")
    wanted = [20, 21, 22, 33]
    select_in_edit_mode(obj, wanted)
    assert bpy.ops.rv_parcellation.assign_landmark(landmark="tricuspid") == {"FINISHED"}

    # The panel counts from the edit mesh while in Edit Mode.
    lines = draw_panel(bpy, bpy.types.RV_PARCELLATION_PT_landmarks)
    texts = [line[1] for line in lines]
    assert texts[texts.index("rv_tricuspid") + 1] == "4 vertices"
    assert ("operator", "rv_parcellation.assign_landmark", "VERTEXSEL") in lines

    # A vertex of the apex group assigned to the pulmonary group: warned, and shown by the panel.
    select_in_edit_mode(obj, [int(sets["apex"][0])])
    result, reports, messages = execute_directly(bpy, "RV_PARCELLATION_OT_assign_landmark", landmark="pulmonary")
    assert result == {"FINISHED"} and messages[0] == "rv_pulmonary: 1 vertices"
    assert reports[1] == ({"WARNING"}, "1 vertices are in two landmark groups: each vertex may belong to one only")
    assert ("label", "1 vertices in two groups", "ERROR") in draw_panel(bpy, bpy.types.RV_PARCELLATION_PT_landmarks)

    select_in_edit_mode(obj, [])
    result, reports, _ = execute_directly(bpy, "RV_PARCELLATION_OT_assign_landmark", landmark="apex")
    assert result == {"CANCELLED"} and "no vertices are selected" in reports[0][1]
    bpy.ops.object.mode_set(mode="OBJECT")
    np.testing.assert_array_equal(group_indices(obj, "rv_tricuspid"), wanted)
    np.testing.assert_array_equal(group_indices(obj, "rv_pulmonary"), sets["apex"][:1])
    np.testing.assert_array_equal(group_indices(obj, "rv_apex"), np.sort(sets["apex"]))  # untouched


def test_detect_finds_the_valves_from_the_caps_of_an_imported_open_surface_and_clear_removes_them(
        blender, dev_addon, tmp_path):
    from rv_parcellation.core.inputs.subject import load_subject

    bpy = blender.bpy
    path, _, _ = open_two_patch_file(tmp_path)
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.active_object
    cli = load_subject(path)  # the command line's surface and landmarks

    result, _, messages = execute_directly(bpy, "RV_PARCELLATION_OT_clear_landmarks", landmark="ALL")
    assert result == {"FINISHED"} and messages == ["removed rv_apex, rv_tricuspid, rv_pulmonary"]
    assert not bpy.ops.rv_parcellation.clear_landmarks.poll()
    assert not bpy.ops.rv_parcellation.distance_maps.poll()
    assert not bpy.types.RV_PARCELLATION_PT_distance_maps.poll(bpy.context)

    result, reports, messages = execute_directly(bpy, "RV_PARCELLATION_OT_detect_landmarks")
    assert result == {"FINISHED"}, reports
    for name in LANDMARKS:
        np.testing.assert_array_equal(group_indices(obj, f"rv_{name}"), np.sort(getattr(cli.landmarks, name)))
    assert messages[0].startswith("the mesh is closed: opened along its")
    counts = ", ".join(f"rv_{name} {getattr(cli.landmarks, name).size}" for name in LANDMARKS)
    assert messages[-1] == f"{obj.name}: landmarks {counts} (used the basis 'Basis', 1 other shape key not used)"


def test_detect_uses_the_tomtec_preset_on_that_topology(blender, dev_addon, shared_data):
    from rv_parcellation.core.io import read_mesh
    from rv_parcellation.core.landmarks import landmarks_preset

    bpy = blender.bpy
    mesh = read_mesh(shared_data / "tomtec_synthetic" / "synthetic_ed.vtk")
    obj = mesh_object(bpy, "tomtec", mesh.vertices_mm, mesh.faces, {})
    make_active(bpy, obj)
    result, _, messages = execute_directly(bpy, "RV_PARCELLATION_OT_detect_landmarks")
    assert result == {"FINISHED"} and "landmarks: preset tomtec_rv_938" in messages
    preset = landmarks_preset("tomtec_rv_938", n_vertices=938)
    for name in LANDMARKS:
        np.testing.assert_array_equal(group_indices(obj, f"rv_{name}"), np.sort(getattr(preset, name)))
    texts = [line[1] for line in draw_panel(bpy, bpy.types.RV_PARCELLATION_PT_landmarks)]
    assert texts[texts.index("rv_tricuspid") + 1] == f"{preset.tricuspid.size} vertices"


def test_detect_on_a_closed_surface_without_valves_is_an_error(blender, dev_addon):
    bpy = blender.bpy
    obj, _ = sphere_object(bpy)
    before = {name: group_indices(obj, f"rv_{name}").tolist() for name in LANDMARKS}
    result, reports, _ = execute_directly(bpy, "RV_PARCELLATION_OT_detect_landmarks")
    assert result == {"CANCELLED"} and reports[0][0] == {"ERROR"}
    assert "cannot choose landmarks automatically" in reports[0][1]
    assert {name: group_indices(obj, f"rv_{name}").tolist() for name in LANDMARKS} == before


# --- repair ----------------------------------------------------------------------------------------------

def test_repair_as_a_new_object_gives_the_command_lines_surface_report_and_carried_shape_keys(
        blender, dev_addon, tmp_path):
    from rv_parcellation.core.inputs.subject import load_subject

    bpy = blender.bpy
    path, vertices, faces = open_two_patch_file(tmp_path)
    _, es_vertices, _ = open_two_patch_file(tmp_path, "es")
    obj = mesh_object(bpy, "open", vertices, faces, {})
    make_active(bpy, obj)
    shape_keys = importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys")
    shape_keys.set_key_vertices(obj, "ES", es_vertices)
    obj.data.shape_keys.key_blocks["ES"].value = 0.25

    result, reports, messages = execute_directly(bpy, "RV_PARCELLATION_OT_repair_surface", mode="NEW")
    assert result == {"FINISHED"}, reports
    cli = load_subject(path)  # the command line's preparation of the same file
    assert messages[:len(cli.report)] == cli.report
    assert any(line.startswith("capped an open boundary loop") for line in cli.report)
    repaired = bpy.data.objects["open repaired"]
    assert bpy.context.active_object == repaired and len(obj.data.vertices) == len(vertices)  # the source stays
    world, tris = bridge().surface_from_object(repaired)
    np.testing.assert_allclose(world, as_float32(cli.ed_vertices_mm), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(tris, cli.faces)
    np.testing.assert_array_equal(bridge().read_attribute(repaired.data, "rv_valve"), cli.valve_faces)
    for name in LANDMARKS:
        np.testing.assert_array_equal(group_indices(repaired, f"rv_{name}"), np.sort(getattr(cli.landmarks, name)))
    from rv_parcellation.core.inputs.prepare import prepare_surface

    carried = prepare_surface(vertices, faces).carry_frame(es_vertices)
    np.testing.assert_allclose(key_coordinates(repaired, "ES"), as_float32(carried), rtol=0, atol=1e-6)
    assert repaired.data.shape_keys.key_blocks["ES"].value == 0.25
    assert messages[-1] == (f"open repaired: {len(cli.ed_vertices_mm)} vertices, {len(cli.faces)} faces, "
                            f"{int(cli.valve_faces.sum())} of them valve (used the basis 'Basis', 1 other shape key "
                            "not used)")


def test_repair_in_place_keeps_the_object_and_its_transform(blender, dev_addon, tmp_path):
    from rv_parcellation.core.inputs.prepare import prepare_surface

    bpy = blender.bpy
    _, vertices, faces = open_two_patch_file(tmp_path)
    obj = mesh_object(bpy, "in place", vertices, faces, {})
    obj.location = (10.0, -4.0, 2.0)
    obj.rotation_euler = (0.2, 0.0, 0.7)
    bpy.context.view_layer.update()
    make_active(bpy, obj)
    world_before, faces_before = bridge().surface_from_object(obj)
    n_meshes = len(bpy.data.meshes)
    result, reports, _ = execute_directly(bpy, "RV_PARCELLATION_OT_repair_surface", mode="IN_PLACE")
    assert result == {"FINISHED"}, reports
    expected = prepare_surface(world_before, faces_before)
    world, tris = bridge().surface_from_object(obj)
    assert [o.name for o in bpy.data.objects] == ["in place"] and len(bpy.data.meshes) == n_meshes
    assert obj.data.name == "in place" and tuple(obj.location) == pytest.approx((10.0, -4.0, 2.0))
    np.testing.assert_allclose(world, expected.vertices_mm, rtol=0, atol=1e-4)
    np.testing.assert_array_equal(tris, expected.faces)


@pytest.mark.parametrize("mode", ["IN_PLACE", "NEW"])
def test_repairing_an_imported_beat_keeps_its_keys_animation_and_frames(blender, dev_addon, shared_data, mode):
    bpy = blender.bpy
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    obj = bpy.context.active_object
    keys_before = {k.name: key_coordinates(obj, k.name) for k in obj.data.shape_keys.key_blocks}
    result, reports, messages = execute_directly(bpy, "RV_PARCELLATION_OT_repair_surface", mode=mode)
    assert result == {"FINISHED"}, reports
    assert messages[0].startswith("nothing to repair: 938 vertices, 1872 faces")
    target = bpy.context.active_object
    assert (target is obj) == (mode == "IN_PLACE")
    assert {k.name for k in target.data.shape_keys.key_blocks} == set(keys_before)
    for name, before in keys_before.items():
        np.testing.assert_allclose(key_coordinates(target, name), before, rtol=0, atol=1e-6)
    assert [(f.key_name, f.scene_frame) for f in target.rv_beat.frames] == [("synthetic_00 ED", 1),
                                                                            ("synthetic_01 ES", 9)]
    assert (target.rv_beat.ed, target.rv_beat.es) == (0, 1)
    for frame, es_weight in ((9, 1.0), (3, 0.25)):  # the keyframes still play the beat
        bpy.context.scene.frame_set(frame)
        assert target.data.shape_keys.key_blocks["synthetic_01 ES"].value == pytest.approx(es_weight, abs=1e-6)
    assert int(bridge().read_attribute(target.data, "rv_valve").sum()) == 171


# --- distance maps ---------------------------------------------------------------------------------------

def test_distance_maps_are_cores_surface_distances_with_the_nearest_region_as_active_colours(
        blender, dev_addon, shared_data):
    from rv_parcellation.core.landmarks import landmarks_preset
    from rv_parcellation.core.parcellation.geodesics import surface_distances
    from rv_parcellation.core.sidebar.distance_maps import region_colours

    bpy = blender.bpy
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(shared_data.joinpath(*TOMTEC_ZIP))) == {"FINISHED"}
    obj = bpy.context.active_object
    result, reports, messages = execute_directly(bpy, "RV_PARCELLATION_OT_distance_maps", method="geodesic",
                                                 iso_spacing_mm=10.0, show=True)
    assert result == {"FINISHED"}, reports
    vertices, faces = bridge().surface_from_object(obj)
    reference = surface_distances(vertices, faces, landmarks_preset("tomtec_rv_938", n_vertices=938))
    mesh = obj.data
    for attribute, column in (("d_t", reference.tricuspid_mm), ("d_p", reference.pulmonary_mm),
                              ("d_a", reference.apex_mm)):
        assert mesh.attributes[attribute].domain == "POINT" and mesh.attributes[attribute].data_type == "FLOAT"
        np.testing.assert_allclose(bridge().read_attribute(mesh, attribute), column, rtol=1e-6, atol=1e-6)
    nearest = np.argmin(reference.as_columns(), axis=1)
    np.testing.assert_array_equal(bridge().read_attribute(mesh, "rv_region"), nearest)
    assert mesh.color_attributes.active_color_name == "rv_regions"
    views = [space for area in bpy.context.screen.areas if area.type == "VIEW_3D" for space in area.spaces
             if space.type == "VIEW_3D" and space.shading.type == "SOLID"]
    assert all(space.shading.color_type == "VERTEX" for space in views)  # Solid shading, Attribute colour
    colours = bridge().read_attribute(mesh, "rv_regions")
    results = importlib.import_module(f"{DEV_MODULE}.rv_addon.results")
    maps = type("Maps", (), {"as_columns": lambda self: reference.as_columns(), "nearest": nearest})()
    # flat region colours: the lines are drawn as lines (per-vertex darkening broke them into dashes)
    np.testing.assert_allclose(colours, region_colours(maps, results.REGION_COLOURS, 0.0, 0.0), rtol=0, atol=1e-6)
    for k in range(3):  # each region colour is on the surface
        assert np.any(np.all(np.isclose(colours, results.REGION_COLOURS[("inlet", "outflow", "apical")[k]],
                                        atol=1e-6), axis=1))
    shares = {label: 100.0 * np.mean(nearest == k) for k, label in enumerate(("Inlet", "RVOT", "Apical"))}
    assert f"nearest region: {', '.join(f'{label} {v:.0f}%' for label, v in shares.items())}; " in messages[-1]

    # The iso-lines and borders: a child of loose edges on the surface, each iso-line point at its level.
    lines = bpy.data.objects[f"{obj.name} map lines"]
    assert lines.parent == obj and lines["rv_map_lines_of"] == obj.name and len(lines.data.polygons) == 0
    assert messages[-1].endswith(f"iso-lines and borders in '{lines.name}'")
    points = np.empty(len(lines.data.vertices) * 3, dtype=np.float32)
    lines.data.vertices.foreach_get("co", points)
    points = points.reshape(-1, 3).astype(np.float64)
    kind = bridge().read_attribute(lines.data, "rv_line_kind")
    assert set(np.unique(kind)) == {0, 1, 2, 3} and len(kind) == len(points) // 2  # three regions' lines, borders
    from scipy.spatial import cKDTree
    gap, nearest_vertex = cKDTree(vertices).query(points)
    edge_mm = np.median(np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1))
    assert gap.max() < 1.5 * edge_mm  # on the surface (within a triangle of it)
    iso = np.repeat(kind < 3, 2)
    levels = np.round(np.min(reference.as_columns()[nearest_vertex[iso]], axis=1) / 10.0) * 10.0
    assert np.all(levels >= 10.0) and np.median(np.abs(levels - np.min(reference.as_columns()[nearest_vertex[iso]],
                                                                            axis=1))) < 0.5 * edge_mm
    make_active(bpy, lines)
    assert not bpy.ops.rv_parcellation.parcellate.poll()  # the lines are not a surface to work on
    make_active(bpy, obj)
    # Running it again replaces the lines object, not adds one.
    assert execute_directly(bpy, "RV_PARCELLATION_OT_distance_maps", method="geodesic", iso_spacing_mm=5.0,
                            show=False)[0] == {"FINISHED"}
    assert [o.name for o in bpy.data.objects if o.get("rv_map_lines_of") == obj.name] == [f"{obj.name} map lines"]

    texts = [line[1] for line in draw_panel(bpy, bpy.types.RV_PARCELLATION_PT_distance_maps)]
    most = float(np.float32(reference.tricuspid_mm.max()))
    assert texts[texts.index("d_t (to tricuspid)") + 1] == f"max {most:.1f} mm"


def test_distance_maps_need_the_landmark_groups(blender, dev_addon):
    bpy = blender.bpy
    vertices, faces, _ = uv_sphere_with_sets(n_lon=12, n_lat=6)
    obj = mesh_object(bpy, "bare", vertices, faces, {})
    make_active(bpy, obj)
    assert not bpy.ops.rv_parcellation.distance_maps.poll()
    assert not bpy.types.RV_PARCELLATION_PT_distance_maps.poll(bpy.context)
    assert bpy.types.RV_PARCELLATION_PT_repair.poll(bpy.context)


# --- registration ----------------------------------------------------------------------------------------

def test_operators_are_undoable_and_unregister_with_their_panels(blender, dev_addon):
    bpy = blender.bpy
    for name in MY_OPERATORS:
        assert {"REGISTER", "UNDO"} <= set(getattr(bpy.types, name).bl_options), name
    for name in MY_PANELS:
        assert getattr(bpy.types, name).bl_parent_id == "RV_PARCELLATION_PT_panel"
    classes = [getattr(bpy.types, name) for name in MY_OPERATORS + MY_PANELS]
    disable(bpy, DEV_MODULE)
    assert not any(cls.is_registered for cls in classes)
    assert not any(hasattr(bpy.types, name) for name in MY_OPERATORS + MY_PANELS)
    enable(bpy, DEV_MODULE)
    assert all(hasattr(bpy.types, name) for name in MY_OPERATORS + MY_PANELS)


def test_a_core_warning_is_reported_once_as_a_warning(blender, dev_addon):
    """Blender prefixes a WARNING report with 'Warning:' itself: core's own 'warning: ' is not repeated."""
    import importlib

    from support.blender import DEV_MODULE

    running = importlib.import_module(f"{DEV_MODULE}.rv_addon.running")

    class Recorder:
        def __init__(self):
            self.reports = []

        def report(self, kind, text):
            self.reports.append((kind, text))

    recorder = Recorder()
    running.report_lines(recorder, ["warning: frame 3 is left out", "ED = frame 0"], "beat: ")
    assert recorder.reports == [({"WARNING"}, "beat: frame 3 is left out"), ({"INFO"}, "beat: ED = frame 0")]
