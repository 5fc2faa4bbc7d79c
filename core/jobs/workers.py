"""Local worker processes for the jobs that run independent pieces in parallel (batch's subjects, validate's
meshes), with one discipline: one BLAS thread each, Ctrl-C left to the parent (which stops them), the
parent's size policy, and nothing left running after the job or after an interrupt.
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterable, Iterator

from ..mesh.cost import allow_large_here, large_allowed

__all__ = ["worker_pool", "stop_workers", "results_as_done", "THREAD_VARIABLES"]

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
                    "NUMEXPR_NUM_THREADS")
"""Set to 1 in the workers' environment: N workers on N cores, not N × cores threads."""


def _start_worker(allow_large: bool) -> None:
    """A worker's start, before it imports numpy: one BLAS thread, Ctrl-C left to the parent (which stops
    it; a terminal sends it to all), the parent's size policy (:mod:`..mesh.cost`).

    The threads are set here, in the worker: the pool starts its processes at the first task, after any
    change to the parent's environment around the pool's construction would have been undone.
    """
    import signal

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
