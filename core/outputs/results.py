"""Tables and files of a parcellation: a text table, CSV, JSON and region meshes."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..io import write_vtk_polydata, write_vtk_tetra
from ..parcellation.clipping import REGION_LABELS, REGIONS
from ..parcellation.ejection import EjectionResult
from ..parcellation.single_frame import Parcellation
from .figure import regions_figure

VOLUME_COLUMNS = ("frame", "time_ms", *(f"{r}_ml" for r in REGIONS), "sum_ml", "enclosed_ml",
                  "mesh_vs_enclosed_percent", *(f"{r}_error_ml" for r in REGIONS))


def write_table(path: Path, rows, columns, ignore_extra: bool = False) -> None:
    """Rows (dicts) as a CSV file with a header of ``columns`` (volumes.csv and the other commands' tables);
    keys outside ``columns`` are an error unless ``ignore_extra``."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore" if ignore_extra else "raise")
        writer.writeheader()
        writer.writerows(rows)


def frame_rows(frames: dict[str, Parcellation], times_ms: dict[str, float | None]) -> list[dict]:
    """One row per frame for volumes.csv and result.json.

    Parameters
    ----------
    frames : dict of str to Parcellation
        Frame name ('ed', 'es') -> its parcellation, in output order.
    times_ms : dict of str to float or None
        Frame name -> frame time (ms); None (or absent) when unknown.

    Returns
    -------
    list of dict
        Keys :data:`VOLUME_COLUMNS`: ``frame``, ``time_ms``; ``inlet_ml``, ``outflow_ml``, ``apical_ml``
        and their sum ``sum_ml`` (ml); ``enclosed_ml``, the surface's enclosed volume (ml);
        ``mesh_vs_enclosed_percent``, 100 (volume-mesh volume - enclosed) / enclosed (%); each region's
        estimated discretisation error ``*_error_ml`` (ml; None where the parcellation has none).
    """
    rows = []
    for frame, r in frames.items():
        row = {"frame": frame, "time_ms": times_ms.get(frame)}
        row.update({f"{k}_ml": v for k, v in r.volumes_ml.items()})
        row.update(sum_ml=sum(r.volumes_ml.values()), enclosed_ml=r.enclosed_volume_ml,
                   mesh_vs_enclosed_percent=100 * r.relative_volume_difference)
        row.update({f"{k}_error_ml": r.error_ml.get(k) for k in REGIONS})
        rows.append(row)
    return rows


def format_table(frames: dict[str, Parcellation], beat: EjectionResult | None = None) -> str:
    """A plain-text table of regional volumes per frame and, for a beat, regional EF.

    Parameters
    ----------
    frames : dict of str to Parcellation
        Frame name -> parcellation; one row '<frame> (ml)' each.
    beat : EjectionResult, optional
        Adds a row 'EF (%)': the ejection fraction of each region and in total (%).

    Returns
    -------
    str
        Columns Inlet, RVOT, Apical, Sum, Enclosed: volumes in ml (two decimals), EF in % (one decimal,
        the total under Sum), then each frame's estimated error (± %, where it has one); no final newline.
    """
    names = [REGION_LABELS[r] for r in REGIONS] + ["Sum", "Enclosed"]
    lines = [f"{'':10}" + "".join(f"{n:>10}" for n in names)]
    for frame, r in frames.items():
        values = [r.volumes_ml[k] for k in REGIONS] + [sum(r.volumes_ml.values()), r.enclosed_volume_ml]
        lines.append(f"{frame + ' (ml)':10}" + "".join(f"{v:10.2f}" for v in values))
    if beat is not None:
        ef = beat.ejection_fraction_percent
        lines.append(f"{'EF (%)':10}" + "".join(f"{ef[k]:10.1f}" for k in (*REGIONS, "total")))
    lines += error_rows({frame: r for frame, r in frames.items() if r.error_ml}, 10)
    return "\n".join(lines)


def error_rows(frames: dict[str, Parcellation], width: int) -> list[str]:
    """'<frame> error (%)' rows: each region's estimated discretisation error as ± % of the region."""
    def cell(r: Parcellation, k: str) -> str:
        return f"{'±' + format(100 * r.error_ml[k] / r.volumes_ml[k], '.2f'):>10}"

    return [f"{frame + ' error (%)':{width}}" + "".join(cell(r, k) for k in REGIONS) for frame, r in frames.items()]


def output_names(frames) -> list[str]:
    """The file names :func:`write_outputs` writes for these frames, result.json last.

    Parameters
    ----------
    frames : iterable of str
        Frame names ('ed', 'es'), in output order.

    Returns
    -------
    list of str
        volumes.csv; per frame <frame>_regions.png, <frame>_surface_distances.vtk and <frame>_<region>.vtk
        for each of :data:`.clipping.REGIONS`; then result.json.
    """
    names = ["volumes.csv"]
    for frame in frames:
        names += [f"{frame}_regions.png", f"{frame}_surface_distances.vtk"] + [f"{frame}_{r}.vtk" for r in REGIONS]
    return names + ["result.json"]


def write_outputs(out_dir: Path, frames: dict[str, Parcellation], surfaces: dict[str, np.ndarray], faces: np.ndarray,
                  summary: dict, times_ms: dict[str, float | None],
                  valve_faces: np.ndarray | None = None) -> list[Path]:
    """Write the tables, pictures and meshes of a parcellation into a folder.

    volumes.csv (:func:`frame_rows`), result.json and, per frame, a picture of the regions on the
    surface (<frame>_regions.png), the surface with its distances (<frame>_surface_distances.vtk, point
    data d_tricuspid_mm, d_pulmonary_mm, d_apex_mm in mm and region, an index into
    :data:`.clipping.REGIONS`) and the region meshes (<frame>_<region>.vtk, tetrahedra in mm).
    ``result.json`` holds ``summary``, the per-frame rows (``"frames"``) and the list of files written
    (``"files"``), by which a later run with --overwrite knows which files were this tool's.

    Parameters
    ----------
    out_dir : Path
        Existing folder; files of these names in it are replaced.
    frames : dict of str to Parcellation
        Frame name -> parcellation, in output order.
    surfaces : dict of str to (n, 3) float array
        Frame name -> surface vertices (mm), in the numbering of ``faces``.
    faces : (m, 3) int array
        Triangles shared by all frames, 0-based.
    summary : dict
        JSON-serialisable summary (numpy scalars and arrays are converted).
    times_ms : dict of str to float or None
        Frame name -> frame time (ms).
    valve_faces : (m,) bool array, optional
        Faces drawn grey in the pictures.

    Returns
    -------
    list of Path
        The files written, in the order of :func:`output_names`.
    """
    out_dir = Path(out_dir)
    rows = frame_rows(frames, times_ms)
    write_table(out_dir / "volumes.csv", rows, VOLUME_COLUMNS)
    names = output_names(frames)
    summary = dict(summary, frames=rows, files=names)
    for frame, r in frames.items():
        d = r.distances
        subject = summary.get("subject", "")
        regions_figure(out_dir / f"{frame}_regions.png", surfaces[frame], faces, d.as_columns(), valve_faces,
                       r.volumes_ml, title=f"{subject}: {frame}, regions" if subject else f"{frame}: regions")
        write_vtk_polydata(out_dir / f"{frame}_surface_distances.vtk", surfaces[frame], faces,
                           point_data={"d_tricuspid_mm": d.tricuspid_mm, "d_pulmonary_mm": d.pulmonary_mm,
                                       "d_apex_mm": d.apex_mm, "region": np.argmin(d.as_columns(), axis=1)})
        for label, name in enumerate(REGIONS):
            region = r.region(name)
            write_vtk_tetra(out_dir / f"{frame}_{name}.vtk", region.points_mm, region.tets,
                            cell_data={"region": np.full(len(region.tets), label)}, binary=True)
    (out_dir / "result.json").write_text(json.dumps(summary, indent=2, default=json_plain) + "\n")
    return [out_dir / n for n in names]


def json_finite(value):
    """``value`` with every NaN or infinite float (also inside dicts, lists and arrays) replaced by None,
    so that the JSON written is valid (``json.dumps`` would write NaN)."""
    if isinstance(value, dict):
        return {k: json_finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_finite(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.generic):  # numpy integers and booleans
        return value.item()
    return value


def json_plain(value):
    """``json.dumps(default=...)``: numpy scalars and arrays as plain Python numbers and lists."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
