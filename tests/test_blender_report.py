"""Export Report in Blender (rv_addon/report.py, report_render.py): the command line's tables and a figure.

The open two-patch phantom export (the RV with both valve holes open, as tests/test_blender.py uses it):
the repair caps the valves, so the figure has grey caps besides the three regions.
"""
from __future__ import annotations

import csv
import importlib
import json

import numpy as np
import pytest
from support.blender import (
    DEV_MODULE,
    disable,
    draw_panel,
    enable,
    image_rgba,
    make_active,
    mesh_object,
    replay_first_volume_mesh,
    skip_without_bpy,
)

skip_without_bpy()

REPORT_PANEL = "RV_PARCELLATION_PT_report"
FILES = ["volumes.csv", "regions_render.png", "result.json"]


@pytest.fixture
def parcellated(blender, dev_addon, monkeypatch, tmp_path):
    """(object, the volume mesh its parcellation used, its OBJ file): the open phantom, parcellated in Blender.

    Every later tetrahedralisation (the command line's) replays that volume mesh: fTetWild is not
    deterministic between runs.
    """
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.io import write_obj

    bpy = blender.bpy
    vertices, faces = open_two_patch_export(make_phantom(resolution=20))
    vertices = vertices.astype(np.float32).astype(np.float64)  # what a Blender mesh holds
    obj = mesh_object(bpy, "open", vertices, faces, {})
    make_active(bpy, obj)
    replay_first_volume_mesh(monkeypatch)
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    path = tmp_path / "open.obj"
    write_obj(path, vertices, faces)
    return obj, path


def _pixels(bpy, path):
    """(h, w, 3) uint8 sRGB pixels of a PNG file, row 0 at the top."""
    return np.round(image_rgba(bpy, path)[::-1, :, :3] * 255).astype(np.uint8)


def _srgb(linear):
    linear = np.asarray(linear[:3], dtype=np.float64)
    return 255 * np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


def _count_near(pixels, rgb, tolerance=4.0):
    return int(np.count_nonzero(np.abs(pixels.astype(np.float64) - rgb).max(axis=2) <= tolerance))


def test_report_writes_the_command_lines_tables_and_a_figure_with_every_colour(blender, parcellated, tmp_path):
    from rv_parcellation.core.cli import main

    bpy = blender.bpy
    obj, path = parcellated
    folder = tmp_path / "report"
    assert bpy.ops.rv_parcellation.export_report(directory=str(folder)) == {"FINISHED"}
    assert sorted(p.name for p in folder.iterdir()) == sorted(FILES)

    # volumes.csv is what `rvparc parcellate` writes for the same surface (on the same volume mesh).
    assert main(["parcellate", str(path), "--out", str(tmp_path / "cli")]) == 0
    assert (folder / "volumes.csv").read_text() == (tmp_path / "cli" / "volumes.csv").read_text()
    ours = json.loads((folder / "result.json").read_text())
    theirs = json.loads((tmp_path / "cli" / "result.json").read_text())
    assert ours["frames"] == theirs["frames"] and ours["report"] == theirs["report"]
    assert ours["regions"] == theirs["regions"] and ours["files"] == FILES
    rows = list(csv.DictReader(open(folder / "volumes.csv")))
    assert [r["frame"] for r in rows] == ["ed"]
    assert float(rows[0]["outflow_ml"]) == pytest.approx(obj["rv_volumes_ml"]["outflow"], rel=1e-12)

    # The figure: each region's colour, the valves' grey and the legend's dark text, on white.
    results = importlib.import_module(f"{DEV_MODULE}.rv_addon.results")
    render = importlib.import_module(f"{DEV_MODULE}.rv_addon.report_render")
    pixels = _pixels(bpy, folder / "regions_render.png")
    assert pixels.shape == (800, 1200, 3)
    split = int(1200 / render.LEGEND_ROOM)  # the regions on the left, the legend on the right
    view, legend = pixels[:, :split], pixels[:, split:]
    colours = dict(results.REGION_COLOURS, valves=render.VALVE_COLOUR)
    in_view = {name: _count_near(view, _srgb(colour)) for name, colour in colours.items()}
    in_legend = {name: _count_near(legend, _srgb(colour)) for name, colour in colours.items()}
    for name in colours:
        assert in_view[name] >= (500 if name == "valves" else 20_000), in_view
        assert in_legend[name] >= 1000, in_legend  # its square
    assert _count_near(legend, _srgb(render.TEXT_COLOUR), tolerance=40) >= 1000  # the labels
    assert _count_near(pixels, (255, 255, 255)) < 0.75 * pixels.shape[0] * pixels.shape[1]  # not blank
    # The temporary scene is gone; the user's scene is as it was.
    assert [s.name for s in bpy.data.scenes] == [bpy.context.scene.name]
    assert not [o.name for o in bpy.data.objects if o.name.startswith("RV report") or o.name.startswith("RV legend")]


def test_after_the_cycle_the_report_has_the_cycle_commands_columns(blender, parcellated, tmp_path):
    from rv_parcellation.core.jobs.cycle_job import CYCLE_COLUMNS, STRAIN_COLUMNS

    bpy = blender.bpy
    obj, _ = parcellated
    cycle = obj.rv_cycle  # as the Cycle operator stores it (two frames here)
    for k, (inlet, mesh) in enumerate(((70.5, "ED"), (40.25, "carried"))):
        frame = cycle.frames.add()
        frame.frame, frame.time_ms, frame.mesh = k, 40.0 * k, mesh
        frame.inlet_ml, frame.outflow_ml, frame.apical_ml, frame.enclosed_ml = inlet, 26.0, 38.5, inlet + 64.5
        frame.total_ml = inlet + 64.5
        for column in STRAIN_COLUMNS:
            item = frame.strain.add()
            item.name, item.value = column, -0.125 * k
    cycle.ed, cycle.es, cycle.ef_inlet = 0, 1, 42.9
    folder = tmp_path / "beat"
    assert bpy.ops.rv_parcellation.export_report(directory=str(folder), figure=False) == {"FINISHED"}
    with open(folder / "volumes.csv", newline="") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames) == CYCLE_COLUMNS
        rows = list(reader)
    cycle_rows = importlib.import_module(f"{DEV_MODULE}.rv_addon.cycle_properties").cycle_rows(obj)
    assert rows == [{k: "" if v is None else str(v) for k, v in row.items()} for row in cycle_rows]
    assert rows[1]["inlet_ml"] == "40.25" and rows[1]["strain_area_whole"] == "-0.125"
    # frames stored without the crossing fields (so are a cycle's from a .blend of 0.3.0): blank, not 0 and False
    assert all(row["turned_over_tetrahedra"] == row["crosses_itself"] == "" for row in rows)
    document = json.loads((folder / "result.json").read_text())
    assert (document["ed_frame"], document["es_frame"]) == (0, 1)
    assert document["ejection_fraction_percent"]["inlet"] == pytest.approx(42.9, rel=1e-6)
    assert document["frames"] == cycle_rows


def test_after_parcellate_cycle_the_report_is_rvparc_cycles_files_figures_included(blender, dev_addon, monkeypatch,
                                                                                    tmp_path):
    """The report after Cycle had volumes.csv, result.json and a Workbench render; ``rvparc cycle`` writes the
    curves and both frames' region pictures too. Now the report is rvparc cycle's files, from the beat the
    cycle measured: same names, volumes to 1e-6, the same figures byte for byte."""
    from support.beat import as_blender_floats, beat_object
    from support.png import read_png

    from rv_parcellation.core.cli import main
    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
    from rv_parcellation.core.io import write_obj
    from rv_parcellation.core.landmarks import save_landmarks_json

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    frames, _ = phantom_sequence(phantom, 4)
    frames = as_blender_floats(frames)  # the files hold what the shape keys hold
    beat = tmp_path / "beat"
    beat.mkdir()
    for k, frame in enumerate(frames):
        write_obj(beat / f"beat_{k:02d}.obj", frame, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    replay_first_volume_mesh(monkeypatch)
    assert main(["cycle", str(beat), "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "rvparc")]) == 0
    name = json.loads((tmp_path / "rvparc" / "result.json").read_text())["subject"]
    obj = beat_object(bpy, name, frames, phantom.faces, sets, times_ms=None, ed=-1, es=-1)
    assert bpy.ops.rv_parcellation.parcellate_cycle() == {"FINISHED"}
    assert bpy.ops.rv_parcellation.export_report(directory=str(tmp_path / "blender")) == {"FINISHED"}

    written = sorted(p.name for p in (tmp_path / "blender").iterdir())
    assert written == sorted(p.name for p in (tmp_path / "rvparc").iterdir()) == sorted(
        ["volumes.csv", "volumes.png", "strain.png", "ed_regions.png", "es_regions.png", "result.json"])
    tables = {}
    for where in ("blender", "rvparc"):
        with open(tmp_path / where / "volumes.csv", newline="") as handle:
            tables[where] = list(csv.DictReader(handle))
    assert len(tables["blender"]) == len(tables["rvparc"]) == 4
    for ours, theirs in zip(tables["blender"], tables["rvparc"]):
        assert ours.keys() == theirs.keys() and ours["mesh"] == theirs["mesh"]
        for column in ("inlet_ml", "outflow_ml", "apical_ml", "total_ml", "strain_area_whole"):
            assert float(ours[column]) == pytest.approx(float(theirs[column]), rel=1e-6, abs=1e-9), column
    for figure in ("volumes.png", "strain.png", "ed_regions.png", "es_regions.png"):
        ours, theirs = read_png(tmp_path / "blender" / figure), read_png(tmp_path / "rvparc" / figure)
        assert ours.shape == theirs.shape and np.abs(ours.astype(int) - theirs).max() <= 2, figure
    document = json.loads((tmp_path / "blender" / "result.json").read_text())
    assert (document["ed_frame"], document["es_frame"]) == (obj.rv_cycle.ed, obj.rv_cycle.es)
    labels = [text for kind, text, _ in draw_panel(bpy, getattr(bpy.types, REPORT_PANEL)) if kind == "label"]
    assert labels == ["rvparc cycle's files, figures included"]

    # A saved file keeps the table, not the parcellation: then the tables, and the report says why no figures.
    importlib.import_module(f"{DEV_MODULE}.rv_addon.kept_beats").KEPT.clear()
    labels = [text for kind, text, _ in draw_panel(bpy, getattr(bpy.types, REPORT_PANEL)) if kind == "label"]
    assert labels == ["Tables only: run Parcellate Cycle for the figures"]
    assert bpy.ops.rv_parcellation.export_report(directory=str(tmp_path / "later"), figure=False) == {"FINISHED"}
    assert sorted(p.name for p in (tmp_path / "later").iterdir()) == ["result.json", "volumes.csv"]


def test_a_folder_with_results_is_refused_unless_overwrite(blender, parcellated, tmp_path):
    bpy = blender.bpy
    folder = tmp_path / "report"
    assert bpy.ops.rv_parcellation.export_report(directory=str(folder), figure=False) == {"FINISHED"}
    assert sorted(p.name for p in folder.iterdir()) == ["result.json", "volumes.csv"]
    before = (folder / "volumes.csv").read_text()
    (folder / "volumes.csv").write_text("edited\n")
    with pytest.raises(RuntimeError, match="already holds results.*tick Overwrite"):
        bpy.ops.rv_parcellation.export_report(directory=str(folder), figure=False)
    assert (folder / "volumes.csv").read_text() == "edited\n"
    assert not [p for p in folder.iterdir() if p.name.startswith(".rvparc-staging")]
    assert bpy.ops.rv_parcellation.export_report(directory=str(folder), figure=False, overwrite=True) == {"FINISHED"}
    assert (folder / "volumes.csv").read_text() == before
    with pytest.raises(RuntimeError, match="choose a folder"):
        bpy.ops.rv_parcellation.export_report(directory="")


def test_report_polls_for_a_parcellated_surface_and_unregisters(blender, dev_addon, parcellated):
    bpy = blender.bpy
    obj, _ = parcellated
    panel = getattr(bpy.types, REPORT_PANEL)
    assert panel.bl_parent_id == "RV_PARCELLATION_PT_panel" and panel.poll(bpy.context)
    assert ("operator", "rv_parcellation.export_report", "EXPORT") in draw_panel(bpy, panel)
    assert set(bpy.types.RV_PARCELLATION_OT_export_report.bl_options) == {"REGISTER"}  # files only: no undo
    region = bpy.data.collections["open regions"].objects[0]
    make_active(bpy, region)
    assert not bpy.ops.rv_parcellation.export_report.poll() and not panel.poll(bpy.context)
    fresh = mesh_object(bpy, "fresh", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)], {})
    make_active(bpy, fresh)
    assert not bpy.ops.rv_parcellation.export_report.poll()

    module = importlib.import_module(f"{DEV_MODULE}.rv_addon.report")
    disable(bpy, DEV_MODULE)
    for cls in module.CLASSES:
        assert not cls.is_registered, cls.__name__
    enable(bpy, DEV_MODULE)
    assert bpy.types.RV_PARCELLATION_OT_export_report.is_registered


def test_only_operators_that_change_the_scene_push_an_undo_step(blender, dev_addon):
    """Export Report writes files only; the operators that change objects keep Blender's undo."""
    bpy = blender.bpy
    assert "UNDO" not in bpy.types.RV_PARCELLATION_OT_export_report.bl_options
    assert "UNDO" in bpy.types.RV_PARCELLATION_OT_parcellate.bl_options
