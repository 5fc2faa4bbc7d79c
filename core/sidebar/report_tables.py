"""The tables of a report, written as the command line writes them, from volumes a front end has stored.

The Blender extension keeps a parcellation's figures (regional volumes, enclosed volume, their relative
difference) rather than the :class:`.single_frame.Parcellation` itself; :class:`StoredFrame` holds them as
:func:`.results.frame_rows` reads them (the function ``rvparc parcellate`` uses, so the columns and numbers
are the same), and :func:`write_report_tables` writes ``volumes.csv`` and
``result.json`` the way :func:`.results.write_outputs` does.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..outputs.results import VOLUME_COLUMNS, json_plain, write_table

__all__ = ["REPORT_FIGURE", "StoredFrame", "report_names", "write_report_tables"]

REPORT_FIGURE = "regions_render.png"
"""The rendered figure's file name (the command line's own pictures are ``<frame>_regions.png``)."""


@dataclass(frozen=True)
class StoredFrame:
    """The figures :func:`.results.frame_rows` reads from a parcellation, as stored (ml; a fraction)."""

    volumes_ml: dict
    enclosed_volume_ml: float
    relative_volume_difference: float
    error_ml: dict = field(default_factory=dict)


def report_names(figure: bool = True) -> list[str]:
    """The files of a report, result.json last: volumes.csv, the figure (if any), result.json."""
    return ["volumes.csv"] + ([REPORT_FIGURE] if figure else []) + ["result.json"]


def write_report_tables(folder, rows: list[dict], document: dict, files: list[str], columns=VOLUME_COLUMNS,
                        indent: int = 2) -> list[Path]:
    """Write volumes.csv (``rows`` under ``columns``) and result.json (``document``, "frames", "files").

    Parameters
    ----------
    folder : str or Path
        An existing folder (a staging folder of :class:`.output_folder.OutputFolder`).
    rows : list of dict
        One row per frame.
    document : dict
        result.json's other content (the summary).
    files : list of str
        The report's file names (:func:`report_names`), listed in result.json as "files": the output
        folder's record of which files are this tool's.
    columns : sequence of str
        The CSV's columns: :data:`.results.VOLUME_COLUMNS` (``rvparc parcellate``) or
        :data:`.cycle_job.CYCLE_COLUMNS` (``rvparc cycle``).
    indent : int
        result.json's indentation: 2 as ``rvparc parcellate`` writes it, 1 as ``rvparc cycle``.

    Returns
    -------
    list of Path
        volumes.csv and result.json.
    """
    folder = Path(folder)
    write_table(folder / "volumes.csv", rows, columns)
    text = json.dumps(dict(document, frames=rows, files=files), indent=indent, default=json_plain)
    (folder / "result.json").write_text(text + "\n")
    return [folder / "volumes.csv", folder / "result.json"]
