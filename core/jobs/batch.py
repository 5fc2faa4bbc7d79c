"""Cohorts: the whole-beat job for every subject of a manifest or folder, resumable and parallel.

Each subject runs :func:`.cycle_job.run_cycle` into ``OUT/subjects/<subject>/`` (the files ``rvparc
cycle`` writes), atomically: its folder is complete or absent. A hash of the subject's input files,
landmarks and options is recorded in its ``result.json``; a later run skips the subjects whose hash is
unchanged (``force`` redoes them), so a run killed halfway finishes the rest when started again. A
subject that fails gets one error row with its one-line message; the others go on. The cohort tables
(``cohort_volumes.csv``: one row per subject and frame; ``cohort_summary.csv``: per subject ED, ES,
regional and total EDV, ESV and EF, or the error) and the plot (``cohort_ef.png``) are rebuilt from the
subjects' folders at the end.

Subjects run in local worker processes (``jobs``), each limited to one BLAS and one fTetWild thread, or
on a Dask distributed cluster (``dask_address``); the task is the same function either way.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import re
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .. import __version__ as TOOL_VERSION
from ..errors import OptionError, OutputError, RVParcellationError, listed, quoted
from ..io import READERS
from ..outputs.folder_lock import FolderLock, sweep
from ..outputs.output_folder import MANIFEST, OutputFolder, previous_outputs
from ..parcellation.clipping import REGIONS
from ..parcellation.tetrahedralise import BEAT_MESH, MeshSettings
from ..progress import Progress, teller
from ..workers import results_as_done

__all__ = ["SubjectTask", "TaskOutcome", "BatchResult", "read_manifest", "tasks_from_folder", "task_hash",
           "run_task", "run_batch", "check_cohort_folder", "COHORT_OUTPUTS"]

MANIFEST_COLUMNS = ("subject", "input", "landmarks", "ed", "es")
TOMTEC_KEYS = ("edv_ml", "esv_ml", "ef_percent")
"""TomTec's own figures, from a TomTec OBJ export's report, as ``tomtec_*`` columns of the cohort summary."""
COHORT_OUTPUTS = ["cohort_volumes.csv", "cohort_summary.csv", "cohort_ef.png", "batch.json"]
SUBJECTS = "subjects"


@dataclass(frozen=True)
class SubjectTask:
    """One subject of a cohort.

    Attributes
    ----------
    subject : str
        Its name (also its output folder's name).
    inputs : tuple of str
        A TomTec zip, a folder of frames, a glob pattern or frame files.
    landmarks : str
        'auto', a preset name or a landmarks JSON file.
    ed, es : int or None
        Frame positions, when given.
    """

    subject: str
    inputs: tuple[str, ...]
    landmarks: str = "auto"
    ed: int | None = None
    es: int | None = None


@dataclass(frozen=True)
class TaskOutcome:
    """What became of one subject: status 'done', 'skipped' (unchanged since a finished run) or 'failed'."""

    subject: str
    status: str
    message: str = ""
    seconds: float = 0.0


@dataclass(frozen=True)
class BatchResult:
    """The outcome of every subject and the cohort files written."""

    outcomes: list[TaskOutcome]
    files: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if o.status == "failed"]


def _safe_name(name: str) -> str:
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return cleaned[:100] or "subject"


def _optional_int(value: str, column: str, line: int, source: str) -> int | None:
    value = (value or "").strip()
    if not value:
        return None
    if not re.fullmatch(r"\d{1,9}", value):
        raise OptionError(f"{source} line {line}: {column} is {quoted(value)}; give a frame number from 0, or leave "
                          "it empty")
    return int(value)


def manifest_rows(path: Path, required: tuple[str, ...], optional: str) -> list[tuple[int, dict]]:
    """(line number, {column: stripped text}) of each row of a CSV manifest (lower-case column names).

    Raises
    ------
    OptionError
        Not UTF-8, no rows, a row with more fields than the header, or a required column missing (the
        message lists ``required`` and ``optional``).
    """
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise OptionError(f"manifest {path} is not UTF-8 text: save it as a UTF-8 CSV") from None
    reader = csv.DictReader(text.splitlines())
    rows = list(reader)
    header = [(h or "").strip().lower() for h in (reader.fieldnames or [])]
    if not rows or any(column not in header for column in required):
        raise OptionError(f"manifest {Path(path).name} needs a header with the columns {' and '.join(required)} (and "
                          f"optionally {optional}) and one row per line")
    for line, raw in enumerate(rows, 2):
        if None in raw:  # csv puts the cells beyond the header under None
            raise OptionError(f"{Path(path).name} line {line} has {len(header) + len(raw[None])} fields but the header "
                              f"has {len(header)}: quote a value that holds a comma, or remove the extra ones")
    return [(line, {(k or "").strip().lower(): (v or "").strip() for k, v in raw.items()})
            for line, raw in enumerate(rows, 2)]


def read_manifest(path) -> list[SubjectTask]:
    """Subjects from a CSV manifest with columns subject, input, landmarks, ed, es (the last three optional).

    ``input`` is a TomTec zip, a folder of frame files, a glob pattern, or several files separated by
    ``;``; relative paths are relative to the manifest's folder. Empty ``landmarks`` means 'auto'.

    Raises
    ------
    OptionError
        A missing column, an empty or repeated subject, a bad frame number (with its line).
    """
    path = Path(path)
    tasks, seen = [], set()
    for line, row in manifest_rows(path, ("subject", "input"), "landmarks, ed, es"):
        subject = row.get("subject", "")
        if not subject or not row.get("input"):
            raise OptionError(f"{path.name} line {line}: subject and input must not be empty")
        if subject in seen:
            raise OptionError(f"{path.name} line {line}: subject {quoted(subject)} appears twice")
        seen.add(subject)
        inputs = tuple(str((path.parent / p.strip()) if not Path(p.strip()).is_absolute() else Path(p.strip()))
                       for p in row["input"].split(";") if p.strip())
        landmarks = row.get("landmarks") or "auto"
        if landmarks.lower().endswith(".json") and not Path(landmarks).is_absolute():
            landmarks = str(path.parent / landmarks)
        tasks.append(SubjectTask(subject, inputs, landmarks, _optional_int(row.get("ed", ""), "ed", line, path.name),
                                 _optional_int(row.get("es", ""), "es", line, path.name)))
    return tasks


def tasks_from_folder(folder, landmarks: str = "auto") -> list[SubjectTask]:
    """One subject per TomTec zip and per sub-folder (of frame files) of ``folder``, in natural order."""
    from ..inputs.sequence import natural_key

    folder = Path(folder)
    entries = sorted(folder.iterdir(), key=lambda p: natural_key(p.name))
    tasks = [SubjectTask(p.name.split(".")[0], (str(p),), landmarks) for p in entries
             if (p.is_file() and p.name.lower().endswith(".zip")) or
             (p.is_dir() and not p.name.startswith(".") and any(q.suffix.lower() in READERS for q in p.iterdir()))]
    if not tasks:
        raise OptionError(f"folder {folder} holds no subjects: a subject is a TomTec *.UCD.data.zip or a sub-folder "
                          "of frame files")
    return tasks


def _input_files(task: SubjectTask) -> list[Path]:
    from ..inputs.sequence import _frame_files

    if len(task.inputs) == 1 and task.inputs[0].lower().endswith(".zip"):
        return [Path(task.inputs[0])]
    return _frame_files(list(task.inputs))[0]


def task_hash(task: SubjectTask, settings: MeshSettings) -> str:
    """SHA-256 of everything a subject's results depend on: its input files' names and bytes, its landmarks
    (a file's bytes), frames, the mesh settings and the tool's version."""
    digest = hashlib.sha256(json.dumps([TOOL_VERSION, asdict(task), asdict(replace(settings, threads=0))],
                                       sort_keys=True).encode())
    files = _input_files(task) + ([Path(task.landmarks)] if task.landmarks.lower().endswith(".json") else [])
    for path in files:
        digest.update(path.name.encode() + b"\0")
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def _previous_hash(folder: Path) -> str | None:
    try:
        return json.loads((folder / "result.json").read_text(encoding="utf-8")).get("input_hash")
    except (OSError, ValueError, AttributeError):
        return None


def run_task(task: SubjectTask, out_root, settings: MeshSettings = BEAT_MESH, force: bool = False) -> TaskOutcome:
    """Run one subject into ``out_root/subjects/<subject>/`` (never raises for a subject's problem).

    Returns
    -------
    TaskOutcome
        'skipped' when the folder holds results of the same inputs and options (unless ``force``),
        'done', or 'failed' with a one-line message (a bug says so).
    """
    from .cycle_job import CYCLE_OUTPUTS, run_cycle

    start = time.perf_counter()
    folder = Path(out_root) / SUBJECTS / _safe_name(task.subject)
    try:
        digest = task_hash(task, settings)
        if not force and _previous_hash(folder) == digest:
            return TaskOutcome(task.subject, "skipped", "unchanged since the last run", 0.0)
        with OutputFolder(folder, CYCLE_OUTPUTS, overwrite=True, root=out_root) as output:
            inputs = list(task.inputs) if len(task.inputs) > 1 else task.inputs[0]
            run_cycle(inputs, output.staging, task.landmarks, task.ed, task.es, settings,
                      extra={"subject": task.subject, "input_hash": digest, "inputs": list(task.inputs)})
            output.commit()
        return TaskOutcome(task.subject, "done", "", time.perf_counter() - start)
    except RVParcellationError as error:
        return TaskOutcome(task.subject, "failed", " ".join(str(error).split()), time.perf_counter() - start)
    except OSError as error:
        where = f"{error.filename}: " if error.filename else ""
        return TaskOutcome(task.subject, "failed", f"{where}{error.strerror or error}", time.perf_counter() - start)
    except Exception as error:  # a bug in rv-parcellation: this subject fails, the cohort goes on  # noqa: BLE001
        log = Path(out_root) / "errors" / f"{_safe_name(task.subject)}.log"
        with contextlib.suppress(OSError):
            _replace_file(log, "".join(traceback.format_exception(error)))
        return TaskOutcome(task.subject, "failed", f"internal error (a bug in rv-parcellation; please report it): "
                           f"{type(error).__name__}: {' '.join(str(error).split())}; traceback in {log}",
                           time.perf_counter() - start)


def _run_local(tasks, out, settings, force, jobs, done: Callable[[TaskOutcome], None]) -> None:
    if jobs <= 1:
        for task in tasks:
            done(run_task(task, out, settings, force))
        return
    ordered = _largest_first(tasks)
    arguments = [(task, str(out), settings, force) for task in ordered]
    for _, outcome in results_as_done(run_task, arguments, jobs, lambda k: _lost(ordered[k])):
        done(outcome)


def _largest_first(tasks: list[SubjectTask]) -> list[SubjectTask]:
    """The order parallel workers take subjects in: the largest inputs first, so that the last to start are
    the quickest and no worker waits long at the end for another's (8 phantom subjects of 1.9-4.7 s left
    one idle 1.6 s). The tables keep the manifest's order."""
    return sorted(tasks, key=_input_bytes, reverse=True)


def _input_bytes(task: SubjectTask) -> int:
    """The size of a subject's input files (bytes; :func:`_input_files`, as its hash reads them): its work,
    roughly. 0 where they cannot be found or read (its own error comes when it runs)."""
    try:
        return sum(path.stat().st_size for path in _input_files(task))
    except (RVParcellationError, OSError):
        return 0


def _lost(task: SubjectTask) -> TaskOutcome:
    """A subject whose worker was killed (out of memory, kill -9) before it finished."""
    return TaskOutcome(task.subject, "failed", "its worker process ended abruptly (killed, or out of memory): run the "
                       "batch again to retry it, with fewer --jobs if memory is short")


def _run_dask(tasks, out, settings, force, address: str, done: Callable[[TaskOutcome], None]) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise OptionError('--dask needs Dask distributed: pip install "rv-parcellation[dask]"') from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as error:  # ValueError: an address that is not one
        raise OptionError(f"cannot reach the Dask scheduler at {address} ({error}): start it (dask scheduler) and its "
                          "workers (dask worker ADDRESS), or check the address") from None
    with client:
        futures = client.map(run_task, _largest_first(tasks), out_root=str(Path(out).resolve()), settings=settings,
                             force=force, pure=False)
        try:
            for future in as_completed(futures):
                done(future.result())
        except BaseException:  # Ctrl-C, SIGTERM: nothing more is started on the cluster
            client.cancel(futures)
            raise


def run_batch(tasks: Iterable[SubjectTask], out, jobs: int = 1, dask_address: str | None = None, force: bool = False,
              settings: MeshSettings = BEAT_MESH, progress: Callable[[TaskOutcome, int, int], None] | None = None,
              say: Progress | None = None) -> BatchResult:
    """Run every subject (see the module docstring) and write the cohort tables and plot.

    Parameters
    ----------
    tasks : iterable of SubjectTask
        The subjects (:func:`read_manifest`, :func:`tasks_from_folder`).
    out : Path
        The cohort's output folder (made if needed).
    jobs : int
        Local worker processes (1: in this process).
    dask_address : str, optional
        A Dask scheduler (``tcp://host:port``) to run the subjects on instead.
    force : bool
        Redo subjects whose results are up to date.
    settings : MeshSettings
        How each ED frame is meshed; in parallel runs fTetWild gets one thread per subject.
    progress : callable, optional
        ``progress(outcome, finished, total)`` as each subject ends.
    say : callable, optional
        Told, one line each, what dead runs left in ``out`` and were removed.

    Returns
    -------
    BatchResult

    Raises
    ------
    OutputError
        Another batch is writing ``out``, or ``out`` holds the results of another command (its
        ``result.json``), which the batch would mix its tables with.

    Examples
    --------
    >>> import tempfile
    >>> from rv_parcellation.core.inputs.phantom import write_phantom_beat
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 3)          # frame_00.obj ... frame_02.obj
    >>> import json
    >>> landmarks = folder / "landmarks.json"
    >>> names = ("apex", "tricuspid", "pulmonary")
    >>> _ = landmarks.write_text(json.dumps({k: getattr(p.landmarks, k).tolist() for k in names}))
    >>> result = run_batch([SubjectTask("s1", (str(folder),), landmarks=str(landmarks))], folder / "cohort")
    >>> [(o.subject, o.status) for o in result.outcomes]
    [('s1', 'done')]
    >>> sorted(f.name for f in result.files)
    ['batch.json', 'cohort_ef.png', 'cohort_summary.csv', 'cohort_volumes.csv']
    >>> tmp.cleanup()
    """
    tasks, say = list(tasks), teller(say)
    names = [_safe_name(t.subject) for t in tasks]
    if len(set(names)) != len(names):
        raise OptionError("two subjects have the same name (after making them safe as folder names): rename one")
    out = Path(out)
    check_cohort_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out) as lock:  # one batch at a time in a cohort folder
        removed = _sweep_subjects(out)
        if removed:
            lock.notices.append(f"removed {len(removed)} staging folder(s) and lock(s) left by runs that ended "
                                f"without finishing ({quoted(removed[0])}{' ...' if len(removed) > 1 else ''})")
        for line in lock.notices:
            say(f"{out}: {line}")
        try:
            return _run_batch(tasks, out, jobs, dask_address, force, settings, progress)
        except KeyboardInterrupt:
            _sweep_subjects(out)  # what the stopped workers were writing
            raise


def check_cohort_folder(out) -> None:
    """OutputError when ``out`` holds another command's results (``parcellate``, ``cycle`` ... write a
    ``result.json``; a batch writes ``batch.json`` and its subjects' folders); :func:`run_batch` checks it
    first, and a caller may before anything is shown."""
    out = Path(out)
    if os.path.lexists(out / MANIFEST):
        others = previous_outputs(out)
        raise OutputError(f"{out} holds the results of another command ({listed(others or [MANIFEST])}), not of a "
                          "batch: choose another --out for the cohort")


def _sweep_subjects(out: Path) -> list[str]:
    """What dead runs left in the subjects' folders (this process holds the cohort folder)."""
    subjects = out / SUBJECTS
    if not subjects.is_dir() or subjects.is_symlink():
        return []
    removed = sweep(subjects)
    for entry in os.scandir(subjects):
        if entry.is_dir(follow_symlinks=False):
            removed += sweep(Path(entry.path))
    return removed


def _run_batch(tasks, out: Path, jobs, dask_address, force, settings, progress) -> BatchResult:
    if jobs > 1 or dask_address:
        settings = replace(settings, threads=1)
    outcomes: dict[str, TaskOutcome] = {}

    def done(outcome: TaskOutcome) -> None:
        outcomes[outcome.subject] = outcome
        if progress:
            progress(outcome, len(outcomes), len(tasks))

    if dask_address:
        _run_dask(tasks, out, settings, force, dask_address, done)
    else:
        _run_local(tasks, out, settings, force, jobs, done)
    ordered = [outcomes[t.subject] for t in tasks]
    return BatchResult(ordered, write_cohort_tables(out, tasks, ordered))


def _replace_file(path: Path, text: str) -> None:
    """Write ``path`` by a new file renamed over it (a link there is replaced, never written through)."""
    if path.parent.is_symlink():
        raise OSError(f"{path.parent} is a link")
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(handle, "w", encoding="utf-8") as file:
        file.write(text)
    os.replace(name, path)


def _subject_document(out: Path, task: SubjectTask, outcome: TaskOutcome) -> dict | TaskOutcome:
    """A done (or skipped) subject's result.json; the failed outcome otherwise."""
    if outcome.status == "failed":
        return outcome
    try:
        return json.loads((out / SUBJECTS / _safe_name(task.subject) / "result.json").read_text())
    except (OSError, ValueError):
        return TaskOutcome(task.subject, "failed", "its result.json is missing or unreadable")


def _summary_row(subject: str, status: str, document: dict) -> dict:
    """One subject's row of cohort_summary.csv from its result.json."""
    from .cycle_job import PEAK_COLUMNS

    ed, es = document["frames"][document["ed_frame"]], document["frames"][document["es_frame"]]
    ef = document["ejection_fraction_percent"]
    row = {"subject": subject, "status": status, "error": "", "ed_frame": document["ed_frame"],
           "es_frame": document["es_frame"]}
    for region in (*REGIONS, "total"):
        row[f"{region}_edv_ml"], row[f"{region}_esv_ml"] = ed[f"{region}_ml"], es[f"{region}_ml"]
        row[f"{region}_ef_percent"] = ef[region]
    peaks = (document.get("strain") or {}).get("peaks", {})
    for component, region in PEAK_COLUMNS:
        peak = (peaks.get(component) or {}).get(region)
        row[f"peak_{component}_strain_{region}"] = peak["value"] if peak else None
    tomtec = (document.get("tomtec_report") or {}).get("tomtec") or {}
    row.update({f"tomtec_{k}": tomtec.get(k) for k in TOMTEC_KEYS})
    row["max_error_percent"] = max((100 * f[f"{r}_error_ml"] / f[f"{r}_ml"] for f in document["frames"]
                                    for r in REGIONS if f.get(f"{r}_error_ml") is not None), default=None)
    row["warnings"] = " | ".join(document.get("warnings", []))
    return row


def write_cohort_tables(out: Path, tasks: list[SubjectTask], outcomes: list[TaskOutcome]) -> list[Path]:
    """cohort_volumes.csv, cohort_summary.csv, cohort_ef.png and batch.json from the subjects' folders."""
    from ..outputs.plots import plot_cohort_ef
    from .cycle_job import CYCLE_COLUMNS, PEAK_COLUMNS

    volume_rows, summary_rows, ef_rows = [], [], []
    for task, outcome in zip(tasks, outcomes):
        document = _subject_document(out, task, outcome)
        if isinstance(document, TaskOutcome):  # failed, or its result.json cannot be read
            summary_rows.append({"subject": task.subject, "status": "failed", "error": document.message})
            continue
        volume_rows += [{"subject": task.subject, **row} for row in document["frames"]]
        summary_rows.append(_summary_row(task.subject, outcome.status, document))
        ef = document["ejection_fraction_percent"]
        ef_rows.append((task.subject, [ef[r] for r in (*REGIONS, "total")]))
    volume_columns = ["subject", *CYCLE_COLUMNS]
    summary_columns = ["subject", "status", "error", "ed_frame", "es_frame",
                       *(f"{r}_{k}" for r in (*REGIONS, "total") for k in ("edv_ml", "esv_ml", "ef_percent")),
                       *(f"peak_{c}_strain_{r}" for c, r in PEAK_COLUMNS), "max_error_percent",
                       *(f"tomtec_{k}" for k in TOMTEC_KEYS), "warnings"]

    def table(rows, columns):
        def write(path: Path) -> None:
            with open(path, "w", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
        return write

    plotted = ["cohort_ef.png"] if ef_rows else []
    names = ["cohort_volumes.csv", "cohort_summary.csv", *plotted, "batch.json"]
    record = {"subjects": [asdict(o) for o in outcomes], "tool_version": TOOL_VERSION, "files": names}
    # links in the cohort folder are replaced, not followed; only a batch's own files are replaced or removed
    with OutputFolder(out, names, overwrite=True, manifest="batch.json") as folder:
        table(volume_rows, volume_columns)(folder.path("cohort_volumes.csv"))
        table(summary_rows, summary_columns)(folder.path("cohort_summary.csv"))
        if plotted:
            subjects, ef_values = zip(*ef_rows)
            plot_cohort_ef(folder.path("cohort_ef.png"), list(subjects), ef_values)
        folder.path("batch.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
        return folder.commit()
