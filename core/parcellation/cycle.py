"""The whole heartbeat (METHOD.md §5): every frame of a sequence parcellated on one carried volume mesh.

The ED frame is parcellated with the landmarks; its surface distances are carried to every other frame
by vertex correspondence, and so is its volume mesh (:mod:`.mesh_motion`), refined after each move until
the estimated discretisation error is below :data:`ACCURACY_TARGET`. A frame on which the carried mesh
would turn over more than a negligible volume is meshed afresh, and the report says so. Regional volume curves,
regional and total EF between the ED and ES frames, warnings and timings come back in a
:class:`CycleResult`; only the ED and ES frames keep their full :class:`.single_frame.Parcellation`
(region meshes), the others their volumes.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import FrameError, RVParcellationError, counted
from ..landmarks import Landmarks
from ..mesh.intersections import find_self_intersections
from ..mesh.surface_checks import check_frame_correspondence, check_no_self_intersections, check_surface
from ..workers import run_beside, workers_available
from .clipping import REGION_LABELS, REGIONS, partition_volume
from .ejection import EjectionResult, negative_ef_warnings, regional_ejection_fraction
from .harmonic import harmonic_extension
from .mesh_motion import CarriedMesh, MovedMesh, carry_mesh
from .single_frame import Parcellation, parcellate
from .tetrahedralise import BEAT_MESH, DEFAULT_MESH, SURFACE_MESH, MeshSettings, VolumeMesh, tetrahedralise

__all__ = ["FrameVolumes", "CycleResult", "parcellate_cycle", "parcellate_ed_es", "parcellate_surface",
           "discretisation_error_ml"]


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
        Tetrahedra the carried mesh turned over on this frame (with 'carried': at most
        :data:`FOLDS_TOLERATED` of the cavity, counted in ``error_ml``).
    inverted_volume_ml : float
        Their volume (ml): what :data:`FOLDS_TOLERATED` bounds on a carried frame that does not cross itself.
    timings_s : dict
        Seconds per stage.
    error_ml : dict
        Each region's estimated discretisation error (ml, :func:`discretisation_error_ml`); empty for a
        frame left out.
    crosses_itself : bool
        The frame's surface crosses itself: measured across the crossing on the carried mesh, which is not
        refined for it (the report says where).
    """

    frame: int
    time_ms: float | None
    volumes_ml: dict[str, float]
    enclosed_volume_ml: float
    volume_mesh_volume_ml: float
    mesh: str
    n_inverted: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)
    error_ml: dict[str, float] = field(default_factory=dict)
    crosses_itself: bool = False
    inverted_volume_ml: float = 0.0

    @property
    def total_ml(self) -> float:
        """The sum of the regional volumes (ml)."""
        return float(sum(self.volumes_ml.values()))

    def progress_line(self) -> str:
        """The line long work tells as this frame is done (``rvparc cycle`` prints it; Blender's status bar
        shows it): 'frame 3 (120 ms): Inlet 41.20, RVOT 20.11, Apical 30.02 ml, carried mesh, 0.21 s'."""
        when = f" ({self.time_ms:g} ms)" if self.time_ms is not None else ""
        if self.mesh == "failed":
            return f"frame {self.frame}{when}: left out (not a valid surface; the report says why)"
        volumes = ", ".join(f"{REGION_LABELS[r]} {self.volumes_ml[r]:.2f}" for r in REGIONS)
        return f"frame {self.frame}{when}: {volumes} ml, {self.mesh} mesh, {sum(self.timings_s.values()):.2f} s"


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
    ed_mesh_passes : int or None
        At most how many optimisation passes fTetWild made the kept ED mesh with: 1 (the one-pass mesh,
        which carries most beats) or the settings' ``max_iterations`` (:func:`_ed_mesh`).
    mesh_levels : tuple of int
        Tetrahedra of the carried mesh at each level, coarsest first: fTetWild's, then each refinement
        (the frames are parcellated on the last, their error estimated against the one before).
    """

    frames: list[FrameVolumes]
    ed: int
    es: int
    ed_parcellation: Parcellation
    es_parcellation: Parcellation
    report: list[str] = field(default_factory=list)
    mesh_levels: tuple[int, ...] = ()
    ed_mesh_passes: int | None = None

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


ACCURACY_TARGET = 0.002
"""The carried mesh is refined until every region's estimated discretisation error on the ED and ES
frames is below this fraction of the region (or the mesh would pass :data:`MAX_BEAT_TETRAHEDRA`); an ES
frame that crosses itself does not count (its change between levels is no measure of convergence:
:meth:`_Beat.frame`), and its note says so."""
ACCURACY_WARNING = 0.003
"""A frame whose estimate exceeds this fraction of a region is named in a warning."""
MAX_BEAT_TETRAHEDRA = 400_000
"""No further refinement once the finest level would exceed this many tetrahedra (a solve per frame)."""
FOLDS_TOLERATED = 1e-4
"""A carried mesh whose inverted tetrahedra, once untangled (:mod:`.untangling`), still hold more than this
fraction of the cavity is not used for that frame (meshed afresh); below it, twice their volume is added
to every region's error estimate (what they can move a region by at most: their signed volumes still add
up to the enclosed volume)."""

LARGE_SURFACE_FACES = 8_000
"""Above this many faces one surface is meshed without fTetWild's optimisation (which costs about 28 s
at 11k faces, against 1.5 s at TomTec's 1.9k), so without the two-level estimate."""
CROSSINGS_TOLERATED = 1e-2
"""A frame whose faces cross each other is parcellated on the carried mesh (no fresh mesh can fill it)
when the mesh's inverted tetrahedra there hold at most this fraction of the cavity (its error estimate
counts them); beyond it the frame is refused as self-intersecting. Real TomTec exports have frames whose
walls cross over a few faces (5 of the 92 export folders we have; at most 0.31% of the cavity turned over,
HC 42's ES frame with 31 crossing face pairs, before the untangling; 0.011-0.013% since, its estimate
0.31-0.76% from run to run, named in a warning)."""


def _regional_ml(mesh: VolumeMesh, boundary_values: np.ndarray) -> dict[str, float]:
    """Regional volumes (ml) of the harmonic fields on ``mesh`` with the given boundary values (b, 3)."""
    fields = harmonic_extension(mesh, mesh.boundary_nodes(), boundary_values)
    return partition_volume(mesh.points_mm, mesh.tets, fields).volumes_ml()


def discretisation_error_ml(fine: Parcellation, coarse_ml: dict[str, float], inverted_ml: float = 0.0) -> dict:
    """Each region's estimated discretisation error (ml), from two levels of one mesh.

    A third of the change under the last uniform refinement, ``|V_fine - V_coarse| / 3``: Richardson's
    estimate of the error left at the fine level for second-order convergence (P1 fields, and a boundary
    whose chords approach the surface as h²); on real TomTec frames the error against a mesh 8x finer was
    0.2-0.35 of the change, but 0.65 on HC 28's ES frame, which converges more slowly (README, *Real
    beats*). To it are added the region's share of the volume mesh's difference from the
    surface's enclosed volume (a boundary error the change does not see) and twice the volume of any
    inverted tetrahedra.

    Parameters
    ----------
    fine : Parcellation
        The frame on the finest level.
    coarse_ml : dict
        The same frame's regional volumes (ml) on the level below.
    inverted_ml : float
        The carried mesh's inverted tetrahedra (ml).

    Returns
    -------
    dict
        Region -> estimated error (ml), non-negative.
    """
    total = sum(fine.volumes_ml.values())
    boundary = abs(fine.volume_mesh_volume_ml - fine.enclosed_volume_ml)
    change = _change_ml(fine, coarse_ml)
    return {r: change[r] + boundary * fine.volumes_ml[r] / total + 2.0 * inverted_ml for r in REGIONS}


RICHARDSON_FACTOR = 1.0 / 3.0
"""The error left at the finer of two levels, as a fraction of their difference: 1 / (2**2 - 1) for
second-order convergence under halving of the edge length."""


def _change_ml(fine: Parcellation, coarse_ml: dict) -> dict:
    """Each region's Richardson estimate (ml) from its change under the last refinement."""
    return {r: RICHARDSON_FACTOR * abs(fine.volumes_ml[r] - coarse_ml[r]) for r in REGIONS}


def _worst_relative(error_ml: dict, volumes_ml: dict) -> float:
    return max(error_ml[r] / max(volumes_ml[r], 1e-12) for r in REGIONS)


def _summary(frame: int, time_ms, outcome: tuple) -> FrameVolumes:
    """The FrameVolumes of :meth:`_Beat.frame`'s ``outcome`` (a change of None: the frame crosses itself)."""
    result, error_ml, mesh, n_inverted, change, inverted_ml = outcome
    return FrameVolumes(frame, time_ms, dict(result.volumes_ml), result.enclosed_volume_ml,
                        result.volume_mesh_volume_ml, mesh, n_inverted, dict(result.timings_s), error_ml or {},
                        crosses_itself=change is None, inverted_volume_ml=inverted_ml)


@dataclass
class _Beat:
    """What every frame of one beat is parcellated with: the ED distances and the carried mesh."""

    faces: np.ndarray
    settings: MeshSettings
    carried: CarriedMesh
    ed_result: Parcellation | None = None
    notes: list[str] = field(default_factory=list)
    ed_settings: MeshSettings | None = None

    def boundary_values(self, levels: list[VolumeMesh]) -> list[np.ndarray]:
        """The ED fields at each level's boundary points (a level's points are a prefix of the next's)."""
        fields = self.ed_result.fields
        return [fields[mesh.boundary_nodes()] for mesh in levels]

    def frame(self, vertices_mm, name: str, landmarks=None, distance_method="geodesic"):
        """(Parcellation on the finest level, regional error estimate (ml), mesh kind, inverted count, and the
        Richardson part of that estimate (ml), which refinement shrinks; None on a frame that crosses itself,
        whose turned-over tetrahedra, untangled differently on each level, make that change no measure of
        convergence: HC 42's ES frame, 31 face pairs crossing, changed by 0.5% between levels and would be
        refined to 275k tetrahedra, 40x the beat's time)."""
        if landmarks is None:  # before the mesh is moved there or fTetWild sees it (it crashes on a frame
            check_surface(vertices_mm, self.faces, name, carried=True, intersections=False)  # collapsed to a point)
        start = time.perf_counter()
        moved, levels = self.carried.levels(vertices_mm, self.faces)
        moving_s = time.perf_counter() - start
        if landmarks is not None:  # the ED frame: its distances, and its fields as every frame's boundary values
            result = parcellate(vertices_mm, self.faces, landmarks, volume_mesh=levels[-1], name=name,
                                distance_method=distance_method)
            self.ed_result = result
            kind, inverted_ml, crossings = "ED", moved.inverted_volume_ml, 0
        else:
            crossings = find_self_intersections(vertices_mm, self.faces, max_pairs=1000).count
            if not crossings and moved.inverted_volume_fraction > FOLDS_TOLERATED:
                return self._fresh(vertices_mm, name, moved)
            if crossings and moved.inverted_volume_fraction > CROSSINGS_TOLERATED:
                check_no_self_intersections(vertices_mm, self.faces, name)  # refused, with where it crosses
            if crossings:  # no fresh mesh can fill it: its signed volume is measured on the carried one
                self.notes.append(f"{name} intersects itself ({counted(crossings, 'pair', 'pairs')} of faces cross): "
                                  f"parcellated on the carried ED mesh, which turns over {moved.n_inverted} "
                                  f"tetrahedra there ({moved.inverted_volume_ml * 1000:.3g} mm³, in its error "
                                  "estimate; the mesh is not refined for this frame)")
            result = parcellate(vertices_mm, self.faces, distances=self.ed_result.distances, volume_mesh=levels[-1],
                                boundary_values=self.boundary_values(levels[-1:])[0], name=name,
                                check_intersections=False)
            kind, inverted_ml = "carried", moved.inverted_volume_ml
        start = time.perf_counter()
        coarse_ml = _regional_ml(levels[-2], self.boundary_values(levels[-2:-1])[0] if landmarks is None
                                 else result.fields[levels[-2].boundary_nodes()])
        result.timings_s["carry_mesh"] = moving_s
        result.timings_s["estimate"] = time.perf_counter() - start
        return (result, discretisation_error_ml(result, coarse_ml, inverted_ml), kind, moved.n_inverted,
                None if crossings else _change_ml(result, coarse_ml), inverted_ml)

    def _fresh(self, vertices_mm, name: str, moved: MovedMesh):
        """A frame on its own mesh, refined as often as the carried one, for when the carried one folds."""
        start = time.perf_counter()
        coarse = tetrahedralise(vertices_mm, self.faces, replace(self.settings, max_edge_fraction=None))
        own = carry_mesh(coarse, vertices_mm, self.faces, refinements=len(self.carried.refinements))
        _, levels = own.levels(vertices_mm, self.faces)  # its boundary on this frame's surface, as the carried
        meshing_s = time.perf_counter() - start
        result = parcellate(vertices_mm, self.faces, distances=self.ed_result.distances, volume_mesh=levels[-1],
                            name=name)
        result.timings_s["tetrahedralise"] = meshing_s
        coarse_ml = _regional_ml(levels[-2], result.fields[levels[-2].boundary_nodes()])
        return (result, discretisation_error_ml(result, coarse_ml), "fresh", moved.n_inverted,
                _change_ml(result, coarse_ml), moved.inverted_volume_ml)


CARRY_S_PER_TETRAHEDRON = 3.5e-6
"""What carrying one frame costs per tetrahedron of the finest level (s; measured here: 0.15 s a frame on
45k tetrahedra), to plan the frames' split with a child process."""
CHILD_START_S = 0.5
"""What a child process costs before its first frame: a fresh interpreter's imports, the beat unpickled (s)."""


def _carry_frames(beat: _Beat, jobs: list[tuple], done: Callable | None = None) -> tuple[list, list[str]]:
    """Frames on the carried mesh, in order: ``[(k, FrameVolumes or the RVParcellationError that left it
    out)]`` for ``jobs`` of (k, vertices_mm, name, time_ms), and the beat's notes after them. ``done(k,
    outcome)`` is told of each as it is done."""
    out = []
    for k, vertices_mm, name, time_ms in jobs:
        try:
            outcome = _summary(k, time_ms, beat.frame(vertices_mm, name))
        except RVParcellationError as error:
            outcome = error
        out.append((k, outcome))
        if done is not None:
            done(k, outcome)
    return out, beat.notes


def _carry_all(beat: _Beat, jobs: list[tuple], done: Callable) -> None:
    """:func:`_carry_frames` of every job, ``done`` told of each in order.

    Where the work would take more than four times what a child process costs to start
    (:data:`CARRY_S_PER_TETRAHEDRON`, :data:`CHILD_START_S`) and workers are available, the later frames
    are carried in a child process (:func:`..workers.run_beside`) while this one carries the earlier ones,
    so many more that both end together: the same frames, the same figures, the beat's notes in the same
    order.
    """
    frame_s = CARRY_S_PER_TETRAHEDRON * beat.carried.finest_tetrahedra
    if len(jobs) * frame_s <= 4 * CHILD_START_S or not workers_available():
        _carry_frames(beat, jobs, done)
        return
    split = min(len(jobs) - 1, math.ceil((len(jobs) + CHILD_START_S / frame_s) / 2))
    before = len(beat.notes)
    (theirs, notes), _ = run_beside(_carry_frames, (beat, jobs[split:]),
                                    lambda: _carry_frames(beat, jobs[:split], done))
    beat.notes.extend(notes[before:])
    for k, outcome in theirs:
        done(k, outcome)


def _ed_mesh(frames_mm, faces, ed: int, settings: MeshSettings, names,
             notes: list[str]) -> tuple[CarriedMesh, MeshSettings]:
    """The beat's ED mesh, carried and refined once, and the settings it was made with: chosen for the
    beat's frames, not for ED alone.

    fTetWild's mesh with :data:`.tetrahedralise.SURFACE_MESH`'s one optimisation pass is tried first and
    moved to every frame: it is kept when it turns over at most :data:`FOLDS_TOLERATED` of the cavity on
    each valid frame (none would be meshed afresh). Otherwise the ED frame is meshed again with ``settings``
    (the beat's ten passes) and the mesh that folds on fewer frames is kept, ties going to the ten passes;
    ``notes`` says so. ``settings`` that ask for no more than one pass, or leave the optimisation to
    fTetWild's rule, are used at once. Measured on the real TomTec beats we have: the one-pass mesh,
    untangled where it folds (:mod:`.untangling`), is kept for all 87 (1.3-3 s of fTetWild saved each;
    84 of 90 before the untangling; README, *The method as implemented*).
    """
    def meshed(with_settings: MeshSettings) -> CarriedMesh:
        coarse = tetrahedralise(frames_mm[ed], faces, with_settings)
        return carry_mesh(coarse, frames_mm[ed], faces, refinements=1)

    settings = replace(settings, max_edge_fraction=None)
    quick = ed_mesh_settings(settings, SURFACE_MESH.max_iterations)
    if not settings.optimize or quick == settings:
        return meshed(settings), settings
    first = meshed(quick)
    folding = _folding_frames(first, frames_mm, faces, ed, names)
    if not folding:
        return first, quick
    again = meshed(settings)
    folding_again = _folding_frames(again, frames_mm, faces, ed, names)
    keep_again = len(folding_again) <= len(folding)
    notes.append(f"the ED volume mesh of one optimisation pass would turn over more than {FOLDS_TOLERATED:.2%} "
                 f"of the cavity on {_frames_named(folding, names)}; meshed again with up to {settings.max_iterations} "
                 f"passes, on {_frames_named(folding_again, names) if folding_again else 'no frame'}: "
                 f"{'that one' if keep_again else 'the one-pass mesh'} kept")
    return (again, settings) if keep_again else (first, quick)


def ed_mesh_settings(settings: MeshSettings, passes: int | None) -> MeshSettings:
    """The fTetWild settings of a beat's coarse ED mesh made with ``passes`` optimisation passes
    (``CycleResult.ed_mesh_passes``): the one-pass mesh's (:data:`.tetrahedralise.SURFACE_MESH`'s stopping
    rule) for one pass, else ``settings``, unrefined."""
    settings = replace(settings, max_edge_fraction=None)
    if settings.optimize and passes == SURFACE_MESH.max_iterations:
        return replace(settings, stop_energy=SURFACE_MESH.stop_energy, max_iterations=SURFACE_MESH.max_iterations)
    return settings


def _folding_frames(carried: CarriedMesh, frames_mm, faces, ed: int, names) -> list[int]:
    """The frames other than ED on which ``carried`` would turn over more than :data:`FOLDS_TOLERATED` of
    the cavity, among those a fresh mesh could replace it on (valid surfaces that do not cross themselves:
    the others are left out, or measured on the carried mesh whatever it is)."""
    out = []
    for k in range(len(frames_mm)):
        if k == ed or not np.isfinite(frames_mm[k]).all():  # (a frame with points at infinity is left out)
            continue
        if carried.levels(frames_mm[k], faces)[0].inverted_volume_fraction <= FOLDS_TOLERATED:
            continue
        try:
            check_surface(frames_mm[k], faces, names(k), carried=True, intersections=False)
        except RVParcellationError:
            continue
        if not find_self_intersections(frames_mm[k], faces, max_pairs=1).count:
            out.append(k)
    return out


def _frames_named(frames: list[int], names) -> str:
    """'frame 5', 'frame 5 and 6 more frames'."""
    more = f" and {counted(len(frames) - 1, 'more frame', 'more frames')}" if len(frames) > 1 else ""
    return f"{names(frames[0])}{more}"


def _beat_mesh(frames_mm, faces, landmarks, ed: int, checked: tuple[int, ...], settings: MeshSettings, names,
               distance_method, target_error: float):
    """The carried mesh of a beat, refined until the estimates of ED and the ``checked`` frames are below
    ``target_error`` (or the mesh would grow past :data:`MAX_BEAT_TETRAHEDRA`).

    Returns the _Beat and those frames done, ``{frame: (result, error, kind, n_inverted, change, inverted_ml)}``.
    """
    start = time.perf_counter()
    notes = []
    carried, ed_settings = _ed_mesh(frames_mm, faces, ed, settings, names, notes)
    beat = _Beat(faces, settings, carried, notes=notes, ed_settings=ed_settings)
    meshing_s = time.perf_counter() - start
    while True:
        level_notes = len(beat.notes)
        done = {ed: beat.frame(frames_mm[ed], names(ed), landmarks, distance_method)}
        done[ed][0].timings_s["tetrahedralise"] = meshing_s  # fTetWild and the mesh's anchoring, once a beat
        for k in checked:
            done[k] = beat.frame(frames_mm[k], names(k))
        # refinement can only shrink the part from the change between levels, not the folds' or the boundary's
        worst = max(_worst_relative(change, result.volumes_ml) for result, _, _, _, change, _ in done.values()
                    if change is not None)
        if worst <= target_error or 8 * beat.carried.finest_tetrahedra > MAX_BEAT_TETRAHEDRA:
            return beat, done
        del beat.notes[level_notes:]  # what these frames said of a level not kept (the next one says it again)
        beat.carried = beat.carried.refined_once_more()


def parcellate_surface(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                       mesh_settings: MeshSettings = SURFACE_MESH, distance_method: str = "geodesic",
                       target_error: float = ACCURACY_TARGET, name: str = "the surface") -> Parcellation:
    """One surface parcellated as a beat's ED frame: with its regional error estimate (``error_ml``).

    The mesh is fTetWild's with one optimisation pass (:data:`.tetrahedralise.SURFACE_MESH`: it need not
    be carried), its boundary points put on the surface, and refined until the estimate is below
    ``target_error`` (see :func:`parcellate_cycle`).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        A closed, outward surface (mm).
    faces : (m, 3) int array
        Its triangles.
    landmarks : Landmarks
        Landmark vertex sets.
    mesh_settings, distance_method, target_error
        As for :func:`parcellate_cycle`.
    name : str
        What the surface is, for messages.

    Returns
    -------
    Parcellation
        With ``error_ml`` filled; on a surface of more than :data:`LARGE_SURFACE_FACES` faces, the
        default single-frame mesh (:data:`.tetrahedralise.DEFAULT_MESH`, no optimisation) and no estimate.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> result = parcellate_surface(p.ed_vertices_mm, p.faces, p.landmarks)
    >>> all(result.error_ml[r] < 0.003 * result.volumes_ml[r] for r in result.volumes_ml)  # within 0.3%
    True
    """
    if len(faces) > LARGE_SURFACE_FACES:
        return parcellate(vertices_mm, faces, landmarks, mesh_settings=DEFAULT_MESH, name=name,
                          distance_method=distance_method)
    frames = np.asarray(vertices_mm, dtype=np.float64)[None]
    _, done = _beat_mesh(frames, faces, landmarks, 0, (), mesh_settings, lambda k: name, distance_method, target_error)
    result, error_ml, *_ = done[0]
    return replace(result, error_ml=error_ml)


def parcellate_cycle(
    frames_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, ed: int, es: int,
    times_ms: np.ndarray | None = None, mesh_settings: MeshSettings = BEAT_MESH,
    progress: Callable[[FrameVolumes, Parcellation], None] | None = None, distance_method: str = "geodesic",
    target_error: float = ACCURACY_TARGET,
) -> CycleResult:
    """Parcellate every frame of a sequence on the ED volume mesh carried to each frame.

    The ED cavity is meshed once for the beat (fTetWild with one optimisation pass where that mesh carries
    to every frame, else ``mesh_settings``' passes: :func:`_ed_mesh`), tied to the ED surface, moved to
    every frame and refined there by splits fixed on ED (:class:`.mesh_motion.CarriedMesh`); the later
    frames are carried in a child process beside this one where that pays (:func:`_carry_all`).
    Each frame is parcellated on the finest level and on the level below; the difference gives each
    region's error estimate (:func:`discretisation_error_ml`), and the mesh is refined once more while the
    estimate of the ED or ES frame is above ``target_error``. A frame on which the carried mesh would turn
    over more than :data:`FOLDS_TOLERATED` of the cavity is meshed afresh, and the report says so.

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
        How fTetWild meshes the ED frame where the one-pass mesh would fold (and any frame meshed afresh);
        its ``max_edge_fraction`` is not used (the estimate decides the refinement).
    progress : callable, optional
        ``progress(frame_volumes, parcellation)`` as each frame is done (ED first, then ES, then in order;
        the parcellation is None but for ED and ES, and for a frame left out).
    distance_method : 'geodesic' or 'heat'
        How the ED frame's surface distances are computed (:func:`.geodesics.surface_distances`).
    target_error : float
        The relative regional error estimate the mesh is refined to (default :data:`ACCURACY_TARGET`).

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

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
    >>> p = make_phantom(resolution=16)
    >>> frames, times = phantom_sequence(p, 4)
    >>> cycle = parcellate_cycle(frames, p.faces, p.landmarks, ed=0, es=2, times_ms=times)
    >>> [f.mesh for f in cycle.frames], cycle.volumes_ml().shape
    (['ED', 'carried', 'carried', 'carried'], (4, 3))
    """
    frames_mm = np.asarray(frames_mm, dtype=np.float64)
    _check_ed_es(len(frames_mm), ed, es)
    record = _FrameRecord(len(frames_mm), ed, es, times_ms, progress)
    beat, first = _beat_mesh(frames_mm, faces, landmarks, ed, (es,), mesh_settings, record.name, distance_method,
                             target_error)
    for k in (ed, es):
        record.finish(k, first[k])
    # every other frame on the carried mesh, in order; a broken one is left out
    _carry_all(beat, [(k, frames_mm[k], record.name(k), record.times[k]) for k in range(len(frames_mm))
                      if k not in record.done], record.settle)
    record.report.extend(dict.fromkeys(beat.notes))
    record.report.extend(_turned_over_note(record))
    record.report.extend(_accuracy_warnings(record))
    levels = tuple(len(beat.carried.anchors.mesh.tets) * 8**k for k in range(len(beat.carried.refinements) + 1))
    frames = [record.done[k] for k in range(len(frames_mm))]
    return CycleResult(frames, ed, es, record.results[ed], record.results[es], record.report, levels,
                       beat.ed_settings.max_iterations)


def _check_ed_es(n_frames: int, ed: int, es: int) -> None:
    """FrameError unless ED and ES are two frames of the sequence."""
    for what, index in (("ED", ed), ("ES", es)):
        if not 0 <= index < n_frames:
            raise FrameError(f"{what} frame {index} does not exist: the sequence has frames 0..{n_frames - 1}")
    if ed == es:
        raise FrameError(f"ED and ES are both frame {ed}: give two different frames")


class _FrameRecord:
    """The frames of a beat as they are done: their volumes, parcellations and the report's lines."""

    def __init__(self, n_frames: int, ed: int, es: int, times_ms, progress):
        self.n_frames, self.ed, self.es, self.progress = n_frames, ed, es, progress
        self.times = [None] * n_frames if times_ms is None else [float(t) for t in times_ms]
        self.report: list[str] = []
        self.done: dict[int, FrameVolumes] = {}
        self.results: dict[int, Parcellation] = {}

    def name(self, k: int) -> str:
        """'the ED frame' of a pair; 'the ED frame (frame 0)', 'frame 3' in a sequence."""
        role = {self.ed: "the ED frame", self.es: "the ES frame"}.get(k)
        return role if role and self.n_frames == 2 else f"{role} (frame {k})" if role else f"frame {k}"

    def finish(self, k: int, outcome) -> None:
        """Frame k (ED or ES) parcellated, kept whole: ``outcome`` is (parcellation, error_ml, mesh kind,
        inverted tets, _)."""
        result, error_ml, *_ = outcome
        self.results[k] = replace(result, error_ml=error_ml)
        self.settle(k, _summary(k, self.times[k], outcome), result)

    def settle(self, k: int, outcome, result: Parcellation | None = None) -> None:
        """Frame k done: ``outcome`` is its FrameVolumes, or the RVParcellationError that left it out (NaN
        volumes and a warning)."""
        if isinstance(outcome, RVParcellationError):
            self.report.append(f"warning: {self.name(k)} is left out: {' '.join(str(outcome).split())}")
            outcome = FrameVolumes(k, self.times[k], {r: float("nan") for r in REGIONS}, float("nan"),
                                   float("nan"), "failed")
        elif outcome.mesh == "fresh":
            self.report.append(f"{self.name(k)}: the carried ED volume mesh would invert {outcome.n_inverted} "
                               "tetrahedra; meshed afresh")
        self.done[k] = outcome
        if self.progress:
            self.progress(outcome, result)


def _frame_list(frames: list[int]) -> str:
    """Sorted frame numbers as runs: 'frames 4-13, 15 and 20-22' ('frame 4' for one)."""
    runs, start = [], frames[0]
    for previous, k in zip(frames, frames[1:] + [None]):
        if k is None or k != previous + 1:
            runs.append(f"{start}" if start == previous else f"{start}-{previous}")
            start = k
    return ("frame " if len(frames) == 1 else "frames ") + (runs[0] if len(runs) == 1 else
                                                             ", ".join(runs[:-1]) + " and " + runs[-1])


def _turned_over_note(record: _FrameRecord) -> list[str]:
    """One line naming the carried frames, not crossing themselves, on which tetrahedra stay turned over
    (each within :data:`FOLDS_TOLERATED` of the cavity, or the frame would have been meshed afresh)."""
    kept = sorted(k for k, f in record.done.items()
                  if f.mesh == "carried" and not f.crosses_itself and f.n_inverted > 0)
    if not kept:
        return []
    counts = [record.done[k].n_inverted for k in kept]
    spread = f"{min(counts)}-{max(counts)}" if min(counts) != max(counts) else f"{counts[0]}"
    return [f"{_frame_list(kept)}: the carried ED mesh keeps {spread} tetrahedra turned over that the untangling "
            f"could not undo (at most {FOLDS_TOLERATED:.2%} of the cavity a frame, counted in full in its error "
            "estimate; turned_over_tetrahedra in volumes.csv)"]


def _accuracy_warnings(record: _FrameRecord) -> list[str]:
    """A warning for each frame whose worst regional error estimate is above :data:`ACCURACY_WARNING`."""
    lines = []
    for k in range(record.n_frames):
        f = record.done[k]
        if f.error_ml and _worst_relative(f.error_ml, f.volumes_ml) > ACCURACY_WARNING:
            worst = max(REGIONS, key=lambda r: f.error_ml[r] / f.volumes_ml[r])
            # a frame crossing itself is measured across the crossing, and no refinement settles it
            why = (f"the frame's surface crosses itself, so it is measured across the crossing on the carried mesh "
                   f"({f.n_inverted} tetrahedra turned over there, counted in full) and not refined for: its "
                   "estimate is no convergence check, and its volumes can move by as much from one session to the next "
                   "(fTetWild's mesh differs between processes); "
                   "fix the crossing in the exporting software for a firm figure" if f.crosses_itself
                   else "check it with rvparc cycle --check-convergence")
            lines.append(f"warning: {record.name(k)}: the {REGION_LABELS[worst]} volume's estimated discretisation "
                         f"error is {100 * f.error_ml[worst] / f.volumes_ml[worst]:.2f}% (more than "
                         f"{100 * ACCURACY_WARNING:g}%); {why}")
    return lines


def parcellate_ed_es(
    ed_vertices_mm: np.ndarray, es_vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
    progress: Callable[[str, Parcellation], None] | None = None, mesh_settings: MeshSettings = BEAT_MESH,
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

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> beat = parcellate_ed_es(p.ed_vertices_mm, p.es_vertices_mm, p.faces, p.landmarks)
    >>> sorted(beat.ejection_fraction_percent), 40 < beat.ejection_fraction_percent["total"] < 60
    (['apical', 'inlet', 'outflow', 'total'], True)
    """
    es_vertices_mm = check_frame_correspondence(len(ed_vertices_mm), es_vertices_mm, "ES frame")
    frames = np.stack([np.asarray(ed_vertices_mm, dtype=np.float64), es_vertices_mm])
    relay = None if progress is None else (lambda summary, result: progress(("ed", "es")[summary.frame], result))
    cycle = parcellate_cycle(frames, faces, landmarks, 0, 1, mesh_settings=mesh_settings, progress=relay,
                             distance_method=distance_method)
    return EjectionResult(cycle.ed_parcellation, cycle.es_parcellation, tuple(cycle.report))
