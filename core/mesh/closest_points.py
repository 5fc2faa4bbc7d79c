"""Closest points on a triangle surface: for each query point, its face, barycentric weights and distance.

Used wherever a point must be read on a surface: the harmonic extension's boundary values, mesh motion,
remeshing, registration, shape differences.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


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


class SurfaceSearch:
    """Exact closest points on one triangle surface, for many queries (the search structures built once).

    The faces are grouped by their centroid-to-corner radius (classes within a factor of 2), each class
    with a k-d tree of its centroids. For each class, a query takes the faces of the nearest centroids
    and is settled once no face of the class whose centroid is farther can be closer (centroid distance
    minus the class's largest radius exceeds the best distance so far); unsettled queries are retried
    with more candidates. Long thin faces (fan-capped valves) thus no longer make every query test many
    faces: the work stays about linear in the number of queries.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    """

    def __init__(self, vertices_mm: np.ndarray, faces: np.ndarray):
        self.vertices_mm = v = np.asarray(vertices_mm, dtype=np.float64)
        self.faces = faces = np.asarray(faces)
        self.triangles = tri = v[faces]  # (m, 3, 3)
        centroid = tri.mean(axis=1)
        radius = np.linalg.norm(tri - centroid[:, None, :], axis=2).max(axis=1)
        self.vertex_tree = cKDTree(v)
        self.on_vertex_tolerance_mm = 1e-12 * max(float(np.ptp(v, axis=0).max()), 1e-300)
        self.holder = np.full(len(v), -1, dtype=np.int64)  # a face holding each vertex
        self.holder[faces.ravel()] = np.repeat(np.arange(len(faces)), 3)
        size_class = np.floor(np.log2(np.maximum(radius, 1e-300) / max(radius.min(), 1e-300))).astype(np.int64)
        self.classes = []  # (member faces, k-d tree of their centroids, their largest radius)
        for cls in np.unique(size_class):  # the smallest faces (most of them) first: good bounds early
            members = np.flatnonzero(size_class == cls)
            self.classes.append((members, cKDTree(centroid[members]), radius[members].max()))

    def closest(self, query_mm: np.ndarray, candidates: int = 16) -> ClosestPoints:
        """The closest point on the surface of each query (q, 3) mm.

        Parameters
        ----------
        query_mm : (q, 3) float array
            Query points (mm).
        candidates : int
            Faces of each class tried first per query; four times as many for each retry.

        Returns
        -------
        ClosestPoints
        """
        faces, tri = self.faces, self.triangles
        q = np.asarray(query_mm, dtype=np.float64)
        face = np.zeros(len(q), dtype=np.int64)
        bary = np.zeros((len(q), 3))
        dist = np.full(len(q), np.inf)
        # Queries on a vertex (fTetWild keeps most input vertices when it does not optimise) are settled at
        # once: the vertex is their closest point, in any face that holds it.
        on_vertex_mm, vertex = self.vertex_tree.query(q)
        exact = on_vertex_mm <= self.on_vertex_tolerance_mm
        hit = np.flatnonzero(exact & (self.holder[vertex] >= 0))
        face[hit] = self.holder[vertex[hit]]
        bary[hit] = faces[face[hit]] == vertex[hit, None]
        dist[hit] = on_vertex_mm[hit]
        remaining = np.setdiff1d(np.arange(len(q)), hit)
        for members, tree, reach in self.classes:
            todo, k = remaining, min(candidates, len(members))
            while len(todo):
                cdist, cand = tree.query(q[todo], k=k)
                cdist, cand = cdist.reshape(len(todo), -1), members[cand.reshape(len(todo), -1)]
                t = tri[cand]  # (r, k, 3, 3)
                w = _closest_on_triangles(q[todo][:, None, :], t[:, :, 0], t[:, :, 1], t[:, :, 2])
                d = np.linalg.norm(np.einsum("rkj,rkji->rki", w, t) - q[todo][:, None, :], axis=2)
                best = np.argmin(d, axis=1)
                rows = np.arange(len(todo))
                better = d[rows, best] < dist[todo]
                hit = todo[better]
                face[hit], bary[hit], dist[hit] = (cand[rows, best][better], w[rows, best][better],
                                                   d[rows, best][better])
                settled = (cdist[:, -1] - reach >= dist[todo]) | (k == len(members))
                todo, k = todo[~settled], min(4 * k, len(members))
        return ClosestPoints(face, bary, dist)

    def points(self, closest: ClosestPoints) -> np.ndarray:
        """The closest points themselves (q, 3) mm."""
        return np.einsum("qj,qjk->qk", closest.barycentric, self.triangles[closest.face])


def closest_points(query_mm: np.ndarray, vertices_mm: np.ndarray, faces: np.ndarray,
                   candidates: int = 16) -> ClosestPoints:
    """Exact closest points on a triangle surface (:class:`SurfaceSearch`, built for this one call).

    Parameters
    ----------
    query_mm : (q, 3) float array
        Query points (mm).
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    candidates : int
        Faces of each class tried first per query; four times as many for each retry.

    Returns
    -------
    ClosestPoints
    """
    return SurfaceSearch(vertices_mm, faces).closest(query_mm, candidates)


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
