"""Cohorts: one row per subject and frame, errors per subject, resumable, parallel, on Dask."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from support.shapes import write_tomtec_zip

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
from rv_parcellation.core.jobs.batch import SubjectTask, read_manifest, run_batch, tasks_from_folder
from rv_parcellation.core.landmarks import save_landmarks_json

SCALES = {"s1": 0.9, "s2": 1.0, "s3": 1.1}


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Three phantom beats of different sizes as TomTec zips, one broken zip, and a manifest."""
    folder = tmp_path_factory.mktemp("cohort")
    phantom = make_phantom(resolution=20)
    frames, times = phantom_sequence(phantom, 6)
    for name, scale in SCALES.items():
        write_tomtec_zip(folder / f"{name}.UCD.data.zip", frames * scale, phantom.faces, times, ed_ms=0,
                         es_ms=times[2], stem=name)
    (folder / "broken.UCD.data.zip").write_bytes((folder / "s1.UCD.data.zip").read_bytes()[:300])
    save_landmarks_json(folder / "lm.json", phantom.landmarks)
    rows = [f"{s},{s}.UCD.data.zip,lm.json,," for s in (*SCALES, "broken")]
    (folder / "manifest.csv").write_text("subject,input,landmarks,ed,es\n" + "\n".join(rows) + "\n")
    return folder


def summary(out) -> dict:
    return {row["subject"]: row for row in csv.DictReader(open(out / "cohort_summary.csv"))}


@pytest.fixture(scope="module")
def one_process_run(cohort, tmp_path_factory):
    """``rvparc batch`` over the manifest in this process, once for the tests that read its results:
    (exit status, what it wrote to stderr, its output folder)."""
    out = tmp_path_factory.mktemp("one_process") / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = main(["batch", str(cohort / "manifest.csv"), "--out", str(out)])
    return status, err.getvalue(), out


def test_a_broken_subject_gets_an_error_row_and_the_others_finish(one_process_run):
    status, err, out = one_process_run
    assert status == 3  # some subjects failed
    rows = summary(out)
    assert [rows[s]["status"] for s in (*SCALES, "broken")] == ["done", "done", "done", "failed"]
    assert "broken.UCD.data.zip" in rows["broken"]["error"] and "\n" not in rows["broken"]["error"]
    assert "broken: failed:" in err
    # the regional volumes scale with the cube of the size; EF does not change
    edv = {s: float(rows[s]["total_edv_ml"]) for s in SCALES}
    assert edv["s3"] / edv["s1"] == pytest.approx((1.1 / 0.9) ** 3, rel=3e-3)
    for region in ("inlet", "outflow", "apical", "total"):
        ef = [float(rows[s][f"{region}_ef_percent"]) for s in SCALES]
        assert max(ef) - min(ef) < 0.3, region
    # strain does not depend on size: the same peaks for the three scaled copies
    for column in ("peak_area_strain_whole", "peak_longitudinal_strain_outflow", "peak_circumferential_strain_inlet"):
        peaks = [float(rows[s][column]) for s in SCALES]
        assert peaks[0] < 0 and max(peaks) - min(peaks) < 1e-9, column
    volumes = list(csv.DictReader(open(out / "cohort_volumes.csv")))
    assert len(volumes) == 3 * 6 and {v["subject"] for v in volumes} == set(SCALES)
    for s in SCALES:  # the subject folders are what `rvparc cycle` writes
        assert sorted(p.name for p in (out / "subjects" / s).iterdir()) == sorted(
            json.loads((out / "subjects" / s / "result.json").read_text())["files"])
    assert (out / "cohort_ef.png").read_bytes()[:4] == b"\x89PNG"
    assert not (out / "subjects" / "broken").exists()


def test_a_second_run_skips_what_is_done_and_force_redoes_it(cohort, tmp_path):
    tasks = read_manifest(cohort / "manifest.csv")[:2]
    first = run_batch(tasks, tmp_path)
    assert [o.status for o in first.outcomes] == ["done", "done"]
    stamp = (tmp_path / "subjects" / "s1" / "result.json").stat().st_mtime_ns
    again = run_batch(tasks, tmp_path)
    assert [o.status for o in again.outcomes] == ["skipped", "skipped"]
    assert (tmp_path / "subjects" / "s1" / "result.json").stat().st_mtime_ns == stamp
    changed = [SubjectTask("s1", tasks[0].inputs, tasks[0].landmarks, ed=0, es=3), tasks[1]]  # other options
    assert [o.status for o in run_batch(changed, tmp_path).outcomes] == ["done", "skipped"]
    assert [o.status for o in run_batch(tasks, tmp_path, force=True).outcomes] == ["done", "done"]
    # a run whose only subject fails plots nothing: the last run's plot, of subjects no longer in the tables, goes
    broken = [t for t in read_manifest(cohort / "manifest.csv") if t.subject == "broken"]
    assert [o.status for o in run_batch(broken, tmp_path).outcomes] == ["failed"]
    assert not (tmp_path / "cohort_ef.png").exists()
    assert json.loads((tmp_path / "batch.json").read_text())["files"] == ["cohort_volumes.csv", "cohort_summary.csv",
                                                                         "batch.json"]


def test_a_folder_holding_another_commands_results_is_refused_before_any_work(cohort, tmp_path, capsys):
    """A batch took a folder of ``rvparc parcellate`` results for its own and deleted them, exit status 0."""
    from rv_parcellation.core.errors import OutputError

    earlier = {"result.json": json.dumps({"files": ["ed_regions.png", "volumes.csv", "result.json"]}),
               "ed_regions.png": "png", "volumes.csv": "frame\n", "notes.txt": "mine"}
    for name, text in earlier.items():
        (tmp_path / name).write_text(text)
    tasks = read_manifest(cohort / "manifest.csv")[:1]
    with pytest.raises(OutputError, match="holds the results of another command .*choose another --out"):
        run_batch(tasks, tmp_path)
    assert main(["batch", str(cohort / "manifest.csv"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rvparc: error:") and err.count("\n") == 1 and "another command" in err, err  # no bar
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(earlier)
    assert all((tmp_path / name).read_text() == text for name, text in earlier.items())


def test_a_killed_run_finishes_the_rest_when_started_again(cohort, tmp_path):
    out = tmp_path / "out"
    command = [sys.executable, "-m", "rv_parcellation.core.cli", "batch", str(cohort / "manifest.csv"), "--out",
               str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (out / "subjects" / "s1" / "result.json").exists() and time.time() < deadline:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    finished = {p.name for p in (out / "subjects").iterdir() if not p.name.startswith(".")}
    assert "s1" in finished and len(finished) < 3  # killed halfway
    for name in finished:  # what is there is complete
        assert (out / "subjects" / name / "result.json").is_file()
    left = [p for p in out.rglob(".rvparc*")]
    assert left  # the killed run's lock (and staging of the subject it was on)
    said = []
    result = run_batch(read_manifest(cohort / "manifest.csv"), out, say=said.append)
    status = {o.subject: o.status for o in result.outcomes}
    assert all(status[name] == "skipped" for name in finished)
    assert {status[s] for s in SCALES if s not in finished} == {"done"}
    assert not list(out.rglob(".rvparc*"))  # removed by the next run, which said so
    assert any("ended without finishing" in line for line in said), said


def _total_edv(out) -> dict:
    return {s: float(r["total_edv_ml"]) for s, r in summary(out).items() if r["status"] != "failed"}


def _regional_ef(out) -> dict:
    return {s: [float(r[f"{k}_ef_percent"]) for k in ("inlet", "outflow", "apical")]
            for s, r in summary(out).items() if r["status"] != "failed"}


def test_two_processes_and_a_dask_cluster_give_the_results_of_one(cohort, one_process_run, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is not installed")
    tasks = [t for t in read_manifest(cohort / "manifest.csv") if t.subject != "broken"]
    run_batch(tasks, tmp_path / "two", jobs=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_batch(tasks, tmp_path / "dask", dask_address=cluster.scheduler_address)
    one, reference = _total_edv(one_process_run[2]), _regional_ef(one_process_run[2])
    assert sorted(one) == sorted(SCALES)
    # fTetWild's meshes differ between processes (not between runs in one process): agreement within its
    # run-to-run spread, not bit for bit
    for other in ("two", "dask"):
        got = _total_edv(tmp_path / other)
        assert got.keys() == one.keys()
        for subject, value in one.items():
            assert got[subject] == pytest.approx(value, rel=5e-4), (other, subject)
        regional = _regional_ef(tmp_path / other)
        for subject in one:
            np.testing.assert_allclose(regional[subject], reference[subject], atol=0.05)


def test_manifest_and_folder_cohorts(cohort, tmp_path):
    tasks = read_manifest(cohort / "manifest.csv")
    assert [t.subject for t in tasks] == [*SCALES, "broken"]
    assert tasks[0].inputs == (str(cohort / "s1.UCD.data.zip"),) and tasks[0].landmarks == str(cohort / "lm.json")
    assert [t.subject for t in tasks_from_folder(cohort)] == ["broken", "s1", "s2", "s3"]
    for text, message in (("subject,landmarks\nx,auto\n", "needs a header with the columns subject and input"),
                          ("subject,input\nx,a.zip\nx,b.zip\n", "subject 'x' appears twice"),
                          ("subject,input,ed\nx,a.zip,first\n", "ed is 'first'")):
        (tmp_path / "m.csv").write_text(text)
        with pytest.raises(OptionError, match=message):
            read_manifest(tmp_path / "m.csv")
    with pytest.raises(OptionError, match="holds no subjects"):
        tasks_from_folder(tmp_path / "empty" if (tmp_path / "empty").mkdir() is None else tmp_path)


def test_a_bug_in_one_subject_is_reported_as_one_with_its_traceback(cohort, tmp_path, monkeypatch):
    import rv_parcellation.core.jobs.cycle_job as cycle_job

    def broken(*args, **kwargs):
        raise TypeError("a programming error")

    monkeypatch.setattr(cycle_job, "run_cycle", broken)
    result = run_batch(read_manifest(cohort / "manifest.csv")[:1], tmp_path)
    (outcome,) = result.outcomes
    assert outcome.status == "failed" and outcome.message.startswith("internal error (a bug in rv-parcellation")
    assert "TypeError: a programming error" in outcome.message
    assert "Traceback" in (tmp_path / "errors" / "s1.log").read_text()
    assert summary(tmp_path)["s1"]["error"] == outcome.message


def test_workers_run_with_one_blas_thread_each():
    """The variables were set in this process around the pool's construction only, and undone before the pool
    started its workers (at the first task): they ran with every core's BLAS threads each."""
    import os

    from rv_parcellation.core.workers import THREAD_VARIABLES, results_as_done

    seen = dict(results_as_done(os.getenv, [(name,) for name in THREAD_VARIABLES], 2, lambda k: None))
    assert [seen[k] for k in range(len(THREAD_VARIABLES))] == ["1"] * len(THREAD_VARIABLES)


def test_parallel_workers_take_the_largest_subjects_first_and_the_tables_keep_the_manifests_order(tmp_path,
                                                                                                   monkeypatch):
    import rv_parcellation.core.jobs.batch as batch
    from rv_parcellation.core.jobs.batch import TaskOutcome

    sizes = {"small": 10, "large": 5000, "folder": 400, "pattern": 900}
    for name, size in sizes.items():
        if name == "folder":
            (tmp_path / "frames").mkdir()
            for k in range(3):  # a folder of frames counts its files: 3 x 400
                (tmp_path / "frames" / f"f{k}.vtk").write_bytes(b"x" * size)
        else:
            (tmp_path / f"{name}.vtk").write_bytes(b"x" * size)
    tasks = [SubjectTask("small", (str(tmp_path / "small.vtk"),)),
             SubjectTask("folder", (str(tmp_path / "frames"),)),
             SubjectTask("large", (str(tmp_path / "large.vtk"),)),
             SubjectTask("pattern", (str(tmp_path / "pat*.vtk"),)),
             SubjectTask("missing", (str(tmp_path / "nowhere.vtk"),))]
    submitted = []

    def in_order(function, argument_lists, jobs, lost):  # the pool, without processes
        for k, (task, *_) in enumerate(argument_lists):
            submitted.append(task.subject)
            yield k, TaskOutcome(task.subject, "failed", "not run here", 0.0)

    monkeypatch.setattr(batch, "results_as_done", in_order)
    result = run_batch(tasks, tmp_path / "out", jobs=2)
    assert submitted == ["large", "folder", "pattern", "small", "missing"]
    assert [o.subject for o in result.outcomes] == [t.subject for t in tasks]
    assert [r["subject"] for r in summary(tmp_path / "out").values()] == [t.subject for t in tasks]
