"""Output folders never end half old, half new; links are never followed; bugs are reported as bugs."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rv_parcellation.core import cli
from rv_parcellation.core.errors import OutputError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.landmarks import save_landmarks_json
from rv_parcellation.core.outputs.output_folder import OutputFolder


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("inputs")
    phantom = make_phantom(resolution=20)
    write_vtk_polydata(folder / "ed.vtk", phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(folder / "es.vtk", phantom.es_vertices_mm, phantom.faces)
    save_landmarks_json(folder / "lm.json", phantom.landmarks)
    return folder


def run(capsys, *argv):
    status = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def listing(folder):
    return sorted(p.name for p in folder.iterdir())


def snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.is_symlink()}


def test_an_ed_only_run_over_a_pair_replaces_every_old_file(files, tmp_path, capsys):
    out = tmp_path / "out"
    assert run(capsys, "parcellate", files / "ed.vtk", files / "es.vtk", "--landmarks", files / "lm.json",
               "--out", out)[0] == 0
    assert "es_apical.vtk" in listing(out)
    (out / "notes.txt").write_text("mine")  # the user's own file stays
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out,
                         "--overwrite")
    assert status == 0, err
    summary = json.loads((out / "result.json").read_text())
    assert [row["frame"] for row in summary["frames"]] == ["ed"]
    assert listing(out) == sorted(summary["files"] + ["notes.txt"])
    assert not any(name.startswith("es_") or name.startswith(".rvparc") for name in listing(out))


def test_a_folder_where_a_result_goes_is_refused_before_any_work(files, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)[0] == 0
    before = snapshot(out)
    (out / "ed_inlet.vtk").unlink()
    (out / "ed_inlet.vtk").mkdir()
    before.pop("ed_inlet.vtk")
    monkeypatch.setattr("rv_parcellation.core.parcellation.single_frame.tetrahedralise",
                        lambda *a, **k: pytest.fail("computed before refusing"))
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out,
                         "--overwrite")
    assert status == 2 and "ed_inlet.vtk is a folder where a result file goes" in err and err.count("\n") == 1
    assert snapshot(out) == before


def test_a_failure_while_writing_leaves_the_old_results(files, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)[0] == 0
    before = snapshot(out)
    calls = []

    def fail_on_third(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(28, "No space left on device", str(path))
        return real(path, *args, **kwargs)

    import rv_parcellation.core.outputs.results as results

    real = results.write_vtk_tetra
    monkeypatch.setattr(results, "write_vtk_tetra", fail_on_third)
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out,
                         "--overwrite")
    assert status == 2 and err.endswith(f"{out / 'ed_apical.vtk'}: No space left on device\n")
    assert snapshot(out) == before and listing(out) == sorted(before)  # nothing half-new, no staging left


def test_links_are_never_followed(files, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "elsewhere.json"
    os.symlink(target, out / "result.json")  # dangling
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)
    assert status == 2 and "already holds results (result.json)" in err
    assert not target.exists()
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out,
                         "--overwrite")
    assert status == 0, err
    assert not target.exists() and not (out / "result.json").is_symlink()
    assert json.loads((out / "result.json").read_text())["files"][-1] == "result.json"


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_text("x"), "exists and is not a folder"),
    (lambda p: (p.parent / "blocker").write_text("x"), "cannot write results"),
])
def test_an_output_folder_that_cannot_be_made_is_refused(tmp_path, make, message):
    target = tmp_path / "out"
    make(target)
    where = target if message != "cannot write results" else tmp_path / "blocker" / "out"
    with pytest.raises(OutputError, match=message):
        OutputFolder(where, ["volumes.csv", "result.json"])


def test_a_new_folder_appears_whole(tmp_path):
    folder = OutputFolder(tmp_path / "new", ["a.txt", "result.json"])
    assert not (tmp_path / "new").exists()
    for name in folder.names:
        folder.path(name).write_text(name)
    assert not (tmp_path / "new").exists()  # nothing visible until commit
    paths = folder.commit()
    assert [p.read_text() for p in paths] == ["a.txt", "result.json"]
    assert listing(tmp_path) == ["new"]


def test_a_bug_exits_1_with_a_log_and_one_line(files, tmp_path, capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise TypeError("unsupported operand type(s)")

    monkeypatch.setattr("rv_parcellation.core.parcellation.single_frame.harmonic_extension", broken)
    out = tmp_path / "out"
    status, stdout, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)
    assert status == 1 and stdout == ""
    line = err.strip().splitlines()[-1]
    assert line.startswith("rvparc: internal error (a bug in rv-parcellation; please report it): TypeError:")
    assert line.endswith(f"traceback in {out / cli.ERROR_LOG}")
    log = (out / cli.ERROR_LOG).read_text()
    assert "Traceback (most recent call last)" in log and "unsupported operand" in log
    assert listing(out) == [cli.ERROR_LOG]  # no results, no staging folder
    status, _, err = run(capsys, "--debug", "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json")
    assert status == 1 and "Traceback (most recent call last)" in err and "the traceback is above" in err


def test_a_missing_file_names_its_path(tmp_path, capsys):
    status, _, err = run(capsys, "parcellate", tmp_path / "nowhere.vtk")
    assert status == 2 and str(tmp_path / "nowhere.vtk") in err and err.count("\n") == 1


def test_negative_ef_is_warned_and_recorded(files, tmp_path, capsys):
    out = tmp_path / "out"
    status, _, err = run(capsys, "parcellate", files / "es.vtk", files / "ed.vtk", "--landmarks", files / "lm.json",
                         "--out", out)
    assert status == 0
    assert "warning: the ES frame" in err and "is larger than the ED frame" in err
    warnings = json.loads((out / "result.json").read_text())["warnings"]
    assert len(warnings) == 1 and "may be swapped" in warnings[0]
    ef = json.loads((out / "result.json").read_text())["ejection_fraction_percent"]
    assert all(np.asarray(list(ef.values())) < 0)


def _ended_process_pid() -> int:
    import subprocess
    import sys

    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_a_second_run_into_a_folder_being_written_is_refused(files, tmp_path, capsys):
    import socket
    import subprocess
    import sys

    out = tmp_path / "out"
    out.mkdir()
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".rvparc-lock").write_text(json.dumps({"pid": alive.pid, "host": socket.gethostname()}))
        status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)
        assert status == 2 and f"another rvparc run (process {alive.pid}" in err
        assert listing(out) == [".rvparc-lock"]
    finally:
        alive.kill()
        alive.wait()
    (out / ".rvparc-lock").write_text(json.dumps({"pid": _ended_process_pid(), "host": socket.gethostname()}))
    stale = out / f".rvparc-staging-{_ended_process_pid()}-abcd"
    stale.mkdir()
    (stale / "ed_inlet.vtk").write_text("half written")
    status, _, err = run(capsys, "parcellate", files / "ed.vtk", "--landmarks", files / "lm.json", "--out", out)
    assert status == 0, err
    assert "removed the lock of a run that ended" in err and "removed 1 staging folder" in err
    assert not [n for n in listing(out) if n.startswith(".")]


def test_a_lock_beside_a_new_folder_refuses_a_second_run(tmp_path):
    first = OutputFolder(tmp_path / "new", ["a.txt"])
    assert (tmp_path / ".new.rvparc-lock").is_file()
    first.path("a.txt").write_text("1")
    import subprocess
    import sys

    code = ("import sys; from rv_parcellation.core.outputs.output_folder import OutputFolder\n"
            "from rv_parcellation.core.errors import OutputError\n"
            f"try: OutputFolder({str(tmp_path / 'new')!r}, ['a.txt'])\n"
            "except OutputError as e: print(e); sys.exit(2)")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert other.returncode == 2 and "another rvparc run" in other.stdout
    first.commit()
    assert listing(tmp_path) == ["new"] and listing(tmp_path / "new") == ["a.txt"]


def test_a_move_into_place_that_fails_half_way_puts_the_old_files_back(tmp_path, monkeypatch):
    target = tmp_path / "out"
    first = OutputFolder(target, ["a.txt", "b.txt", "result.json"])
    for name in first.names:
        first.path(name).write_text(f"old {name}")
    first.commit()
    second = OutputFolder(target, ["a.txt", "b.txt", "result.json"], overwrite=True)
    for name in second.names:
        second.path(name).write_text(f"new {name}")
    real, calls = os.replace, []

    def failing(source, destination):
        calls.append(destination)
        if str(source) == str(second.staging / "b.txt"):  # the second new file
            raise OSError(28, "No space left on device", str(destination))
        return real(source, destination)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match="No space"), second:
        second.commit()
    monkeypatch.setattr(os, "replace", real)
    assert {n: (target / n).read_text() for n in listing(target)} == {n: f"old {n}" for n in first.names}


def test_batch_never_writes_through_a_link_in_its_folder(files, tmp_path):
    from rv_parcellation.core.jobs.batch import SubjectTask, run_batch

    out, mine = tmp_path / "out", tmp_path / "mine"
    (out / "subjects").mkdir(parents=True)
    mine.mkdir()
    (mine / "precious.txt").write_text("mine")
    os.symlink(mine, out / "subjects" / "s1")
    elsewhere = tmp_path / "summary_elsewhere.csv"
    elsewhere.write_text("mine")
    os.symlink(elsewhere, out / "cohort_summary.csv")
    tasks = [SubjectTask("s1", (str(files / "ed.vtk"), str(files / "es.vtk")), str(files / "lm.json"))]
    result = run_batch(tasks, out)
    assert result.outcomes[0].status == "failed" and "is a link" in result.outcomes[0].message
    assert listing(mine) == ["precious.txt"] and elsewhere.read_text() == "mine"
    assert not (out / "cohort_summary.csv").is_symlink() and "failed" in (out / "cohort_summary.csv").read_text()
