"""One surface, or an ED/ES pair, parcellated and written: what ``rvparc parcellate`` and ``rvparc demo`` run;
and the template of surfaces in correspondence: what ``rvparc template`` runs.

A single surface is meshed on its own with its accuracy estimate (:func:`.parcellation.cycle.parcellate_surface`);
a pair on one volume mesh carried from ED to ES (:func:`.parcellation.cycle.parcellate_ed_es`); with a template,
each frame takes the template's distances (:func:`.reproducibility.template.template_partition`).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..landmarks import Landmarks
from ..progress import teller

__all__ = ["ParcellateJob", "run_parcellate", "run_parcellate_files", "run_demo", "TemplateJob", "run_template",
           "REGIONS_NOTE"]

REGIONS_NOTE = "pictures: *_regions.png, inlet blue, RVOT orange, apical green, valves grey"


@dataclass(frozen=True)
class ParcellateJob:
    """A finished parcellation of ED (and ES).

    Attributes
    ----------
    name : str
        The subject.
    results : dict
        'ed' (and 'es') -> :class:`.parcellation.single_frame.Parcellation`.
    beat : EjectionResult or None
        ED and ES with their EF, None for one surface.
    table : str
        The printed table (regional volumes in ml, EF in %, estimated errors in %).
    summary : dict
        What ``result.json`` holds besides the frames.
    """

    name: str
    results: dict
    beat: object
    table: str
    summary: dict


def run_parcellate(frames_mm: dict, faces: np.ndarray, landmarks: Landmarks, name: str, report: list[str],
                   folder=None, times_ms: dict | None = None, valve_faces: np.ndarray | None = None,
                   distance_method: str = "geodesic", template=None,
                   progress: Callable[[str], None] | None = None) -> ParcellateJob:
    """Parcellate ED (and ES) and write the outputs into ``folder``.

    Parameters
    ----------
    frames_mm : dict
        'ed' (and 'es') -> (n, 3) float vertices (mm) on ``faces``.
    faces : (m, 3) int array
    landmarks : Landmarks
    name : str
        The subject, for messages and ``result.json``.
    report : list of str
        How the input became this surface (repairs, choices).
    folder : Path, optional
        An existing (staging) folder to write :func:`.outputs.results.output_names` into.
    times_ms : dict, optional
        'ed' / 'es' -> frame time (ms) or None.
    valve_faces : (m,) bool array, optional
    distance_method : {'geodesic', 'heat'}
    template : TemplateSurface or SurfaceDistances, optional
        Take the template's distances instead (the registration partition).
    progress : callable, optional
        Told each step, one line each.

    Returns
    -------
    ParcellateJob
    """
    from ..outputs.results import format_table, write_outputs
    from ..parcellation.clipping import REGIONS
    from ..parcellation.cycle import parcellate_ed_es, parcellate_surface

    say = teller(progress)
    say(f"{name}: parcellating {' and '.join(frames_mm)} ({len(frames_mm['ed'])} vertices)")

    def done(frame, result):
        stages = ", ".join(f"{stage} {s:.2f}" for stage, s in result.timings_s.items())
        say(f"{name}: {frame} done in {sum(result.timings_s.values()):.1f} s ({stages})")

    if template is not None:  # the template's distances on every frame, each meshed on its own
        from ..parcellation.ejection import EjectionResult
        from ..reproducibility.template import template_partition

        results = {frame: template_partition(v, faces, template, landmarks, name=f"{name} {frame}")
                   for frame, v in frames_mm.items()}
        for frame, result in results.items():
            done(frame, result)
        beat = EjectionResult(results["ed"], results["es"]) if "es" in results else None
    elif "es" in frames_mm:
        beat = parcellate_ed_es(frames_mm["ed"], frames_mm["es"], faces, landmarks, progress=done,
                                distance_method=distance_method)
        results = {"ed": beat.ed, "es": beat.es}
    else:
        beat, results = None, {"ed": parcellate_surface(frames_mm["ed"], faces, landmarks,
                                                        distance_method=distance_method)}
        done("ed", results["ed"])
    for line in beat.warnings if beat else []:
        say(f"{name}: {line}")
    warnings = [line for line in report if line.startswith("warning:")] + (beat.warnings if beat else [])
    summary = {"subject": name, "regions": list(REGIONS),
               "distances": "template" if template is not None else distance_method, "report": report,
               "warnings": warnings,
               "landmarks": {k: getattr(landmarks, k) for k in ("apex", "tricuspid", "pulmonary")},
               "ejection_fraction_percent": beat.ejection_fraction_percent if beat else None,
               "timings_s": {f: r.timings_s for f, r in results.items()}}
    if folder is not None:
        write_outputs(Path(folder), results, frames_mm, faces, summary, times_ms or {}, valve_faces)
    return ParcellateJob(name, results, beat, format_table(results, beat), summary)


def run_parcellate_files(mesh, es_mesh=None, folder=None, landmarks="auto", ed: int | None = None,
                         es: int | None = None, distance_method: str = "geodesic", template_file=None,
                         progress: Callable[[str], None] | None = None) -> ParcellateJob:
    """:func:`run_parcellate` of a surface file (and its ES file), or a TomTec zip (``rvparc parcellate``)."""
    from ..inputs.subject import load_subject

    say = teller(progress)
    subject = load_subject(mesh, es_mesh, landmarks, ed=ed, es=es)
    for line in subject.report:
        say(f"{subject.name}: {line}")
    frames = {"ed": subject.ed_vertices_mm}
    if subject.es_vertices_mm is not None:
        frames["es"] = subject.es_vertices_mm
    template = None
    if template_file is not None:
        from ..reproducibility.template import read_template

        template = read_template(template_file)
        say(f"{subject.name}: the template partition of {Path(template_file).name}")
    elif distance_method != "geodesic":
        say(f"{subject.name}: surface distances by the {distance_method} method")
    return run_parcellate(frames, subject.faces, subject.landmarks, subject.name, subject.report, folder,
                          {"ed": subject.ed_time_ms, "es": subject.es_time_ms}, subject.valve_faces,
                          distance_method, template, progress)


def run_demo(folder=None, progress: Callable[[str], None] | None = None) -> ParcellateJob:
    """:func:`run_parcellate` of the generated phantom's ED and ES (``rvparc demo``)."""
    from ..inputs.phantom import make_phantom

    phantom = make_phantom()
    report = [f"phantom RV: {len(phantom.ed_vertices_mm)} vertices, {len(phantom.faces)} faces"]
    teller(progress)(report[0])
    return run_parcellate({"ed": phantom.ed_vertices_mm, "es": phantom.es_vertices_mm}, phantom.faces,
                          phantom.landmarks, "phantom", report, folder, valve_faces=phantom.valve_faces,
                          progress=progress)


@dataclass(frozen=True)
class TemplateJob:
    """A finished template: the sequence it was made of and the template (mean shape and distances)."""

    sequence: object
    template: object


def run_template(inputs, folder=None, landmarks="auto", progress: Callable[[str], None] | None = None) -> TemplateJob:
    """The template of surfaces in correspondence, written as ``template.vtk`` into ``folder``."""
    from ..inputs.sequence import load_sequence
    from ..reproducibility.template import build_template, write_template

    sequence = load_sequence(inputs, landmarks)
    for line in sequence.report:
        teller(progress)(f"{sequence.name}: {line}")
    template = build_template(sequence.frames_mm, sequence.faces, sequence.landmarks)
    if folder is not None:
        write_template(Path(folder) / "template.vtk", template)
    return TemplateJob(sequence, template)
