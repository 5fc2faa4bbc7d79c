"""Local worker processes for independent pieces of work run in parallel (batch's subjects, validate's
meshes and cases, a large surface's distances beside its volume mesh), with one discipline: one BLAS
thread each, Ctrl-C left to the parent (which stops them), the parent's size policy, no workers of
workers, and nothing left running after the job or after an interrupt.
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from .mesh.cost import allow_large_here, large_allowed

__all__ = ["worker_pool", "stop_workers", "results_as_done", "run_beside", "workers_available", "THREAD_VARIABLES"]

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
                    "NUMEXPR_NUM_THREADS")
"""Set to 1 in the workers' environment: N workers on N cores, not N × cores threads."""
_IN_WORKER = False
"""True in a worker process (:func:`_start_worker`): its work runs in it, without workers of its own."""


def _start_worker(allow_large: bool) -> None:
    """A worker's start, before it imports numpy: one BLAS thread, Ctrl-C left to the parent (which stops
    it; a terminal sends it to all), the parent's size policy (:mod:`..mesh.cost`).

    The threads are set here, in the worker: the pool starts its processes at the first task, after any
    change to the parent's environment around the pool's construction would have been undone.
    """
    import signal

    global _IN_WORKER
    _IN_WORKER = True
    os.environ.update({k: "1" for k in THREAD_VARIABLES})
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    allow_large_here(allow_large)


def worker_pool(jobs: int):
    """A ProcessPoolExecutor of ``jobs`` workers.

    Linux: a fork server, started clean (no threads: forking a process after fTetWild has run could
    deadlock); the workers import what they need in parallel. Elsewhere: spawn.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_worker, initargs=(large_allowed(),))


def stop_workers(pool) -> None:
    """Cancel what has not started, end the workers (terminate, then kill after 5 s), wait for them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.terminate()
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.join(5)
            if process.is_alive():
                process.kill()
                process.join(5)


def results_as_done(function: Callable, argument_lists: Iterable[tuple], jobs: int,
                    lost: Callable[[int], object]) -> Iterator[tuple[int, object]]:
    """``(k, function(*argument_lists[k]))`` as each finishes, in ``jobs`` worker processes.

    A worker killed from outside (out of memory) breaks the pool: every piece without a result is then
    given ``lost(k)`` and the rest of the job goes on. On Ctrl-C or SIGTERM the workers are stopped at
    once and the interrupt goes on up.
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = worker_pool(jobs)
    try:
        futures = {pool.submit(function, *arguments): k for k, arguments in enumerate(argument_lists)}
        reported = set()
        for future in as_completed(futures):
            try:
                result = future.result()
            except BrokenProcessPool:
                for other, k in futures.items():
                    if other not in reported:
                        done = other.done() and not other.cancelled() and other.exception() is None
                        yield k, other.result() if done else lost(k)
                break
            reported.add(future)
            yield futures[future], result
    except BaseException:  # Ctrl-C, SIGTERM (or the caller stopped listening): stop the workers now
        stop_workers(pool)
        raise
    pool.shutdown()


def workers_available() -> bool:
    """Whether this process may start a worker for a piece of its own work: not in a worker already (the
    cores are taken), and the package importable by its own name, which a worker process needs (inside
    Blender it is ``bl_ext.<repository>.rv_parcellation``, importable only in Blender)."""
    return not _IN_WORKER and __name__.split(".")[0] == "rv_parcellation"


def run_beside(function: Callable, arguments: tuple, here: Callable[[], object]) -> tuple[object, object]:
    """``(function(*arguments), here())``: ``function`` in a fresh interpreter while ``here()`` runs in this one.

    A child process of its own, not a multiprocessing worker: those import the caller's main script again
    (a script without ``if __name__ == "__main__"`` would run twice), and this runs from any caller.
    ``function`` must be importable by name; its arguments and result go through pickle, in files (a pipe
    fed by a thread stalled while ``here`` held the GIL in fTetWild, and the child with it). Its errors
    are raised here as they were raised there (after ``here`` is done). If the child cannot start or dies
    (out of memory, killed) only the parallelism is lost: ``function`` then runs here. Ctrl-C, SIGTERM
    or an error of ``here`` end the child at once.
    """
    import pickle
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rvparc_child_") as folder:
        work, answer = Path(folder) / "work.pickle", Path(folder) / "answer.pickle"
        work.write_bytes(pickle.dumps((function, arguments, large_allowed()), protocol=pickle.HIGHEST_PROTOCOL))
        env = dict(os.environ, **{k: "1" for k in THREAD_VARIABLES})
        try:
            child = subprocess.Popen([sys.executable, "-c", _CHILD, str(work), str(answer), _package_folder()],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     env=env)
        except OSError:  # no interpreter to start (an embedding without sys.executable): one after the other
            return function(*arguments), here()
        try:
            mine = here()
            child.wait()
        except BaseException:
            child.kill()
            child.wait()
            raise
        try:
            status, value = pickle.loads(answer.read_bytes()) if child.returncode == 0 else (None, None)
        except Exception:  # noqa: BLE001 (a missing or truncated answer: the child's work is redone here)
            status = None
    if status == "error":
        raise value
    return (value if status == "done" else function(*arguments)), mine


_CHILD = "import sys; from rv_parcellation.core.workers import _child_main; _child_main(*sys.argv[1:])"
"""What :func:`run_beside`'s child runs: ``python -c _CHILD WORK ANSWER PACKAGE``."""


def _package_folder() -> str:
    """The folder of the rv_parcellation package this process runs."""
    return str(Path(__file__).resolve().parents[1])


def _child_main(work: str, answer: str, package: str) -> None:
    """In :func:`run_beside`'s child: read (function, arguments, size policy) from ``work``, run it as a
    worker does (:func:`_start_worker`), write ('done', result) or ('error', exception) to ``answer``.
    A child that imported another copy of the package than its parent's answers nothing (the parent then
    does the work itself, with its own code)."""
    import pickle

    if _package_folder() != package:
        raise SystemExit(3)
    function, arguments, allow_large = pickle.loads(Path(work).read_bytes())
    _start_worker(allow_large)
    try:
        outcome = ("done", function(*arguments))
    except Exception as error:  # noqa: BLE001 (handed to the parent, which raises it)
        outcome = ("error", error)
    try:
        data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 (an error that does not pickle: its words)
        data = pickle.dumps(("error", RuntimeError(repr(outcome[1]))))
    Path(answer).write_bytes(data)
