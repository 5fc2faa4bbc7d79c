"""One subject's whole-beat job: read the sequence, parcellate every frame, write the results.

:func:`run_cycle` is what ``rvparc cycle`` runs, and what each task of ``rvparc batch`` runs for one
subject, so a cohort's per-subject folders are exactly what ``cycle`` writes: ``volumes.csv`` (one row
per frame), ``volumes.png`` (the curves, ED and ES marked), ``ed_regions.png`` and ``es_regions.png``
(the regions on the surface) and ``result.json`` (frames, ED and ES, regional and total EF, warnings,
report, timings, and the list of files), and the strain of every frame against ED: its regional mean
longitudinal, circumferential and area strain as columns of ``volumes.csv``, their curves in
``strain.png``, and the peaks with the frame of each in result.json (``"strain"``).
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import FrameError, counted
from ..inputs.sequence import PreparedSequence, load_sequence
from ..outputs.plots import STRAIN_PANELS
from ..outputs.results import error_rows, json_finite, json_plain, write_table
from ..parcellation.clipping import REGION_LABELS, REGIONS
from ..parcellation.cycle import CycleResult, FrameVolumes, ed_mesh_settings, parcellate_cycle
from ..parcellation.mesh_motion import carry_mesh
from ..parcellation.tetrahedralise import BEAT_MESH, MeshSettings, forget_meshes, tetrahedralise
from ..parcellation.triangle_split import region_area_fractions
from ..progress import teller
from ..strain.anatomical_frame import anatomical_frame
from ..strain.beat_strain import CURVE_REGIONS, BeatStrain, strain_over_beat
from ..strain.surface_strain import COMPONENTS

__all__ = ["CYCLE_COLUMNS", "CYCLE_OUTPUTS", "STRAIN_COLUMNS", "PEAK_COLUMNS", "CycleJob", "run_cycle", "cycle_rows",
           "cycle_document", "format_cycle_table", "write_cycle_outputs", "check_convergence", "cycle_strain",
           "ERROR_COLUMNS", "tomtec_comparison", "format_tomtec_comparison"]

PEAK_COLUMNS = tuple((c, r) for c in STRAIN_PANELS for r in CURVE_REGIONS)
"""(component, region) of each strain curve written: the columns of volumes.csv and the cohort's peaks."""
STRAIN_COLUMNS = tuple(f"strain_{c}_{r}" for c, r in PEAK_COLUMNS)
"""Regional mean small strain (U − I, dimensionless) of each frame against ED, in ``volumes.csv``."""
ERROR_COLUMNS = tuple(f"{r}_error_ml" for r in REGIONS)
"""Each region's estimated discretisation error (ml) of each frame, in ``volumes.csv``."""
CYCLE_COLUMNS = ("frame", "time_ms", *(f"{r}_ml" for r in REGIONS), "total_ml", "enclosed_ml", *ERROR_COLUMNS,
                 "mesh", "turned_over_tetrahedra", "crosses_itself", *STRAIN_COLUMNS)
CYCLE_OUTPUTS = ["volumes.csv", "volumes.png", "strain.png", "ed_regions.png", "es_regions.png", "result.json"]
CONVERGENCE_LIMIT_PERCENT = 0.3


def cycle_rows(cycle: CycleResult, strain: BeatStrain | None = None) -> list[dict]:
    """One row per frame: ``frame``, ``time_ms``, regional volumes and their sum ``total_ml``, the surface's
    ``enclosed_ml`` (ml), each region's estimated error :data:`ERROR_COLUMNS` (ml), ``mesh`` ('ED', 'carried',
    'fresh' or 'failed'), ``turned_over_tetrahedra`` (those the carried mesh leaves turned over on the frame,
    counted in its error; on a fresh frame, those that made it fresh), ``crosses_itself`` (the frame's
    surface crosses itself: measured across the crossing) and, given ``strain``, the :data:`STRAIN_COLUMNS`.
    A frame left out has None for all but its frame, time and mesh."""
    rows = []
    for k, f in enumerate(cycle.frames):
        measured = f.mesh != "failed"  # a frame left out has no volumes (empty in the CSV, null in JSON)
        row = {"frame": f.frame, "time_ms": f.time_ms,
               **{f"{r}_ml": f.volumes_ml[r] if measured else None for r in REGIONS}}
        row.update(total_ml=f.total_ml if measured else None, enclosed_ml=f.enclosed_volume_ml if measured else None)
        row.update({f"{r}_error_ml": f.error_ml.get(r) for r in REGIONS}, mesh=f.mesh)
        row.update(turned_over_tetrahedra=f.n_inverted if measured else None,
                   crosses_itself=f.crosses_itself if measured else None)
        if strain is not None:
            row.update({f"strain_{c}_{r}": json_finite(strain.curve(c, r)[k]) for c, r in PEAK_COLUMNS})
        rows.append(row)
    return rows


def _where_carried(cycle: CycleResult) -> str:
    """'carried to every frame', or how many frames were meshed afresh or left out."""
    kinds = [f.mesh for f in cycle.frames]
    other = [counted(kinds.count(kind), "frame", "frames") + f" {word}" for kind, word in
             (("fresh", "meshed afresh"), ("failed", "left out")) if kind in kinds]
    if not other:
        return "carried to every frame"
    carried = kinds.count("carried") + kinds.count("ED")
    return f"carried to {counted(carried, 'frame', 'frames')} ({', '.join(other)})"


def cycle_strain(sequence: PreparedSequence, cycle: CycleResult) -> BeatStrain:
    """The strain of every frame against ED, on ED's anatomical frame and region split (its parcellation's
    distances); NaN for a frame the beat left out (not a valid surface)."""
    ed_mm = sequence.frames_mm[cycle.ed]
    frame = anatomical_frame(ed_mm, sequence.faces, sequence.landmarks, sequence.valve_faces)
    fractions = region_area_fractions(cycle.ed_parcellation.distances.as_columns(), sequence.faces)
    left_out = tuple(f.frame for f in cycle.frames if f.mesh == "failed")
    return strain_over_beat(sequence.frames_mm, sequence.faces, frame, fractions, cycle.ed, left_out)


def format_cycle_table(cycle: CycleResult) -> str:
    """Plain text: the volume of each region at ED and ES, and the regional and total EF."""
    names = [REGION_LABELS[r] for r in REGIONS] + ["Total"]
    lines = [f"{'':16}" + "".join(f"{n:>10}" for n in names)]
    for label, frame in (("ED", cycle.ed), ("ES", cycle.es)):
        f = cycle.frames[frame]
        values = [f.volumes_ml[r] for r in REGIONS] + [f.total_ml]
        lines.append(f"{f'{label} frame {frame} (ml)':16}" + "".join(f"{v:10.2f}" for v in values))
    ef = cycle.ejection_fraction_percent
    lines.append(f"{'EF (%)':16}" + "".join(f"{ef[k]:10.1f}" for k in (*REGIONS, "total")))
    lines += error_rows({"ED": cycle.ed_parcellation, "ES": cycle.es_parcellation}, 16)
    return "\n".join(lines)


def tomtec_comparison(sequence: PreparedSequence, cycle: CycleResult) -> dict | None:
    """Our EDV, ESV and EF beside TomTec's own report, when the input had one (None otherwise).

    Returns
    -------
    dict or None
        ``tomtec`` (its EDV, ESV in ml, EF in %), ``ours`` (the same from our ED and ES frames),
        ``difference`` (ours − TomTec's: ml, ml, EF points) and ``curve_at_our_frames`` (TomTec's curve at
        our ED and ES frame times, ml: the figures a frame can match, since TomTec's EDV and ESV are its
        interpolated curve's extremes, often between two frames).
    """
    report = sequence.reference
    if report is None:
        return None
    ed, es = cycle.frames[cycle.ed], cycle.frames[cycle.es]
    ours = {"edv_ml": ed.total_ml, "esv_ml": es.total_ml, "ef_percent": cycle.ejection_fraction_percent["total"]}
    theirs = {"edv_ml": report.edv_ml, "esv_ml": report.esv_ml, "ef_percent": report.ef_percent}
    times = sequence.times_ms
    curve = {"edv_ml": report.curve_at(None if times is None else times[cycle.ed]),
             "esv_ml": report.curve_at(None if times is None else times[cycle.es])}
    return {"tomtec": theirs, "ours": ours, "difference": {k: ours[k] - theirs[k] for k in ours},
            "curve_at_our_frames": curve}


def format_tomtec_comparison(comparison: dict) -> str:
    """One line: TomTec's EDV, ESV and EF beside ours, with the differences."""
    t, o, d = comparison["tomtec"], comparison["ours"], comparison["difference"]
    line = (f"TomTec's report: EDV {t['edv_ml']:.2f} ml, ESV {t['esv_ml']:.2f} ml, EF {t['ef_percent']:.2f}%; ours "
            f"{o['edv_ml']:.2f} ml ({100 * d['edv_ml'] / t['edv_ml']:+.2f}%), {o['esv_ml']:.2f} ml "
            f"({100 * d['esv_ml'] / t['esv_ml']:+.2f}%), {o['ef_percent']:.2f}% ({d['ef_percent']:+.2f} points)")
    curve = comparison["curve_at_our_frames"]
    if curve["esv_ml"] is not None:
        line += (f"; TomTec's curve at our ED and ES frames: {curve['edv_ml']:.2f} and {curve['esv_ml']:.2f} ml "
                 "(its EDV and ESV are its interpolated curve's extremes)")
    return line


CHECK_TETRAHEDRA = 500_000
"""The convergence check's largest mesh; beyond it the check is skipped, and says so. Measured here: 322k
tetrahedra (HC 22's ED, 41k in the beat) 21 s for the whole beat and its check, 0.9 GB at most; 1.4M (ToF
20's ED at --edge-length 0.1, 173k in the beat) passed 6.6 GB in the direct solve before it was stopped."""


def check_convergence(sequence: PreparedSequence, cycle: CycleResult, settings: MeshSettings) -> dict:
    """The ED frame again on an independent mesh of half the edge length, and the regional change (%).

    fTetWild meshes the ED frame again (its kept meshes forgotten: another run, another mesh) with the
    settings and passes of the beat's ED mesh, and that mesh is refined once more than the beat's: 8x the
    tetrahedra the beat measured ED on, edges half as long. Skipped (``"skipped"`` says why) beyond
    :data:`CHECK_TETRAHEDRA`. (Before 0.3.2 the check took the single frame's refinement rule, which stops
    at a fixed edge length while the beat refines until its estimate is met: its "finer" mesh was as coarse
    as the beat's, or coarser.)
    """
    from ..parcellation.single_frame import parcellate

    start = time.perf_counter()
    frame, used = sequence.frames_mm[cycle.ed], len(cycle.ed_parcellation.volume_mesh.tets)
    refinements = len(cycle.mesh_levels)  # one more than the beat's (its levels: fTetWild's, then each refinement)
    record = {"frame": cycle.ed, "finer_refinements": refinements, "default_tetrahedra": used,
              "within_percent": CONVERGENCE_LIMIT_PERCENT}
    if 8 * used > CHECK_TETRAHEDRA:
        return {**record, "converged": None, "skipped": f"a mesh of half the edge length would have about "
                f"{8 * used:,} tetrahedra, more than the check's {CHECK_TETRAHEDRA:,} (its memory grows faster than "
                "its size): the beat's own estimate is the guide here, or check with the default --edge-length"}
    forget_meshes()
    coarse = tetrahedralise(frame, sequence.faces, ed_mesh_settings(settings, cycle.ed_mesh_passes))
    _, levels = carry_mesh(coarse, frame, sequence.faces, refinements).levels(frame, sequence.faces)
    finer = parcellate(frame, sequence.faces, distances=cycle.ed_parcellation.distances, volume_mesh=levels[-1])
    base = cycle.frames[cycle.ed].volumes_ml
    change = {r: 100.0 * (base[r] / finer.volumes_ml[r] - 1.0) for r in REGIONS}
    worst = max(abs(c) for c in change.values())
    return {**record, "finer_tetrahedra": len(finer.volume_mesh.tets), "finer_volumes_ml": finer.volumes_ml,
            "change_percent": change, "converged": worst <= CONVERGENCE_LIMIT_PERCENT,
            "seconds": time.perf_counter() - start}


@dataclass(frozen=True)
class CycleJob:
    """A finished whole-beat job: the prepared sequence, the results, and result.json's content."""

    sequence: PreparedSequence
    cycle: CycleResult
    strain: BeatStrain
    document: dict


def cycle_summary(sequence: PreparedSequence, cycle: CycleResult, mesh_settings: MeshSettings = BEAT_MESH,
                  extra: dict | None = None, distances: str = "geodesic") -> dict:
    """result.json's summary of a parcellated beat: subject, regions, report, landmarks, the distance
    method, mesh settings (and ``extra``); :func:`cycle_document` adds the frames and the rest."""
    return {"subject": sequence.name, "regions": list(REGIONS), "report": sequence.report + cycle.report,
            "landmarks": {k: getattr(sequence.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")},
            "distances": distances, "mesh_settings": asdict(mesh_settings),
            "ed_mesh_optimisation_passes": cycle.ed_mesh_passes, **(extra or {})}


def cycle_document(sequence: PreparedSequence, cycle: CycleResult, strain: BeatStrain, summary: dict) -> dict:
    """result.json's content: ``summary`` and the frames, ED and ES, EF, strain peaks, warnings, timings and
    files."""
    strain_summary = {"reference_frame": strain.reference, "measure": "small strain U - I (dimensionless)",
                      "global_axis": strain.frame.global_longitudinal, "peaks": strain.peaks()}
    document = dict(summary, frames=cycle_rows(cycle, strain), ed_frame=cycle.ed, es_frame=cycle.es,
                    strain=strain_summary, frame_names=list(sequence.names),
                    ejection_fraction_percent=cycle.ejection_fraction_percent,
                    warnings=sequence.warnings + cycle.warnings + summary.get("warnings", []),
                    timings_s={f.frame: f.timings_s for f in cycle.frames}, files=CYCLE_OUTPUTS,
                    tomtec_report=tomtec_comparison(sequence, cycle),
                    volume_mesh={"tetrahedra_per_level": list(cycle.mesh_levels),
                                 "frames": {kind: [f.frame for f in cycle.frames if f.mesh == kind]
                                            for kind in ("ED", "carried", "fresh", "failed")}})
    return json.loads(json.dumps(document, default=json_plain))  # plain JSON types, as read back from the file


def write_cycle_outputs(folder: Path, job: CycleJob) -> list[Path]:
    """Write :data:`CYCLE_OUTPUTS` into ``folder`` (an existing folder; files of these names are replaced).

    Parameters
    ----------
    folder : Path
        Where to write.
    job : CycleJob
        The finished job (the sequence for the pictures' surfaces, the results, the document).

    Returns
    -------
    list of Path
    """
    from ..outputs.figure import regions_figure
    from ..outputs.plots import plot_strain_curves, plot_volume_curves

    folder, sequence, cycle = Path(folder), job.sequence, job.cycle
    write_table(folder / "volumes.csv", job.document["frames"], CYCLE_COLUMNS)
    report = sequence.reference
    tomtec = None if report is None or report.curve_times_ms is None else (
        report.curve_times_ms, report.curve_volumes_ml, "TomTec's total")
    plot_volume_curves(folder / "volumes.png", cycle.volumes_ml(), cycle.ed, cycle.es, sequence.times_ms,
                       title=f"{sequence.name}: regional volumes over the beat", reference=tomtec)
    plot_strain_curves(folder / "strain.png", {c: job.strain.curves[:, COMPONENTS.index(c)] for c in STRAIN_PANELS},
                       cycle.ed, cycle.es, sequence.times_ms,
                       title=f"{sequence.name}: regional strain against ED (circles: peaks)")
    for label, result, frame in (("ed", cycle.ed_parcellation, cycle.ed), ("es", cycle.es_parcellation, cycle.es)):
        regions_figure(folder / f"{label}_regions.png", sequence.frames_mm[frame], sequence.faces,
                       result.distances.as_columns(), sequence.valve_faces, result.volumes_ml,
                       cycle.ejection_fraction_percent,
                       title=f"{sequence.name}: {label.upper()} (frame {frame}), regions and regional EF")
    (folder / "result.json").write_text(json.dumps(job.document, indent=1) + "\n")
    return [folder / name for name in CYCLE_OUTPUTS]


def run_cycle(inputs, folder=None, landmarks="auto", ed: int | None = None, es: int | None = None,
              mesh_settings: MeshSettings = BEAT_MESH, convergence: bool = False,
              progress: Callable[[str], None] | None = None, extra: dict | None = None) -> CycleJob:
    """Load a sequence, parcellate every frame and, given a folder, write the results there.

    Parameters
    ----------
    inputs : str, Path or list of them
        A TomTec zip, a folder of frames, a pattern or files (:func:`.sequence.read_sequence`).
    folder : Path, optional
        An existing (staging) folder to write :data:`CYCLE_OUTPUTS` into.
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface`.
    ed, es : int, optional
        Frame positions; default: the header's times, else the volume extremes.
    mesh_settings : MeshSettings
        How the ED frame is meshed.
    convergence : bool
        Also run the ED frame on a finer mesh and record the change (``"convergence"``).
    progress : callable, optional
        Receives one line per step (the report, each frame).
    extra : dict, optional
        More entries for result.json.

    Returns
    -------
    CycleJob

    Raises
    ------
    RVParcellationError
        Any problem with the input, in one line.

    Examples
    --------
    >>> import tempfile
    >>> from rv_parcellation.core.inputs.phantom import write_phantom_beat
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 3)          # frame_00.obj ... frame_02.obj
    >>> job = run_cycle(folder, landmarks=p.landmarks)
    >>> job.cycle.volumes_ml().shape, job.sequence.ed, job.sequence.es
    ((3, 3), 0, 1)
    >>> tmp.cleanup()
    """
    say = teller(progress)
    sequence = load_sequence(inputs, landmarks, ed=ed, es=es)
    for line in sequence.report:
        say(f"{sequence.name}: {line}")
    if len(sequence.frames_mm) < 2:
        raise FrameError(f"{sequence.name} has one frame: a cycle needs two or more (rvparc parcellate takes one)")
    say(f"{sequence.name}: parcellating {len(sequence.frames_mm)} frames ({len(sequence.faces)} faces), "
        f"ED = frame {sequence.ed}, ES = frame {sequence.es}")

    def frame_done(summary: FrameVolumes, _result) -> None:
        say(f"{sequence.name}: {summary.progress_line()}")

    cycle = parcellate_cycle(sequence.frames_mm, sequence.faces, sequence.landmarks, sequence.ed, sequence.es,
                             sequence.times_ms, mesh_settings, progress=frame_done)
    if cycle.mesh_levels:
        say(f"{sequence.name}: volume mesh: fTetWild's {cycle.mesh_levels[0]} tetrahedra refined "
            f"{len(cycle.mesh_levels) - 1}x to {cycle.mesh_levels[-1]}, {_where_carried(cycle)}")
    for line in dict.fromkeys(cycle.report + cycle.warnings):
        say(f"{sequence.name}: {line}")
    comparison = tomtec_comparison(sequence, cycle)
    if comparison is not None:
        say(f"{sequence.name}: {format_tomtec_comparison(comparison)}")
    summary = cycle_summary(sequence, cycle, mesh_settings, extra)
    if convergence:
        check = summary["convergence"] = check_convergence(sequence, cycle, mesh_settings)
        if "skipped" in check:
            summary["warnings"] = [f"warning: the convergence check is skipped: {check['skipped']}"]
            say(f"{sequence.name}: {summary['warnings'][0]}")
        else:
            say(f"{sequence.name}: convergence: on a mesh of half the edge length ({check['finer_tetrahedra']:,} "
                f"tetrahedra, against {check['default_tetrahedra']:,}) the ED regions change by "
                + ", ".join(f"{REGION_LABELS[r]} {check['change_percent'][r]:+.3f}%" for r in REGIONS))
        if check["converged"] is False:
            summary["warnings"] = [f"warning: the ED regional volumes change by more than {CONVERGENCE_LIMIT_PERCENT}% "
                                   "on a mesh of half the edge length: the default mesh is too coarse for this surface"]
            say(f"{sequence.name}: {summary['warnings'][0]}")
    strain = cycle_strain(sequence, cycle)
    job = CycleJob(sequence, cycle, strain, cycle_document(sequence, cycle, strain, summary))
    if folder is not None:
        write_cycle_outputs(Path(folder), job)
    return job
