"""The whole heartbeat (METHOD.md §5): every frame of a sequence parcellated on one carried volume mesh.

The ED frame is parcellated with the landmarks; its surface distances are carried to every other frame
by vertex correspondence, and so is its volume mesh (:mod:`.mesh_motion`). A frame on which the carried
mesh would invert a tetrahedron is meshed afresh, and the report says so. Regional volume curves,
regional and total EF between the ED and ES frames, warnings and timings come back in a
:class:`CycleResult`; only the ED and ES frames keep their full :class:`.parcellation.Parcellation`
(region meshes), the others their volumes.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .clipping import REGIONS
from .ejection import EjectionResult, negative_ef_warnings, regional_ejection_fraction
from .errors import FrameError, RVParcellationError
from .landmarks import Landmarks
from .mesh_motion import anchor_volume_mesh, move_volume_mesh
from .parcellation import Parcellation, parcellate
from .surface_checks import check_frame_correspondence
from .tetrahedralise import DEFAULT_MESH, MeshSettings

__all__ = ["FrameVolumes", "CycleResult", "parcellate_cycle", "parcellate_ed_es"]


@dataclass(frozen=True)
class FrameVolumes:
    """One frame's regional volumes and how they were obtained.

    Attributes
    ----------
    frame : int
        0-based position in the sequence.
    time_ms : float or None
        The frame's time, when the sequence has times.
    volumes_ml : dict
        inlet, outflow (RVOT), apical volumes (ml).
    enclosed_volume_ml : float
        The frame's surface volume by the divergence theorem (ml).
    volume_mesh_volume_ml : float
        The volume of the tetrahedra the regions were cut from (ml).
    mesh : str
        'ED' (the ED frame's own mesh), 'carried' (the ED mesh moved to this frame), 'fresh' (meshed
        for this frame, because the carried mesh would have inverted ``n_inverted`` tetrahedra) or
        'failed' (the frame is not a valid surface with the ED faces: volumes NaN, the report says why).
    n_inverted : int
        See ``mesh``.
    timings_s : dict
        Seconds per stage.
    """

    frame: int
    time_ms: float | None
    volumes_ml: dict[str, float]
    enclosed_volume_ml: float
    volume_mesh_volume_ml: float
    mesh: str
    n_inverted: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def total_ml(self) -> float:
        """The sum of the regional volumes (ml)."""
        return float(sum(self.volumes_ml.values()))


@dataclass(frozen=True)
class CycleResult:
    """Every frame of a beat parcellated.

    Attributes
    ----------
    frames : list of FrameVolumes
        One per frame, in sequence order.
    ed, es : int
        The ED and ES frames (positions).
    ed_parcellation, es_parcellation : Parcellation
        The full results of those two frames (distances, volume mesh, region meshes).
    report : list of str
        How frames were meshed (fresh meshes where the carried one would invert), and frames left out
        ('warning: ...': a frame other than ED and ES that is not a valid surface does not stop the beat).
    """

    frames: list[FrameVolumes]
    ed: int
    es: int
    ed_parcellation: Parcellation
    es_parcellation: Parcellation
    report: list[str] = field(default_factory=list)

    def volumes_ml(self) -> np.ndarray:
        """(F, 3) regional volumes (ml), columns in :data:`.clipping.REGIONS` order."""
        return np.array([[f.volumes_ml[r] for r in REGIONS] for f in self.frames])

    @property
    def ejection_fraction_percent(self) -> dict[str, float]:
        """EF between the ED and ES frames, per region and 'total' (percent)."""
        return regional_ejection_fraction(self.frames[self.ed].volumes_ml, self.frames[self.es].volumes_ml)

    @property
    def warnings(self) -> list[str]:
        """Results that call for a look: frames left out, a larger ES than ED volume (negative EF)."""
        left_out = [line for line in self.report if line.startswith("warning:")]
        return left_out + negative_ef_warnings(self.frames[self.ed].total_ml, self.frames[self.es].total_ml)


def _summary(frame: int, time_ms, result: Parcellation, mesh: str, n_inverted: int = 0) -> FrameVolumes:
    return FrameVolumes(frame, time_ms, dict(result.volumes_ml), result.enclosed_volume_ml,
                        result.volume_mesh_volume_ml, mesh, n_inverted, dict(result.timings_s))


def _carried_frame(vertices_mm, faces, anchors, boundary_values, ed_result, mesh_settings, name):
    """(Parcellation, 'carried' or 'fresh', tetrahedra the carried mesh would invert) of one frame."""
    start = time.perf_counter()
    moved = move_volume_mesh(anchors, vertices_mm, faces)
    moving_s = time.perf_counter() - start
    if moved.n_inverted:
        result = parcellate(vertices_mm, faces, distances=ed_result.distances, mesh_settings=mesh_settings, name=name)
    else:
        result = parcellate(vertices_mm, faces, distances=ed_result.distances, volume_mesh=moved.mesh,
                            boundary_values=boundary_values, name=name)
    result.timings_s["carry_mesh"] = moving_s
    return result, "fresh" if moved.n_inverted else "carried", moved.n_inverted


def parcellate_cycle(
    frames_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, ed: int, es: int,
    times_ms: np.ndarray | None = None, mesh_settings: MeshSettings = DEFAULT_MESH,
    progress: Callable[[FrameVolumes, Parcellation], None] | None = None,
) -> CycleResult:
    """Parcellate every frame of a sequence on the ED volume mesh carried to each frame.

    Parameters
    ----------
    frames_mm : (F, n, 3) float array
        Every frame's vertices (mm), in vertex correspondence, on the same ``faces``.
    faces : (m, 3) int array
        The shared triangles (closed, outward; a prepared surface's).
    landmarks : Landmarks
        Landmark vertex sets (for the ED frame's surface distances).
    ed, es : int
        The ED and ES frames (positions in ``frames_mm``).
    times_ms : (F,) float array, optional
        Frame times (ms), recorded with the volumes.
    mesh_settings : MeshSettings
        How fTetWild meshes the ED frame (and any frame meshed afresh).
    progress : callable, optional
        ``progress(frame_volumes, parcellation)`` as each frame is done (ED first, then in order).

    Returns
    -------
    CycleResult

    Raises
    ------
    FrameError
        ``ed`` or ``es`` is not a frame, or they are the same frame.
    SurfaceError, MeshingError
        The ED or ES frame is not a valid surface, or cannot be meshed (other frames are left out, with
        a warning in the report).
    """
    frames_mm = np.asarray(frames_mm, dtype=np.float64)
    n_frames = len(frames_mm)
    for what, index in (("ED", ed), ("ES", es)):
        if not 0 <= index < n_frames:
            raise FrameError(f"{what} frame {index} does not exist: the sequence has frames 0..{n_frames - 1}")
    if ed == es:
        raise FrameError(f"ED and ES are both frame {ed}: give two different frames")
    times = [None] * n_frames if times_ms is None else [float(t) for t in times_ms]
    done: dict[int, FrameVolumes] = {}

    def finish(summary: FrameVolumes, result: Parcellation) -> None:
        done[summary.frame] = summary
        if progress:
            progress(summary, result)

    def frame_name(k: int) -> str:
        role = {ed: "the ED frame", es: "the ES frame"}.get(k)
        return role if role and n_frames == 2 else f"{role} (frame {k})" if role else f"frame {k}"

    ed_result = parcellate(frames_mm[ed], faces, landmarks, mesh_settings=mesh_settings, name=frame_name(ed))
    start = time.perf_counter()
    anchors = anchor_volume_mesh(ed_result.volume_mesh, frames_mm[ed], faces)
    boundary_values = anchors.on_surface(ed_result.distances.as_columns(), faces)
    ed_result.timings_s["anchor_mesh"] = time.perf_counter() - start
    finish(_summary(ed, times[ed], ed_result, "ED"), ed_result)
    report, es_result = [], None
    for k in range(n_frames):
        if k == ed:
            continue
        name = frame_name(k)
        try:
            result, mesh, n_inverted = _carried_frame(frames_mm[k], faces, anchors, boundary_values, ed_result,
                                                      mesh_settings, name)
        except RVParcellationError as error:
            if k == es:
                raise
            report.append(f"warning: {name} is left out: {' '.join(str(error).split())}")
            finish(FrameVolumes(k, times[k], {r: float("nan") for r in REGIONS}, float("nan"), float("nan"),
                                "failed"), None)
            continue
        if n_inverted:
            report.append(f"{name}: the carried ED volume mesh would invert {n_inverted} tetrahedra; meshed afresh")
        if k == es:
            es_result = result
        finish(_summary(k, times[k], result, mesh, n_inverted), result)
    return CycleResult([done[k] for k in range(n_frames)], ed, es, ed_result, es_result, report)


def parcellate_ed_es(
    ed_vertices_mm: np.ndarray, es_vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
    progress: Callable[[str, Parcellation], None] | None = None, mesh_settings: MeshSettings = DEFAULT_MESH,
) -> EjectionResult:
    """Parcellate ED with the landmarks, then ES with the ED distances and volume mesh carried over.

    Parameters
    ----------
    ed_vertices_mm, es_vertices_mm : (n, 3) float arrays
        The two frames (mm), in vertex correspondence, on the same ``faces`` (m, 3).
    landmarks : Landmarks
        Landmark vertex sets of the ED frame.
    progress : callable, optional
        ``progress('ed' | 'es', result)`` is called as each frame is done.
    mesh_settings : MeshSettings
        How fTetWild meshes the ED frame (and the ES frame if the carried mesh would invert).

    Returns
    -------
    EjectionResult
    """
    es_vertices_mm = check_frame_correspondence(len(ed_vertices_mm), es_vertices_mm, "ES frame")
    frames = np.stack([np.asarray(ed_vertices_mm, dtype=np.float64), es_vertices_mm])
    relay = None if progress is None else (lambda summary, result: progress(("ed", "es")[summary.frame], result))
    cycle = parcellate_cycle(frames, faces, landmarks, 0, 1, mesh_settings=mesh_settings, progress=relay)
    return EjectionResult(cycle.ed_parcellation, cycle.es_parcellation, tuple(cycle.report))
