"""Mesh combinatorics shared by the steps: edge keys, half-edges, boundary loops, renumbering.

Index arrays only (no coordinates): every module that needs an edge key, the edges of a triangle list,
its boundary loops or a compact renumbering of the vertices its cells use takes it from here.
"""
from __future__ import annotations

import numpy as np

from ..errors import SurfaceError

__all__ = ["row_keys", "edge_keys", "HalfEdges", "boundary_loops", "compact", "tetrahedra_boundary", "ranks_within"]


def row_keys(rows: np.ndarray) -> np.ndarray:
    """One int64 per row of a non-negative int array, equal for equal rows (1-D unique is faster).

    Rows are read as numbers in base ``max + 1``; when that overflows int64 the rows are ranked instead.
    Either way the keys order the rows lexicographically.

    Parameters
    ----------
    rows : (k, w) int array
        Non-negative integers.

    Returns
    -------
    (k,) int64 array
        Equal keys for equal rows, different keys for different rows (comparable within one call only).
    """
    if rows.size == 0:
        return np.zeros(rows.shape[0], dtype=np.int64)
    base = int(rows.max()) + 1
    if base ** rows.shape[1] >= 2**63:
        return np.unique(rows, axis=0, return_inverse=True)[1].ravel()
    keys = np.zeros(rows.shape[0], dtype=np.int64)
    for column in rows.T:
        keys = keys * base + column
    return keys


def edge_keys(a: np.ndarray, b: np.ndarray, base: int) -> np.ndarray:
    """One int64 per undirected edge (a, b) of vertex indices < ``base``: min(a, b) * base + max(a, b).

    A fixed ``base`` (such as 2**31) keeps keys valid while vertices are added.

    Parameters
    ----------
    a, b : int array
        Vertex indices of the edges' ends (broadcast together), from 0 to ``base`` - 1.
    base : int
        More than every index; base**2 must fit int64.

    Returns
    -------
    int64 array
        Each edge's key, the same for (a, b) and (b, a).
    """
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    return np.minimum(a, b) * base + np.maximum(a, b)


class HalfEdges:
    """The half-edges of a triangle list (m, 3): half-edge h = 3 * face + corner runs corner -> corner + 1.

    Parameters
    ----------
    faces : (m, 3) int array
        Triangles, 0-based.
    n_vertices : int, optional
        Vertex count n, the key base; default the largest index + 1.

    Attributes
    ----------
    tails, heads : (3m,) int64 array
        Start and end vertex of each half-edge.
    opposite : (3m,) int64 array
        The face's third vertex.
    keys : (3m,) int64 array
        Undirected edge key, :func:`edge_keys` in base n.
    edge : (3m,) int64 array
        Index of the undirected edge (0..E-1, in key order).
    pairs : (E, 2) int64 array
        Each undirected edge's vertices, smaller first.
    counts : (E,) int64 array
        How many faces use each undirected edge.
    half_count : (3m,) int64 array
        ``counts[edge]``.
    """

    def __init__(self, faces: np.ndarray, n_vertices: int | None = None):
        faces = np.asarray(faces, dtype=np.int64)
        n = int(faces.max(initial=-1)) + 1 if n_vertices is None else int(n_vertices)
        self.tails = faces.ravel()
        self.heads = np.roll(faces, -1, axis=1).ravel()
        self.opposite = np.roll(faces, -2, axis=1).ravel()
        self.keys = edge_keys(self.tails, self.heads, max(n, 1))
        unique, first, self.edge, self.counts = np.unique(
            self.keys, return_index=True, return_inverse=True, return_counts=True)
        self.edge = self.edge.ravel()
        self.pairs = np.column_stack([np.minimum(self.tails, self.heads), np.maximum(self.tails, self.heads)])[first]
        self.half_count = self.counts[self.edge]

    def interior_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The two half-edges (h1, h2) of every edge shared by exactly two faces, in edge order.

        Returns
        -------
        h1, h2 : (e,) int64 array
            Half-edge indices; h1[i] and h2[i] lie on the same edge (their faces are h // 3).
        """
        halves = np.flatnonzero(self.half_count == 2)
        halves = halves[np.argsort(self.edge[halves], kind="stable")]
        return halves[0::2], halves[1::2]

    def boundary(self) -> np.ndarray:
        """Half-edges whose edge belongs to one face only.

        Returns
        -------
        (b,) int64 array
            Half-edge indices, increasing.
        """
        return np.flatnonzero(self.half_count == 1)


def boundary_loops(tails: np.ndarray, heads: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Boundary half-edges (tail -> head) chained into closed loops, vertex lists in traversal order.

    Each boundary vertex must start exactly one boundary half-edge (the caller checks for vertices where
    two holes touch).

    Parameters
    ----------
    tails, heads : (b,) int array
        Start and end vertex of each boundary half-edge.
    n_vertices : int
        More than every vertex index.

    Returns
    -------
    list of (k,) int64 array
        One loop per hole: its vertices from tail to head, the first not repeated at the end.

    Raises
    ------
    SurfaceError
        The half-edges do not close into loops.
    """
    following = np.full(n_vertices, -1, dtype=np.int64)
    following[tails] = heads
    seen = np.zeros(n_vertices, dtype=bool)
    loops = []
    for start in tails:
        if seen[start]:
            continue
        loop = [start]
        seen[start] = True
        nxt = following[start]
        while nxt != start:
            if nxt < 0 or seen[nxt]:
                raise SurfaceError("boundary edges do not form closed loops: check the mesh for non-manifold places")
            loop.append(nxt)
            seen[nxt] = True
            nxt = following[nxt]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def compact(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices that cells use and the cells renumbered onto them.

    Parameters
    ----------
    cells : (k, w) int array
        0-based vertex indices.

    Returns
    -------
    used : (u,) int array
        The distinct vertex indices of ``cells``, sorted (dtype of ``cells``).
    cells : (k, w) int64 array
        ``cells`` renumbered 0..u-1 so that ``used[new] == old``.
    """
    cells = np.asarray(cells)
    used, inverse = np.unique(cells, return_inverse=True)
    return used, inverse.reshape(cells.shape)


def first_occurrence_order(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices that cells use, in the order they first appear (row by row), and the cells renumbered.

    This is the numbering a reader of a format without shared vertices (STL) gives back.

    Parameters and returns as :func:`compact`, except that ``used`` (int64) is in first-occurrence order.
    """
    cells = np.asarray(cells, dtype=np.int64)
    flat = cells.ravel()
    distinct, first = np.unique(flat, return_index=True)
    used = flat[np.sort(first)]
    rank = np.empty(int(distinct.max(initial=-1)) + 1, dtype=np.int64)
    rank[used] = np.arange(len(used))
    return used, rank[cells]


def tetrahedra_boundary(tets: np.ndarray) -> np.ndarray:
    """The triangles of positively oriented tetrahedra (t, 4) that belong to one of them only, oriented
    outward: (f, 3) int64."""
    t = np.asarray(tets, dtype=np.int64)
    # Faces opposite each vertex, ordered so that their normals point away from that vertex.
    faces = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 3, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 1]]])
    _, inverse, counts = np.unique(row_keys(np.sort(faces, axis=1)), return_inverse=True, return_counts=True)
    return faces[counts[inverse.reshape(-1)] == 1]


def ranks_within(counts: np.ndarray) -> np.ndarray:
    """For ``counts[i]`` copies of each item i, one after the other, each copy's rank 0..counts[i]-1:
    (sum(counts),) int64 (what goes with ``np.repeat(items, counts)``).

    >>> ranks_within(np.array([2, 0, 3])).tolist()
    [0, 1, 0, 1, 2]
    """
    counts = np.asarray(counts, dtype=np.int64)
    return np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
