"""Long work that behaves: core runs in a worker thread, the operator stays modal, Esc cancels.

An operator with long work (Cycle, Remodel) mixes in :class:`LongOperator` and splits its work in three:

1. ``prepare(context)`` (main thread) reads from Blender everything the work needs (arrays, names,
   options) and returns a :class:`LongWork`;
2. ``work.compute(progress)`` runs core only, no ``bpy``: in a worker thread when the operator was invoked
   from the interface, in place when a script runs it (``execute``; ``blender --background``);
3. ``work.apply(context, outcome)`` (main thread) writes the outcome into Blender and reports.

Blender's data is touched only in 1 and 3, so a cancelled or failed run leaves the scene as it was. The
progress callback is core's (:data:`core.progress.Progress`: the lines ``rvparc`` prints). :class:`Job`
counts them for the status bar's progress bar and raises :class:`core.progress.Cancelled` at the next
line once Esc was pressed (a Cycle stops within one frame).
"""
from __future__ import annotations

import contextlib
import contextvars
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import bpy

from .running import report_error, run_reported, size_policy_of_preferences, ui

POLL_S = 0.2
"""How often the modal operator looks at its job (seconds)."""
RUNNING: dict[str, Job] = {}
"""The job running per object name (an object runs one long job at a time; :func:`busy`)."""


@dataclass(frozen=True)
class LongWork:
    """Long work split for a worker thread.

    Attributes
    ----------
    label : str
        What the status bar says ('Cycle of RV').
    compute : callable
        ``compute(progress) -> outcome``: core only, no ``bpy`` (it runs in a worker thread).
    apply : callable
        ``apply(context, outcome)``: writes the outcome into Blender and reports (main thread).
    steps : int or None
        The progress lines ``compute`` tells in all (a frame counter); None: unknown (a spinner).
    owner : str
        The object it works on (:data:`RUNNING`).
    """

    label: str
    compute: Callable[[Callable[[str], None]], Any]
    apply: Callable[[Any, Any], None]
    steps: int | None
    owner: str


class Job:
    """``work.compute`` in a worker thread; progress counted, a cancel request honoured at the next step."""

    def __init__(self, work: LongWork, policy=None) -> None:
        """``policy``: a context manager the work runs in (:func:`.running.size_policy_of_preferences`,
        made on the main thread, which reads Blender's preferences); None: none."""
        self.work, self.told, self.line, self.outcome, self.error = work, 0, "", None, None
        self.started, self._policy = time.perf_counter(), policy or contextlib.nullcontext()
        self._cancel, self._done = threading.Event(), threading.Event()
        context = contextvars.copy_context()  # the worker sees the caller's context variables
        self._thread = threading.Thread(target=context.run, args=(self._run,), name=f"rv_parcellation {work.label}",
                                        daemon=True)

    def start(self) -> Job:
        """Start the worker thread; this job."""
        RUNNING[self.work.owner] = self
        self._thread.start()
        return self

    def tell(self, line: str) -> None:
        """core's progress callback: count the line, keep it for the status bar; stop if cancelled."""
        from ..core.progress import Cancelled

        if self._cancel.is_set():
            raise Cancelled(f"{self.work.label} cancelled")
        self.told, self.line = self.told + 1, line

    def _run(self) -> None:
        from ..core.progress import Cancelled

        try:
            with self._policy:
                self.outcome = self.work.compute(self.tell)
            if self._cancel.is_set():  # Esc after the last step: still cancelled, nothing is written
                raise Cancelled(f"{self.work.label} cancelled")
        except BaseException as error:  # handed to the main thread, which reports it  # noqa: BLE001
            self.error = error
        finally:
            self._done.set()

    def cancel(self) -> None:
        """Ask the work to stop at its next progress line."""
        self._cancel.set()

    @property
    def cancelling(self) -> bool:
        return self._cancel.is_set()

    @property
    def finished(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for the worker; whether it has finished."""
        return self._done.wait(timeout_s)

    @property
    def fraction(self) -> float:
        """How far it got (0..1; with unknown steps, a fraction that keeps moving)."""
        if self.work.steps:
            return min(self.told / self.work.steps, 1.0)
        return (time.perf_counter() - self.started) % 4.0 / 4.0

    def status(self) -> str:
        """The status bar's text: what, how far, the last line, how to cancel."""
        count = (ui("{k} of {n}", k=self.told, n=self.work.steps) if self.work.steps
                 else ui("step {k}", k=self.told))
        how = ui("cancelling…") if self.cancelling else ui("Esc to cancel")
        return f"{self.work.label}: {count} ({time.perf_counter() - self.started:.0f} s) {self.line}  [{how}]"

    def result(self):
        """The outcome; raises what the work raised (after :meth:`wait`)."""
        RUNNING.pop(self.work.owner, None)
        if self.error is not None:
            raise self.error
        return self.outcome


def busy(obj) -> bool:
    """Whether a long job started on ``obj`` has not been concluded yet (its operators' poll refuses a
    second one)."""
    return getattr(obj, "name", None) in RUNNING


def not_busy(cls, context) -> bool:
    """An operator's poll: no long job runs on the active object (else say so)."""
    if busy(context.active_object):
        cls.poll_message_set("rv_parcellation is still working on this object (Esc in the viewport cancels it)")
        return False
    return True


def unchanged_object(name: str, n_vertices: int, what: str):
    """The object ``name`` the long work read, to write its outcome on.

    Raises
    ------
    RVParcellationError
        It was deleted, renamed or its mesh changed while the work ran (nothing is written).
    """
    from ..core.errors import RVParcellationError

    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "MESH" or len(obj.data.vertices) != n_vertices:
        raise RVParcellationError(f"'{name}' was deleted, renamed or its mesh changed while {what} ran: nothing "
                                  f"was written; run {what} again")
    return obj


def _status_bar(context, job: Job | None) -> None:
    """Show ``job``'s progress bar and text in the status bar (None: give the status bar back)."""
    workspace = getattr(context, "workspace", None)
    if workspace is None:
        return
    if job is None:
        workspace.status_text_set(None)
        return

    def draw(header, _context) -> None:
        row = header.layout.row()
        row.progress(factor=job.fraction, type="BAR" if job.work.steps else "RING", text=job.status())

    workspace.status_text_set(draw)


class LongOperator:
    """Mix-in for an operator whose work is long: ``prepare(context) -> LongWork``.

    From the interface (``invoke`` with a window) it runs modal: the work in a worker thread, a progress
    bar and frame counter in the status bar, Esc to cancel (the scene stays as it was). From a script
    (``execute``) it runs in place, with the same results.
    """

    def prepare(self, context) -> LongWork:  # pragma: no cover - every operator defines it
        raise NotImplementedError

    def execute(self, context):
        if getattr(self, "_interactive", False) and context.window is not None:
            return self.start(context)

        def work() -> None:
            long_work = self.prepare(context)
            long_work.apply(context, long_work.compute(_print_line))
        return run_reported(self, work)

    def invoke(self, context, event):
        self._interactive = True
        return self.execute(context)

    def start(self, context):
        """Prepare on this thread, start the job and the timer; RUNNING_MODAL (or CANCELLED: reported)."""
        holder = {}
        if run_reported(self, lambda: holder.setdefault("work", self.prepare(context))) != {"FINISHED"}:
            return {"CANCELLED"}
        self._job = Job(holder["work"], size_policy_of_preferences()).start()
        self._timer = None
        if context.window is not None:  # (without a window, as in a headless test, the caller sends the events)
            self._timer = context.window_manager.event_timer_add(POLL_S, window=context.window)
            context.window_manager.modal_handler_add(self)
        _status_bar(context, self._job)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()
        if event.type == "ESC" or event.type == "TIMER":
            if not job.finished:
                _status_bar(context, job)
                return {"RUNNING_MODAL"}
            return self.conclude(context)
        return {"PASS_THROUGH"}  # the interface stays usable while the work runs

    def cancel(self, context) -> None:
        """Blender ends the operator (a file is loaded, the window closes): stop the work, write nothing."""
        self._job.cancel()
        self._end(context)
        RUNNING.pop(self._job.work.owner, None)

    def _end(self, context) -> None:
        """Take the timer away and give the status bar back."""
        if getattr(self, "_timer", None) is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        _status_bar(context, None)

    def conclude(self, context):
        """The job has finished: apply its outcome, or report why not (cancelled: nothing changed)."""
        from ..core.progress import Cancelled

        self._end(context)
        job = self._job
        try:
            outcome = job.result()
        except Cancelled:
            self.report({"WARNING"}, ui("{what} cancelled: nothing was changed", what=job.work.label))
            return {"CANCELLED"}
        except Exception as error:  # noqa: BLE001 (classified by report_error: the user's or a bug)
            report_error(self, error)
            return {"CANCELLED"}
        return run_reported(self, lambda: job.work.apply(context, outcome))


def _print_line(line: str) -> None:
    """Progress of work run in place (a script, ``blender --background``): the system console."""
    print(f"rv_parcellation: {line}", flush=True)
