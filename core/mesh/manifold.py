"""Closed surfaces that a modeller calls clean: every edge on two faces, every vertex one fan, no slivers.

A region's boundary (the faces of its tetrahedra that no other of its tetrahedra shares) is closed, but it
was cut from a tetrahedral mesh along iso-surfaces: it has edges on four faces where two of its tetrahedra
touch along an edge only, vertices where two sheets touch, and faces of almost no area where a cut passed
close to a vertex. Blender's region objects are made from :func:`solid_surface` of it:

1. **pinches** of the region (not of the whole mesh, whose boundary fTetWild can let touch itself) are
   filled: the tetrahedra round them are added, round after round;
2. **needles** go: the ends of edges shorter than :data:`WELD_EDGE_FRACTION` of the median edge merge;
3. **non-manifold edges and vertices are split**, not welded: around an edge with 2k faces, each face is
   paired with its neighbour in angle on the solid's side (the two faces of one wedge of tetrahedra), and
   every vertex gets one copy per fan of faces joined through paired edges. The copies coincide: the
   surface and its enclosed volume do not change; every edge then has two faces and every vertex one fan;
4. **slivers** (area below :data:`SLIVER_AREA_FRACTION` of the median face) go: each is a vertex b almost on
   the opposite (longest) edge pq; the face across pq is split at b, which removes the sliver and moves the
   surface by at most its height (twice its area over |pq|; Blender's "dissolve degenerate" does the same);
   a last split (3.) mends an edge such a split made twice.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .repair import retriangulate_flat_faces
from .topology import HalfEdges, tetrahedra_boundary
from .volume import face_areas_mm2, face_edge_lengths_mm

__all__ = ["SLIVER_AREA_FRACTION", "CleanSurface", "clean_closed_surface", "solid_surface", "split_non_manifold"]

SLIVER_AREA_FRACTION = 1e-3
"""A face with less area than this fraction of the median face's is a sliver."""
WELD_EDGE_FRACTION = 0.05
"""The ends of an edge shorter than this fraction of the median edge are merged (a needle's short side)."""


@dataclass(frozen=True)
class CleanSurface:
    """A closed surface with every edge on two faces and every vertex one fan.

    Attributes
    ----------
    vertices_mm : (n, 3) float array
    faces : (m, 3) int64 array
        Oriented as the input.
    source_vertex : (n,) int64 array
        The input vertex each vertex copies (split vertices share one).
    n_slivers : int
        Slivers removed.
    n_split_vertices : int
        Vertices added by splitting non-manifold edges and vertices.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    source_vertex: np.ndarray
    n_slivers: int
    n_split_vertices: int


def clean_closed_surface(vertices_mm: np.ndarray, faces: np.ndarray) -> CleanSurface:
    """Remove the slivers of a closed oriented surface and split its non-manifold edges and vertices.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles of a closed, consistently oriented surface (each edge on an even number of faces, half
        each way), such as the boundary of a set of tetrahedra.

    Returns
    -------
    CleanSurface

    Examples
    --------
    Two tetrahedra that share one edge (0-1): the edge is on four faces. Split, it is two coincident
    edges of two faces each, and its two vertices have two copies each.

    >>> import numpy as np
    >>> v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    >>> f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3],     # the first tetrahedron, outward
    ...               [0, 4, 1], [0, 1, 5], [0, 5, 4], [1, 4, 5]])    # the second
    >>> clean = clean_closed_surface(v, f)
    >>> clean.n_split_vertices, clean.n_slivers, len(clean.vertices_mm)
    (2, 0, 8)
    """
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    areas = face_areas_mm2(vertices_mm, faces)
    sliver_mm2 = SLIVER_AREA_FRACTION * float(np.median(areas)) if len(areas) else 0.0
    faces = _weld_short_edges(vertices_mm, faces, WELD_EDGE_FRACTION)
    first = split_non_manifold(vertices_mm, faces)  # every edge on two faces: each sliver has a neighbour
    # retriangulate_flat_faces takes a length: a face is flat when its area is at most half its square
    unslivered, _, n_split, n_dropped = retriangulate_flat_faces(first.vertices_mm, first.faces,
                                                                 np.arange(len(first.faces)),
                                                                 float(np.sqrt(2.0 * sliver_mm2)), refuse_many=False)
    second = split_non_manifold(first.vertices_mm, unslivered)  # a split may have made an edge twice
    return _without_pillows(CleanSurface(second.vertices_mm, second.faces, first.source_vertex[second.source_vertex],
                                         n_split + n_dropped, len(second.vertices_mm) - len(np.unique(faces))))


def _without_pillows(surface: CleanSurface) -> CleanSurface:
    """``surface`` without its pillows: two faces on the same three vertices, turned opposite ways, that
    enclose nothing and touch nothing else (the split separates them once a weld or a sliver's removal has
    folded two faces onto each other). Most region surfaces of the hard beat's ED frame had 1-5; Blender's
    ``Mesh.validate`` removed one face of a pair now and then, which left a hole of three edges."""
    _, pair, counts = np.unique(np.sort(surface.faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    doubled = counts[pair.ravel()] > 1
    if not doubled.any():
        return surface
    used, faces = np.unique(surface.faces[~doubled], return_inverse=True)
    return CleanSurface(surface.vertices_mm[used], faces.reshape(-1, 3).astype(np.int64),
                        surface.source_vertex[used], surface.n_slivers, surface.n_split_vertices)


def solid_surface(points_mm: np.ndarray, tets: np.ndarray, inside: np.ndarray, max_rounds: int = 8) -> CleanSurface:
    """The clean closed surface of the tetrahedra ``inside`` (a region), for display.

    Where the set is pinched (two of its tetrahedra meet along an edge or at a vertex only), the
    tetrahedra round the pinch are added to it, round after round, until its boundary has no edge on more
    than two faces and no vertex where two sheets meet; :func:`clean_closed_surface` then removes its
    slivers. The volume inside can grow by a few tetrahedra at the pinches: a picture, not a measurement.

    Parameters
    ----------
    points_mm : (p, 3) float array
    tets : (t, 4) int array
        Positively oriented tetrahedra.
    inside : (t,) bool array
        The tetrahedra of the solid.
    max_rounds : int
        Rounds of filling at most.

    Returns
    -------
    CleanSurface
        In the numbering of ``points_mm`` through ``source_vertex``.
    """
    points_mm, tets = np.asarray(points_mm, dtype=np.float64), np.asarray(tets, dtype=np.int64)
    inside = np.asarray(inside, dtype=bool).copy()
    # The whole mesh's own pinches (fTetWild's boundary can touch itself) do not go away by filling: the
    # split of clean_closed_surface separates them.
    outer = _pinched_vertices(points_mm, tetrahedra_boundary(tets))
    for _ in range(max_rounds):
        faces = tetrahedra_boundary(tets[inside])
        pinched = np.setdiff1d(_pinched_vertices(points_mm, faces), outer)
        if pinched.size == 0:
            break
        at_pinch = np.zeros(len(points_mm), dtype=bool)
        at_pinch[pinched] = True
        inside |= at_pinch[tets].any(axis=1)
    faces = tetrahedra_boundary(tets[inside])
    return clean_closed_surface(points_mm, faces)


def _pinched_vertices(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The vertices on an edge of more than two faces, or with more than one fan of faces."""
    half = HalfEdges(faces, len(vertices_mm))
    crowded = half.pairs[half.counts > 2].ravel()
    fans = split_non_manifold(vertices_mm, faces).source_vertex
    several = np.flatnonzero(np.bincount(fans, minlength=len(vertices_mm)) > 1)
    return np.unique(np.concatenate([crowded, several]))


def _weld_short_edges(vertices_mm: np.ndarray, faces: np.ndarray, fraction: float):
    """Merge the ends of edges shorter than ``fraction`` of the median edge (needles), then drop the faces
    that lost a vertex and every pair of faces on the same three vertices (a wall met from both sides):
    the faces, in the same vertex numbering (a merged vertex is no longer used)."""
    from .repair import merge_coincident_vertices

    lengths = face_edge_lengths_mm(vertices_mm, faces)
    representative = merge_coincident_vertices(vertices_mm, fraction * float(np.median(lengths)))
    faces = representative[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])]
    keys = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] % 2 == 1]  # pairs cancel; an odd one out stays


def split_non_manifold(vertices_mm: np.ndarray, faces: np.ndarray, max_tries: int = 4) -> CleanSurface:
    """Give every fan of faces round a vertex its own copy of the vertex (see the module's step 2).

    Where an edge keeps more than two faces (the fan round one of its ends passes through it twice: two
    sheets touch along the edge and are joined round both ends), its faces are paired the other way round
    and the fans computed again, up to ``max_tries`` pairings.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
    faces : (m, 3) int array
        A closed, consistently oriented surface.
    max_tries : int
        Pairings tried at a crowded edge.

    Returns
    -------
    CleanSurface
        With ``n_slivers`` 0.
    """
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    half = HalfEdges(faces, len(vertices_mm))
    shifts: dict[int, int] = {}
    for _ in range(max_tries):
        fan_vertex, new_faces = _fans(half, *_paired_half_edges(vertices_mm, half, shifts), len(faces))
        crowded = HalfEdges(new_faces, len(fan_vertex))
        still = np.flatnonzero(crowded.half_count > 2)
        if still.size == 0:
            break
        original = np.unique(half.edge[still])  # half-edge numbering is the same before and after
        for edge in original.tolist():
            shifts[edge] = shifts.get(edge, 0) + 1
    used = np.unique(faces)
    return CleanSurface(vertices_mm[fan_vertex], new_faces, fan_vertex, 0, len(fan_vertex) - len(used))


def _fans(half: HalfEdges, h1: np.ndarray, h2: np.ndarray, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Corners joined across paired half-edges: (each fan's source vertex, faces numbered by fan)."""
    # Corner c = 3 * face + k sits at faces[face, k]; half-edge h = 3 * face + k runs corner k -> k + 1.
    # Paired half-edges run opposite ways: h1's tail is h2's head, and h1's head is h2's tail.
    next_corner = lambda h: 3 * (h // 3) + (h % 3 + 1) % 3  # noqa: E731
    rows = np.concatenate([h1, next_corner(h1)])
    columns = np.concatenate([next_corner(h2), h2])
    n_corners = 3 * n_faces
    graph = coo_matrix((np.ones(len(rows)), (rows, columns)), shape=(n_corners, n_corners))
    _, fan = connected_components(graph, directed=False)
    first = np.full(fan.max(initial=-1) + 1, -1, dtype=np.int64)
    first[fan[::-1]] = np.arange(n_corners)[::-1]  # each fan's first corner
    return half.tails[first], fan.reshape(-1, 3).astype(np.int64)


def _paired_half_edges(vertices_mm: np.ndarray, half: HalfEdges, shifts: dict[int, int]) -> tuple[np.ndarray,
                                                                                                 np.ndarray]:
    """Each half-edge's partner on the same edge, running the other way: (h1, h2), each half-edge once.

    Where an edge has two faces they pair. Where it has more, the faces are ordered by angle round the
    edge and each is paired with the next one on the side its normal points away from (the solid's side);
    ``shifts[edge]`` = s pairs each with the (s+1)-th instead.
    """
    h1, h2 = half.interior_pairs()
    crowded = np.flatnonzero(half.half_count > 2)
    if crowded.size == 0:
        return h1, h2
    crowded = crowded[np.argsort(half.edge[crowded], kind="stable")]
    starts = np.flatnonzero(np.r_[True, np.diff(half.edge[crowded]) != 0])
    extra1, extra2 = [], []
    for group in np.split(crowded, starts[1:]):
        a, b = half.pairs[half.edge[group[0]]]
        axis = vertices_mm[b] - vertices_mm[a]
        axis /= np.linalg.norm(axis) or 1.0
        u = vertices_mm[half.opposite[group]] - vertices_mm[a]
        u -= np.outer(u @ axis, axis)
        x = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        angle = np.arctan2(u @ np.cross(axis, x), u @ x)  # counter-clockwise round a -> b
        forward = half.tails[group] == a  # the face runs a -> b: its normal is axis x u, the solid behind
        order = np.argsort(angle)
        ring, runs = group[order], forward[order]
        # A face running b -> a has the solid counter-clockwise of it (at larger angles): its wedge's other
        # face is the next one counter-clockwise, which runs a -> b.
        # (Where the ring does not alternate, as near a face of no area whose angle means nothing, the
        # b -> a faces in turn take the a -> b faces in turn, starting from the first one after them.)
        backward, forward = np.flatnonzero(~runs), np.flatnonzero(runs)
        if len(backward) != len(forward) or len(forward) == 0:
            continue  # not the boundary of a solid here: left as it is
        start = int(np.searchsorted(forward, backward[0])) + shifts.get(int(half.edge[group[0]]), 0)
        for i, k in enumerate(backward):
            extra1.append(ring[forward[(start + i) % len(forward)]])
            extra2.append(ring[k])
    return (np.concatenate([h1, np.array(extra1, dtype=np.int64)]),
            np.concatenate([h2, np.array(extra2, dtype=np.int64)]))
