"""What ``rvparc remodel`` and ``rvparc validate`` run: files in, remodelled surfaces and tables out.

``remodel`` writes the remodelled surface in the input's format with the input's own vertex order and
faces (a repaired input is carried back: merged seam vertices move together, cap centres are left out,
vertices the repair dropped keep their place; a TomTec zip gives its ED frame as UCD),
``remodelled.vtk`` (the repaired, closed surface that was remodelled, with the imposed strain ε_ll, ε_cc
and the valve faces as cell data), and ``remodel.json``. ``validate`` runs the cases on one or more meshes
and writes ``validation.json``, ``validation.csv`` and ``validation.md`` (both of the paper's tables with
its published figures beside ours; with several meshes, their means).
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError
from ..inputs.subject import Subject, load_subject
from ..io import read_mesh, written_suffix
from ..mesh.repair import to_input_numbering
from ..outputs.results import json_finite, write_table
from ..parcellation.clipping import REGIONS
from ..progress import teller
from ..remodelling.cases import PAPER_CASES, RemodellingCase, available_cases, load_case
from ..remodelling.growth import RemodelResult, remodel
from ..remodelling.validation import CaseOutcome, validate_case, validate_cases, validation_reference

__all__ = ["REMODEL_OUTPUTS", "VALIDATION_OUTPUTS", "run_remodel", "run_validation", "validation_markdown",
           "select_cases"]

REMODEL_OUTPUTS = ["remodel.json", "remodelled.vtk"]
VALIDATION_OUTPUTS = ["validation.json", "validation.csv", "validation.md"]


@dataclass(frozen=True)
class RemodelJob:
    """A finished ``remodel``: the subject, the result and remodel.json's content."""

    subject: Subject
    result: RemodelResult
    document: dict
    surface_name: str
    surface: tuple[np.ndarray, np.ndarray]
    """(vertices (n_in, 3) mm, faces (m_in, 3)) written as ``surface_name``: the input's numbering."""


def _surface_name(mesh: Path) -> str:
    """The remodelled surface's file name: the input's stem and format (VTK for formats we do not write)."""
    return f"{mesh.name.split('.')[0]}_remodelled{written_suffix(mesh)}"  # the subject's name


def run_remodel(mesh, case: str | RemodellingCase, folder=None, landmarks="auto", target_ml: float | None = None,
                target_percent: float | None = None, method: str = "log",
                progress: Callable[[str], None] | None = None) -> RemodelJob:
    """Read a surface, remodel it by ``case`` (a preset name, a case file or a RemodellingCase), write the files.

    Returns
    -------
    RemodelJob

    Raises
    ------
    RVParcellationError
        Any problem with the input or the case, in one line.
    """
    say = teller(progress)
    case = case if isinstance(case, RemodellingCase) else load_case(case)
    subject = load_subject(mesh, landmarks=landmarks)
    for line in subject.report:
        say(f"{subject.name}: {line}")
    say(f"{subject.name}: remodelling by {case.name} ({case.kind} {case.direction}), {method} reconstruction")
    result = remodel(subject.ed_vertices_mm, subject.faces, subject.landmarks, case, subject.valve_faces,
                     target_ml=target_ml, target_percent=target_percent, method=method,
                     progress=lambda line: say(f"{subject.name}: {line}"))
    r = result.reconstruction
    document = {"subject": subject.name, "case": case.name, "kind": case.kind, "direction": case.direction,
                "landmark": case.landmark, "method": method if case.kind == "local" else "affine",
                "lambda": result.scale, "target_ml": result.target_ml,
                "volume_before_ml": result.volume_before_ml, "volume_after_ml": result.volume_after_ml,
                "iterations": result.iterations,
                "evaluations": [{"lambda": s, "volume_ml": v} for s, v in result.history],
                "reconstruction": None if r is None else {"energy": r.energy, "iterations": r.iterations,
                                                          "seconds": r.seconds},
                "max_imposed_strain": float(np.nanmax(np.abs(result.imposed))) if np.isfinite(result.imposed).any()
                else None, "max_valve_stretch": result.max_valve_stretch,
                "seconds": result.seconds, "report": subject.report,
                "files": REMODEL_OUTPUTS + [_surface_name(Path(mesh))]}
    job = RemodelJob(subject, result, json_finite(document), _surface_name(Path(mesh)),
                     _in_input_numbering(Path(mesh), subject, result.vertices_mm))
    if folder is not None:
        _write_remodel(Path(folder), job)
    return job


def _in_input_numbering(mesh: Path, subject: Subject, remodelled_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The remodelled surface on the input file's own vertices and faces (the repaired one for a TomTec
    zip, or when the repair changed nothing)."""
    if subject.repair is None or not subject.repair.changed:
        return remodelled_mm, subject.faces
    data = read_mesh(mesh)
    return to_input_numbering(remodelled_mm, subject.repair.vertex_map, fill=data.vertices_mm), data.faces


def _write_remodel(folder: Path, job: RemodelJob) -> None:
    from .. import io

    v, f = job.result.vertices_mm, job.subject.faces
    (folder / "remodel.json").write_text(json.dumps(job.document, indent=1, allow_nan=False) + "\n")
    imposed = job.result.imposed
    along_l = job.result.case.direction in ("longitudinal", "scaling")
    along_c = job.result.case.direction in ("circumferential", "scaling")
    cell = {"imposed_longitudinal": np.where(np.isfinite(imposed), imposed if along_l else 0.0, np.nan),
            "imposed_circumferential": np.where(np.isfinite(imposed), imposed if along_c else 0.0, np.nan),
            "valve": job.subject.valve_faces}
    io.write_vtk_polydata(folder / "remodelled.vtk", v, f, cell_data=cell)
    io.write_surface(folder / job.surface_name, *job.surface)


def select_cases(names: str) -> list[RemodellingCase]:
    """'all' (the paper's nine), or comma-separated preset names or case files."""
    chosen = list(PAPER_CASES) if names == "all" else [n.strip() for n in names.split(",") if n.strip()]
    if not chosen:
        raise OptionError(f"--cases {names!r}: give 'all' or preset names ({', '.join(available_cases())})")
    return [load_case(n) for n in chosen]


@dataclass(frozen=True)
class ValidationJob:
    """A finished ``rvparc validate``.

    Attributes
    ----------
    document : dict
        validation.json's content: ``{"cases": {case: figures (the mean over meshes)}, "meshes": {name:
        {"cases": ...}}}``.
    markdown : str
        The paper's two tables with ours beside them (validation.md).
    """

    document: dict
    markdown: str


def _loaded(mesh, landmarks, say) -> Subject:
    """The mesh loaded as a subject, its report told."""
    subject = load_subject(mesh, landmarks=landmarks)
    for line in subject.report:
        say(f"{subject.name}: {line}")
    return subject


def _validate_mesh(mesh, landmarks, cases: list[RemodellingCase], method: str, local_target_ml, remesh_mm,
                   progress: Callable[[str], None] | None = None) -> tuple[dict, list[str]]:
    """One mesh's reference volumes and case outcomes, and its progress lines (kept for a worker process)."""
    lines = []

    def say(line: str) -> None:
        lines.append(line)
        if progress is not None:
            progress(line)

    subject = _loaded(mesh, landmarks, say)
    reference_ml, outcomes = validate_cases(subject.ed_vertices_mm, subject.faces, subject.landmarks, cases,
                                            subject.valve_faces, method, local_target_ml,
                                            progress=lambda line: say(f"{subject.name}: {line}"), remesh_mm=remesh_mm)
    return {"reference_ml": reference_ml, "outcomes": outcomes}, lines


def _validate_one_case(reference, case) -> tuple:
    """One case in a worker process: (its outcome, its progress lines)."""
    lines = []
    return validate_case(reference, case, lines.append), lines


def _validate_cases_in_parallel(mesh, landmarks, cases: list[RemodellingCase], method: str, local_target_ml,
                                remesh_mm, jobs: int, say) -> dict:
    """One mesh's cases in ``jobs`` worker processes, the reference parcellated once here."""
    from ..workers import results_as_done

    subject = _loaded(mesh, landmarks, say)
    reference = validation_reference(subject.ed_vertices_mm, subject.faces, subject.landmarks, subject.valve_faces,
                                     method, local_target_ml, remesh_mm=remesh_mm)
    outcomes = [None] * len(cases)
    arguments = [(reference, case) for case in cases]
    for k, (outcome, lines) in results_as_done(_validate_one_case, arguments, jobs, lambda k: (None, [])):
        if outcome is None:
            raise OptionError(f"the worker validating {cases[k].name} on {subject.name} ended abruptly (killed, or "
                              "out of memory): run again with fewer -j")
        for line in lines:
            say(f"{subject.name}: {line}")
        outcomes[k] = outcome
    return {"reference_ml": reference.reference_ml, "outcomes": outcomes}


def run_validation(meshes: list, folder=None, landmarks="auto", cases: str = "all", method: str = "log",
                   local_target_ml: float | None = None, progress: Callable[[str], None] | None = None,
                   remesh_mm: float | None = None, jobs: int = 1) -> ValidationJob:
    """Validate every case on every mesh; write :data:`VALIDATION_OUTPUTS` into ``folder``.

    With ``jobs`` > 1 the meshes are validated in that many worker processes (:mod:`..workers`), each mesh's
    lines told when it is done; a single mesh has its cases validated in parallel instead, its reference
    parcellated once.

    Returns
    -------
    ValidationJob

    Raises
    ------
    OptionError
        A worker process ended abruptly (killed, or out of memory).
    """
    say = teller(progress)
    chosen = select_cases(cases)
    keys = _distinct_names(meshes)
    per_mesh = {}
    if jobs <= 1:
        for mesh, key in zip(meshes, keys):
            per_mesh[key], _ = _validate_mesh(mesh, landmarks, chosen, method, local_target_ml, remesh_mm, say)
    elif len(meshes) == 1:  # one mesh: its cases in parallel, on one reference parcellation
        per_mesh[keys[0]] = _validate_cases_in_parallel(meshes[0], landmarks, chosen, method, local_target_ml,
                                                        remesh_mm, jobs, say)
    else:
        from ..workers import results_as_done

        arguments = [(mesh, landmarks, chosen, method, local_target_ml, remesh_mm) for mesh in meshes]
        for k, (figures, lines) in results_as_done(_validate_mesh, arguments, jobs, lambda k: (None, [])):
            if figures is None:
                raise OptionError(f"the worker validating {keys[k]} ended abruptly (killed, or out of memory): run "
                                  "again with fewer -j")
            for line in lines:
                say(line)
            per_mesh[keys[k]] = figures
        per_mesh = {key: per_mesh[key] for key in keys}  # the given order, not the finishing one
    document = {"method": method, "local_target_ml": local_target_ml, "remesh_mm": remesh_mm,
                "cases": {c.name: _mean_figures([m["outcomes"][k] for m in per_mesh.values()])
                          for k, c in enumerate(chosen)},
                "meshes": {name: {"reference_ml": m["reference_ml"],
                                  "cases": {o.case.name: o.document() for o in m["outcomes"]}}
                           for name, m in per_mesh.items()}}
    document = json_finite(document)
    markdown = validation_markdown(document, chosen)
    if folder is not None:
        folder = Path(folder)
        (folder / "validation.json").write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
        _write_csv(folder / "validation.csv", per_mesh)
        (folder / "validation.md").write_text(markdown)
    return ValidationJob(document, markdown)


def _distinct_names(meshes) -> list[str]:
    """One name per mesh for the tables: its file's stem, with its folder where two stems are alike
    (``a/ed.vtk`` and ``b/ed.vtk`` had been one entry), and a count where even that repeats."""
    paths = [Path(m) for m in meshes]
    stems = [p.name.split(".")[0] for p in paths]
    names = [f"{p.parent.name}/{stem}" if stems.count(stem) > 1 else stem for p, stem in zip(paths, stems)]
    return [f"{name} ({names[:k].count(name) + 1})" if names.count(name) > 1 else name
            for k, name in enumerate(names)]


_FIGURES = ("accuracy_percent", "registration_accuracy_percent", "strain_error_mean", "strain_error_relative_percent",
            "max_imposed_strain")


def _mean_figures(outcomes: list[CaseOutcome]) -> dict:
    """Each figure's mean over the meshes where the case ran; how many ran; the paper's figures."""
    ran = [o for o in outcomes if o.error is None]
    out = {k: (float(np.mean([getattr(o, k) for o in ran])) if ran and getattr(ran[0], k) is not None else None)
           for k in _FIGURES}
    out["delta_ml"] = {r: float(np.mean([o.delta_ml[r] for o in ran])) for r in (*REGIONS, "total")} if ran else None
    out["lambda"] = float(np.mean([o.result.scale for o in ran])) if ran else None
    out["max_valve_stretch"] = max((o.result.max_valve_stretch for o in ran), default=None)  # the worst mesh
    out.update(meshes_run=len(ran), meshes=len(outcomes), paper=outcomes[0].case.paper,
               errors=[o.error for o in outcomes if o.error])
    return out


def _write_csv(path: Path, per_mesh: dict) -> None:
    columns = ["mesh", "case", "accuracy_percent", "registration_accuracy_percent",
               *(f"delta_{r}_ml" for r in (*REGIONS, "total")),
               "strain_error_mean", "strain_error_relative_percent", "max_imposed_strain", "lambda",
               "max_valve_stretch", "error"]
    rows = []
    for name, m in per_mesh.items():
        for o in m["outcomes"]:
            row = {"mesh": name, "case": o.case.name, "error": o.error or ""}
            row.update({k: getattr(o, k) for k in _FIGURES})
            if o.delta_ml:
                row.update({f"delta_{r}_ml": o.delta_ml[r] for r in (*REGIONS, "total")})
            row["lambda"] = o.result.scale if o.result else None
            row["max_valve_stretch"] = o.result.max_valve_stretch if o.result else None
            rows.append(row)
    write_table(path, rows, columns)


def _cell(value, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _reached(figures: dict, n: int) -> str:
    """'k of n': on how many meshes the case reached its target (the means are over those)."""
    return f"{figures.get('meshes_run', n - len(figures['errors']))} of {figures.get('meshes', n)}"


def validation_markdown(document: dict, cases: list[RemodellingCase]) -> str:
    """Both tables of the paper (strain reconstruction, parcellation accuracy), ours beside its figures."""
    n = len(document["meshes"])
    where = "mean over " + f"{n} meshes" if n > 1 else "one mesh: " + next(iter(document["meshes"]))
    remeshed = f"; remodelled surfaces remeshed to {document['remesh_mm']:g} mm" if document.get("remesh_mm") else ""
    lines = [f"# Validation by synthetic remodelling ({where}; {document['method']} reconstruction{remeshed})", "",
             "## Strain reconstruction (local cases)", "",
             "| case | meshes reached | mean abs error | relative to max imposed (%) | paper (%) | "
             "max imposed strain | valves: max abs(stretch - 1) |",
             "|---|---|---|---|---|---|---|"]
    for case in cases:
        figures = document["cases"][case.name]
        if case.kind != "local":
            continue
        lines.append(f"| {case.name} | {_reached(figures, n)} | {_cell(figures['strain_error_mean'], 4)} | "
                     f"{_cell(figures['strain_error_relative_percent'])} | "
                     f"{_cell(case.paper.get('strain_error_relative_percent'))} | "
                     f"{_cell(figures['max_imposed_strain'], 3)} | {_cell(figures.get('max_valve_stretch'), 4)} |")
    lines += ["", "## Parcellation accuracy", "",
              "| case | meshes reached | geodesic (%) | paper, geodesic (%) | registration (%) | "
              "paper, registration (%) | ΔV inlet / outflow / apical / total (ml) | note |",
              "|---|---|---|---|---|---|---|---|"]
    for case in cases:
        figures = document["cases"][case.name]
        delta = figures["delta_ml"]
        shown = " / ".join(_cell(delta[r]) for r in (*REGIONS, "total")) if delta else "–"
        errors = figures["errors"]
        if n == 1:  # one mesh: its refusal whole, pipes escaped
            note = "; ".join(errors).replace("|", "\\|")
        else:  # the means are over the meshes that reached the target; each refusal is in validation.csv
            note = f"not reached on {len(errors)} of {n}: validation.csv says why, per mesh" if errors else ""
        lines.append(f"| {case.name} | {_reached(figures, n)} | {_cell(figures['accuracy_percent'], 1)} | "
                     f"{_cell(case.paper.get('accuracy_percent'), 1)} | "
                     f"{_cell(figures['registration_accuracy_percent'], 1)} | "
                     f"{_cell(case.paper.get('registration_accuracy_percent'), 1)} | {shown} | {note} |")
    return "\n".join(lines) + "\n"
