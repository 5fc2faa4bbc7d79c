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
from dataclasses import dataclass, field, replace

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
        Tetrahedra the carried mesh turned over on this frame (with 'carried': slivers of negligible
        volume, below :data:`NEGLIGIBLE_FOLDS` of the cavity).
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


def _ed_frame(vertices_mm, faces, landmarks, settings, name, distance_method="geodesic"):
    """(Parcellation, mesh anchors, boundary values (b, 3) mm) of the ED frame."""
    result = parcellate(vertices_mm, faces, landmarks, mesh_settings=settings, name=name,
                        distance_method=distance_method)
    start = time.perf_counter()
    anchors = anchor_volume_mesh(result.volume_mesh, vertices_mm, faces)
    boundary_values = anchors.on_surface(result.distances.as_columns(), faces)
    result.timings_s["anchor_mesh"] = time.perf_counter() - start
    return result, anchors, boundary_values


def _folds(moved) -> bool:
    """Whether a moved mesh turns over more than a negligible volume of tetrahedra."""
    return moved.n_inverted > 0 and moved.inverted_volume_fraction > NEGLIGIBLE_FOLDS


def _carried_frame(vertices_mm, faces, moved, boundary_values, ed_result, settings, name) -> Parcellation:
    """One frame on the moved ED mesh, or on a fresh mesh when the moved one folds."""
    if _folds(moved):
        return parcellate(vertices_mm, faces, distances=ed_result.distances, mesh_settings=settings, name=name)
    return parcellate(vertices_mm, faces, distances=ed_result.distances, volume_mesh=moved.mesh,
                      boundary_values=boundary_values, name=name)


NEGLIGIBLE_FOLDS = 1e-5
"""Tetrahedra a carried mesh turns over are ignored when their volume is below this fraction of the
cavity's (slivers: they can change a region by twice that at most); beyond it the mesh is not used."""
SLIVER_FOLDS = 0.01
"""A carried unoptimised mesh that would invert fewer than this fraction of its tetrahedra folds at its
slivers: the ED frame is meshed again with fTetWild's optimisation (whose meshes fold less)."""


def parcellate_cycle(
    frames_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, ed: int, es: int,
    times_ms: np.ndarray | None = None, mesh_settings: MeshSettings = DEFAULT_MESH,
    progress: Callable[[FrameVolumes, Parcellation], None] | None = None, distance_method: str = "geodesic",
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
    distance_method : 'geodesic' or 'heat'
        How the ED frame's surface distances are computed (:func:`.geodesics.surface_distances`).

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

    settings, remeshed = mesh_settings, None
    while True:  # twice at most: an unoptimised ED mesh that folds at its slivers is replaced by an optimised one
        done.clear()
        report: list[str] = [] if settings is mesh_settings else [remeshed]
        ed_result, anchors, boundary_values = _ed_frame(frames_mm[ed], faces, landmarks, settings, frame_name(ed),
                                                        distance_method)
        finish(_summary(ed, times[ed], ed_result, "ED"), ed_result)
        es_result, remeshed = None, None
        for k in range(n_frames):
            if k == ed:
                continue
            name = frame_name(k)
            start = time.perf_counter()
            moved = move_volume_mesh(anchors, frames_mm[k], faces)
            moving_s = time.perf_counter() - start
            if (_folds(moved) and not ed_result.volume_mesh.topology.get("optimized", True)
                    and moved.n_inverted < SLIVER_FOLDS * len(moved.mesh.tets)):
                remeshed = (f"{name}: the carried ED volume mesh (not optimised by fTetWild) would invert "
                            f"{moved.n_inverted} of its {len(moved.mesh.tets)} tetrahedra, at slivers; the ED frame "
                            "was meshed again with fTetWild's optimisation and every frame carried on that mesh")
                break
            try:
                result = _carried_frame(frames_mm[k], faces, moved, boundary_values, ed_result, settings, name)
            except RVParcellationError as error:
                if k == es:
                    raise
                report.append(f"warning: {name} is left out: {' '.join(str(error).split())}")
                finish(FrameVolumes(k, times[k], {r: float("nan") for r in REGIONS}, float("nan"), float("nan"),
                                    "failed"), None)
                continue
            result.timings_s["carry_mesh"] = moving_s
            if _folds(moved):
                report.append(f"{name}: the carried ED volume mesh would invert {moved.n_inverted} tetrahedra; "
                              "meshed afresh")
            if k == es:
                es_result = result
            mesh = "fresh" if _folds(moved) else "carried"
            finish(_summary(k, times[k], result, mesh, moved.n_inverted), result)
        if remeshed is None:
            break
        settings = replace(settings, optimize=True)
    return CycleResult([done[k] for k in range(n_frames)], ed, es, ed_result, es_result, report)


def parcellate_ed_es(
    ed_vertices_mm: np.ndarray, es_vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
    progress: Callable[[str, Parcellation], None] | None = None, mesh_settings: MeshSettings = DEFAULT_MESH,
    distance_method: str = "geodesic",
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
    distance_method : 'geodesic' or 'heat'
        See :func:`parcellate_cycle`.

    Returns
    -------
    EjectionResult
    """
    es_vertices_mm = check_frame_correspondence(len(ed_vertices_mm), es_vertices_mm, "ES frame")
    frames = np.stack([np.asarray(ed_vertices_mm, dtype=np.float64), es_vertices_mm])
    relay = None if progress is None else (lambda summary, result: progress(("ed", "es")[summary.frame], result))
    cycle = parcellate_cycle(frames, faces, landmarks, 0, 1, mesh_settings=mesh_settings, progress=relay,
                             distance_method=distance_method)
    return EjectionResult(cycle.ed_parcellation, cycle.es_parcellation, tuple(cycle.report))
