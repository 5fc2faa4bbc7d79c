"""Step 3 (paper eq. 2): harmonic extension of the surface distances into the cavity.

Boundary values come from the input surface at the closest point, barycentrically interpolated
(fTetWild's boundary is near, not on, the input vertices). One P1 stiffness matrix and one sparse
LU factorisation serve all fields.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from .tetrahedralise import VolumeMesh
from .volume import tetra_volumes_mm3


@dataclass(frozen=True)
class ClosestPoints:
    """For each query point, its closest point on a triangle surface.

    Attributes
    ----------
    face : (q,) int64 array
        0-based index of the surface face the closest point lies on.
    barycentric : (q, 3) float64 array
        Weights of that face's three corners (in the order of its row of ``faces``), summing to 1.
    distance_mm : (q,) float64 array
        Distance from the query to its closest point (mm).
    """

    face: np.ndarray
    barycentric: np.ndarray
    distance_mm: np.ndarray


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric weights (…, 3) of the closest point to p on triangles abc (Ericson, RTCD §5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("...i,...i", ab, ap), np.einsum("...i,...i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("...i,...i", ab, bp), np.einsum("...i,...i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("...i,...i", ab, cp), np.einsum("...i,...i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom  # interior
        cases = [  # (condition, v, w): Ericson's tests in reverse, so the first of his to hold wins
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
             1 - (d4 - d3) / ((d4 - d3) + (d5 - d6)), (d4 - d3) / ((d4 - d3) + (d5 - d6))),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 0 * d2, d2 / (d2 - d6)),
            ((d6 >= 0) & (d5 <= d6), 0 * d6, 1 + 0 * d6),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), d1 / (d1 - d3), 0 * d1),
            ((d3 >= 0) & (d4 <= d3), 1 + 0 * d3, 0 * d3),
            ((d1 <= 0) & (d2 <= 0), 0 * d1, 0 * d1),
        ]
    for cond, cv, cw in cases:
        v, w = np.where(cond, cv, v), np.where(cond, cw, w)
    # v is the weight of b, w of c; in the edge bc case the formulas give (1 - t, t) for (b, c).
    return np.stack([1 - v - w, v, w], axis=-1)


def closest_points(query_mm: np.ndarray, vertices_mm: np.ndarray, faces: np.ndarray,
                   candidates: int = 32) -> ClosestPoints:
    """Exact closest points on a triangle surface.

    Candidates come from the nearest face centroids; a query is settled once no face whose centroid
    is farther can be closer (centroid distance minus the largest centroid-to-corner radius exceeds
    the best distance); unsettled queries are retried with more candidates.

    Parameters
    ----------
    query_mm : (q, 3) float array
        Query points (mm).
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    candidates : int
        Faces tried first per query; four times as many for each retry.

    Returns
    -------
    ClosestPoints
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    tri = v[np.asarray(faces)]  # (m, 3, 3)
    centroid = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centroid[:, None, :], axis=2).max()
    tree = cKDTree(centroid)
    q = np.asarray(query_mm, dtype=np.float64)
    face = np.zeros(len(q), dtype=np.int64)
    bary = np.zeros((len(q), 3))
    dist = np.zeros(len(q))
    todo = np.arange(len(q))
    k = min(candidates, len(centroid))
    while len(todo):
        cdist, cand = tree.query(q[todo], k=k)
        cdist, cand = cdist.reshape(len(todo), -1), cand.reshape(len(todo), -1)
        t = tri[cand]  # (r, k, 3, 3)
        w = _closest_on_triangles(q[todo][:, None, :], t[:, :, 0], t[:, :, 1], t[:, :, 2])
        pts = np.einsum("rkj,rkji->rki", w, t)
        d = np.linalg.norm(pts - q[todo][:, None, :], axis=2)
        best = np.argmin(d, axis=1)
        rows = np.arange(len(todo))
        face[todo], bary[todo], dist[todo] = cand[rows, best], w[rows, best], d[rows, best]
        settled = (cdist[:, -1] - radius >= dist[todo]) | (k == len(centroid))
        todo, k = todo[~settled], min(4 * k, len(centroid))
    return ClosestPoints(face, bary, dist)


def surface_values_at(query_mm: np.ndarray, vertices_mm: np.ndarray, faces: np.ndarray,
                      vertex_values: np.ndarray) -> np.ndarray:
    """Vertex fields interpolated at the closest surface point of each query.

    Parameters
    ----------
    query_mm : (q, 3) float array
        Query points (mm).
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    vertex_values : (n, c) float array
        Fields at the surface vertices (2-D; their units are kept, mm for distances).

    Returns
    -------
    (q, c) float64 array
        ``vertex_values`` interpolated barycentrically at each query's closest point on the surface.
    """
    cp = closest_points(query_mm, vertices_mm, faces)
    corner_values = np.asarray(vertex_values, dtype=np.float64)[np.asarray(faces)[cp.face]]  # (q, 3, c)
    return np.einsum("qj,qjc->qc", cp.barycentric, corner_values)


def stiffness_matrix(mesh: VolumeMesh):
    """P1 Laplace stiffness matrix of a tetrahedral mesh, assembled by scikit-fem.

    Tetrahedra that are flat to rounding (fTetWild leaves some when its optimisation is off) have no
    measure: they add nothing to the Dirichlet energy and are left out of the assembly. A point used
    only by flat tetrahedra would then be unattached, so the mesh's graph Laplacian, scaled to 1e-10
    of the stiffness, is added: such a point takes the mean of its neighbours, every other value moves
    by about 1e-10 relative.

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
    from skfem import Basis, ElementTetP1, MeshTet
    from skfem.models.poisson import laplace

    p, t = mesh.points_mm, mesh.tets
    edge = np.linalg.norm(p[t[:, 1]] - p[t[:, 0]], axis=1).mean()
    solid = tetra_volumes_mm3(p, t) > 1e-12 * edge**3
    basis = Basis(MeshTet(np.ascontiguousarray(p.T), np.ascontiguousarray(t[solid].T)), ElementTetP1())
    K = laplace.assemble(basis).tocoo()
    # scikit-fem sizes the matrix by the largest point index its tetrahedra use: a last point used only
    # by flat tetrahedra would make it one short, so the size is set here.
    K = csr_matrix((K.data, (K.row, K.col)), shape=(len(p), len(p)))
    return (K + 1e-10 * np.median(K.diagonal()) * _graph_laplacian(t, len(p))).tocsr()


def _graph_laplacian(tets: np.ndarray, n_points: int):
    """Graph Laplacian (unit weights) of the edges of a tetrahedral mesh."""
    from scipy.sparse import coo_matrix, diags

    tails, heads = tets[:, [0, 0, 0, 1, 1, 2]].ravel(), tets[:, [1, 2, 3, 2, 3, 3]].ravel()
    rows, cols = np.concatenate([tails, heads]), np.concatenate([heads, tails])
    adjacency = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_points, n_points)).tocsr()
    adjacency.data[:] = 1.0  # an edge shared by several tetrahedra counts once
    return diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency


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
        rhs = -(K[interior][:, boundary_nodes] @ values)
        u[interior] = splu(K[interior][:, interior].tocsc()).solve(rhs)
    return u
