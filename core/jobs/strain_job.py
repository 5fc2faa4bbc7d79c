"""The strain of one frame against a reference frame: what ``rvparc strain`` runs.

Reads two meshes in vertex correspondence (REFERENCE then DEFORMED) or a sequence (a TomTec zip, a folder,
files) with two frame numbers (default: ED and ES), repairs the reference once for both, and writes
``strain.json`` (regional mean strain of both measures and the global axis), ``strain.vtk`` (the reference
surface with u as point data, the displacement to the deformed frame, and l, c, n and every strain
component as cell data) and ``strain.png`` (the surface coloured by ε_cc and ε_ll).
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FrameError
from ..inputs.sequence import PreparedSequence, load_sequence
from ..io import READERS
from ..mesh.surface_checks import check_surface
from ..outputs.results import json_finite
from ..parcellation.clipping import REGION_LABELS, REGIONS
from ..progress import teller
from ..strain.surface_strain import COMPONENTS, MEASURES, RegionalStrain, regional_strain

__all__ = ["STRAIN_OUTPUTS", "StrainJob", "run_strain", "write_strain_outputs", "format_strain_table"]

STRAIN_OUTPUTS = ["strain.json", "strain.vtk", "strain.png"]
NO_DIRECTION_WARNING = 0.01
"""Warn when more than this fraction of the myocardial area has no longitudinal direction."""
PLAUSIBLE_WHOLE_STRAIN = 0.75
"""Warn when a whole-myocardium mean strain (small, any component) is larger than this in magnitude: the RV's
over a beat are about -15 to -30% (longitudinal, circumferential) and -30 to -55% (area); two frames of
different ventricles that share a topology (two TomTec exports) give +100% and more."""


@dataclass(frozen=True)
class StrainJob:
    """A finished strain job: the prepared sequence, the two frames, the result and strain.json's content."""

    sequence: PreparedSequence
    reference: int
    deformed: int
    result: RegionalStrain
    document: dict


def _two_mesh_files(inputs) -> bool:
    """Two separate surface files (REFERENCE DEFORMED), whose order is the user's, not ED/ES by volume."""
    if isinstance(inputs, (str, Path)) or len(inputs) != 2:
        return False
    return all(Path(p).suffix.lower() in READERS and Path(p).is_file() for p in inputs)


def _warnings(result: RegionalStrain) -> list[str]:
    frame = result.frame
    myocardium = ~frame.valve_faces
    lost = frame.area_mm2[myocardium & frame.undefined].sum() / max(frame.area_mm2[myocardium].sum(), 1e-300)
    out = []
    if lost > NO_DIRECTION_WARNING:
        out.append(f"warning: {100 * lost:.1f}% of the myocardial area has no longitudinal direction (u is flat "
                   "there: a landmark set covers it, or a patch lies beyond a valve); it is left out of the means")
    whole = {c: result.mean_strain["small"][c]["whole"] for c in ("longitudinal", "circumferential", "area")}
    large = {c: v for c, v in whole.items() if v is not None and abs(v) > PLAUSIBLE_WHOLE_STRAIN}
    if large:
        shown = ", ".join(f"{c} {100 * v:+.0f}%" for c, v in large.items())
        out.append(f"warning: the whole myocardium's mean strain ({shown}) is beyond what a heartbeat does (within "
                   f"±{100 * PLAUSIBLE_WHOLE_STRAIN:.0f}%): are the two frames of one ventricle, in vertex "
                   "correspondence?")
    collapsed = int((result.field.defined & ~np.isfinite(result.field.small[:, 0, 0])).sum())
    if collapsed:
        out.append(f"warning: {collapsed} triangles collapse to a point in the deformed frame; their strain is "
                   "undefined and left out of the means")
    return out


def run_strain(inputs, folder=None, landmarks="auto", reference: int | None = None, deformed: int | None = None,
               progress: Callable[[str], None] | None = None) -> StrainJob:
    """Load two frames, compute the strain of ``deformed`` against ``reference``, and write the outputs.

    Parameters
    ----------
    inputs : str, Path or list of them
        Two surface files in vertex correspondence (reference first), or a sequence
        (:func:`.sequence.read_sequence`).
    folder : Path, optional
        An existing (staging) folder to write :data:`STRAIN_OUTPUTS` into.
    landmarks : LandmarkSpec
        See :func:`.prepare.prepare_surface` (found on the reference frame).
    reference, deformed : int, optional
        Frame positions (0-based). Default: for two files, the first and the second; for a sequence, ED
        and ES (the header's times, else the largest and smallest volume).
    progress : callable, optional
        Receives one line per step.

    Returns
    -------
    StrainJob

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
    >>> job = run_strain(folder, landmarks=p.landmarks)
    >>> job.reference, job.deformed                             # ED and ES, chosen by volume
    (0, 1)
    >>> tmp.cleanup()
    """
    say = teller(progress)
    if reference is not None and reference == deformed:
        raise FrameError(f"the reference and deformed frames are both frame {reference}: give two different frames")
    naming = {"roles": ("reference", "deformed")}
    two_files = _two_mesh_files(inputs)
    if two_files:  # frames 0 and 1 in the order given, whatever their names
        for given in (reference, deformed):
            if given is not None and given not in (0, 1):
                raise FrameError(f"frame {given} does not exist: two files are frames 0 (the first given) and 1")
        if reference is None and deformed is None:
            naming["given"] = "the files in the order given"
        if reference is None:
            reference = 0 if deformed is None else 1 - deformed
        if deformed is None:
            deformed = 1 - reference
    sequence = load_sequence(inputs, landmarks, ed=reference, es=deformed, keep_order=two_files, **naming)
    for line in sequence.report:
        say(f"{sequence.name}: {line}")
    ref, other = sequence.ed, sequence.es
    say(f"{sequence.name}: strain of frame {other} ({sequence.names[other]}) against frame {ref} "
        f"({sequence.names[ref]}), {len(sequence.faces)} faces")
    # a mirrored frame has the reference's edge lengths: its strain would read as none, not as an error
    check_surface(sequence.frames_mm[other], sequence.faces, f"the deformed frame ({sequence.names[other]})",
                  carried=True, intersections=False)
    result = regional_strain(sequence.frames_mm[ref], sequence.frames_mm[other], sequence.faces, sequence.landmarks,
                             sequence.valve_faces)
    warnings = sequence.warnings + _warnings(result)
    for line in warnings:
        say(f"{sequence.name}: {line}")
    frame = result.frame
    document = {"subject": sequence.name, "reference_frame": ref, "deformed_frame": other,
                "frame_names": [sequence.names[ref], sequence.names[other]], **result.document(),
                "global_circumferential": frame.global_circumferential,
                "faces": {"total": len(sequence.faces), "valve": int(frame.valve_faces.sum()),
                          "no_direction": int((frame.undefined & ~frame.valve_faces).sum())},
                "units": "dimensionless (0.1 = 10%); small = U - I, green_lagrange = (F^T F - I)/2",
                "report": sequence.report, "warnings": warnings, "files": STRAIN_OUTPUTS}
    job = StrainJob(sequence, ref, other, result, json_finite(document))
    if folder is not None:
        write_strain_outputs(Path(folder), job)
    return job


def strain_cell_data(result: RegionalStrain) -> dict[str, np.ndarray]:
    """The per-face arrays of strain.vtk: l, c, n, flags, region shares and every component of both measures."""
    frame, field = result.frame, result.field
    data = {"longitudinal": frame.longitudinal, "circumferential": frame.circumferential, "normal": frame.normal,
            "valve": frame.valve_faces, "no_direction": frame.undefined,
            "region": np.argmax(result.region_fractions, axis=1), "region_fractions": result.region_fractions}
    for measure in MEASURES:
        for component, values in field.components(measure).items():
            data[f"{measure}_{component}"] = values
    return data


def write_strain_outputs(folder: Path, job: StrainJob) -> list[Path]:
    """Write :data:`STRAIN_OUTPUTS` into ``folder`` (an existing folder; files of these names are replaced).

    Returns
    -------
    list of Path
    """
    from ..io import write_vtk_polydata
    from ..outputs.plots import plot_strain_maps

    folder, sequence, result = Path(folder), job.sequence, job.result
    reference_mm = sequence.frames_mm[job.reference]
    (folder / "strain.json").write_text(json.dumps(job.document, indent=1, allow_nan=False) + "\n")
    write_vtk_polydata(folder / "strain.vtk", reference_mm, sequence.faces,
                       point_data={"u": result.frame.u,
                                   "displacement_mm": sequence.frames_mm[job.deformed] - reference_mm},
                       cell_data=strain_cell_data(result))
    small = result.field.components("small")
    shown = {f"{name} strain {symbol}": np.where(result.frame.myocardial, small[name], np.nan)
             for name, symbol in (("circumferential", "ε_cc"), ("longitudinal", "ε_ll"))}
    plot_strain_maps(folder / "strain.png", reference_mm, sequence.faces, shown, int(sequence.landmarks.apex[0]),
                     title=f"{sequence.name}: frame {job.deformed} against frame {job.reference} (U − I)")
    return [folder / name for name in STRAIN_OUTPUTS]


def format_strain_table(job: StrainJob) -> str:
    """Plain text: regional mean small strain (%) of each component, and the global axis."""
    means = job.document["mean_strain"]["small"]
    columns = [*REGIONS, "whole"]
    names = [REGION_LABELS[r] for r in REGIONS] + ["Whole"]
    lines = [f"strain of frame {job.deformed} against frame {job.reference} (U - I, %)",
             f"{'':18}" + "".join(f"{n:>10}" for n in names)]
    for component in COMPONENTS:
        values = [means[component][r] for r in columns]
        lines.append(f"{component:18}" + "".join(f"{100 * v:10.2f}" if v is not None else f"{'-':>10}"
                                                 for v in values))
    axis = ", ".join(f"{x:.3f}" for x in job.document["global_axis"])
    lines.append(f"global longitudinal axis (apex to valves): ({axis})")
    return "\n".join(lines)
