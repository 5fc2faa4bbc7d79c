"""A deterministic RV-like phantom: closed ED and ES surfaces with valve caps and landmarks.

The project's demo default and test fixture. Frame (mm): z is the long axis (apex at the origin, base
up), x runs from the outflow side (-) to the inlet side (+), y from the free wall (-) to the septum (+).

The smooth wall is the unit sphere carried by a chain of diffeomorphisms of R^3 (ellipsoid scaling, a
flatter base, an apical taper, a parabolic shear that wraps the free wall round a convex septum, and a
lift of the pulmonary region along the outflow axis that is monotone along that axis), so it is embedded.
Each orifice is a plane cut of that surface (planar annulus, area-equivalent diameter by bisection),
closed by a planar disc of valve faces. The wall triangulation is the convex hull of parameter points
(annulus edges kept as Gabriel edges), relaxed in the final geometry: area-weighted tangential smoothing
pulled back through the map, and Delaunay edge flips. End systole is a smooth radial contraction towards
the LV axis (strongest at the apex, weakest in the outflow tract) with long-axis shortening towards the
base.
"""
from __future__ import annotations

import copy
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from ..errors import OptionError
from ..landmarks import Landmarks
from ..mesh.surface_meshing import (
    Subdivision,
    centroid_targets,
    compact_faces,
    delaunay_flips,
    drop_valence3,
    jitter_tangentially,
    planar_disc,
    polygon_area_centroid,
    refine_along,
    subdivide_midpoint,
)
from ..mesh.topology import HalfEdges, compact, edge_keys

__all__ = ["PhantomShape", "Phantom", "make_phantom", "subdivide_phantom", "subdivide_midpoint", "Subdivision",
           "open_two_patch_export", "irregular_variants", "phantom_sequence"]


@dataclass(frozen=True)
class PhantomShape:
    """Shape and motion parameters (lengths in mm, fractions unitless); directions need not be unit.

    Attributes
    ----------
    half_width_mm : float
        Ellipsoid semi-axis along x (inlet-outflow).
    outflow_widening : float
        In [0, 1): the outflow half is (1 + w/2), the inlet half (1 - w/2) as wide.
    half_depth_mm : float
        Semi-axis along y (free wall-septum).
    half_length_mm : float
        Semi-axis along z (apex-base).
    apical_taper : float
        Section scale at the apex relative to the base.
    base_flatness : float
        In [0, 1): 0 an ellipsoidal dome, towards 1 a flat base.
    crescent : float
        Septal bulge: horn rise / half-depth at the equator (> 1: a crescent section).
    tricuspid_normal, pulmonary_normal : tuple of 3 floats
        Outward orifice normals; the pulmonary one is also the RVOT lift direction.
    tricuspid_diameter_mm, pulmonary_diameter_mm : float
        Area-equivalent orifice diameters.
    outflow_lift_mm : float
        How far the outflow region is lifted along the pulmonary normal.
    outflow_core_radius_mm, outflow_flare_radius_mm : float
        Fully lifted within the core radius of the RVOT axis, not lifted beyond the flare radius.
    lv_radius_mm : float
        The ES contraction keeps this circle round the LV axis.
    radial_contraction_inlet, radial_contraction_outflow, radial_contraction_apex : float
        Fractions of the distance beyond the LV circle lost at ES, blended smoothly between the regions.
    long_axis_shortening : float
        Fraction of the base-apex distance lost at ES (towards the base).
    """

    half_width_mm: float = 38.0  # ellipsoid semi-axis along x (inlet-outflow)
    outflow_widening: float = 0.3  # in [0, 1): the outflow half is (1 + w/2), the inlet half (1 - w/2) wide
    half_depth_mm: float = 21.0  # semi-axis along y (free wall-septum)
    half_length_mm: float = 46.0  # semi-axis along z (apex-base)
    apical_taper: float = 0.6  # section scale at the apex relative to the base
    base_flatness: float = 0.8  # in [0, 1): 0 ellipsoidal dome, towards 1 a flat base
    crescent: float = 1.5  # septal bulge: horn rise / half-depth at the equator (>1: crescent)
    tricuspid_normal: tuple[float, float, float] = (1.4, -0.1, 1.0)  # outward orifice normals
    pulmonary_normal: tuple[float, float, float] = (-0.7, -0.3, 1.0)  # also the RVOT lift direction
    tricuspid_diameter_mm: float = 37.0  # area-equivalent orifice diameter
    pulmonary_diameter_mm: float = 23.0
    outflow_lift_mm: float = 22.0
    outflow_core_radius_mm: float = 8.0  # fully lifted within this distance of the RVOT axis
    outflow_flare_radius_mm: float = 28.0  # not lifted beyond
    lv_radius_mm: float = 32.0  # ES contraction keeps this circle round the LV axis
    # fractions of the distance beyond the LV circle lost at ES, blended smoothly between the regions
    radial_contraction_inlet: float = 0.38
    radial_contraction_outflow: float = 0.10
    radial_contraction_apex: float = 0.65
    long_axis_shortening: float = 0.08  # fraction of the base-apex distance


@dataclass(frozen=True)
class Phantom:
    """ED and ES surfaces in vertex correspondence (mm), outward faces, valve-cap flags and landmarks.

    Attributes
    ----------
    name : str
        The phantom's name.
    ed_vertices_mm, es_vertices_mm : (n, 3) float64 array
        End-diastolic and end-systolic vertices (mm), in the frame of the module docstring.
    faces : (m, 3) int64 array
        Triangles, 0-based, oriented outward; shared by both frames.
    valve_faces : (m,) bool array
        True for the faces of the two planar valve caps.
    landmarks : Landmarks
        apex = the apex vertex; tricuspid / pulmonary = annulus ring plus cap vertices (int64).
    tricuspid_ring, pulmonary_ring : (r,) int64 array
        Annulus vertex indices in order round each orifice.
    """

    name: str
    ed_vertices_mm: np.ndarray
    es_vertices_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray
    landmarks: Landmarks
    tricuspid_ring: np.ndarray  # annulus vertex indices in order round the orifice
    pulmonary_ring: np.ndarray


# ---------------------------------------------------------------------------------------------- helpers


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _orthonormal_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to ``axis`` and to each other (rows: one pair per axis)."""
    axis = np.atleast_2d(axis)
    helper = np.where(np.abs(axis[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = _unit(np.cross(axis, helper))
    return e1, np.cross(axis, e1)


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


# ------------------------------------------------------------------------------------------ the shape


class _Body:
    """The smooth embedding R^3 -> R^3 applied to the unit parameter sphere (mm out)."""

    LIFT_RAMP_MM = (-35.0, -5.0)  # along the outflow axis from its foot: not lifted below, fully above

    def __init__(self, shape: PhantomShape):
        self.s = shape
        a, b, c = shape.half_width_mm, shape.half_depth_mm, shape.half_length_mm
        self.scale = np.array([a, b, c])
        tau_equator = 1.0 - (1.0 - shape.apical_taper) * 0.25
        self.shear = shape.crescent * b / (a * a * tau_equator)  # y += shear * x^2 (1/mm)
        self.outflow = _unit(np.asarray(shape.pulmonary_normal, dtype=float))
        self.probe = _fibonacci_sphere(20000)
        e1, e2 = _orthonormal_basis(self.probe)
        jac = self.jacobian(self.probe, e1, e2, self.before_lift)
        normal = np.cross(jac[:, :, 0], jac[:, :, 1])
        self.outflow_axis_point = self.before_lift(self.probe[np.argmax(_unit(normal) @ self.outflow)][None])[0]

    def before_lift(self, u: np.ndarray) -> np.ndarray:
        """Ellipsoid, flattened base, apical taper and the crescent shear (apex at the origin)."""
        s = self.s
        p = u * self.scale
        p[:, 0] -= 0.5 * s.outflow_widening * s.half_width_mm * u[:, 0] ** 2  # monotone for |u_x| <= 1
        up = np.clip(u[:, 2], 0.0, None)
        p[:, 2] += s.half_length_mm * s.base_flatness * up * up * (1.0 - up)  # monotone in z
        t = (p[:, 2] + s.half_length_mm) / (2.0 * s.half_length_mm)  # 0 at the apex
        tau = 1.0 - (1.0 - s.apical_taper) * (1.0 - np.clip(t, 0.0, 1.0)) ** 2
        x, y = tau * p[:, 0], tau * p[:, 1]
        return np.column_stack([x, y + self.shear * x * x, p[:, 2] + s.half_length_mm])

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """Surface points (mm) of parameter points ``u``; the RVOT lift is monotone along its axis."""
        s = self.s
        p = self.before_lift(u)
        rel = p - self.outflow_axis_point
        along = rel @ self.outflow
        across = np.linalg.norm(rel - along[:, None] * self.outflow, axis=1)
        core, flare = s.outflow_core_radius_mm, s.outflow_flare_radius_mm
        lo, hi = self.LIFT_RAMP_MM
        lift = (1.0 - _smoothstep((across - core) / (flare - core))) * _smoothstep((along - lo) / (hi - lo))
        return p + (s.outflow_lift_mm * lift)[:, None] * self.outflow

    def jacobian(self, u: np.ndarray, e1: np.ndarray, e2: np.ndarray, f=None, eps: float = 1e-5) -> np.ndarray:
        """(n, 3, 2) derivative of ``f`` (default: the map) along tangents e1, e2 (central differences)."""
        f = self if f is None else f
        d1 = (f(u + eps * e1) - f(u - eps * e1)) / (2 * eps)
        d2 = (f(u + eps * e2) - f(u - eps * e2)) / (2 * eps)
        return np.stack([d1, d2], axis=2)


def _polar(centre: np.ndarray, radius: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Parameter points at angular distance ``radius`` from unit ``centre`` in azimuths ``beta``."""
    e1, e2 = _orthonormal_basis(centre)
    radius = np.asarray(radius)[..., None]
    direction = np.cos(beta)[..., None] * e1 + np.sin(beta)[..., None] * e2
    return np.cos(radius) * centre + np.sin(radius) * direction


def _polar_coordinates(centre: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1, e2 = _orthonormal_basis(centre)
    radius = np.arccos(np.clip(u @ centre, -1.0, 1.0))
    return radius, np.mod(np.arctan2(u @ e2[0], u @ e1[0]), 2 * np.pi)


@dataclass(frozen=True)
class _Orifice:
    """A plane {x . normal = level} cutting off a dome of the surface round parameter point ``centre``."""

    centre: np.ndarray
    normal: np.ndarray
    level: float
    beta: np.ndarray  # the cut in polar coordinates round ``centre`` (rad)
    radius: np.ndarray

    def inside(self, u: np.ndarray, margin: float) -> np.ndarray:
        radius, beta = _polar_coordinates(self.centre, u)
        return radius < np.interp(beta, self.beta, self.radius, period=2 * np.pi) + margin


def _section_radii(body: _Body, centre, normal, level, beta, refine: int = 30, n_r: int = 80) -> np.ndarray:
    """Angular distance from ``centre`` along each azimuth to where the surface first crosses the plane.

    Bracketed on a grid, interpolated linearly, then ``refine`` bisection steps.
    """
    r = np.linspace(0.0, 1.6, n_r)
    grid = _polar(centre, np.broadcast_to(r, (len(beta), n_r)), beta[:, None]).reshape(-1, 3)
    g = (body(grid) @ normal - level).reshape(len(beta), n_r)
    below = g < 0
    if below[:, 0].any() or not below.any(axis=1).all():
        if refine == 0:
            return np.full(len(beta), np.nan)
        raise OptionError("an orifice plane does not cut a dome off the phantom's surface: choose another orifice "
                          "normal or diameter")
    k = np.argmax(below, axis=1)
    rows = np.arange(len(beta))
    lo, hi = r[k - 1], r[k]
    if refine == 0:
        g0, g1 = g[rows, k - 1], g[rows, k]
        return lo + (hi - lo) * g0 / (g0 - g1)
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        above = body(_polar(centre, mid, beta)) @ normal > level
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return 0.5 * (lo + hi)


def _orifice(body: _Body, normal, diameter_mm: float, n_beta: int = 512) -> _Orifice:
    """The plane with the given outward normal cutting an orifice of the given area-equivalent diameter."""
    normal = _unit(np.asarray(normal, dtype=float))
    height = body(body.probe) @ normal
    centre = body.probe[np.argmax(height)]
    coarse = np.linspace(0.0, 2 * np.pi, 128, endpoint=False)
    lo, hi = 0.0, 60.0  # depth of the plane below the top (mm)
    for _ in range(30):
        depth = 0.5 * (lo + hi)
        radii = _section_radii(body, centre, normal, height.max() - depth, coarse, refine=0)
        ok = not np.isnan(radii).any()
        area = polygon_area_centroid(body(_polar(centre, radii, coarse)))[0] if ok else np.inf
        lo, hi = (depth, hi) if 2.0 * np.sqrt(area / np.pi) < diameter_mm else (lo, depth)
    level = height.max() - 0.5 * (lo + hi)
    beta = np.linspace(0.0, 2 * np.pi, n_beta, endpoint=False)
    return _Orifice(centre, normal, level, beta, _section_radii(body, centre, normal, level, beta))


def _ring_parameters(body: _Body, orifice: _Orifice, n: int) -> np.ndarray:
    """Parameter points of ``n`` annulus vertices, equally spaced in arc length (mm) along the cut."""
    fine = body(_polar(orifice.centre, orifice.radius, orifice.beta))
    step = np.linalg.norm(np.roll(fine, -1, axis=0) - fine, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    beta = np.interp(np.arange(n) / n * arc[-1], arc, np.append(orifice.beta, 2 * np.pi))
    radius = _section_radii(body, orifice.centre, orifice.normal, orifice.level, beta)
    return _polar(orifice.centre, radius, beta)


def _perimeter_mm(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1).sum())


# ------------------------------------------------------------------------------------------ meshing


def _smooth_wall(body: _Body, u: np.ndarray, faces: np.ndarray, movable: np.ndarray, step: float) -> np.ndarray:
    """Move parameter points so that their images go towards their centroid targets (pulled back)."""
    x = body(u)
    dx = (centroid_targets(x, faces) - x)[movable]
    um = u[movable]
    e1, e2 = _orthonormal_basis(um)
    jac = body.jacobian(um, e1, e2)
    normal_matrix, rhs = np.einsum("nki,nkj->nij", jac, jac), np.einsum("nki,nk->ni", jac, dx)
    du = np.linalg.solve(normal_matrix, rhs[..., None])[..., 0]  # least squares in the tangent plane
    out = u.copy()
    out[movable] = _unit(um + step * (du[:, :1] * e1 + du[:, 1:] * e2))
    return out


def _wall_faces(faces: np.ndarray, n: int, rings: list[np.ndarray], seed_vertex: int) -> np.ndarray:
    """The faces on the seed's side of the annulus loops (face adjacency never crosses an annulus edge)."""
    key = HalfEdges(faces, n).keys
    cut = np.concatenate([edge_keys(r, np.roll(r, -1), n) for r in rings])
    order = np.argsort(key, kind="stable")
    same = (key[order][1:] == key[order][:-1]) & ~np.isin(key[order][1:], cut)
    f1, f2 = order[:-1][same] // 3, order[1:][same] // 3
    graph = coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(len(faces), len(faces)))
    _, label = connected_components(graph, directed=False)
    wall = label == label[np.flatnonzero((faces == seed_vertex).any(axis=1))[0]]
    boundary = np.unique(HalfEdges(faces[wall], n).keys, return_counts=True)
    if len(faces) - wall.sum() != sum(len(r) - 2 for r in rings) or not np.array_equal(
        np.sort(boundary[0][boundary[1] == 1]), np.sort(cut)
    ):
        raise OptionError("the phantom's annuli are not clean loops of its wall triangulation: raise the resolution "
                          "or choose other shape parameters")
    return faces[wall]


def _margin(ring_u: np.ndarray) -> float:
    """Half the mean annulus edge on the parameter sphere (rad): how far wall points keep off a cut dome."""
    return 0.5 * float(np.mean(np.linalg.norm(np.roll(ring_u, -1, axis=0) - ring_u, axis=1)))


def _wall_parameters(body: _Body, orifices: list[_Orifice], rings_u: list[np.ndarray], spacing_mm: float):
    """Wall parameter points: Fibonacci probes picked with density proportional to the mapped area,
    off the cut domes, off the apex, and off the annulus edges' diametral caps (so that those edges
    are edges of the convex hull)."""
    probe = body.probe
    e1, e2 = _orthonormal_basis(probe)
    jac = body.jacobian(probe, e1, e2)
    density = np.linalg.norm(np.cross(jac[:, :, 0], jac[:, :, 1]), axis=1)  # mm^2 per parameter area
    keep = probe[:, 2] > -np.cos(0.5 * spacing_mm / np.sqrt(density[np.argmin(probe[:, 2])]))
    for orifice, ring in zip(orifices, rings_u):
        keep &= ~orifice.inside(probe, _margin(ring))
        mid = _unit(ring + np.roll(ring, -1, axis=0))
        half = np.arccos(np.clip(np.einsum("ij,ij->i", mid, ring), -1.0, 1.0))
        keep &= (probe @ mid.T < np.cos(1.3 * half)).all(axis=1)
    weight = density * keep
    n_wall = int(round(4 * np.pi * weight.mean() / (0.866 * spacing_mm**2)))  # equilateral triangles
    cumulative = np.cumsum(weight)
    return probe[np.unique(np.searchsorted(cumulative, (np.arange(n_wall) + 0.5) * cumulative[-1] / n_wall))]


# ------------------------------------------------------------------------------------------ end systole


def _end_systole(x: np.ndarray, shape: PhantomShape, base_z_mm: float) -> np.ndarray:
    """ED -> ES (mm): the distance beyond the LV circle shrinks by a fraction (radial), z towards the base.

    Both are diffeomorphisms: the fraction depends only on height and on the angle round the LV axis.
    """
    septum_y = shape.half_depth_mm * (1.0 - (1.0 - shape.apical_taper) * 0.25)  # septum at mid-height
    axis_xy = np.array([0.0, septum_y + shape.lv_radius_mm])
    rel = x[:, :2] - axis_xy
    d = np.linalg.norm(rel, axis=1)
    height = x[:, 2] / base_z_mm
    apical = 1.0 - _smoothstep(height / 0.6)
    outflow = _smoothstep((-rel[:, 0] / d - 0.2) / 0.6) * _smoothstep((height - 0.4) / 0.5)
    inlet_or_outflow = outflow * shape.radial_contraction_outflow + (1 - outflow) * shape.radial_contraction_inlet
    eps = apical * shape.radial_contraction_apex + (1 - apical) * inlet_or_outflow
    r = shape.lv_radius_mm
    y = x.copy()
    y[:, :2] = axis_xy + rel * ((r + (d - r) * (1.0 - eps)) / d)[:, None]
    y[:, 2] = base_z_mm + (x[:, 2] - base_z_mm) * (1.0 - shape.long_axis_shortening)
    return y


# ------------------------------------------------------------------------------------------ public API


def make_phantom(
    resolution: int = 36,
    shape: PhantomShape = PhantomShape(),
    relax_iterations: int = 12,
    name: str = "phantom",
) -> Phantom:
    """Deterministic RV-like phantom; ``resolution`` = vertices on the tricuspid annulus.

    Target edge length = tricuspid annulus perimeter / resolution (mm); the vertex count grows as
    resolution^2 (36: ~1,550 vertices, 46: ~2,500; 16 is about the least the default shape allows).

    Parameters
    ----------
    resolution : int
        Vertices on the tricuspid annulus, at least 8 (the pulmonary annulus gets as many as keep the
        edge length, at least 8).
    shape : PhantomShape
        Shape and motion parameters.
    relax_iterations : int
        Rounds of wall relaxation (valence-3 vertex removal, Delaunay flips, tangential smoothing).
    name : str
        The phantom's name.

    Returns
    -------
    Phantom
        Wall faces first, then the tricuspid and the pulmonary cap.

    Raises
    ------
    OptionError
        ``resolution`` below 8, orifices less than two edges apart, an orifice plane that cuts no dome
        off the surface, or annuli that are not clean loops of the wall triangulation.
    """
    for label, value in (("resolution", resolution), ("relax_iterations", relax_iterations)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise OptionError(f"{label} is {value!r}: it must be a whole number")
    resolution, relax_iterations = int(resolution), int(relax_iterations)
    if resolution < 8:
        raise OptionError(f"resolution is {resolution}: it must be at least 8 (vertices on the tricuspid annulus)")
    try:
        hash((shape, name))
    except TypeError:  # unhashable arguments (a list for a normal, say): built without the memo
        return _built(resolution, shape, relax_iterations, name)
    return copy.deepcopy(_built_once(resolution, shape, relax_iterations, name))  # the caller's own arrays


@functools.lru_cache(maxsize=16)
def _built_once(resolution: int, shape: PhantomShape, relax_iterations: int, name: str) -> Phantom:
    """:func:`_built`, once per process and arguments (0.1-0.3 s a phantom; tests, batches and the demo
    make the same ones again)."""
    return _built(resolution, shape, relax_iterations, name)


def _built(resolution: int, shape: PhantomShape, relax_iterations: int, name: str) -> Phantom:
    """The phantom of :func:`make_phantom` (arguments checked there)."""
    body = _Body(shape)
    orifices = [
        _orifice(body, shape.tricuspid_normal, shape.tricuspid_diameter_mm),
        _orifice(body, shape.pulmonary_normal, shape.pulmonary_diameter_mm),
    ]
    fine = [body(_polar(o.centre, o.radius, o.beta)) for o in orifices]
    spacing = _perimeter_mm(fine[0]) / resolution
    counts = [resolution, max(8, int(round(_perimeter_mm(fine[1]) / spacing)))]
    rings_u = [_ring_parameters(body, o, k) for o, k in zip(orifices, counts)]
    gap_mm = np.linalg.norm(fine[0][:, None] - fine[1][None], axis=2).min()
    if gap_mm < 2 * spacing:
        raise OptionError(
            f"the orifices are {gap_mm:.1f} mm apart, less than two edges ({2 * spacing:.1f} mm):"
            " raise the resolution or move them apart"
        )

    tri_ring = np.arange(counts[0])
    pul_ring = np.arange(counts[0], counts[0] + counts[1])
    apex = counts[0] + counts[1]
    u = np.vstack([rings_u[0], rings_u[1], [[0.0, 0.0, -1.0]], _wall_parameters(body, orifices, rings_u, spacing)])
    ring_vertex = np.arange(len(u)) < apex

    # wall: the hull, oriented outward, without the faces inside the two annuli; then relaxed
    faces = ConvexHull(u).simplices.astype(np.int64)
    normal = np.cross(u[faces[:, 1]] - u[faces[:, 0]], u[faces[:, 2]] - u[faces[:, 0]])
    flip = np.einsum("ij,ij->i", normal, u[faces].sum(axis=1)) < 0
    faces[flip] = faces[flip][:, ::-1]
    faces = _wall_faces(faces, len(u), [tri_ring, pul_ring], apex)
    margins = [_margin(r) for r in rings_u]
    for _ in range(relax_iterations):
        faces, keep = drop_valence3(faces, np.arange(len(u)) > apex, ring_vertex)
        u, faces = u[keep], compact_faces(faces, keep)
        ring_vertex, movable = np.arange(len(u)) < apex, np.arange(len(u)) > apex
        delaunay_flips(body(u), faces, ring_vertex)
        moved = _smooth_wall(body, u, faces, movable, 0.8)
        bad = np.any([o.inside(moved, 0.5 * m) for o, m in zip(orifices, margins)], axis=0)
        u = np.where(bad[:, None], u, moved)
    x = body(u)
    for ring, orifice in zip((tri_ring, pul_ring), orifices):  # remove the root-finding residue (~1e-9 mm)
        x[ring] -= (x[ring] @ orifice.normal - orifice.level)[:, None] * orifice.normal
    delaunay_flips(x, faces, ring_vertex)

    # valve caps: planar discs facing outward (+normal)
    all_x, all_faces, cap_vertices = [x], [faces], []
    nxt = len(x)
    for ring, orifice in zip((tri_ring, pul_ring), orifices):
        inner, local = planar_disc(x[ring], spacing)
        cap = np.concatenate([ring, np.arange(nxt, nxt + len(inner))])[local]
        xyz = np.vstack([x[ring], inner])[local]
        if np.cross(xyz[:, 1] - xyz[:, 0], xyz[:, 2] - xyz[:, 0]).sum(axis=0) @ orifice.normal < 0:
            cap = cap[:, ::-1]
        all_x.append(inner)
        all_faces.append(cap)
        cap_vertices.append(np.arange(nxt, nxt + len(inner)))
        nxt += len(inner)
    ed = np.vstack(all_x)
    faces = np.vstack(all_faces).astype(np.int64)
    valve_faces = np.arange(len(faces)) >= len(all_faces[0])
    base_z = float(ed[tri_ring, 2].mean())
    es = _end_systole(ed, shape, base_z)
    landmarks = Landmarks(
        apex=np.array([apex], dtype=np.int64),
        tricuspid=np.concatenate([tri_ring, cap_vertices[0]]).astype(np.int64),
        pulmonary=np.concatenate([pul_ring, cap_vertices[1]]).astype(np.int64),
    )
    return Phantom(
        name=name,
        ed_vertices_mm=ed,
        es_vertices_mm=es,
        faces=faces,
        valve_faces=valve_faces,
        landmarks=landmarks,
        tricuspid_ring=tri_ring.astype(np.int64),
        pulmonary_ring=pul_ring.astype(np.int64),
    )


def subdivide_phantom(phantom: Phantom, levels: int = 1) -> Phantom:
    """Midpoint-subdivide both frames ``levels`` times (flat: volumes unchanged).

    Apex keeps its vertex; each valve landmark becomes all the vertices of its valve faces, each ring
    gains its edge midpoints in order. The ES vertices of the new midpoints are the midpoints of the ES
    edges, so the frames stay in correspondence; '-subdivided' is appended to the name at each level.

    Parameters
    ----------
    phantom : Phantom
        The phantom to subdivide.
    levels : int
        Number of subdivisions; each multiplies the face count by 4.

    Returns
    -------
    Phantom
    """
    p = phantom
    for _ in range(levels):
        sub = subdivide_midpoint(p.ed_vertices_mm, p.faces, p.valve_faces)
        valves, rings = [], []
        pairs = ((p.landmarks.tricuspid, p.tricuspid_ring), (p.landmarks.pulmonary, p.pulmonary_ring))
        for landmark, ring in pairs:
            own = p.valve_faces & np.isin(p.faces, landmark).all(axis=1)
            valves.append(np.unique(sub.faces[np.tile(own, 4)]))
            rings.append(np.column_stack([ring, sub.midpoint(ring, np.roll(ring, -1))]).ravel())
        p = Phantom(
            name=f"{p.name}-subdivided",
            ed_vertices_mm=sub.vertices_mm,
            es_vertices_mm=sub.carry(p.es_vertices_mm),
            faces=sub.faces,
            valve_faces=sub.valve_faces,
            landmarks=Landmarks(p.landmarks.apex, valves[0], valves[1]),
            tricuspid_ring=rings[0],
            pulmonary_ring=rings[1],
        )
    return p


def open_two_patch_export(phantom: Phantom, frame: str = "ed", flip_every: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """A CMR-style export of a phantom frame, as model-fitting pipelines write them.

    The valve faces are removed (two open orifices), the wall is in two patches (faces split by the sign
    of their centroid's x) whose seam vertices are duplicated, and every ``flip_every``-th face is wound
    the other way. :func:`.prepare.prepare_surface` repairs it.

    Returns
    -------
    (vertices_mm (n', 3) float64, faces (m', 3) int64)
    """
    return _two_patch_wall(getattr(phantom, f"{frame}_vertices_mm"), phantom.faces[~phantom.valve_faces], flip_every)


def _two_patch_wall(vertices_mm: np.ndarray, wall_faces: np.ndarray, flip_every: int = 7):
    """The wall faces alone, split in two patches at x = 0 with the seam vertices copied, every
    ``flip_every``-th face wound the other way: (vertices (n', 3) mm, faces (m', 3))."""
    used, faces = compact(wall_faces)
    vertices = np.asarray(vertices_mm, dtype=np.float64)[used]
    second = vertices[faces].mean(axis=1)[:, 0] >= 0
    copy_of = np.unique(faces[second])  # the second patch gets its own copy of every vertex it uses
    renumber = np.full(len(vertices), -1)
    renumber[copy_of] = len(vertices) + np.arange(len(copy_of))
    faces[second] = renumber[faces[second]]
    vertices = np.vstack([vertices, vertices[copy_of]])
    faces[::flip_every] = faces[::flip_every, ::-1]
    return vertices, faces


def irregular_variants(phantom: Phantom) -> dict[str, tuple[np.ndarray, np.ndarray, object]]:
    """The phantom's ED frame triangulated as real files are: the accuracy test set.

    Returns
    -------
    dict
        name -> (vertices_mm (n, 3), faces (m, 3), landmarks): the landmarks are :class:`Landmarks` of
        these vertices, or 'auto' where the surface has open valves for :func:`.prepare.prepare_surface`
        to cap (with fans of long thin triangles) and detect.
    """
    v, f, lm = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks
    wall = np.ones(len(v), dtype=bool)
    wall[f[phantom.valve_faces].ravel()] = False
    anisotropic = refine_along(v, f, (0.0, 0.0, 1.0), rounds=2)  # aspect ratios ~4
    open_faces = compact(f[~phantom.valve_faces])
    return {
        "phantom": (v, f, lm),
        "phantom, anisotropic": (anisotropic.vertices_mm, anisotropic.faces, lm),
        "phantom, jittered": (jitter_tangentially(v, f, 0.15, seed=1, movable=wall), f, lm),
        "phantom, fan-capped valves": (v[open_faces[0]], open_faces[1], "auto"),
        "phantom, open two patches": (*open_two_patch_export(phantom), "auto"),
    }


def phantom_sequence(phantom: Phantom, n_frames: int = 25, beat_ms: float = 800.0,
                     systole_fraction: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """A beat of the phantom: ED at time 0, ES at ``systole_fraction`` of the beat, back to ED.

    Each frame is ED + s(t) (ES − ED) with s rising smoothly from 0 to 1 over systole and falling back
    over diastole (a raised cosine on each), so every frame is in vertex correspondence with ED.

    Parameters
    ----------
    phantom : Phantom
        The ED and ES frames.
    n_frames : int
        Frames over one beat (the last one before the next ED).
    beat_ms : float
        The beat's duration (ms).
    systole_fraction : float
        Where ES falls, as a fraction of the beat.

    Returns
    -------
    (frames_mm (F, n, 3) float64, times_ms (F,) float64)
    """
    if n_frames < 2:
        raise OptionError(f"n_frames is {n_frames}: a beat needs at least 2 frames")
    t = np.arange(n_frames) / n_frames
    systole = t <= systole_fraction
    phase = np.where(systole, t / systole_fraction, (1.0 - t) / (1.0 - systole_fraction))
    s = 0.5 * (1.0 - np.cos(np.pi * np.clip(phase, 0.0, 1.0)))
    frames = phantom.ed_vertices_mm[None] + s[:, None, None] * (phantom.es_vertices_mm - phantom.ed_vertices_mm)[None]
    return frames, t * beat_ms


def write_phantom_beat(folder, n_frames: int = 3, resolution: int = 16) -> tuple[Phantom, Path]:
    """A small phantom beat written as a folder of frames (``frame_00.obj``, ...), to try the readers and
    jobs on (the docstring Examples use it).

    Parameters
    ----------
    folder : str or Path
        An existing folder.
    n_frames : int
        Frames of the beat (:func:`phantom_sequence`; ED first, ES at 40% of it).
    resolution : int
        As for :func:`make_phantom`.

    Returns
    -------
    (Phantom, Path)
        The phantom (its faces and landmarks fit every frame) and the folder.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> p, folder = write_phantom_beat(tmp.name, 4)
    >>> sorted(f.name for f in folder.iterdir())
    ['frame_00.obj', 'frame_01.obj', 'frame_02.obj', 'frame_03.obj']
    >>> tmp.cleanup()
    """
    from ..io import write_surface

    phantom = make_phantom(resolution=resolution)
    frames, _ = phantom_sequence(phantom, n_frames)
    folder = Path(folder)
    for k, frame in enumerate(frames):
        write_surface(folder / f"frame_{k:02d}.obj", frame, phantom.faces)
    return phantom, folder


HARD_BEAT_SHAPE = PhantomShape(radial_contraction_inlet=0.40, radial_contraction_outflow=0.25,
                               radial_contraction_apex=0.55, long_axis_shortening=0.0)
"""The phantom's shape with a stronger contraction (EF about 55%); the long axis moves by :func:`hard_beat`."""


def beat_motion(x_mm: np.ndarray, s: float, shape: PhantomShape, base_z_mm: float, pulmonary_centre_mm: np.ndarray,
                descent_mm: float = 12.0, twist_deg: float = 10.0, outflow_shortening: float = 0.2) -> np.ndarray:
    """Points of the ED cavity's space carried to systolic phase ``s`` in [0, 1] (1 = ES), in mm.

    The radial contraction of :func:`_end_systole`, then a base descending ``descent_mm`` towards the fixed
    apex, a twist about the long axis from +``twist_deg`` at the apex to −``twist_deg`` at the base, and the
    outflow tract drawn towards the pulmonary orifice's centre (its length shortened by up to
    ``outflow_shortening``); every step, scaled by ``s``, is a diffeomorphism, so the frames stay embedded.
    """
    x = np.asarray(x_mm, dtype=np.float64)
    y = x + s * (_end_systole(x, shape, base_z_mm) - x)
    height = np.clip(y[:, 2] / base_z_mm, 0.0, 1.2)
    y[:, 2] -= s * descent_mm * height
    angle = np.radians(s * twist_deg * (1.0 - 2.0 * height))
    centre = y[:, :2].mean(axis=0)
    rel = y[:, :2] - centre
    y[:, 0] = centre[0] + np.cos(angle) * rel[:, 0] - np.sin(angle) * rel[:, 1]
    y[:, 1] = centre[1] + np.sin(angle) * rel[:, 0] + np.cos(angle) * rel[:, 1]
    pull = outflow_shortening * s * np.exp(-np.sum((x - pulmonary_centre_mm) ** 2, axis=1) / (2 * 25.0**2))
    return y + pull[:, None] * (pulmonary_centre_mm - y)


def hard_beat(n_frames: int = 25, resolution: int = 22, beat_ms: float = 800.0, systole_fraction: float = 0.4,
              anisotropy_rounds: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A demanding synthetic beat on an irregular, fitted-like triangulation: the test of a carried mesh.

    The wall of a :data:`HARD_BEAT_SHAPE` phantom is refined anisotropically along the long axis
    (``anisotropy_rounds`` rounds: triangles of aspect ratio up to about 8), opened at both valves and cut
    into two patches with duplicated seam vertices and mixed windings (as a CMR model-fitting export;
    :func:`.prepare.prepare_surface` welds it and caps the valves with fans of thin triangles). Its frames
    move by :func:`beat_motion`: EF about 55%, the base 12 mm towards the apex, ±10° of twist, the outflow
    tract shortening.

    Returns
    -------
    (frames_mm (F, n, 3) float64, faces (m, 3) int64, times_ms (F,) float64, es)
        Every frame's vertices (an open two-patch export, in correspondence), the shared faces, the
        frame times and the ES frame.
    """
    phantom = make_phantom(resolution=resolution, shape=HARD_BEAT_SHAPE, name="hard beat")
    refined = refine_along(phantom.ed_vertices_mm, phantom.faces, (0.0, 0.0, 1.0), rounds=anisotropy_rounds)
    valve = phantom.valve_faces[refined.parent_face]
    vertices, faces = _two_patch_wall(refined.vertices_mm, refined.faces[~valve])
    base_z = float(phantom.ed_vertices_mm[:, 2].max())
    pulmonary = phantom.ed_vertices_mm[phantom.pulmonary_ring].mean(axis=0)
    t = np.arange(n_frames) / n_frames
    systole = t <= systole_fraction
    phase = np.where(systole, t / systole_fraction, (1.0 - t) / (1.0 - systole_fraction))
    s = 0.5 * (1.0 - np.cos(np.pi * np.clip(phase, 0.0, 1.0)))
    frames = np.stack([beat_motion(vertices, sk, HARD_BEAT_SHAPE, base_z, pulmonary) for sk in s])
    return frames, faces, t * beat_ms, int(np.argmax(s))
