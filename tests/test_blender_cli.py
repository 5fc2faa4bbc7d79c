"""Scripts and the command line in Blender: ``blender --command rv_parcellation ...`` (rv_addon/cli_command.py)
and the README's example script for ``blender --background --python``.

The command's handler is the function the extension registers with ``bpy.utils.register_cli_command``
(recorded here by wrapping that function while the extension is enabled again); it must write what
``rvparc parcellate`` writes. Both tetrahedralise the same surface and fTetWild is not deterministic
between runs, so the first volume mesh is replayed for the second run: the files are then equal.

``EXAMPLE_SCRIPT`` is the example script of the README, run as written.
"""
from __future__ import annotations

import importlib
import re
import sys

import numpy as np
import pytest
from support.blender import DEV_MODULE, ROOT, disable, enable, replay_first_volume_mesh, skip_without_bpy

skip_without_bpy()

README = ROOT / "README.md"
EXAMPLE_SCRIPT = re.search(r"```py\n(.*?)```", README.read_text(encoding="utf-8"), re.S).group(1)
"""The README's Blender script (its only ``py`` block; tests/test_readme.py runs the ``python`` ones)."""


@pytest.fixture
def replayed_volume_mesh(monkeypatch):
    """Every tetrahedralisation after the first (in the extension's core or the installed one) replays it."""
    return replay_first_volume_mesh(monkeypatch)


@pytest.fixture
def registered(blender, dev_addon, monkeypatch):
    """{'register': [(id, handler)], 'unregister': [handle]}: the calls the extension makes on enable/disable."""
    bpy = blender.bpy
    calls = {"register": [], "unregister": []}
    register, unregister = bpy.utils.register_cli_command, bpy.utils.unregister_cli_command

    def recording_register(command, handler):
        calls["register"].append((command, handler))
        return register(command, handler)

    def recording_unregister(handle):
        calls["unregister"].append(handle)
        return unregister(handle)

    monkeypatch.setattr(bpy.utils, "register_cli_command", recording_register)
    monkeypatch.setattr(bpy.utils, "unregister_cli_command", recording_unregister)
    disable(bpy, DEV_MODULE)
    enable(bpy, DEV_MODULE)
    return calls


def _open_phantom_file(path):
    """The phantom RV exported as two open patches (valves found automatically), written as OBJ."""
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.io import write_obj

    write_obj(path, *open_two_patch_export(make_phantom(resolution=20)))
    return path


def test_the_blender_command_writes_what_rvparc_parcellate_writes(blender, registered, replayed_volume_mesh, tmp_path):
    from rv_parcellation.core.cli import main

    [(command, handler)] = registered["register"]
    assert command == "rv_parcellation"
    surface = _open_phantom_file(tmp_path / "open.obj")
    argv = ["parcellate", str(surface), "--out"]
    assert handler(argv + [str(tmp_path / "blender")]) == 0
    assert main(argv + [str(tmp_path / "rvparc")]) == 0
    assert len(replayed_volume_mesh) == 1
    written = sorted(p.name for p in (tmp_path / "blender").iterdir())
    assert written == sorted(p.name for p in (tmp_path / "rvparc").iterdir())
    assert "volumes.csv" in written and "ed_regions.png" in written
    for name in ("volumes.csv", "ed_surface_distances.vtk", "ed_regions.png"):
        assert (tmp_path / "blender" / name).read_bytes() == (tmp_path / "rvparc" / name).read_bytes(), name

    # Input errors are rvparc's exit status 2 and one line, never an exception out of Blender's command.
    assert handler(["parcellate"]) == 2  # argparse: a missing argument
    assert handler(["parcellate", str(tmp_path / "missing.vtk")]) == 2
    assert handler(["--help"]) == 0


def test_the_blender_command_writes_what_rvparc_cycle_writes_figures_included(blender, registered,
                                                                             replayed_volume_mesh, tmp_path,
                                                                             monkeypatch):
    """Blender ships no matplotlib: ``blender --command rv_parcellation cycle`` wrote neither volumes.png nor
    strain.png. The figures are drawn with numpy now: the same files, the same bytes."""
    from rv_parcellation.core.cli import main
    from rv_parcellation.core.inputs.phantom import write_phantom_beat
    from rv_parcellation.core.landmarks import save_landmarks_json

    [(_, handler)] = registered["register"]
    beat = tmp_path / "beat"
    beat.mkdir()
    phantom, folder = write_phantom_beat(beat, 4)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    argv = ["cycle", str(folder), "--landmarks", str(tmp_path / "lm.json"), "--out"]
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as in Blender
    assert handler(argv + [str(tmp_path / "blender")]) == 0
    monkeypatch.delitem(sys.modules, "matplotlib")
    assert main(argv + [str(tmp_path / "rvparc")]) == 0
    written = sorted(p.name for p in (tmp_path / "blender").iterdir())
    assert written == sorted(p.name for p in (tmp_path / "rvparc").iterdir())
    assert {"volumes.png", "strain.png", "ed_regions.png", "es_regions.png", "volumes.csv"} <= set(written)
    for name in ("volumes.csv", "volumes.png", "strain.png", "ed_regions.png", "es_regions.png"):
        assert (tmp_path / "blender" / name).read_bytes() == (tmp_path / "rvparc" / name).read_bytes(), name


def test_disable_unregisters_the_command(blender, registered):
    bpy = blender.bpy
    module = importlib.import_module(f"{DEV_MODULE}.rv_addon.cli_command")
    assert len(module._handles) == 1
    handle, before = module._handles[0], len(registered["unregister"])
    disable(bpy, DEV_MODULE)
    assert registered["unregister"][before:] == [handle] and module._handles == []
    enable(bpy, DEV_MODULE)  # registers again without a duplicate (the first was removed)
    assert len(registered["register"]) == 2 and len(module._handles) == 1


def test_the_example_script_runs_headless(blender, dev_addon, monkeypatch, tmp_path, capsys):
    _open_phantom_file(tmp_path / "ED.obj")
    script = tmp_path / "rv_example.py"
    script.write_text(EXAMPLE_SCRIPT)
    monkeypatch.setattr(sys, "argv", ["blender", "--background", "--python", str(script), "--",
                                      str(tmp_path / "ED.obj"), str(tmp_path / "out")])
    exec(compile(EXAMPLE_SCRIPT, str(script), "exec"), {"__name__": "__main__"})

    bpy = blender.bpy
    rv = bpy.data.objects["ED"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["regions_render.png", "result.json", "volumes.csv"]
    change = rv.rv_remodel.results[-1]
    assert change.key_name == "Remodel global_scaling"
    assert change.volume_after_ml / change.volume_before_ml == pytest.approx(1.10, abs=1e-6)
    assert change.delta_total_ml == pytest.approx(0.10 * sum(rv["rv_volumes_ml"].values()), rel=0.02)
    keys = importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys")
    moved = keys.key_vertices(rv, change.key_name) - keys.key_vertices(rv, "Basis")
    assert np.linalg.norm(moved, axis=1).max() > 1.0  # mm: a 3.2% scaling of a ~10 cm ventricle
    assert f"{change.key_name}: inlet {change.delta_inlet_ml:+.2f} ml" in capsys.readouterr().out
