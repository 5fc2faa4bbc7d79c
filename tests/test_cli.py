"""The command line end to end: outputs, refusals, repairs and landmark choices, exit codes."""
import csv
import json

import numpy as np
import pytest

from rv_parcellation.core.cli import main
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import write_obj, write_vtk_polydata


@pytest.fixture(scope="module")
def phantom():
    return make_phantom()


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_demo_prints_regional_volumes_and_ef(capsys):
    status, out, err = run(capsys, "demo")
    assert status == 0
    assert "Inlet" in out and "RVOT" in out and "Apical" in out and "EF (%)" in out
    ef_row = [line for line in out.splitlines() if line.startswith("EF (%)")][0]
    ef = [float(x) for x in ef_row.split()[2:]]
    assert len(ef) == 4 and all(0 < e < 100 for e in ef)


def test_pair_writes_tables_and_meshes_and_never_overwrites(tmp_path, capsys, phantom):
    ed, es = tmp_path / "ed.vtk", tmp_path / "es.vtk"
    write_vtk_polydata(ed, phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(es, phantom.es_vertices_mm, phantom.faces)
    landmarks = tmp_path / "landmarks.json"
    landmarks.write_text(json.dumps({k: getattr(phantom.landmarks, k).tolist()
                                     for k in ("apex", "tricuspid", "pulmonary")}))
    out_dir = tmp_path / "out"
    status, out, err = run(capsys, "parcellate", ed, es, "--landmarks", landmarks, "--out", out_dir)
    assert status == 0, err
    rows = list(csv.DictReader(open(out_dir / "volumes.csv")))
    assert [r["frame"] for r in rows] == ["ed", "es"]
    for r in rows:
        regions = sum(float(r[f"{k}_ml"]) for k in ("inlet", "outflow", "apical"))
        assert regions == pytest.approx(float(r["sum_ml"]), rel=1e-12)
        assert regions == pytest.approx(float(r["enclosed_ml"]), rel=2e-3)
    summary = json.loads((out_dir / "result.json").read_text())
    ed_ml, es_ml = (float(rows[i]["inlet_ml"]) for i in (0, 1))
    assert summary["ejection_fraction_percent"]["inlet"] == pytest.approx(100 * (ed_ml - es_ml) / ed_ml, rel=1e-9)
    assert (out_dir / "es_apical.vtk").stat().st_size > 0
    before = (out_dir / "volumes.csv").read_bytes()
    status, out, err = run(capsys, "parcellate", ed, es, "--landmarks", landmarks, "--out", out_dir)
    assert status == 2 and "--overwrite" in err and "Traceback" not in err
    assert (out_dir / "volumes.csv").read_bytes() == before


def test_open_valves_are_capped_and_landmarks_found(tmp_path, capsys, phantom):
    """A CMR-style export: the valve faces removed, the seam duplicated and windings mixed."""
    keep = phantom.faces[~phantom.valve_faces]
    used, faces = np.unique(keep, return_inverse=True)
    faces = faces.reshape(-1, 3)
    faces[::7] = faces[::7, ::-1]  # disagreeing windings
    path = tmp_path / "open.obj"
    write_obj(path, phantom.ed_vertices_mm[used], faces)
    status, out, err = run(capsys, "parcellate", path)
    assert status == 0, err
    assert "capped" in err and "tricuspid" in err
    ed_row = [line for line in out.splitlines() if line.startswith("ed (ml)")][0]
    total = float(ed_row.split()[-2])
    assert total == pytest.approx(float(ed_row.split()[-1]), rel=2e-3)


@pytest.mark.parametrize("case, message", [
    ("missing", "does not exist"),
    ("nan", "not a finite number"),
    ("es_count", "ES frame"),
    ("landmarks", "automatic"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, phantom, case, message):
    ed = tmp_path / "ed.vtk"
    vertices = phantom.ed_vertices_mm.copy()
    args = [ed]
    write_vtk_polydata(ed, vertices, phantom.faces)
    if case == "nan":  # our writers refuse NaN: write the file by hand
        ed = tmp_path / "nan.obj"
        vertices[5, 1] = np.nan
        lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in phantom.faces]
        ed.write_text("\n".join(lines) + "\n")
        args = [ed]
    if case == "missing":
        args = [tmp_path / "nowhere.vtk"]
    if case == "es_count":
        es = tmp_path / "es.obj"
        write_obj(es, phantom.es_vertices_mm[:-1], phantom.faces[phantom.faces.max(axis=1) < len(vertices) - 1])
        args += [es, "--landmarks", "auto"]
    status, out, err = run(capsys, "parcellate", *args)
    assert status == 2
    assert err.startswith("rvparc: error:") and message in err and err.count("\n") == 1


@pytest.mark.parametrize("command", ["parcellate", "cycle", "strain", "remodel", "validate", "compare", "remesh",
                                     "template", "reproducibility", "batch", "demo"])
def test_every_command_has_a_help_that_exits_0(command, capsys):
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.startswith("usage: rvparc " + command)


@pytest.mark.parametrize("argv, message", [
    (["validate", "x.vtk", "--local-target-ml", "nan", "--out", "v"], "nan is not a volume change in ml"),
    (["validate", "x.vtk", "--local-target-ml", "0", "--out", "v"], "0 is not a volume change in ml"),
    (["remodel", "x.vtk", "--preset", "global_scaling", "--target-percent", "1e300", "--out", "r"],
     "1e300 is not a volume change in %"),
    (["remodel", "x.vtk", "--preset", "global_scaling", "--target-ml", "inf", "--out", "r"], "inf is not a volume"),
])
def test_numbers_that_are_no_targets_are_refused_before_any_work(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_edge_lengths_that_would_name_the_same_files_are_refused(tmp_path, capsys):
    from rv_parcellation.core.errors import OptionError
    from rv_parcellation.core.jobs.remesh_job import _check_edges

    with pytest.raises(OptionError, match="the edge lengths repeat"):
        _check_edges([3.0, 3.0000001])
    assert _check_edges([2.0, 3.0]) == [2.0, 3.0]


def test_a_manifest_row_with_more_fields_than_its_header_or_a_bad_dask_address(tmp_path, capsys):
    (tmp_path / "m.csv").write_text("subject,input,landmarks,ed,es\ns1,a.zip,,,,extra\n")
    assert main(["batch", str(tmp_path / "m.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "line 2 has 6 fields but the header has 5" in capsys.readouterr().err
    (tmp_path / "p.csv").write_text("subject,a,b\np1,a.vtk,b.vtk,c.vtk\n")
    assert main(["reproducibility", str(tmp_path / "p.csv"), "--out", str(tmp_path / "r")]) == 2
    assert "line 2 has 4 fields but the header has 3" in capsys.readouterr().err
    pytest.importorskip("distributed")
    (tmp_path / "s").mkdir()
    phantom = make_phantom(resolution=12)
    write_vtk_polydata(tmp_path / "s" / "f_0.vtk", phantom.ed_vertices_mm, phantom.faces)
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "d"), "--dask", "not an address"]) == 2
    assert "cannot reach the Dask scheduler at not an address" in capsys.readouterr().err


def test_validate_keeps_two_meshes_of_one_name_apart(tmp_path, capsys):
    from rv_parcellation.core.jobs.remodel_job import _distinct_names
    from rv_parcellation.core.landmarks import save_landmarks_json

    assert _distinct_names(["a/ed.vtk", "b/ed.vtk", "c/es.vtk", "a/ed.vtk"]) == ["a/ed (1)", "b/ed", "es", "a/ed (2)"]
    phantom = make_phantom(resolution=14)
    for folder, scale in (("a", 1.0), ("b", 1.1)):
        (tmp_path / folder).mkdir()
        write_vtk_polydata(tmp_path / folder / "ed.vtk", scale * phantom.ed_vertices_mm, phantom.faces)
    save_landmarks_json(tmp_path / "lm.json", phantom.landmarks)
    assert main(["validate", str(tmp_path / "a" / "ed.vtk"), str(tmp_path / "b" / "ed.vtk"), "--landmarks",
                 str(tmp_path / "lm.json"), "--cases", "global_scaling", "--out", str(tmp_path / "v")]) == 0
    meshes = json.loads((tmp_path / "v" / "validation.json").read_text())["meshes"]
    assert sorted(meshes) == ["a/ed", "b/ed"]  # one entry each, not one for both
    ratio = sum(meshes["b/ed"]["reference_ml"].values()) / sum(meshes["a/ed"]["reference_ml"].values())
    assert ratio == pytest.approx(1.1**3, rel=3e-3)


def test_the_last_line_counts_its_files_in_words():
    """'wrote 1 files' (rvparc template writes one)."""
    from pathlib import Path
    from types import SimpleNamespace

    from rv_parcellation.core.cli import _wrote

    folder = SimpleNamespace(target=Path("out"))
    assert _wrote([Path("out/template.vtk")], folder) == "\nwrote 1 file to out"
    assert _wrote([Path("out/a.png"), Path("out/b.csv")], folder, "a.png", "the curves") == \
        "\nwrote 2 files to out (a.png: the curves)"
    assert _wrote([Path("out/b.csv")], folder, "a.png", "the curves") == "\nwrote 1 file to out"
