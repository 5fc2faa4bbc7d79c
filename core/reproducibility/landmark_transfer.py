"""Landmarks carried from a surface to its remeshing (paper §3.4): a point to the nearest new vertex, a ring
to the chain of new vertices along it, an area to the new vertices it spans."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import LandmarkError
from ..landmarks import LANDMARK_NAMES, Landmarks, validate_landmarks
from ..mesh.closest_points import closest_points
from ..mesh.remesh import edge_lengths_mm
from ..mesh.topology import HalfEdges, boundary_loops, ranks_within

__all__ = ["transfer_landmarks", "AREA_REACH"]


AREA_REACH = np.sqrt(3.0) / 4.0
"""A landmark area takes the new vertices within this many new median edges of it (:func:`transfer_landmarks`)."""


def _new_rims(new_vertices_mm, new_faces, original_vertices_mm, original_faces):
    """For each original boundary loop, the new boundary vertices on it: a list of index arrays."""
    old_half = HalfEdges(original_faces, len(original_vertices_mm))
    new_half = HalfEdges(new_faces, len(new_vertices_mm))
    old_border, new_border = old_half.boundary(), new_half.boundary()
    old_loops = boundary_loops(old_half.tails[old_border], old_half.heads[old_border], len(original_vertices_mm))
    new_loops = boundary_loops(new_half.tails[new_border], new_half.heads[new_border], len(new_vertices_mm))
    if not old_loops:
        return [], []
    which = np.concatenate([np.full(len(lp), k) for k, lp in enumerate(old_loops)])
    tree = cKDTree(original_vertices_mm[np.concatenate(old_loops)])
    rims = [np.zeros(0, dtype=np.int64) for _ in old_loops]
    for loop in new_loops:
        owner = np.bincount(which[tree.query(new_vertices_mm[loop])[1]], minlength=len(old_loops)).argmax()
        rims[owner] = np.union1d(rims[owner], loop)
    return old_loops, rims


def _edge_samples(vertices_mm: np.ndarray, pairs: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Points (k, 3) along the edges ``pairs`` (e, 2), ends included, at most ``spacing_mm`` apart."""
    if not len(pairs):
        return np.zeros((0, 3))
    p, q = vertices_mm[pairs[:, 0]], vertices_mm[pairs[:, 1]]
    pieces = np.maximum(np.ceil(np.linalg.norm(q - p, axis=1) / spacing_mm).astype(np.int64), 1)
    edge = np.repeat(np.arange(len(pairs)), pieces + 1)
    t = ranks_within(pieces + 1) / pieces[edge]
    return p[edge] + t[:, None] * (q[edge] - p[edge])


def _carried_set(members, old_v, old_f, old_half, new_tree, spacing_mm, reach_mm, old_loops, rims) -> np.ndarray:
    """The new vertices (bool (n',)) of one landmark set of several vertices (see :func:`transfer_landmarks`)."""
    inside = np.zeros(len(old_v), dtype=bool)
    inside[members] = True
    claim = np.zeros(new_tree.n, dtype=bool)
    on_whole_rim = np.zeros(len(old_v), dtype=bool)
    for loop, rim in zip(old_loops, rims):
        if inside[loop].all():
            claim[rim] = True
            on_whole_rim[loop] = True
    set_face = inside[old_f].all(axis=1)
    in_area = np.zeros(len(old_v), dtype=bool)
    in_area[old_f[set_face].ravel()] = True
    area_edge = np.zeros(len(old_half.pairs), dtype=bool)
    area_edge[old_half.edge.reshape(-1, 3)[set_face].ravel()] = True
    ring = inside[old_half.pairs].all(axis=1) & ~area_edge & ~on_whole_rim[old_half.pairs].all(axis=1)
    points = members[~in_area[members] & ~on_whole_rim[members]]
    samples = np.vstack([old_v[points], _edge_samples(old_v, old_half.pairs[ring], spacing_mm)])
    if len(samples):
        claim[new_tree.query(samples)[1]] = True
    if not set_face.any():
        return claim
    near = new_tree.query_ball_point(old_v[members[in_area[members]]], 2.0 * reach_mm)
    near = np.unique(np.concatenate([np.asarray(n, dtype=np.int64) for n in near]))
    area = np.zeros(new_tree.n, dtype=bool)
    area[near] = closest_points(new_tree.data[near], old_v, old_f[set_face]).distance_mm <= reach_mm
    if not area.any():  # an area smaller than the new triangles: its nearest vertices
        claim[new_tree.query(old_v[members[in_area[members]]])[1]] = True
    return claim | area


def transfer_landmarks(landmarks: Landmarks, original_vertices_mm: np.ndarray, new_vertices_mm: np.ndarray,
                       original_faces: np.ndarray, new_faces: np.ndarray) -> Landmarks:
    """Landmark sets carried from a surface to its remeshing, by closest points.

    A landmark set is read as the part of the surface it spans: its vertices, the edges joining two of
    them and the faces of three of them.

    - A set of one vertex (the apex: a point) becomes the new vertex nearest to it.
    - An area (the faces of a larger set) becomes the new vertices within :data:`AREA_REACH` of the new
      median edge of it (or, if it is smaller than the new triangles, the new vertices nearest to its
      vertices). Half the spacing of rows of equilateral triangles (√3/4 of the edge) keeps the
      set's border where it was on average: no reach shrinks the set by that much, the nearest vertex
      to its border grows it.
    - A ring or a point of a larger set outside its faces (a valve annulus on a closed surface) becomes the
      new vertices nearest to it (to points along its edges at most a third of the new mesh's median
      edge apart), so that it stays an unbroken ring of new vertices about one vertex wide.
    - A set that holds every vertex of an open boundary loop (a valve rim) gets every new boundary vertex
      of that loop (and no interior vertex for it).
    - A new vertex claimed by several sets goes to the set with the nearest original vertex.

    Parameters
    ----------
    landmarks : Landmarks
        Sets of the original surface's vertex indices.
    original_vertices_mm, new_vertices_mm : (n, 3), (n', 3) float arrays
        The surfaces' vertices (mm).
    original_faces, new_faces : (m, 3), (m', 3) int arrays
        Their triangles.

    Returns
    -------
    Landmarks
        Sets of new vertex indices, sorted, each non-empty, pairwise disjoint.

    Raises
    ------
    LandmarkError
        Landmarks that do not fit the original surface, or a set left empty (the new mesh is too coarse
        to keep the sets apart).
    """
    old_v = np.asarray(original_vertices_mm, dtype=np.float64)
    new_v = np.asarray(new_vertices_mm, dtype=np.float64)
    old_f, new_f = np.asarray(original_faces, dtype=np.int64), np.asarray(new_faces, dtype=np.int64)
    validate_landmarks(landmarks, len(old_v))
    new_tree, old_half = cKDTree(new_v), HalfEdges(old_f, len(old_v))
    median_edge = float(np.median(edge_lengths_mm(new_v, new_f)))
    spacing, reach = median_edge / 3.0, AREA_REACH * median_edge
    old_loops, rims = _new_rims(new_v, new_f, old_v, old_f)
    claims, nearness = [], []
    for name in LANDMARK_NAMES:
        members = np.unique(np.asarray(getattr(landmarks, name), dtype=np.int64))
        if members.size == 1:
            claim = np.zeros(len(new_v), dtype=bool)
            claim[new_tree.query(old_v[members])[1]] = True
        else:
            claim = _carried_set(members, old_v, old_f, old_half, new_tree, spacing, reach, old_loops, rims)
        claims.append(claim)
        nearness.append(cKDTree(old_v[members]).query(new_v)[0])
    claims = np.array(claims)
    winner = np.argmin(np.where(claims, np.array(nearness), np.inf), axis=0)
    sets = {name: np.flatnonzero(claims[k] & (winner == k)) for k, name in enumerate(LANDMARK_NAMES)}
    empty = [name for name, members in sets.items() if not members.size]
    if empty:
        raise LandmarkError(f"the landmark set {', '.join(empty)} is left without vertices on the remeshed surface: "
                            "the sets lie too close for this edge length; give a smaller edge length")
    return Landmarks(**sets)
