"""Step 4 (paper eq. 3): exact partition of a P1 volume mesh into the three regions.

Inside a tetrahedron the interpolated fields are linear, so region k = {u_k <= u_j for both other
fields j} is the intersection of two half-spaces. For each region, a tetrahedron whose four vertices
all lie in it is kept whole (the region is convex there); one that it touches is cut exactly by the
region's two bisector planes (new vertices on the planes), vectorised over all tetrahedra.

A cut of a tetrahedron leaves a tetrahedron and a prism, or two prisms; prisms are split into three
tetrahedra with the diagonal of each quadrilateral through its lowest-numbered vertex (Dompierre et
al. 1999), and a cut point is made once per (edge, bisector) and shared by all tetrahedra around the
edge, so the pieces conform and each region's boundary is a closed surface. A whole tetrahedron's faces
are never crossed by its region's bisectors, so whole and cut tetrahedra conform too.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh.topology import edge_keys
from ..mesh.vectors import cross
from ..mesh.volume import MM3_PER_ML, tetra_volumes_mm3
from .regions import REGION_LABELS, REGIONS  # noqa: F401  (re-exported: imported from here throughout)

_KEY_BASE = 2**31  # edge keys stay valid while cut points are added (fewer than 2**31 points)


# Vertex orders that move prism vertex k (0-2 one triangle, 3-5 the other, i <-> i+3 lateral edges)
# to position 0 while keeping the prism's structure.
_PRISM_ROTATIONS = np.array(
    [[0, 1, 2, 3, 4, 5], [1, 2, 0, 4, 5, 3], [2, 0, 1, 5, 3, 4],
     [3, 4, 5, 0, 1, 2], [4, 5, 3, 1, 2, 0], [5, 3, 4, 2, 0, 1]]
)
# The two splits of a prism with its lowest vertex at position 0 (Dompierre et al., table for V1 first).
_PRISM_SPLIT_A = np.array([[0, 1, 2, 5], [0, 1, 5, 4], [0, 4, 5, 3]])  # diagonal 1-5
_PRISM_SPLIT_B = np.array([[0, 1, 2, 4], [0, 4, 2, 5], [0, 4, 5, 3]])  # diagonal 2-4


@dataclass(frozen=True)
class PartitionedMesh:
    """Tetrahedral mesh of the cavity cut along the region borders (each region's part conforming).

    Attributes
    ----------
    points_mm : (k, 3) float64 array
        Points (mm): those of the mesh that was cut, then the cut points.
    fields : (k, 3) float64 array
        The interpolated fields u_t, u_p, u_a at the points (mm).
    tets : (t, 4) int64 array
        0-based point indices, positively oriented.
    region : (t,) int64 array
        Index into :data:`REGIONS` of each tetrahedron.
    """

    points_mm: np.ndarray
    fields: np.ndarray
    tets: np.ndarray
    region: np.ndarray

    def volumes_ml(self) -> dict[str, float]:
        """Exact volume of each region.

        Returns
        -------
        dict of str to float
            Region name (:data:`REGIONS`) -> the sum of its tetrahedra's volumes (ml).
        """
        vol = tetra_volumes_mm3(self.points_mm, self.tets)
        sums = np.bincount(self.region, weights=vol, minlength=len(REGIONS)) / MM3_PER_ML
        return {name: float(sums[i]) for i, name in enumerate(REGIONS)}


# Reference embedding of a tetrahedron whose vertices are sorted negatives first: its corners
# (labels 0-3, positively oriented) and the midpoints of its edges (labels 4-9). A piece's
# orientation is read off this embedding, never off the sign of its own (possibly ~0) volume.
_EDGES = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
_CORNERS = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
_REFERENCE = np.vstack([_CORNERS, [(_CORNERS[i] + _CORNERS[j]) / 2 for i, j in _EDGES]])
_LABEL = {edge: 4 + k for k, edge in enumerate(_EDGES)}


class _Cutter:
    """Grows a shared point array while cutting tetrahedra along zero sets of linear functions.

    A cut point is made once per (edge, pair of fields) and reused by every tetrahedron around the
    edge and by every region whose border is that pair's bisector, so all pieces conform.
    """

    def __init__(self, points_mm: np.ndarray, fields: np.ndarray):
        points_mm, fields = np.asarray(points_mm, dtype=np.float64), np.asarray(fields, dtype=np.float64)
        self.count = len(points_mm)
        # points and fields side by side, with room to grow (a cut adds points; copying all on each was a
        # third of the partition's time)
        self._store = np.empty((2 * self.count + 64, 3 + fields.shape[1]))
        self._store[: self.count, :3], self._store[: self.count, 3:] = points_mm, fields
        # per pair of fields: sorted edge keys and the index of each edge's cut point
        self._edge_cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def points(self) -> np.ndarray:
        """(k, 3) every point so far (mm): the mesh's, then the cut points."""
        return self._store[: self.count, :3]

    @property
    def fields(self) -> np.ndarray:
        """(k, c) the fields at :attr:`points`."""
        return self._store[: self.count, 3:]

    def _add(self, rows: np.ndarray) -> None:
        """Append points with their fields, (r, 3 + c)."""
        if self.count + len(rows) > len(self._store):
            grown = np.empty((2 * (self.count + len(rows)), self._store.shape[1]))
            grown[: self.count] = self._store[: self.count]
            self._store = grown
        self._store[self.count: self.count + len(rows)] = rows
        self.count += len(rows)

    def keep_negative(self, tets: np.ndarray, pair: tuple[int, int], inclusive: bool = False) -> np.ndarray:
        """The pieces of ``tets`` where fields[:, i] - fields[:, j] < 0, (i, j) = ``pair``.

        ``tets`` must be positively oriented (combinatorially); so are the pieces.
        """
        level = self.fields[:, pair[0]] - self.fields[:, pair[1]]
        negative = level[tets] <= 0 if inclusive else level[tets] < 0
        count = negative.sum(axis=1)
        parts = [tets[count == 4]]
        for n_neg in (1, 2, 3):
            sel = count == n_neg
            if not sel.any():
                continue
            # Negative vertices first (stable sort keeps the rest in their order).
            order = np.argsort(~negative[sel], axis=1, kind="stable")
            pieces, labels = self._negative_piece(np.take_along_axis(tets[sel], order, axis=1), level, n_neg, pair)
            r = _REFERENCE[labels]  # (rows, pieces, 4, 3)
            ref_volume = np.einsum("...i,...i", r[..., 1, :] - r[..., 0, :],
                                   cross(r[..., 2, :] - r[..., 0, :], r[..., 3, :] - r[..., 0, :]))
            flip = (ref_volume * _parity(order)[:, None] < 0).reshape(-1)
            pieces = pieces.reshape(-1, 4)
            pieces[flip] = pieces[flip][:, [1, 0, 2, 3]]
            parts.append(pieces)
        tets = np.concatenate(parts)
        s = np.sort(tets, axis=1)
        return tets[np.all(s[:, 1:] != s[:, :-1], axis=1)]  # a repeated vertex: a piece of no volume

    def _negative_piece(self, t: np.ndarray, level: np.ndarray, n_neg: int, pair):
        """Negative pieces of tetrahedra whose ``n_neg`` negative vertices come first.

        Returns the pieces (rows, p, 4) as point indices and as labels of the reference embedding.
        """
        rows = len(t)

        def cut(i, j):
            return self._edge_points(t[:, i], t[:, j], level, pair), np.full(rows, _LABEL[(i, j)])

        def corner(i):
            return t[:, i], np.full(rows, i)

        if n_neg == 1:
            return _tet(corner(0), cut(0, 1), cut(0, 2), cut(0, 3))
        if n_neg == 2:
            return _prism(corner(0), cut(0, 2), cut(0, 3), corner(1), cut(1, 2), cut(1, 3))
        return _prism(corner(0), corner(1), corner(2), cut(0, 3), cut(1, 3), cut(2, 3))

    def _edge_points(self, neg: np.ndarray, pos: np.ndarray, level: np.ndarray, pair) -> np.ndarray:
        """Index of the zero of ``level`` on each edge (neg, pos): one point per edge, made once.

        Where an end is itself on the zero set (level 0: the positive end when the negative side is
        strict, the negative end when it is inclusive) that end is the cut point.
        """
        result = np.where(level[pos] == 0, pos, neg)
        todo = np.flatnonzero((level[pos] != 0) & (level[neg] != 0))
        keys, first, inverse = np.unique(edge_keys(neg[todo], pos[todo], _KEY_BASE), return_index=True,
                                         return_inverse=True)
        pair = tuple(sorted(pair))
        cached_keys, cached_points = self._edge_cache.get(pair, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
        at = np.minimum(np.searchsorted(cached_keys, keys), max(len(cached_keys) - 1, 0))
        known = np.full(len(keys), -1, dtype=np.int64)
        if len(cached_keys):
            hit = cached_keys[at] == keys
            known[hit] = cached_points[at[hit]]
        new = np.flatnonzero(known < 0)
        n, p = neg[todo][first[new]], pos[todo][first[new]]
        s = (level[n] / (level[n] - level[p]))[:, None]
        known[new] = self.count + np.arange(len(new))
        merged_keys = np.concatenate([cached_keys, keys[new]])
        order = np.argsort(merged_keys, kind="stable")
        self._edge_cache[pair] = (merged_keys[order], np.concatenate([cached_points, known[new]])[order])
        self._add((1 - s) * self._store[n] + s * self._store[p])
        result[todo] = known[inverse.reshape(-1)]
        return result


def _parity(order: np.ndarray) -> np.ndarray:
    """+1 / -1: the sign of each row's permutation."""
    inversions = sum((order[:, i] > order[:, j]).astype(int) for i in range(4) for j in range(i + 1, 4))
    return 1 - 2 * (inversions % 2)


def _tet(*corners):
    """One piece (rows, 1, 4) from four (indices, labels) pairs."""
    return tuple(np.stack(arrays, axis=1)[:, None, :] for arrays in zip(*corners))


def _prism(*corners):
    """Three tetrahedra (rows, 3, 4) from six (indices, labels) pairs: two triangles 0-2, 3-5, lateral
    edges i - i+3. Each quadrilateral's diagonal runs through its lowest point index, so prisms
    sharing a quadrilateral split it alike (Dompierre et al. 1999)."""
    index, label = (np.stack(arrays, axis=1) for arrays in zip(*corners))
    rotation = _PRISM_ROTATIONS[np.argmin(index, axis=1)]
    index, label = np.take_along_axis(index, rotation, axis=1), np.take_along_axis(label, rotation, axis=1)
    use_a = np.minimum(index[:, 1], index[:, 5]) < np.minimum(index[:, 2], index[:, 4])
    pattern = np.where(use_a[:, None, None], _PRISM_SPLIT_A, _PRISM_SPLIT_B)
    pick = lambda a: np.take_along_axis(a[:, None, :].repeat(3, axis=1), pattern, axis=2)  # noqa: E731
    return pick(index), pick(label)


# Region k = {u_k <= u_j for both other fields j}; field columns: 0 tricuspid, 1 pulmonary, 2 apex.
_REGION_FIELD = {"inlet": 0, "outflow": 1, "apical": 2}


def partition_volume(points_mm: np.ndarray, tets: np.ndarray, fields: np.ndarray) -> PartitionedMesh:
    """Cut a tetrahedral mesh into inlet, outflow and apical regions (paper eq. 3), exactly.

    A tetrahedron whose four vertices lie in one region lies in it whole (regions are convex in a
    tetrahedron) and is returned unchanged; only the others are cut. Ties go to the first region in
    :data:`REGIONS` order (region k is u_k < u_j for j before k and u_k <= u_j for j after k), so every
    point belongs to exactly one region even where two fields are equal over a whole tetrahedron, and
    the regional volumes always add up to the mesh's.

    Parameters
    ----------
    points_mm : (k, 3) float array
        Mesh points (mm).
    tets : (t, 4) int array
        0-based point indices, positively oriented.
    fields : (k, 3) float array
        The harmonic extensions u_t, u_p, u_a (mm) at the mesh points.

    Returns
    -------
    PartitionedMesh
        The mesh's points followed by the cut points, and the tetrahedra of the regions in
        :data:`REGIONS` order (each region's whole tetrahedra, then its cut pieces).
    """
    tets = np.asarray(tets, dtype=np.int64)
    fields = np.asarray(fields, dtype=np.float64)
    cutter = _Cutter(points_mm, fields)
    # Each point's region (exactly one, by the tie rule); a tetrahedron whose corners share one lies in it
    # whole, and only the others (a few percent) can touch more than one region.
    corner = point_regions(fields)[tets]
    whole = (corner == corner[:, :1]).all(axis=1)
    mixed = tets[~whole]
    at_corners = fields[mixed]  # (s, 4, 3)
    pieces, labels = [], []
    for label, name in enumerate(REGIONS):
        k = _REGION_FIELD[name]
        others = [j for j in range(3) if j != k]
        inside = _inside(at_corners[:, :, [k]], at_corners[:, :, others], k, others)  # (s, 4, 2)
        part = mixed[inside.any(axis=1).all(axis=1)]
        for j in others:
            part = cutter.keep_negative(part, (k, j), inclusive=j > k)
        region_tets = np.concatenate([tets[whole & (corner[:, 0] == label)], part])
        pieces.append(region_tets)
        labels.append(np.full(len(region_tets), label))
    return PartitionedMesh(cutter.points.copy(), cutter.fields.copy(), np.concatenate(pieces), np.concatenate(labels))


def _inside(own: np.ndarray, other: np.ndarray, k: int, others: list[int]) -> np.ndarray:
    """Where field ``k`` (``own``) wins against each of ``others`` (``other``, last axis), ties going to the
    first region: u_k <= u_j for j after k, u_k < u_j for j before."""
    return np.where(np.array(others) > k, own <= other, own < other)


def point_regions(fields: np.ndarray) -> np.ndarray:
    """(k,) int64: the region (index into :data:`REGIONS`) of each point, by the tie rule of
    :func:`partition_volume` (ties go to the first region in :data:`REGIONS` order)."""
    fields = np.asarray(fields, dtype=np.float64)
    region = np.zeros(len(fields), dtype=np.int64)
    for label, name in enumerate(REGIONS):
        k = _REGION_FIELD[name]
        others = [j for j in range(3) if j != k]
        region[_inside(fields[:, [k]], fields[:, others], k, others).all(axis=1)] = label
    return region
