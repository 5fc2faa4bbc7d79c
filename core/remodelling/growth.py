"""Synthetic remodelling by prescribed strain (paper §2.4; METHOD.md §8).

Local cases: per face t, ε_t(λ) = λ (v_t ⊗ v_t) g_M h in the tangent plane, where v_t is the reference
face's l or c (:mod:`.anatomical_frame`), g_M = exp(−d_M²/ω²) decays with the geodesic distance d_M to
the landmark set M (ω = 15 mm), h = 1 − exp(−d_v²/ω_v²) with d_v = min(d_t, d_p) keeps the valves still
(ω_v = 7.5 mm; the paper prints both exponents with a + sign, a typo), and ε = 0 on valve faces and faces
without a direction. A face's distances are the mean of its three vertices'. The remodelled description
(:func:`.local_description.with_strain`) is rebuilt (:mod:`.reconstruction`) and λ is found by regula
falsi (the Illinois variant: a bracket grown until the target is inside, warm starts between iterations)
so that the enclosed volume grows by the target, to 0.01 ml.

Global cases are affine maps about the centroid of the vertices: longitudinal I + t l_g⊗l_g (volume
× (1 + t)), circumferential I + t (I − l_g⊗l_g) (× (1 + t)²), scaling (1 + t) I (× (1 + t)³), t chosen
in closed form for the target.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import OptionError, SurfaceError
from ..landmarks import Landmarks
from ..mesh.stretch import largest_stretch
from ..mesh.volume import enclosed_volume_ml
from ..parcellation.geodesics import SurfaceDistances, landmark_distances
from ..progress import teller
from ..strain.anatomical_frame import AnatomicalFrame, anatomical_frame
from .cases import RemodellingCase
from .local_description import LocalDescription, describe, face_frames, with_strain
from .reconstruction import METHODS, Reconstruction, reconstruct_linear, reconstruct_log

__all__ = ["RemodelResult", "remodel", "imposed_strain", "strain_weight", "global_map", "VOLUME_TOLERANCE_ML"]

VOLUME_TOLERANCE_ML = 0.01
"""The regula falsi stops when the enclosed volume is this close to its target (ml)."""
MAX_ITERATIONS = 40
RECONSTRUCTION_TOLERANCE = 1e-7
"""Relative energy decrease at which each reconstruction of the search stops (the volume is then settled
to ~1e-4 ml, against 0.01 ml asked; 1e-8 costs 1.7x the time on the 938-vertex TomTec mesh)."""
LARGEST_STRETCH = 1.0
"""λ g h may not exceed this (a 100% stretch) nor go below −0.5 (halving): beyond, triangles fold or the
prescribed field is not a plausible remodelling."""


@dataclass(frozen=True)
class RemodelResult:
    """A remodelled surface and how it was found.

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        The remodelled vertices (same numbering and faces as the input).
    case : RemodellingCase
        What was prescribed.
    scale : float
        λ for local cases, t for global ones (dimensionless).
    imposed : (m,) float64 array
        The imposed strain along the case's direction per face, λ g h (local) or the global stretch on
        every myocardial face (dimensionless).
    direction : (m, 3) float64 array
        The direction v_t of each face (l or c; NaN where undefined).
    volume_before_ml, volume_after_ml, target_ml : float
        Enclosed volumes and the target (ml).
    iterations : int
        Regula falsi iterations (each one reconstruction).
    reconstruction : Reconstruction or None
        The last reconstruction (None for global cases).
    seconds : float
        Wall time.
    history : list of (λ, volume_ml)
        Every evaluation.
    max_valve_stretch : float
        The largest |principal stretch − 1| over the valve faces (dimensionless): how far the valves, held
        rigid by the reconstruction's weight, moved from rigid (:func:`.mesh.stretch.largest_stretch`).
    """

    vertices_mm: np.ndarray
    case: RemodellingCase
    scale: float
    imposed: np.ndarray
    direction: np.ndarray
    volume_before_ml: float
    volume_after_ml: float
    target_ml: float
    iterations: int
    reconstruction: Reconstruction | None
    seconds: float
    history: list = field(default_factory=list)
    max_valve_stretch: float = 0.0


def strain_weight(distances: SurfaceDistances, faces: np.ndarray, case: RemodellingCase,
                  frame: AnatomicalFrame) -> np.ndarray:
    """(m,) g_M h per face (dimensionless, in [0, 1)); 0 on valve faces and faces without a direction."""
    columns = distances.as_columns()[np.asarray(faces, dtype=np.int64)].mean(axis=1)  # (m, 3): d_t, d_p, d_a
    d_m = columns[:, {"tricuspid": 0, "pulmonary": 1, "apex": 2}[case.landmark]]
    d_valves = np.minimum(columns[:, 0], columns[:, 1])
    weight = np.exp(-(d_m / case.omega_mm) ** 2) * (1.0 - np.exp(-(d_valves / case.omega_valves_mm) ** 2))
    return np.where(frame.myocardial, weight, 0.0)


def imposed_strain(description: LocalDescription, frames: np.ndarray, direction: np.ndarray,
                   weight: np.ndarray, scale: float) -> np.ndarray:
    """(m, 2, 2) ε_t = scale · weight_t (v ⊗ v) in each face's own frame (v = the direction in it)."""
    v = np.einsum("mka,mk->ma", frames[:, :, :2], np.nan_to_num(direction))  # (m, 2) in (e1, e2)
    return scale * weight[:, None, None] * np.einsum("ma,mb->mab", v, v)


def global_map(case: RemodellingCase, axis: np.ndarray, relative_increase: float) -> tuple[np.ndarray, float]:
    """The 3 x 3 linear map and its t for a global case whose volume grows by ``relative_increase``."""
    growth = 1.0 + relative_increase
    if growth <= 0:
        raise OptionError(f"a volume change of {100 * relative_increase:.1f}% would leave no volume")
    outer = np.outer(axis, axis)
    if case.direction == "longitudinal":
        t = growth - 1.0
        return np.eye(3) + t * outer, t
    if case.direction == "circumferential":
        t = np.sqrt(growth) - 1.0
        return np.eye(3) + t * (np.eye(3) - outer), t
    t = np.cbrt(growth) - 1.0
    return (1.0 + t) * np.eye(3), t


def _target_ml(case: RemodellingCase, volume_ml: float, target_ml: float | None, target_percent: float | None):
    if target_ml is not None and target_percent is not None:
        raise OptionError("give the target as ml or as percent, not both")
    if target_ml is None and target_percent is None:
        target_ml, target_percent = case.target_ml, case.target_percent
    value = target_ml if target_ml is not None else volume_ml * target_percent / 100.0
    if not np.isfinite(value) or value == 0:
        raise OptionError(f"the target volume change is {value!r} ml: give a non-zero number")
    return float(value)


def remodel(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, case: RemodellingCase,
            valve_faces: np.ndarray | None = None, target_ml: float | None = None,
            target_percent: float | None = None, method: str = "log",
            distances: SurfaceDistances | None = None, frame: AnatomicalFrame | None = None,
            progress: Callable[[str], None] | None = None) -> RemodelResult:
    """Remodel a closed surface by ``case`` until its enclosed volume grows by the target.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The reference surface (mm), closed and outward.
    faces : (m, 3) int array
        Its triangles.
    landmarks : Landmarks
        Apex and valve sets.
    case : RemodellingCase
        The prescription (:mod:`.remodelling.cases`).
    valve_faces : (m,) bool array, optional
        Faces labelled as valve (never strained).
    target_ml, target_percent : float, optional
        The volume change (ml, or % of the enclosed volume); default the case's.
    method : 'log' or 'linear'
        The reconstruction.
    distances : SurfaceDistances, optional
        d_t, d_p, d_a on the reference (computed when not given).
    frame : AnatomicalFrame, optional
        The reference's anatomical frame (computed when not given).
    progress : callable, optional
        Receives one line per regula falsi step.

    Returns
    -------
    RemodelResult

    Raises
    ------
    OptionError
        An unknown method or an impossible target.
    SurfaceError
        The target cannot be reached within plausible strains (λ g h beyond −0.5 or 1), or the surface
        cannot be described (open, zero-area faces).

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.remodelling.cases import load_case
    >>> grown = remodel(p.ed_vertices_mm, p.faces, p.landmarks, load_case("apex_circumferential"),
    ...                 p.valve_faces, target_ml=1.0)
    >>> round(grown.volume_after_ml - grown.volume_before_ml, 1)
    1.0
    >>> grown.max_valve_stretch < 1e-3                          # the valves keep their shape
    True
    """
    clock = time.perf_counter()
    if method not in METHODS:
        raise OptionError(f"reconstruction method {method!r}: use {' or '.join(METHODS)}")
    say = teller(progress)
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if frame is None:
        frame = anatomical_frame(v, f, landmarks, valve_faces)
    before = enclosed_volume_ml(v, f)
    target = _target_ml(case, before, target_ml, target_percent)
    if case.kind == "global":
        matrix, t = global_map(case, frame.global_longitudinal, target / before)
        centre = v.mean(axis=0)
        remodelled = (v - centre) @ matrix.T + centre
        imposed = np.where(frame.myocardial, t, np.nan)
        direction = np.tile(frame.global_longitudinal, (len(f), 1))
        return RemodelResult(remodelled, case, t, imposed, direction, before, enclosed_volume_ml(remodelled, f),
                             target, 0, None, time.perf_counter() - clock,
                             max_valve_stretch=largest_stretch(v, remodelled, f, frame.valve_faces))
    if distances is None:
        distances = landmark_distances(v, f, landmarks)
    weight = strain_weight(distances, f, case, frame)
    if weight.max() <= 0:
        raise SurfaceError(f"the strain of case {case.name!r} is zero on every myocardial face: its landmark is "
                           "farther than a few ω from all of them, or covered by the valves")
    direction = frame.longitudinal if case.direction == "longitudinal" else frame.circumferential
    reference = replace(describe(v, f), face_weight=np.where(frame.valve_faces, case.valve_weight, 1.0))
    frames = face_frames(v, f)
    anchor = int(np.argmin(np.where(np.isfinite(weight), weight, np.inf)))  # an unstrained face holds the gauge
    state = {"warm": None}

    def volume(scale: float) -> float:
        description = with_strain(reference, imposed_strain(reference, frames, direction, weight, scale))
        if method == "linear":
            result = reconstruct_linear(description, v, anchor)
        else:
            result = reconstruct_log(description, v, anchor, start=state["warm"] or "reference",
                                     tolerance=RECONSTRUCTION_TOLERANCE)
        state["warm"], state["last"] = result, result
        folded = _folded_faces(result.vertices_mm, f, result.frames)
        if folded:
            raise SurfaceError(f"at λ = {scale:.3g} the remodelled surface turns {folded} triangles over before "
                               "reaching the target: choose a smaller target or a wider ω")
        return enclosed_volume_ml(result.vertices_mm, f)

    scale, history = _regula_falsi(volume, before + target, weight.max(), case.omega_mm, say)
    # the last evaluation is the accepted one (regula falsi evaluates the answer last)
    result = state["last"]
    return RemodelResult(result.vertices_mm, case, scale, np.where(frame.myocardial, scale * weight, np.nan),
                         direction, before, history[-1][1], target, len(history), result,
                         time.perf_counter() - clock, history,
                         largest_stretch(v, result.vertices_mm, f, frame.valve_faces))


def _folded_faces(vertices_mm: np.ndarray, faces: np.ndarray, frames: np.ndarray) -> int:
    """How many rebuilt triangles face against their own frame's normal (turned over)."""
    x = vertices_mm[faces]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    return int((np.einsum("mi,mi->m", normal, frames[:, :, 2]) < 0).sum())


def _regula_falsi(volume: Callable[[float], float], goal_ml: float, largest_weight: float, omega_mm: float,
                  say):
    """λ with volume(λ) = goal_ml to :data:`VOLUME_TOLERANCE_ML`: Illinois regula falsi on a grown bracket.

    Returns (λ, history) with the accepted λ evaluated last.
    """
    history = []

    def g(scale: float) -> float:
        value = volume(scale)
        history.append((scale, value))
        say(f"λ = {scale:.5f}: volume {value:.3f} ml (goal {goal_ml:.3f})")
        return value - goal_ml

    low, g_low = 0.0, g(0.0)
    if abs(g_low) <= VOLUME_TOLERANCE_ML:
        return 0.0, history
    sign = 1.0 if g_low < 0 else -1.0  # growth needs λ > 0 (a stretch), shrinkage λ < 0
    limit = (LARGEST_STRETCH if sign > 0 else 0.5) / largest_weight
    high = sign * min(0.1 / largest_weight, limit)
    g_high = g(high)
    while g_high * g_low > 0:  # grow the bracket until the goal is inside (secant guess, at least doubled)
        if abs(high) >= limit * (1 - 1e-12):
            raise SurfaceError(f"the target volume cannot be reached: at the largest plausible strain "
                               f"(λ g h = {sign * limit * largest_weight:+.2f}) the volume is {history[-1][1]:.2f} ml, "
                               f"the goal {goal_ml:.2f} ml; choose a smaller target or a wider ω")
        slope = (g_high - g_low) / (high - low)
        if slope <= 0:  # the volume turned back (it must rise with λ: a stretch grows it, a shortening, λ < 0,
            # shrinks it): the strain folds the wall instead of changing its volume
            best = max(history, key=lambda h: sign * h[1])
            how = (f"the volume moves away from the goal of {goal_ml:.2f} ml from the start (at λ = {high:.3g} it is "
                   f"{g_high + goal_ml:.2f} ml, against {history[0][1]:.2f} ml unstrained)" if best[0] == 0 else
                   f"the volume turns back near {best[1]:.2f} ml (λ = {best[0]:.3g}), short of the goal of "
                   f"{goal_ml:.2f} ml")
            raise SurfaceError(f"the target volume cannot be reached: {how}; a local strain with ω = {omega_mm:g} mm "
                               "cannot change this ventricle so: choose a smaller target (--target-ml), another "
                               "case or a wider ω")
        secant = high - g_high / slope
        low, g_low = high, g_high
        high = sign * min(max(abs(high) * 2.0, 1.25 * abs(secant)), limit)
        g_high = g(high)
    if abs(g_high) <= VOLUME_TOLERANCE_ML:
        return high, history
    a, g_a, b, g_b, side = low, g_low, high, g_high, 0
    for _ in range(MAX_ITERATIONS):
        c = (a * g_b - b * g_a) / (g_b - g_a)
        g_c = g(c)
        if abs(g_c) <= VOLUME_TOLERANCE_ML:
            return c, history
        if g_c * g_b > 0:  # c replaces b; Illinois: halve a's value when a is kept twice running
            b, g_b = c, g_c
            g_a = g_a / 2.0 if side == -1 else g_a
            side = -1
        else:
            a, g_a = c, g_c
            g_b = g_b / 2.0 if side == +1 else g_b
            side = +1
    raise SurfaceError(f"the volume did not reach its target within {MAX_ITERATIONS} steps "
                       f"(last {history[-1][1]:.3f} ml, goal {goal_ml:.3f} ml)")
