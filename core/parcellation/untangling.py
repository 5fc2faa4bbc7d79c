"""Untangling a carried volume mesh: interior points moved until its tetrahedra turn the right way again.

The harmonic extension of :mod:`.mesh_motion` moves a carried mesh's interior points smoothly, but where
the wall moves unevenly over a few millimetres (the base of a contracting RV, a thin outflow tract) it
can put an interior point on the wrong side of a face and turn tetrahedra inside out. Their points are
not pinned: only the boundary points must stay on the frame's surface. So the interior points near the
inverted tetrahedra are moved to where every tetrahedron they touch has at least a fraction
:data:`KEPT_VOLUME_FRACTION` of its ED volume, by minimising

    E(x) = Σ_t max(0, η V_t^ED − V_t(x))²

over those points x (the points of the inverted tetrahedra and :data:`RINGS` rings of neighbours, but
not the boundary's; L-BFGS: each V_t is linear in each of its points, so E is smooth and its gradient
exact), the squared-hinge form of Knupp's untangling objective (P. Knupp, *Hexahedral and tetrahedral
mesh untangling*, Eng. Comput. 17, 2001). A tetrahedron whose four points are all on the boundary is
fixed by the surface and stays as it is, and one ring of free points cannot turn back every other one
(of those left, a quarter to a third have a free point on HC 45's beat, half on HC 19's); their signed
volumes are still counted in every sum, and what they can change a region by stays in the error estimate
(:mod:`.cycle`).

Moving interior points changes neither the mesh's topology nor its boundary, so the enclosed volume
(the sum of the signed volumes) is unchanged, and the carried mesh keeps one topology over the beat.
"""
from __future__ import annotations

import numpy as np

from ..mesh.vectors import cross
from ..mesh.volume import tetra_volumes_mm3
from .tetrahedralise import VolumeMesh

__all__ = ["KEPT_VOLUME_FRACTION", "LEFT_BELOW", "untangle"]

LEFT_BELOW = 1e-6
"""Folds holding at most this fraction of the mesh's volume are left as they are: twice their volume is
in the error estimate (:mod:`.cycle`), 0.0002% of the cavity. Most frames of real beats fold a few
slivers (10⁻⁸-10⁻⁷ of the cavity); untangling those too made the median real beat 8% slower."""
KEPT_VOLUME_FRACTION = 0.1
"""η: a tetrahedron near a fold is pushed back to at least this fraction of its ED volume."""
RINGS = 1
"""How many rings of points around the inverted tetrahedra are free to move (two: the same folds left on
HC 19's and HC 45's beats, 25-30% slower)."""
MAX_ITERATIONS = 300
"""L-BFGS iterations at most."""
RELATIVE_DECREASE = 1e-4
"""L-BFGS stops once an iteration lowers E by less than this fraction of its starting value (E is scaled
by it, and the points by a length of the mesh, so neither the stop nor the steps depend on the units:
scipy's ``ftol`` alone is absolute below 1). Moving HC 45's and HC 19's beats took 0.74 s and 0.79 s with
it, against 1.10 s and 2.12 s at 1e-5, the largest fold left 0.002-0.003% of the cavity either way
(fTetWild's run-to-run spread is as large)."""


def untangle(mesh: VolumeMesh, ed_volumes_mm3: np.ndarray, volumes_mm3: np.ndarray | None = None) -> VolumeMesh:
    """``mesh`` with the interior points near its inverted tetrahedra moved to turn them back.

    Parameters
    ----------
    mesh : VolumeMesh
        A carried mesh on a frame: points (k, 3) in mm, tetrahedra (t, 4).
    ed_volumes_mm3 : (t,) float array
        The same tetrahedra's volumes on ED (mm³), the shape they are pushed back towards.
    volumes_mm3 : (t,) float array, optional
        Their volumes on ``mesh``'s points (mm³), where the caller has them already.

    Returns
    -------
    VolumeMesh
        Same tetrahedra and boundary points; ``mesh`` itself when its folds hold at most
        :data:`LEFT_BELOW` of its volume, nothing near them is free to move, or a point is not finite.
    """
    tets = mesh.tets
    if not np.isfinite(mesh.points_mm).all():
        return mesh  # a frame with points at infinity is refused by the surface checks, not untangled
    volumes = tetra_volumes_mm3(mesh.points_mm, tets) if volumes_mm3 is None else volumes_mm3
    inverted = volumes <= 0
    if -volumes[inverted].sum() <= LEFT_BELOW * volumes.sum():
        return mesh
    free = _points_near(tets, inverted, len(mesh.points_mm))
    free[mesh.boundary_nodes()] = False
    if not free.any():
        return mesh
    touched = np.flatnonzero(free[tets].any(axis=1))
    used, local = np.unique(tets[touched], return_inverse=True)
    problem = _Objective(mesh.points_mm[used], local.reshape(-1, 4), free[used],
                         KEPT_VOLUME_FRACTION * np.asarray(ed_volumes_mm3)[touched])
    if problem.scale == 0.0:  # every tetrahedron a free point touches is above its floor already
        return mesh
    from scipy.optimize import minimize  # here: 60 ms of imports a process that untangles nothing is spared

    found = minimize(problem, problem.start, jac=True, method="L-BFGS-B",
                     options={"maxiter": MAX_ITERATIONS, "ftol": RELATIVE_DECREASE, "gtol": 0.0})
    points = mesh.points_mm.copy()
    points[used[problem.free]] = problem.points_mm(found.x)
    return mesh.with_points(points)


def _points_near(tets: np.ndarray, inverted: np.ndarray, n_points: int) -> np.ndarray:
    """(k,) bool: the points of the inverted tetrahedra and :data:`RINGS` rings of neighbours."""
    near = np.zeros(n_points, dtype=bool)
    near[tets[inverted].ravel()] = True
    for _ in range(RINGS):
        near[tets[near[tets].any(axis=1)].ravel()] = True
    return near


class _Objective:
    """E / E(start) and its gradient over the free points of a small mesh (see the module docstring), in
    units of ``length_mm`` (the cube root of the mean floor), so that neither the stop nor the steps depend
    on the units; ``scale`` is 1 / E(start), 0 where E(start) is 0. :meth:`points_mm` turns a solution
    back into points."""

    def __init__(self, points_mm: np.ndarray, tets: np.ndarray, free: np.ndarray, floor_mm3: np.ndarray):
        self.points = points_mm.copy()
        self.tets = tets
        self.free = np.flatnonzero(free)
        self.floor = floor_mm3
        self.length_mm = float(np.cbrt(np.mean(np.abs(floor_mm3)))) or 1.0
        self.start = self.points[self.free].ravel() / self.length_mm
        self.scale = 1.0
        start_value = self(self.start)[0]
        self.scale = 1.0 / start_value if start_value > 0 else 0.0

    def points_mm(self, x: np.ndarray) -> np.ndarray:
        """The free points (f, 3) in mm of a solution ``x``."""
        return x.reshape(-1, 3) * self.length_mm

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.points[self.free] = self.points_mm(x)
        p = self.points
        p0 = p[self.tets[:, 0]]
        e1, e2, e3 = (p[self.tets[:, i]] - p0 for i in (1, 2, 3))
        g1, g2, g3 = cross(e2, e3) / 6, cross(e3, e1) / 6, cross(e1, e2) / 6  # dV/dp1, dV/dp2, dV/dp3
        shortfall = np.maximum(0.0, self.floor - np.einsum("ti,ti->t", e1, g1))
        corner = -2.0 * shortfall[:, None, None] * np.stack([-(g1 + g2 + g3), g1, g2, g3], axis=1)
        flat, weights = self.tets.ravel(), corner.reshape(-1, 3)
        gradient = np.stack([np.bincount(flat, weights[:, c], minlength=len(p)) for c in range(3)], axis=1)
        return self.scale * float(shortfall @ shortfall), self.scale * self.length_mm * gradient[self.free].ravel()
