"""Directions and strain of a beat frame against ED as face attributes (rv_addon/strain_tools.py).

Blender stores attributes in single precision: each attribute is core's per-face value rounded to the
nearest float32 (so within 1e-9 of core's value rounded that way, and within half a float32 step of core's
double). Beats are made as the importer makes them (tests/support/beat.py).
"""
from __future__ import annotations

import importlib
import types

import numpy as np
from support.beat import beat_object, reference_landmarks
from support.blender import DEV_MODULE, disable, draw_panel, enable, skip_without_bpy

skip_without_bpy()

OPERATOR = "RV_PARCELLATION_OT_strain"
PANEL = "RV_PARCELLATION_PT_strain"
FLOAT32_STEP = 2.0**-24  # half a float32 step, relative


def _addon(name):
    return importlib.import_module(f"{DEV_MODULE}.rv_addon.{name}")


def _run(bpy, **properties):
    """The operator's execute with a stand-in for self: (result, reports)."""
    reports = []
    values = {"frame_choice": "CURRENT", "frame": 0, "component": "CIRCUMFERENTIAL", "colour_range_percent": 0.0,
              **properties}
    cls = getattr(bpy.types, OPERATOR)
    stub = types.SimpleNamespace(report=lambda kind, message: reports.append((set(kind), message)), **values)
    stub._deformed = lambda context, obj: cls._deformed(stub, context, obj)
    stub._run = lambda context, obj: cls._run(stub, context, obj)
    return cls.execute(stub, bpy.context), reports


def _attribute(obj, name):
    return _addon("beat_bridge").read_face_attribute(obj, name)


def _assert_single_precision_of(stored, expected):
    expected = np.asarray(expected, dtype=np.float64)
    finite = np.isfinite(expected)
    np.testing.assert_array_equal(np.isfinite(stored), finite)
    np.testing.assert_allclose(stored[finite], expected[finite].astype(np.float32), rtol=0, atol=1e-9)
    assert (np.abs(stored[finite] - expected[finite]) <= FLOAT32_STEP * np.abs(expected[finite]) + 1e-30).all()


def test_strain_attributes_are_cores_per_face_strain(blender, dev_addon, shared_data):
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.inputs.sequence import load_sequence
    from rv_parcellation.core.sidebar.face_transfer import diverging_rgba
    from rv_parcellation.core.strain.surface_strain import regional_strain

    bpy = blender.bpy
    sequence = load_sequence(shared_data / "tomtec_synthetic" / "synthetic.UCD.data.zip")
    sets = {k: getattr(sequence.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = beat_object(bpy, "tomtec", sequence.frames_mm, sequence.faces, sets, sequence.times_ms, ed=0, es=1,
                      first_scene_frame=1, spacing=10)
    assert bpy.ops.rv_parcellation.strain.poll()
    bpy.context.scene.frame_set(15)  # frame 1 (ES) is shown from scene frame 11 on
    result, reports = _run(bpy, component="LONGITUDINAL")
    assert result == {"FINISHED"}, reports
    assert reports[-1][1].startswith("tomtec: frame 1 against ED (frame 0): ε_ll ")

    frames = _addon("beat_bridge").beat_frames(obj)
    _, faces = _addon("mesh_bridge").surface_from_object(obj)
    prepared = prepare_surface(frames[0], faces, reference_landmarks(obj))
    reference = regional_strain(prepared.vertices_mm, prepared.carry_frame(frames[1]), prepared.faces,
                                prepared.landmarks, prepared.valve_faces)
    np.testing.assert_array_equal(prepared.repair.face_map, np.arange(len(faces)))  # polygons = core's faces
    small = reference.field.components("small")
    for name, component in (("rv_strain_ll", "longitudinal"), ("rv_strain_cc", "circumferential"),
                            ("rv_strain_area", "area")):
        assert obj.data.attributes[name].domain == "FACE" and obj.data.attributes[name].data_type == "FLOAT"
        _assert_single_precision_of(_attribute(obj, name), small[component])
    for name, direction in (("rv_l", reference.frame.longitudinal), ("rv_c", reference.frame.circumferential)):
        assert obj.data.attributes[name].data_type == "FLOAT_VECTOR" and obj.data.attributes[name].domain == "FACE"
        _assert_single_precision_of(_attribute(obj, name), direction)
    stored = obj.rv_strain
    assert (stored.reference, stored.deformed, stored.component) == (0, 1, "longitudinal")
    for component in ("longitudinal", "circumferential", "area"):
        means = reference.mean_strain["small"][component]
        for value, region in zip(getattr(stored, component), ("inlet", "outflow", "apical", "whole")):
            assert abs(value - means[region]) <= 1e-7 + 1e-6 * abs(means[region]), (component, region)

    # Colours: a symmetric range (the 98th percentile of |ε_ll| on the myocardium), grey off the myocardium.
    myocardial = reference.frame.myocardial
    limit = np.percentile(np.abs(small["longitudinal"][myocardial]), 98)
    assert abs(stored.colour_limit - limit) <= 1e-6 * limit
    colours = obj.data.color_attributes["rv_strain_colour"]
    assert obj.data.color_attributes.active_color.name == "rv_strain_colour"
    rgba = np.empty(len(colours.data) * 4, dtype=np.float32)
    colours.data.foreach_get("color_srgb", rgba)
    corner = rgba.reshape(-1, 4)[::3]  # triangles: three corners per polygon, the polygon's colour
    grey = np.array([150, 150, 150]) / 255
    np.testing.assert_allclose(corner[~myocardial, :3], np.tile(grey, ((~myocardial).sum(), 1)), atol=3e-3)
    strongest = np.argmax(np.where(myocardial, small["longitudinal"], -np.inf))
    np.testing.assert_allclose(corner[strongest, :3], [0.70, 0.09, 0.17], atol=3e-3)  # beyond the range: red
    expected = diverging_rgba(small["longitudinal"], limit, ~myocardial)
    np.testing.assert_allclose(corner, expected, atol=3e-3)  # one byte per channel

    lines = draw_panel(bpy, getattr(bpy.types, PANEL))
    texts = [text for kind, text, _ in lines if kind == "label"]
    assert "Frame 1 against ED (frame 0), U − I" in texts
    assert f"{100 * stored.longitudinal[3]:+.1f} %" in texts and "ε_cc" in texts


def test_a_uniformly_scaled_frame_has_equal_directional_strain(blender, dev_addon):
    from rv_parcellation.core.inputs.phantom import make_phantom

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    s = 1.1
    centre = np.array([3.0, -7.0, 12.0])
    frames = np.stack([phantom.ed_vertices_mm, centre + s * (phantom.ed_vertices_mm - centre)])
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = beat_object(bpy, "scaled", frames, phantom.faces, sets, ed=0, es=1)
    obj.rotation_euler = (0.5, 0.0, 0.3)
    bpy.context.view_layer.update()
    result = bpy.ops.rv_parcellation.strain(frame_choice="CHOSEN", frame=1, component="AREA",
                                            colour_range_percent=10.0)
    assert result == {"FINISHED"}
    ll, cc, area = (_attribute(obj, name) for name in ("rv_strain_ll", "rv_strain_cc", "rv_strain_area"))
    defined = np.isfinite(ll)
    assert defined.mean() > 0.8  # the rest: the valve caps (covered by the landmark sets: no direction)
    np.testing.assert_allclose(ll[defined], s - 1, atol=2e-6)
    np.testing.assert_allclose(cc[defined], s - 1, atol=2e-6)
    np.testing.assert_allclose(area[defined], s**2 - 1, atol=2e-6)
    for component, expected in (("longitudinal", s - 1), ("circumferential", s - 1), ("area", s**2 - 1)):
        np.testing.assert_allclose(getattr(obj.rv_strain, component), expected, atol=2e-6)
    # l and c: unit, orthogonal, tangent (the frame is the ED surface's, in world space)
    l_vectors, c_vectors = _attribute(obj, "rv_l")[defined], _attribute(obj, "rv_c")[defined]
    np.testing.assert_allclose(np.linalg.norm(l_vectors, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.einsum("ij,ij->i", l_vectors, c_vectors), 0.0, atol=1e-6)
    assert abs(obj.rv_strain.colour_limit - 0.1) < 1e-7  # the range given: 21% area strain is beyond it: red
    colours = obj.data.color_attributes["rv_strain_colour"]
    rgba = np.empty(len(colours.data) * 4, dtype=np.float32)
    colours.data.foreach_get("color_srgb", rgba)
    red = np.all(np.abs(rgba.reshape(-1, 4)[:, :3] - [0.70, 0.09, 0.17]) < 3e-3, axis=1)
    grey = np.all(np.abs(rgba.reshape(-1, 4)[:, :3] - 150 / 255) < 3e-3, axis=1)
    assert (red | grey).all() and red.mean() > 0.8 and grey.any()  # the phantom's valve caps are grey

    # Faces the object marks as valve (rv_valve: an earlier repair's caps) are left out and grey too.
    marked = np.zeros(len(obj.data.polygons), dtype=bool)
    marked[np.flatnonzero(defined)[:25]] = True
    _addon("mesh_bridge").write_valve_faces(obj.data, marked)
    assert bpy.ops.rv_parcellation.strain(frame_choice="CHOSEN", frame=1, component="AREA") == {"FINISHED"}
    rgba = np.empty(len(colours.data) * 4, dtype=np.float32)
    obj.data.color_attributes["rv_strain_colour"].data.foreach_get("color_srgb", rgba)
    polygon_grey = np.all(np.abs(rgba.reshape(-1, 4)[::3, :3] - 150 / 255) < 3e-3, axis=1)
    np.testing.assert_array_equal(polygon_grey, marked | ~defined)
    assert abs(obj.rv_strain.colour_limit - (s**2 - 1)) < 1e-6  # automatic: all the myocardium at 21%


def test_strain_polls_for_a_beat_with_ed_and_refuses_a_frame_it_does_not_have(blender, dev_addon):
    from rv_parcellation.core.inputs.phantom import make_phantom

    bpy = blender.bpy
    phantom = make_phantom(resolution=12)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = beat_object(bpy, "no ED", np.stack([phantom.ed_vertices_mm, phantom.es_vertices_mm]), phantom.faces, sets,
                      ed=-1, es=-1)
    panel = getattr(bpy.types, PANEL)
    assert panel.bl_parent_id == "RV_PARCELLATION_PT_panel" and panel.poll(bpy.context)
    assert not bpy.ops.rv_parcellation.strain.poll()
    assert draw_panel(bpy, panel) == [("operator", "rv_parcellation.strain", "FORCE_HARMONIC")]
    obj.rv_beat.ed = 0
    assert bpy.ops.rv_parcellation.strain.poll()
    result, reports = _run(bpy, frame_choice="CHOSEN", frame=5)
    assert result == {"CANCELLED"} and reports == [({"ERROR"}, "frame 5: the beat has frames 0..1")]
    assert "rv_strain_ll" not in obj.data.attributes and obj.rv_strain.deformed == -1
    assert {"REGISTER", "UNDO"} <= set(getattr(bpy.types, OPERATOR).bl_options)
    # strain of the reference (ED) against itself is refused: it gave a zero colour range over the map shown
    result, reports = _run(bpy, frame_choice="CHOSEN", frame=0)
    assert result == {"CANCELLED"} and "is the reference (ED)" in reports[0][1]
    assert "rv_strain_ll" not in obj.data.attributes and obj.rv_strain.deformed == -1


def test_disable_removes_the_strain_classes(blender, dev_addon):
    bpy = blender.bpy
    classes = _addon("strain_tools").CLASSES
    disable(bpy, DEV_MODULE)
    try:
        assert not hasattr(bpy.types.Object, "rv_strain")
        assert all(not cls.is_registered for cls in classes)
        assert "strain" not in dir(bpy.ops.rv_parcellation)
    finally:
        enable(bpy, DEV_MODULE)
    assert hasattr(bpy.types, OPERATOR)
