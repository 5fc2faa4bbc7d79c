"""Building and improving triangle meshes: Delaunay edge flips, valence-3 vertex removal, centroid
smoothing targets, planar discs closing a ring, rings zipped together, midpoint subdivision.

General tools on (vertices_mm (n, 3), faces (m, 3)) arrays, used by the phantom generator and the tests;
nothing here knows about ventricles.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .topology import HalfEdges, edge_keys
from .volume import face_areas_mm2

__all__ = ["Subdivision", "subdivide_midpoint", "Refinement", "bisect_edges", "refine_along", "jitter_tangentially",
           "delaunay_flips", "centroid_targets", "drop_valence3",
           "compact_faces", "planar_disc", "zip_rings", "polygon_area_centroid"]


@dataclass(frozen=True)
class Subdivision:
    """Result of a midpoint subdivision: old vertices keep their indices, edge midpoints are appended.

    Unpacks as ``vertices_mm, faces, valve_faces, parents``.

    Attributes
    ----------
    vertices_mm : (n + k, 3) float64 array
        The n old vertices, then the midpoints of the k edges (mm).
    faces : (4m, 3) int64 array
        Face i of the input is split into faces i, i+m, i+2m (its corners) and i+3m (the middle), all
        wound like it.
    valve_faces : (4m,) bool array or None
        The input's per-face flags carried to its four faces; None if none were given.
    parents : (k, 2) int64 array
        The two old vertices of each midpoint, smaller first; rows sorted by edge.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray | None  # face k of the input is split into faces k, k+m, k+2m, k+3m
    parents: np.ndarray  # (k, 2) the two old vertices of each appended midpoint, sorted by edge

    def carry(self, values: np.ndarray) -> np.ndarray:
        """Extend a per-vertex array (old vertices first) to the new vertices by averaging the parents.

        Parameters
        ----------
        values : (n, ...) array
            Values at the old vertices, e.g. another frame's coordinates (mm).

        Returns
        -------
        (n + k, ...) array
            ``values``, then the mean of each midpoint's two parents (float64 for integer values).
        """
        values = np.asarray(values)
        return np.concatenate([values, values[self.parents].mean(axis=1)])

    def __iter__(self):
        """Unpacks as (vertices_mm, faces, valve_faces, parents)."""
        return iter((self.vertices_mm, self.faces, self.valve_faces, self.parents))

    def __getitem__(self, index):
        return tuple(self)[index]

    def midpoint(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """New vertex index of the midpoint of each old edge (a, b).

        Parameters
        ----------
        a, b : (e,) int array
            Old vertex indices of edges of the input, in either order (not checked: a pair that is not an
            edge gives a wrong index).

        Returns
        -------
        (e,) int64 array
            Index in ``vertices_mm`` of each edge's midpoint.
        """
        n_old = len(self.vertices_mm) - len(self.parents)
        keys = edge_keys(self.parents[:, 0], self.parents[:, 1], n_old)
        return n_old + np.searchsorted(keys, edge_keys(a, b, n_old))


def polygon_area_centroid(points: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and area centroid of a closed, nearly planar polygon.

    Parameters
    ----------
    points : (k, 3) float array
        The polygon's vertices in order (mm).

    Returns
    -------
    area : float
        The norm of the polygon's vector area (mm²).
    centroid : (3,) float64 array
        Area-weighted centroid of the triangles fanned from the vertices' mean (mm).
    """
    centre = points.mean(axis=0)
    a, b = points - centre, np.roll(points, -1, axis=0) - centre
    cross = np.cross(a, b)
    weight = np.linalg.norm(cross, axis=1)
    area = 0.5 * np.linalg.norm(cross.sum(axis=0))
    return float(area), centre + ((a + b) / 3.0 * weight[:, None]).sum(axis=0) / weight.sum()


def zip_rings(outer: np.ndarray, t_outer: np.ndarray, inner: np.ndarray, t_inner: np.ndarray) -> np.ndarray:
    """Triangles joining two closed vertex rings ordered alike.

    Parameters
    ----------
    outer : (n1,) int array
        Vertex indices of one ring, in order.
    t_outer : (n1,) float array
        Their increasing positions along the ring, in [0, 1).
    inner : (n2,) int array
        Vertex indices of the other ring, in the same direction.
    t_inner : (n2,) float array
        Their increasing positions, in [0, 1).

    Returns
    -------
    (n1 + n2, 3) int array
        The band's triangles (dtype of the rings), each with two vertices on one ring and one on the
        other; counter-clockwise when the rings run counter-clockwise and ``inner`` lies inside.
    """
    n1, n2 = len(outer), len(inner)
    is_inner = np.concatenate([np.zeros(n1, bool), np.ones(n2, bool)])
    w = is_inner[np.lexsort((is_inner, np.concatenate([t_outer, t_inner])))]
    c1 = np.cumsum(~w) - ~w  # outer events before this one
    c2 = np.cumsum(w) - w
    i_cur, i_new = outer[(c1 - 1) % n1], outer[c1 % n1]
    j_cur, j_new = inner[(c2 - 1) % n2], inner[c2 % n2]
    return np.where(w[:, None], np.column_stack([i_cur, j_new, j_cur]), np.column_stack([i_cur, i_new, j_cur]))


def _angle(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Angle (rad) at p of the triangles (p, q, r)."""
    u, v = q - p, r - p
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))


def _flip_pass(x: np.ndarray, faces: np.ndarray, ring_vertex: np.ndarray) -> int:
    """One round of independent Delaunay edge flips (in place); returns how many were made.

    Never flips boundary edges, never joins two ``ring_vertex`` vertices, never folds a triangle pair.
    """
    n = len(x)
    half = HalfEdges(faces, n)
    a, b, c, key = half.tails, half.heads, half.opposite, half.keys
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    h1, h2 = order[:-1][same], order[1:][same]
    ea, eb, ec, ed = a[h1], b[h1], c[h1], c[h2]
    score = _angle(x[ec], x[ea], x[eb]) + _angle(x[ed], x[ea], x[eb]) - np.pi
    new_key = edge_keys(ec, ed, n)
    n_old = np.cross(x[eb] - x[ea], x[ec] - x[ea]) + np.cross(x[ea] - x[eb], x[ed] - x[eb])
    n1 = np.cross(x[ed] - x[ea], x[ec] - x[ea])
    n2 = np.cross(x[ec] - x[eb], x[ed] - x[eb])
    ok = (
        (score > 1e-9)
        & (ec != ed)
        & ~(ring_vertex[ec] & ring_vertex[ed])
        & ~np.isin(new_key, key)
        & (np.einsum("ij,ij->i", n1, n_old) > 0)
        & (np.einsum("ij,ij->i", n2, n_old) > 0)
    )
    f1, f2 = h1 // 3, h2 // 3
    best = np.full(len(faces), -np.inf)
    np.maximum.at(best, f1[ok], score[ok])
    np.maximum.at(best, f2[ok], score[ok])
    chosen = np.flatnonzero(ok & (score == best[f1]) & (score == best[f2]))
    used = np.bincount(np.concatenate([f1[chosen], f2[chosen]]), minlength=len(faces))
    chosen = chosen[(used[f1[chosen]] == 1) & (used[f2[chosen]] == 1)]
    chosen = chosen[np.unique(new_key[chosen], return_index=True)[1]]
    faces[f1[chosen]] = np.column_stack([ea[chosen], ed[chosen], ec[chosen]])
    faces[f2[chosen]] = np.column_stack([eb[chosen], ec[chosen], ed[chosen]])
    return len(chosen)


def delaunay_flips(x: np.ndarray, faces: np.ndarray, ring_vertex: np.ndarray, max_passes: int = 50) -> None:
    """Delaunay edge flips, in place, in rounds of independent flips until none is left or ``max_passes``.

    An edge is flipped when the two angles opposite it sum to more than π. Boundary edges are never
    flipped, two ``ring_vertex`` vertices are never joined, a flip never folds a triangle pair nor makes
    an edge that exists.

    Parameters
    ----------
    x : (n, 3) float array
        Vertex positions (mm).
    faces : (m, 3) int array
        Triangles, 0-based; modified in place.
    ring_vertex : (n,) bool array
        Vertices that no new edge may join to each other (annulus vertices).
    max_passes : int
        Most rounds.
    """
    for _ in range(max_passes):
        if _flip_pass(x, faces, ring_vertex) == 0:
            return


def centroid_targets(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted mean of the incident face centroids, per vertex (mm).

    Parameters
    ----------
    x : (n, 3) float array
        Vertex positions (mm).
    faces : (m, 3) int array
        Triangles, 0-based.

    Returns
    -------
    (n, 3) float64 array
        Smoothing target of each vertex (mm); (0, 0, 0) for a vertex no face uses.
    """
    tri = x[faces]
    area = face_areas_mm2(x, faces)
    idx = faces.ravel()
    weighted = np.repeat(area[:, None] * tri.mean(axis=1), 3, axis=0)
    den = np.bincount(idx, weights=np.repeat(area, 3), minlength=len(x))
    num = np.column_stack([np.bincount(idx, weights=weighted[:, k], minlength=len(x)) for k in range(3)])
    return num / np.maximum(den, 1e-300)[:, None]


def drop_valence3(faces: np.ndarray, movable: np.ndarray, ring: np.ndarray | None = None):
    """Remove movable vertices of valence 3 (no flip can improve them): their three faces become one.

    Not when all three neighbours are ``ring`` vertices (the new face would lie across an orifice); of
    candidates that share a face, none is removed (they wait for the next round).

    Parameters
    ----------
    faces : (m, 3) int array
        Triangles, 0-based.
    movable : (n,) bool array
        Vertices that may be removed.
    ring : (n,) bool array, optional
        Annulus vertices.

    Returns
    -------
    faces : (m - 2d, 3) int array
        The new faces in the old numbering: the kept faces, then one face (wound like the three it
        replaces) per removed vertex.
    keep : (n,) bool array
        False for the d removed vertices (see :func:`compact_faces`).
    """
    n = len(movable)
    drop = (np.bincount(faces.ravel(), minlength=n) == 3) & movable
    hits = drop[faces].sum(axis=1)
    drop[faces[hits > 1].ravel()] = False  # neighbouring candidates wait for the next round
    if ring is not None:
        one = faces[drop[faces].sum(axis=1) == 1]
        on_ring = np.bincount(one[drop[one]], weights=ring[one].sum(axis=1), minlength=n)
        drop &= on_ring < 6  # each neighbour is counted in two of the three faces
    hits = drop[faces].sum(axis=1)
    own = np.flatnonzero(hits == 1)
    rolled = faces[own]
    shift = np.argmax(drop[rolled], axis=1)  # rotate so that the dropped vertex comes first
    rolled = np.take_along_axis(rolled, (shift[:, None] + np.arange(3)) % 3, axis=1)
    order = np.argsort(rolled[:, 0], kind="stable")
    trio = rolled[order].reshape(-1, 3, 3)  # the three faces of each dropped vertex
    x0, y0 = trio[:, 0, 1], trio[:, 0, 2]
    others = trio[:, 1:, 1:].reshape(-1, 4)
    z = np.where((others != x0[:, None]) & (others != y0[:, None]), others, -1).max(axis=1)
    kept_faces = np.delete(faces, own, axis=0)
    return np.vstack([kept_faces, np.column_stack([x0, y0, z])]), ~drop


def compact_faces(faces: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Renumber faces after dropping the vertices not in ``keep``.

    Parameters
    ----------
    faces : (m, 3) int array
        Triangles in the old numbering, using kept vertices only.
    keep : (n,) bool array
        The vertices kept.

    Returns
    -------
    (m, 3) int64 array
        The faces in the numbering of ``vertices[keep]``.
    """
    return (np.cumsum(keep) - 1)[faces]


def planar_disc(ring_xyz: np.ndarray, spacing_mm: float, iterations: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Planar disc closing a planar annulus (local indices, ring first): interior vertices (mm), faces.

    Concentric rings shrunk towards the ring's area centroid, zipped together and closed by a fan, then
    ``iterations`` rounds of valence-3 removal, Delaunay flips and smoothing of the interior vertices.

    Parameters
    ----------
    ring_xyz : (n, 3) float array
        The annulus vertices in order (mm), nearly planar.
    spacing_mm : float
        Target edge length (mm).
    iterations : int
        Rounds of relaxation.

    Returns
    -------
    interior : (p, 3) float64 array
        The new vertices inside the ring (mm).
    faces : (f, 3) int64 array
        Triangles in local indices: 0..n-1 the ring vertices (in ``ring_xyz`` order), n..n+p-1 the
        interior ones; counter-clockwise seen from where the ring runs counter-clockwise.
    """
    n = len(ring_xyz)
    area, centre = polygon_area_centroid(ring_xyz)
    n_rings = max(1, int(round(np.sqrt(area / np.pi) / (0.87 * spacing_mm))))
    closed = np.vstack([ring_xyz, ring_xyz[:1]])
    arc = np.linspace(0.0, 1.0, n + 1)
    verts, faces = [ring_xyz], []
    outer, t_outer, nxt = np.arange(n), arc[:-1], n
    for j in range(1, n_rings):
        s = 1.0 - j / n_rings
        m = max(6, int(round(n * s)))
        t_inner = (np.arange(m) + 0.5 * (j % 2)) / m
        on_ring = np.column_stack([np.interp(t_inner, arc, closed[:, k]) for k in range(3)])
        verts.append(centre + s * (on_ring - centre))
        inner = np.arange(nxt, nxt + m)
        faces.append(zip_rings(outer, t_outer, inner, t_inner))
        outer, t_outer, nxt = inner, t_inner, nxt + m
    verts.append(centre[None])
    faces.append(np.column_stack([outer, np.roll(outer, -1), np.full(len(outer), nxt)]))
    x, faces = np.vstack(verts), np.vstack(faces)
    ring_vertex = np.arange(len(x)) < n
    for _ in range(iterations):
        faces, keep = drop_valence3(faces, np.arange(len(x)) >= n)
        x, faces = x[keep], compact_faces(faces, keep)
        ring_vertex = np.arange(len(x)) < n
        delaunay_flips(x, faces, ring_vertex)
        x[~ring_vertex] += 0.8 * (centroid_targets(x, faces) - x)[~ring_vertex]
    delaunay_flips(x, faces, ring_vertex)
    return x[n:], faces


def subdivide_midpoint(
    vertices_mm: np.ndarray, faces: np.ndarray, valve_faces: np.ndarray | None = None
) -> Subdivision:
    """Split every triangle into 4 at shared, flat edge midpoints (the geometry is unchanged).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    valve_faces : (m,) bool array, optional
        Per-face flags to carry to the new faces.

    Returns
    -------
    Subdivision
        n + k vertices (k = number of edges) and 4m faces.
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    half = HalfEdges(f, n)
    parents = half.pairs
    mid = (n + half.edge).reshape(-1, 3)  # midpoint of edge (k, k+1) of each face
    v0, v1, v2 = f.T
    m01, m12, m20 = mid.T
    new_faces = np.concatenate(
        [
            np.column_stack([v0, m01, m20]),
            np.column_stack([v1, m12, m01]),
            np.column_stack([v2, m20, m12]),
            np.column_stack([m01, m12, m20]),
        ]
    )
    new_valve = None if valve_faces is None else np.tile(np.asarray(valve_faces, bool), 4)
    return Subdivision(
        vertices_mm=np.concatenate([v, v[parents].mean(axis=1)]),
        faces=new_faces,
        valve_faces=new_valve,
        parents=parents,
    )


@dataclass(frozen=True)
class Refinement:
    """Result of :func:`bisect_edges`: old vertices keep their indices, edge midpoints are appended.

    Attributes
    ----------
    vertices_mm : (n + k, 3) float64 array
        Vertices (mm); the last k are the midpoints of the split edges.
    faces : (m', 3) int64 array
        Triangles, wound as their parent faces.
    parent_face : (m',) int64 array
        The input face each face lies in.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    parent_face: np.ndarray


def bisect_edges(vertices_mm: np.ndarray, faces: np.ndarray, split: np.ndarray) -> Refinement:
    """Split the marked edges at their midpoints and re-triangulate the faces around them, conformingly.

    A face with one split edge becomes two triangles, with two becomes three, with three becomes four;
    faces keep their winding and the surface does not move.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    split : (E,) bool array
        Per undirected edge, in the order of :class:`.topology.HalfEdges` ``pairs``: split it.
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    half = HalfEdges(f, len(v))
    split = np.asarray(split, dtype=bool)
    new_index = np.full(len(split), -1, dtype=np.int64)
    new_index[split] = len(v) + np.arange(np.count_nonzero(split))
    mid = new_index[half.edge].reshape(-1, 3)  # midpoint of edge (corner k, k+1), or -1
    marked = mid >= 0
    count = marked.sum(axis=1)
    out_faces, parents = [f[count == 0]], [np.flatnonzero(count == 0)]
    for n_marked in (1, 2):
        rows = np.flatnonzero(count == n_marked)
        # Rotate each face so that its pattern is canonical: one split edge first (corner 0 -> 1), or
        # two split edges 0 -> 1 and 1 -> 2.
        start = np.argmax(marked[rows] & (n_marked == 1 or ~np.roll(marked[rows], 1, axis=1)), axis=1)
        roll = (start[:, None] + np.arange(3)) % 3
        a, b, c = np.take_along_axis(f[rows], roll, axis=1).T
        m_ab, m_bc, _ = np.take_along_axis(mid[rows], roll, axis=1).T
        if n_marked == 1:
            pieces = [np.column_stack([a, m_ab, c]), np.column_stack([m_ab, b, c])]
        else:
            pieces = [np.column_stack([m_ab, b, m_bc]), np.column_stack([a, m_ab, m_bc]),
                      np.column_stack([a, m_bc, c])]
        out_faces += pieces
        parents += [rows] * len(pieces)
    rows = np.flatnonzero(count == 3)
    a, b, c = f[rows].T
    m_ab, m_bc, m_ca = mid[rows].T
    out_faces += [np.column_stack(x) for x in ((a, m_ab, m_ca), (b, m_bc, m_ab), (c, m_ca, m_bc),
                                                (m_ab, m_bc, m_ca))]
    parents += [rows] * 4
    return Refinement(np.vstack([v, v[half.pairs[split]].mean(axis=1)]), np.vstack(out_faces),
                      np.concatenate(parents))


def refine_along(vertices_mm: np.ndarray, faces: np.ndarray, direction, rounds: int = 2,
                 within_deg: float = 35.0) -> Refinement:
    """Anisotropic refinement: edges within ``within_deg`` of ``direction`` are halved, ``rounds`` times.

    Triangles become short along ``direction`` and long across it (an aspect ratio of about 2**rounds),
    the surface does not move: a test of robustness to anisotropic triangulations.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    direction : (3,) float array
        The direction along which the triangles are shortened.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    v, f = np.asarray(vertices_mm, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    parent = np.arange(len(f))
    for _ in range(rounds):
        pairs = HalfEdges(f, len(v)).pairs
        edge = v[pairs[:, 1]] - v[pairs[:, 0]]
        cosine = np.abs(edge @ d) / np.linalg.norm(edge, axis=1)
        step = bisect_edges(v, f, cosine >= np.cos(np.radians(within_deg)))
        v, f, parent = step.vertices_mm, step.faces, parent[step.parent_face]
    return Refinement(v, f, parent)


def jitter_tangentially(vertices_mm: np.ndarray, faces: np.ndarray, fraction: float = 0.25, seed: int = 0,
                        movable: np.ndarray | None = None) -> np.ndarray:
    """Vertices moved at random in their tangent planes by about ``fraction`` of their mean edge length.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm) of a surface.
    faces : (m, 3) int array
        Its triangles, oriented alike.
    fraction : float
        Standard deviation of the move per tangent direction, as a fraction of each vertex's mean edge.
    seed : int
        Random seed (the result is deterministic).
    movable : (n,) bool array, optional
        Only these vertices move (default: all).

    Returns
    -------
    (n, 3) float64 array
        The moved vertices (mm).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    half = HalfEdges(f, len(v))
    length = np.linalg.norm(v[half.heads] - v[half.tails], axis=1)
    mean_edge = np.bincount(half.tails, weights=length, minlength=len(v)) / np.maximum(
        np.bincount(half.tails, minlength=len(v)), 1)
    tri = v[f]
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal = np.column_stack([np.bincount(f.ravel(), weights=np.repeat(face_normal[:, k], 3), minlength=len(v))
                              for k in range(3)])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    step = np.random.default_rng(seed).normal(size=v.shape) * (fraction * mean_edge)[:, None]
    step -= np.einsum("ij,ij->i", step, normal)[:, None] * normal
    if movable is not None:
        step[~np.asarray(movable, dtype=bool)] = 0.0
    return v + step
