"""core/workers.py's run_beside: a piece of work in a child process while this one works, its result or its
error brought back, the child never left behind; and the large surface's distances computed that way."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from support.processes import live_processes

from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.workers import run_beside, workers_available

SUPPORT = Path(__file__).resolve().parent


def _children() -> list[int]:
    """This process's child processes (Linux: from /proc)."""
    return live_processes("parent", os.getpid())


def test_the_work_runs_in_another_process_and_both_results_come_back():
    here_pid = []
    theirs, mine = run_beside(os.getpid, (), lambda: here_pid.append(os.getpid()) or "mine")
    assert mine == "mine" and here_pid == [os.getpid()]
    assert isinstance(theirs, int) and theirs != os.getpid()  # it ran elsewhere


def test_an_error_of_the_work_is_raised_here_as_raised_there():
    from rv_parcellation.core.parcellation.geodesics import surface_distances

    with pytest.raises(OptionError, match="distance method 'nearest'"):
        run_beside(surface_distances, (np.zeros((3, 3)), np.array([[0, 1, 2]]), None, "nearest"), lambda: None)


def test_a_child_that_dies_costs_only_the_parallelism(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(SUPPORT))  # the child imports the work by name
    from support.child_work import die_unless_in

    theirs, mine = run_beside(die_unless_in, (os.getpid(),), lambda: 7)
    assert (theirs, mine) == (f"ran in {os.getpid()}", 7)  # the child died; the work was done here


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="counts child processes in /proc")
def test_an_error_here_ends_the_child_at_once():
    import time

    def fail():
        raise KeyboardInterrupt

    before = _children()
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        run_beside(time.sleep, (60,), fail)
    assert time.perf_counter() - start < 30  # not waiting for the child's minute
    assert _children() == before


def test_a_large_surfaces_distances_beside_its_mesh_are_the_distances(monkeypatch):
    """From DISTANCES_BESIDE_MESH_VERTICES vertices the exact geodesics run in a child beside fTetWild (a
    40k-vertex frame: both ~17 s, single-threaded); the result is the same distances, in one timed stage."""
    from rv_parcellation.core.inputs.phantom import make_phantom
    from rv_parcellation.core.parcellation import single_frame
    from rv_parcellation.core.parcellation.geodesics import surface_distances

    assert workers_available()
    p = make_phantom(resolution=16)
    monkeypatch.setattr(single_frame, "DISTANCES_BESIDE_MESH_VERTICES", len(p.ed_vertices_mm))
    result = single_frame.parcellate(p.ed_vertices_mm, p.faces, p.landmarks)
    assert "geodesics_and_tetrahedralise" in result.timings_s and "geodesics" not in result.timings_s
    alone = surface_distances(p.ed_vertices_mm, p.faces, p.landmarks)
    assert np.array_equal(result.distances.as_columns(), alone.as_columns())
    assert sum(result.volumes_ml.values()) == pytest.approx(result.volume_mesh_volume_ml, rel=1e-9)
    monkeypatch.setattr(single_frame, "DISTANCES_BESIDE_MESH_VERTICES", len(p.ed_vertices_mm) + 1)
    serial = single_frame.parcellate(p.ed_vertices_mm, p.faces, p.landmarks)
    assert "geodesics" in serial.timings_s and "geodesics_and_tetrahedralise" not in serial.timings_s


def test_a_child_that_imports_another_copy_of_the_package_answers_nothing_and_the_work_is_done_here(tmp_path,
                                                                                                   monkeypatch):
    """The child imports rv_parcellation by name: if that is another copy (an installed release beside a
    checkout put on sys.path), it would have computed with other code. It answers nothing instead."""
    import pickle

    from rv_parcellation.core import workers

    work, answer = tmp_path / "work.pickle", tmp_path / "answer.pickle"
    work.write_bytes(pickle.dumps((os.getpid, (), False)))
    with pytest.raises(SystemExit) as stopped:
        workers._child_main(str(work), str(answer), str(tmp_path / "another copy"))
    assert stopped.value.code == 3 and not answer.exists()
    monkeypatch.setattr(workers, "_package_folder", lambda: str(tmp_path / "elsewhere"))  # the child's differs
    theirs, mine = run_beside(os.getpid, (), lambda: "mine")
    assert (theirs, mine) == (os.getpid(), "mine")  # done here
