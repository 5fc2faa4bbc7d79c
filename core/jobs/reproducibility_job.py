"""Cohort reproducibility (paper §3.3–3.4, its reproducibility tables): pairs of acquisitions or readings of
the same subjects, compared, and the mean errors of each figure.

A manifest (CSV) has one row per pair: ``subject, a, b`` (the two ED surfaces or TomTec zips) and
optionally ``es_a, es_b`` (ES surfaces, for the EF) and ``landmarks`` (a JSON file, 'tomtec' or 'auto'
for both). Per pair: the shape differences of B against A (:mod:`.shape_difference`) and both regional
ED volumes and EF; over the cohort: the mean error of the total volume, the mean Dice, node-to-node and
node-to-surface distances, and for each region the mean absolute and relative (% of the mean of the two)
errors of the ED volume and the EF, with the mean values.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError, RVParcellationError
from ..inputs.subject import load_subject
from ..outputs.results import write_table
from ..parcellation.clipping import REGIONS
from ..progress import teller
from ..reproducibility.shape_difference import align_by_landmarks, shape_difference
from .batch import manifest_rows
from .compare_job import ed_parcellation_and_ef

__all__ = ["PairTask", "read_pairs", "pair_figures", "run_reproducibility", "REPRODUCIBILITY_OUTPUTS"]

REPRODUCIBILITY_OUTPUTS = ["reproducibility.csv", "reproducibility.md"]
_GROUPS = (*REGIONS, "total")


@dataclass(frozen=True)
class PairTask:
    """Two readings of one subject: ED inputs ``a`` and ``b``, optional ES inputs, the landmark spec."""

    subject: str
    a: str
    b: str
    es_a: str | None = None
    es_b: str | None = None
    landmarks: str = "auto"


def read_pairs(path) -> list[PairTask]:
    """The pairs of a reproducibility manifest (module docstring); paths relative to the manifest.

    Raises
    ------
    OptionError
        A missing column or value, or ES given for one reading only (with its line).
    """
    path = Path(path)

    def where(text: str) -> str | None:
        if not text:
            return None
        return text if Path(text).is_absolute() or text.lower() in ("auto", "tomtec") else str(path.parent / text)

    pairs = []
    for line, row in manifest_rows(path, ("subject", "a", "b"), "es_a, es_b, landmarks"):
        if not row.get("subject") or not row.get("a") or not row.get("b"):
            raise OptionError(f"{path.name} line {line}: subject, a and b must not be empty")
        if bool(row.get("es_a")) != bool(row.get("es_b")):
            raise OptionError(f"{path.name} line {line}: give ES surfaces for both readings (es_a and es_b) or none")
        pairs.append(PairTask(row["subject"], where(row["a"]), where(row["b"]), where(row.get("es_a", "")),
                              where(row.get("es_b", "")), where(row.get("landmarks", "")) or "auto"))
    return pairs


def _volumes_and_ef(subject) -> tuple[dict, dict | None]:
    parcel, ef = ed_parcellation_and_ef(subject)
    volumes = dict(parcel.volumes_ml)
    return {**volumes, "total": sum(volumes.values())}, ef


def pair_figures(task: PairTask, align: bool = False) -> dict:
    """One pair's row: shape differences, both readings' regional ED volumes (ml) and EF (%).

    With ``align``, reading B is first moved rigidly onto A by its apex and valve centres (for test/retest
    acquisitions, which do not share a coordinate frame); volumes and EF do not depend on it.
    """
    readings = [load_subject(task.a, task.es_a, task.landmarks), load_subject(task.b, task.es_b, task.landmarks)]
    a, b = readings
    b_ed = b.ed_vertices_mm
    if align:
        b_ed = align_by_landmarks(b_ed, b.landmarks, a.ed_vertices_mm, a.landmarks)
    difference = shape_difference(a.ed_vertices_mm, a.faces, b_ed, b.faces)
    d = difference.document()
    row = {"subject": task.subject, "error": "", "total_volume_error_ml": d["volume_difference_ml"],
           "dice": d["dice"], "node_to_node_mm": d["node_to_node_mean_mm"],
           "node_to_surface_mm": d["node_to_surface_mm"]["symmetric_mean"]}
    (vol_a, ef_a), (vol_b, ef_b) = (_volumes_and_ef(s) for s in readings)
    for g in _GROUPS:
        row[f"{g}_edv_a_ml"], row[f"{g}_edv_b_ml"] = vol_a[g], vol_b[g]
        row[f"{g}_ef_a_percent"] = ef_a[g] if ef_a else None
        row[f"{g}_ef_b_percent"] = ef_b[g] if ef_b else None
    return row


def _columns() -> list[str]:
    per_group = [f"{g}_{k}" for g in _GROUPS for k in ("edv_a_ml", "edv_b_ml", "ef_a_percent", "ef_b_percent")]
    return ["subject", "error", "total_volume_error_ml", "dice", "node_to_node_mm", "node_to_surface_mm", *per_group]


def _summary(rows: list[dict]) -> dict:
    """Cohort means: shape figures, and per region the mean value and the mean absolute and relative errors."""
    done = [r for r in rows if not r["error"]]

    def mean(values):
        values = [v for v in values if v is not None]
        return float(np.mean(values)) if values else None

    out = {"pairs": len(rows), "compared": len(done),
           "with_ef": sum(r["total_ef_a_percent"] is not None and r["total_ef_b_percent"] is not None for r in done),
           "total_volume_abs_error_ml": mean([abs(r["total_volume_error_ml"]) for r in done]),
           "dice": mean([r["dice"] for r in done]), "node_to_node_mm": mean([r["node_to_node_mm"] for r in done]),
           "node_to_surface_mm": mean([r["node_to_surface_mm"] for r in done])}
    for g in _GROUPS:
        for what, a_key, b_key in (("edv", f"{g}_edv_a_ml", f"{g}_edv_b_ml"),
                                   ("ef", f"{g}_ef_a_percent", f"{g}_ef_b_percent")):
            pairs = [(r[a_key], r[b_key]) for r in done if r[a_key] is not None and r[b_key] is not None]
            out[f"{g}_{what}_mean"] = mean([(a + b) / 2 for a, b in pairs])
            out[f"{g}_{what}_abs_error"] = mean([abs(b - a) for a, b in pairs])
            out[f"{g}_{what}_rel_error_percent"] = mean([200 * abs(b - a) / abs(a + b) for a, b in pairs if a + b])
    return out


def _markdown(summary: dict) -> str:
    def cell(v, digits=2):
        return "–" if v is None else f"{v:.{digits}f}"

    lines = [f"# Reproducibility ({summary['compared']} of {summary['pairs']} pairs compared)", "",
             "| total volume error (ml) | Dice | node to node (mm) | node to surface (mm) |", "|---|---|---|---|",
             f"| {cell(summary['total_volume_abs_error_ml'])} | {cell(summary['dice'], 3)} | "
             f"{cell(summary['node_to_node_mm'])} | {cell(summary['node_to_surface_mm'])} |", "",
             "| region | EDV mean (ml) | EDV error (ml) | EDV error (%) | EF mean (%) | EF error (points) "
             "| EF error (%) |",
             "|---|---|---|---|---|---|---|"]
    for g in _GROUPS:
        lines.append(f"| {g} | {cell(summary[f'{g}_edv_mean'])} | {cell(summary[f'{g}_edv_abs_error'])} | "
                     f"{cell(summary[f'{g}_edv_rel_error_percent'], 1)} | {cell(summary[f'{g}_ef_mean'], 1)} | "
                     f"{cell(summary[f'{g}_ef_abs_error'], 1)} | {cell(summary[f'{g}_ef_rel_error_percent'], 1)} |")
    if summary["with_ef"] < summary["compared"]:
        lines += ["", f"EDV over the {summary['compared']} pairs compared; EF over the {summary['with_ef']} of them "
                      "with both readings' ES frames."]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ReproducibilityJob:
    """A finished ``rvparc reproducibility``: one row per pair (a failed pair has its ``error``), the
    cohort means, and the printed tables."""

    rows: list
    summary: dict
    markdown: str


def run_reproducibility(manifest, folder=None, progress: Callable[[str], None] | None = None,
                        align: bool = False) -> ReproducibilityJob:
    """Compare every pair of the manifest; write :data:`REPRODUCIBILITY_OUTPUTS` into ``folder``.

    A pair that fails (a file that cannot be read, say) gets its one-line error in its row and the others
    go on. ``align``: see :func:`pair_figures`.

    Returns
    -------
    ReproducibilityJob
    """
    say = teller(progress)
    rows = []
    for task in read_pairs(manifest):
        try:
            rows.append(pair_figures(task, align))
            row = rows[-1]
            say(f"{task.subject}: Dice {row['dice']:.3f}, total volume {row['total_volume_error_ml']:+.2f} ml")
        except (RVParcellationError, OSError) as error:  # this pair fails, the others go on
            message = str(error) if isinstance(error, RVParcellationError) else (
                f"{error.filename}: {error.strerror or error}" if error.filename else str(error))
            rows.append({"subject": task.subject, "error": message})
            say(f"{task.subject}: failed: {message}")
    summary = _summary([{k: r.get(k) for k in _columns()} | {"error": r.get("error", "")} for r in rows])
    text = _markdown(summary)
    if folder is not None:
        write_table(Path(folder) / "reproducibility.csv", rows, _columns(), ignore_extra=True)
        (Path(folder) / "reproducibility.md").write_text(text)
    return ReproducibilityJob(rows, summary, text)
