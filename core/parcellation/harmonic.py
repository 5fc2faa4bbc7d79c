"""Step 3 (paper eq. 2): harmonic extension of the surface distances into the cavity.

Boundary values come from the input surface at the closest point, barycentrically interpolated
(fTetWild's boundary is near, not on, the input vertices). One P1 stiffness matrix and one sparse
LU factorisation serve all fields.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import splu

from ..mesh.vectors import cross
from .tetrahedralise import VolumeMesh

FLAT_VOLUME = 1e-9
"""Tetrahedra enter the stiffness with a volume of at least this times their mesh's mean edge cubed."""


class P1Stiffness:
    """P1 Laplace stiffness matrices of one tetrahedral connectivity, for any positions of its points.

    The sparsity pattern and the place of every element entry in it are worked out once; each matrix
    is then a few vectorised products and one weighted count, so the frames of a sequence (one mesh
    moved to each frame) cost little each.

    Tetrahedra that are flat to rounding (fTetWild leaves some when its optimisation is off, and
    uniform refinement splits each into 8 flat ones) have no measure, but they are not left out: the P1
    energy of a nearly flat tetrahedron grows as 1/V and in the limit demands that its four values be
    those of one linear function. Leaving such a tetrahedron out drops that condition and breaks the
    reproduction of linear fields at its vertices (measured: errors of 2 mm on a refined mesh). So each
    element enters with its volume kept at or above :data:`FLAT_VOLUME` times the mean edge cubed: a
    stiff penalty that linear fields satisfy exactly. The mesh's graph Laplacian, scaled to 1e-10 of the
    stiffness, is added for points that no tetrahedron with a face of some area holds (every other
    value moves by about 1e-10 relative).

    Parameters
    ----------
    tets : (t, 4) int array
        Tetrahedra, 0-based point indices.
    n_points : int
        Number of points (the matrices are n_points x n_points, whatever the tetrahedra use).
    """

    def __init__(self, tets: np.ndarray, n_points: int):
        self.tets = np.asarray(tets, dtype=np.int64)
        self.n = int(n_points)
        rows = np.repeat(self.tets, 4, axis=1).ravel()
        cols = np.tile(self.tets, (1, 4)).ravel()
        keys, self._slot = np.unique(rows * self.n + cols, return_inverse=True)
        self._slot = self._slot.ravel()
        self._rows, self._cols = keys // self.n, keys % self.n
        self._indptr = np.searchsorted(self._rows, np.arange(self.n + 1)).astype(np.int64)
        off_diagonal = self._rows != self._cols
        self._graph = np.where(off_diagonal, -1.0, 0.0)  # unit-weight graph Laplacian in the same slots
        degree = np.bincount(self._rows[off_diagonal], minlength=self.n)
        self._diagonal = np.flatnonzero(~off_diagonal)
        self._graph[self._diagonal] = degree[self._rows[self._diagonal]]

    def matrix(self, points_mm: np.ndarray) -> csr_matrix:
        """The (n, n) symmetric CSR matrix K_ij = integral of grad(phi_i) . grad(phi_j) (mm), plus the
        small graph Laplacian, for points (n, 3) in mm."""
        p = np.asarray(points_mm, dtype=np.float64)
        x0 = p[self.tets[:, 0]]
        e1, e2, e3 = (p[self.tets[:, i]] - x0 for i in (1, 2, 3))  # (t, 3) each, contiguous
        # 6V grad(lambda_i) for i = 1, 2, 3 are the cross products of the other two edges; lambda_0 closes.
        c1, c2, c3 = cross(e2, e3), cross(e3, e1), cross(e1, e2)
        six_volume = np.abs(np.einsum("ti,ti->t", e1, c1))
        floor = 6.0 * FLAT_VOLUME * np.sqrt(np.einsum("ti,ti->t", e1, e1)).mean() ** 3
        c = np.stack([-(c1 + c2 + c3), c1, c2, c3], axis=1)  # (t, 4, 3)
        # V grad(phi_i) . grad(phi_j) = c_i . c_j / (36 V), with V kept off zero (class docstring)
        element = c @ c.transpose(0, 2, 1)
        element /= (6.0 * np.maximum(six_volume, floor))[:, None, None]
        data = np.bincount(self._slot, weights=element.ravel(), minlength=len(self._rows))
        data += 1e-10 * np.median(data[self._diagonal]) * self._graph
        return csr_matrix((data, self._cols, self._indptr), shape=(self.n, self.n))


def stiffness_matrix(mesh: VolumeMesh) -> csr_matrix:
    """P1 Laplace stiffness matrix of a tetrahedral mesh (see :class:`P1Stiffness`).

    Parameters
    ----------
    mesh : VolumeMesh
        Points (k, 3) in mm and positively oriented tetrahedra (t, 4).

    Returns
    -------
    (k, k) scipy.sparse.csr_matrix, float64
        Symmetric K_ij = integral of grad(phi_i) . grad(phi_j) over the mesh (mm), plus the small graph
        Laplacian.
    """
    if mesh.cache.stiffness is None:
        mesh.cache.stiffness = P1Stiffness(mesh.tets, len(mesh.points_mm))
    return mesh.cache.stiffness.matrix(mesh.points_mm)


def factorise_spd(matrix):
    """Sparse LU of a symmetric positive definite matrix, in SuperLU's symmetric mode (diagonal pivots, a
    minimum-degree ordering of A + A^T): about half the fill and time of the general mode."""
    return splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})


def harmonic_extension(mesh: VolumeMesh, boundary_nodes: np.ndarray, boundary_values: np.ndarray) -> np.ndarray:
    """Solve Δu = 0 inside the mesh with u = ``boundary_values`` on ``boundary_nodes`` (P1, Dirichlet).

    One sparse LU factorisation of the interior block serves all c fields.

    Parameters
    ----------
    mesh : VolumeMesh
        Points (k, 3) in mm and tetrahedra (t, 4).
    boundary_nodes : (b,) int array
        Distinct 0-based indices of the points whose values are given.
    boundary_values : (b, c) float array
        The values at those points (their units are kept, mm for distances).

    Returns
    -------
    (k, c) float64 array
        u at every point; equal to ``boundary_values`` at ``boundary_nodes``.
    """
    K = stiffness_matrix(mesh)
    values = np.asarray(boundary_values, dtype=np.float64)
    u = np.zeros((len(mesh.points_mm), values.shape[1]))
    u[boundary_nodes] = values
    interior = np.setdiff1d(np.arange(len(mesh.points_mm)), boundary_nodes)
    if len(interior):
        rows = K[interior]
        u[interior] = factorise_spd(rows[:, interior]).solve(-(rows[:, boundary_nodes] @ values))
    return u
