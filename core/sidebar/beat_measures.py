"""The sidebar's Parcellate, Cycle and Strain, each one call: a surface parcellated as ``rvparc parcellate``
does, with the region of each face to colour it; a beat held in memory measured as ``rvparc cycle`` measures
a file's; and one frame's strain against the reference as ``rvparc strain`` does.

Blender only moves the frames in and the results out (per polygon); the pipeline is defined here and in
:mod:`..jobs.cycle_job`, and tested without bpy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..inputs.prepare import LandmarkSpec, PreparedSurface, prepare_surface
from ..io.tomtec import TomtecReport
from ..jobs.cycle_job import (
    CycleJob,
    cycle_document,
    cycle_rows,
    cycle_strain,
    cycle_summary,
    format_tomtec_comparison,
    tomtec_comparison,
)
from ..parcellation.cycle import CycleResult, FrameVolumes, parcellate_cycle, parcellate_surface
from ..parcellation.mesh_settings import BEAT_MESH, MeshSettings, beat_mesh
from ..parcellation.single_frame import Parcellation
from ..parcellation.triangle_split import region_area_fractions
from ..progress import Progress, teller
from ..strain.beat_strain import BeatStrain
from ..strain.surface_strain import RegionalStrain, regional_strain
from .beat_preparation import PreparedBeat, prepare_beat
from .face_transfer import face_regions

__all__ = ["MeasuredSurface", "measure_surface", "MeasuredBeat", "measure_beat", "FrameStrain", "frame_strain"]


@dataclass(frozen=True)
class MeasuredSurface:
    """One prepared surface parcellated, with the region of each of its faces.

    Attributes
    ----------
    result : Parcellation
        As :func:`..parcellation.cycle.parcellate_surface` gives it (regional volumes and their estimate).
    face_regions : (m,) int array
        The region of each prepared face (its largest share), in :data:`..parcellation.clipping.REGIONS` order.
    """

    result: Parcellation
    face_regions: np.ndarray


def measure_surface(prepared: PreparedSurface, name: str = "the surface",
                    distance_method: str = "geodesic") -> MeasuredSurface:
    """Parcellate a prepared surface as ``rvparc parcellate`` does, and give each face its region (to colour
    the surface itself, so that no region object has to lie on it). ``distance_method``: 'geodesic' or
    'heat' (:func:`.geodesics.surface_distances`).

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> from rv_parcellation.core.inputs.prepare import prepare_surface
    >>> p = make_phantom(resolution=16)
    >>> measured = measure_surface(prepare_surface(p.ed_vertices_mm, p.faces, p.landmarks))
    >>> measured.face_regions.shape == (len(p.faces),), sorted(set(measured.face_regions.tolist()))
    (True, [0, 1, 2])
    """
    result = parcellate_surface(prepared.vertices_mm, prepared.faces, prepared.landmarks, name=name,
                                distance_method=distance_method)
    return MeasuredSurface(result, face_regions(region_area_fractions(result.distances.as_columns(), prepared.faces)))


@dataclass(frozen=True)
class MeasuredBeat:
    """A beat parcellated frame by frame, with its strain against ED.

    Attributes
    ----------
    beat : PreparedBeat
        The ED frame's repair and every frame carried through it.
    cycle : CycleResult
    strain : BeatStrain
    rows : list of dict
        ``rvparc cycle``'s volumes.csv rows, one per frame.
    face_regions : (m,) int array
        The region of each prepared face on the ED surface (its largest share).
    report : list of str
        The preparation's and the cycle's lines, warnings included, once each.
    distance_method : str
        'geodesic' or 'heat'.
    mesh_settings : MeshSettings
        The settings of the beat's volume mesh.
    """

    beat: PreparedBeat
    cycle: CycleResult
    strain: BeatStrain
    rows: list
    face_regions: np.ndarray
    report: list
    distance_method: str = "geodesic"
    mesh_settings: MeshSettings = BEAT_MESH

    def job(self) -> CycleJob:
        """The beat as ``rvparc cycle`` holds it (result.json's document included), to write its files with
        :func:`.cycle_job.write_cycle_outputs` (Blender's Export Report after Parcellate Cycle)."""
        sequence = self.beat.sequence
        summary = cycle_summary(sequence, self.cycle, self.mesh_settings, distances=self.distance_method)
        return CycleJob(sequence, self.cycle, self.strain, cycle_document(sequence, self.cycle, self.strain, summary))


def measure_beat(frames_mm: np.ndarray, faces: np.ndarray, landmarks: LandmarkSpec = "auto",
                 ed: int | None = None, es: int | None = None, times_ms: np.ndarray | None = None,
                 names: tuple[str, ...] | None = None, name: str = "beat", valve_faces: np.ndarray | None = None,
                 progress: Progress | None = None, distance_method: str = "geodesic",
                 edge_length_fraction: float | None = None, tomtec_report: str = "",
                 notes: tuple[str, ...] = ()) -> MeasuredBeat:
    """Prepare a beat held in memory (:func:`.beat_preparation.prepare_beat`), parcellate every frame on one
    carried volume mesh, and take the strain of every frame against ED.

    Parameters are those of :func:`.beat_preparation.prepare_beat`; ``progress`` (:data:`~core.progress.Progress`)
    is told exactly one line per frame as it is done, the line ``rvparc cycle`` prints
    (``'<name>: frame 3 (120 ms): Inlet ... ml, carried mesh, 0.21 s'``), so a caller can count frames; it
    may raise :class:`~core.progress.Cancelled` to stop. ``distance_method``: the ED frame's distances,
    'geodesic' or 'heat'. ``edge_length_fraction``: fTetWild's edge length for the ED volume mesh
    (:func:`.mesh_settings.beat_mesh`, as ``rvparc cycle --edge-length``; None: the default).
    ``tomtec_report``: TomTec's own report as its import kept it (:meth:`..io.tomtec.TomtecReport.to_json`;
    '' for none), set beside ours as ``rvparc cycle`` does (the report line, result.json's
    ``tomtec_report``); ``notes``: what the import said, first in the report.
    """
    settings = BEAT_MESH if edge_length_fraction is None else beat_mesh(_from_single(edge_length_fraction))
    times_ms = None if times_ms is None else np.array([_from_single(t) for t in times_ms])
    beat = prepare_beat(frames_mm, faces, landmarks, ed=ed, es=es, times_ms=times_ms, names=names, name=name,
                        valve_faces=valve_faces, reference=TomtecReport.from_json(tomtec_report), notes=notes)
    sequence, say = beat.sequence, teller(progress)

    def frame_done(summary: FrameVolumes, _result) -> None:
        say(f"{name}: {summary.progress_line()}")

    cycle = parcellate_cycle(sequence.frames_mm, sequence.faces, sequence.landmarks, sequence.ed, sequence.es,
                             sequence.times_ms, settings, progress=frame_done, distance_method=distance_method)
    strain = cycle_strain(sequence, cycle)
    regions = face_regions(region_area_fractions(cycle.ed_parcellation.distances.as_columns(), sequence.faces))
    comparison = tomtec_comparison(sequence, cycle)
    compared = [] if comparison is None else [format_tomtec_comparison(comparison)]
    report = list(dict.fromkeys(sequence.report + cycle.report + cycle.warnings + compared))
    return MeasuredBeat(beat, cycle, strain, cycle_rows(cycle, strain), regions, report, distance_method, settings)


def _from_single(value: float) -> float:
    """A number Blender kept in single precision (a frame time, a preference) as the decimal it was given:
    204.88, not 204.8800048828125 (7 significant digits, what single precision holds)."""
    return float(f"{float(value):.7g}")


@dataclass(frozen=True)
class FrameStrain:
    """One frame's strain against the reference: the reference's preparation and the regional strain."""

    prepared: PreparedSurface
    result: RegionalStrain


def frame_strain(reference_mm: np.ndarray, deformed_mm: np.ndarray, faces: np.ndarray,
                 landmarks: LandmarkSpec = "auto", valve_faces: np.ndarray | None = None,
                 deformed_name: str = "the deformed frame") -> FrameStrain:
    """Prepare the reference surface, carry the deformed frame through its repair, take the strain.

    Parameters
    ----------
    reference_mm, deformed_mm : (n, 3) float arrays
        The two frames (mm) in vertex correspondence on ``faces``.
    faces : (m, 3) int array
    landmarks : LandmarkSpec
    valve_faces : (m,) bool array, optional
        Input faces known to be valve.
    deformed_name : str
        The deformed frame, for messages.
    """
    prepared = prepare_surface(reference_mm, faces, landmarks, valve_faces=valve_faces)
    carried = prepared.carry_frame(deformed_mm, deformed_name)
    return FrameStrain(prepared, regional_strain(prepared.vertices_mm, carried, prepared.faces, prepared.landmarks,
                                                 prepared.valve_faces))
