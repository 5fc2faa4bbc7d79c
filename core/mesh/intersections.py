"""Self-intersections of a triangulated surface: which faces cross each other, and where.

A surface that passes through itself encloses no well-defined volume, and the later steps (volume mesh,
harmonic fields, regional volumes) then return confident but wrong numbers. The repair and check step
calls :func:`find_self_intersections` to refuse such a surface.

Method (numpy only; no Python loop over faces):

1. Faces with a repeated vertex index, or with zero area (|cross product| <= 1e-12 x longest edge²),
   are skipped: they bound no area (repair drops them anyway).
2. Candidate pairs come from a uniform grid hashing of the faces' axis-aligned bounding boxes. The cell
   size starts at the median box size (largest extent over the axes) and doubles until the (face, cell)
   entries number at most 30 per face. A face whose box would cover more than 256 cells (a fan-capped
   valve's long triangles, a giant triangle in a crafted file) stays out of the grid and is tested
   against every face at once, by box overlap and by its plane crossing the other face's box. In each
   cell every pair of entries is a candidate; a pair is kept only in the cell at the low corner of the
   overlap of the two faces' cell ranges, so each pair is seen once without a global ``unique``. Faces
   that share a vertex (neighbours touch by construction) are dropped, then those whose exact boxes do
   not overlap.
3. Predicate: two non-coplanar triangles cross iff an edge of one meets the other triangle. Orientation
   determinants (signed volumes) in float64 decide it; a determinant counts as non-zero only beyond
   1e-10 x the product of the lengths that bound it (so the test is scale-free and a sign is never a
   rounding artefact). Each face must have corners strictly on both sides of the other's plane, and an
   edge of one must have its ends strictly on either side of the other's plane and pass through the
   closed triangle. So faces that merely touch, or lie in one plane (flat valve caps: fans of coplanar
   triangles), are never reported; coplanar overlapping faces are not reported either (a limitation).

Bounded work: candidates are processed in chunks of 2**17 pairs (extra memory O(faces): about 70 MB at
80k faces), and a budget of work (default 200 candidate pairs per face plus 10**6) stops hostile inputs
such as a surface crumpled into a small ball, with ``complete=False``.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import SurfaceError
from .topology import ranks_within

__all__ = ["SelfIntersections", "find_self_intersections", "RELATIVE_TOLERANCE"]

RELATIVE_TOLERANCE = 1e-10
"""A determinant counts as non-zero only beyond this times the product of the lengths that bound it."""

_DEGENERATE = 1e-12  # a face with |cross product| <= this x (longest edge)**2 has no area
_CELL_FACTOR = 1.0  # initial cell size / median bounding-box size (largest extent over the axes)
_ENTRIES_PER_FACE = 30  # budget of (face, cell) entries, per face
_LARGE_CELLS = 256  # a face whose box covers more cells than this is tested against all faces at once
_LARGE_TESTS = 20_000_000  # budget of (large face, face) tests, beyond which the cell size grows instead
_CHUNK = 1 << 17  # candidate pairs per chunk
_WORK_PER_FACE = 200  # default work budget per face (a valid surface needs about 20-60)
_WORK_BASE = 1_000_000  # ... plus this
_EXACT_COST = 10  # work units of a pair that reaches the orientation tests (a grid candidate costs 1)
_PAIRS_PER_FACE = 10  # with max_pairs=None: stop beyond this many crossings per face (memory bound)


@dataclass(frozen=True)
class SelfIntersections:
    """The pairs of faces of a surface that cross each other, and a point on each crossing.

    Attributes
    ----------
    pairs : numpy.ndarray
        (k, 2) int64 indices into the input ``faces``: each row sorted (first < second), rows unique and
        in lexicographic order.
    points_mm : numpy.ndarray
        (k, 3) float64, mm: one point on each crossing, where an edge of one face of the pair passes
        through the other face. Row i belongs to ``pairs[i]``.
    complete : bool
        True when every candidate pair was tested. False when the search stopped early (``max_pairs``
        crossings found, or the work budget spent); ``pairs`` then holds the crossings found so far.
    """

    pairs: np.ndarray
    points_mm: np.ndarray
    complete: bool = True

    @property
    def count(self) -> int:
        """Number of crossing face pairs found (``len(pairs)``)."""
        return int(self.pairs.shape[0])


def find_self_intersections(
    vertices_mm: np.ndarray,
    faces: np.ndarray,
    max_pairs: int | None = None,
    *,
    max_work: int | None = None,
) -> SelfIntersections:
    """Find the pairs of faces of a triangulated surface that cross each other.

    Two faces cross when an edge of one passes through the other (see the module docstring). Faces that
    share a vertex or an edge are never paired; faces that only touch, and coplanar overlapping faces,
    are not reported. The pairs found do not depend on the position, orientation or scale of the input,
    nor on the order of its vertices and faces (the point reported on a crossing may).

    Parameters
    ----------
    vertices_mm : array_like
        (n, 3) float vertex coordinates, mm; finite.
    faces : array_like
        (m, 3) integer vertex indices in ``[0, n)``; m may be 0. Faces with a repeated index or zero area
        are skipped.
    max_pairs : int or None
        Stop once at least this many crossing pairs are found (a caller that needs only a count and a
        location passes a small number). The chunk of candidates that reached ``max_pairs`` is finished,
        so a few more may be returned; ``complete`` is then False. None: find them all, up to 10 per face
        (a surface with more is crumpled; the bound keeps memory O(faces)).
    max_work : int or None
        Work budget, in candidate pairs: a pair from the grid or a large face costs 1, a pair that reaches
        the orientation tests 10. When it is spent the search stops with ``complete=False``. None:
        200 per face plus 10**6, several times what a valid surface needs (20-60 per face); it bounds the
        time (a few seconds at 80k faces) on hostile input such as a surface crumpled into a small ball.

    Returns
    -------
    SelfIntersections
        ``pairs`` (k, 2) int64 face index pairs, ``points_mm`` (k, 3) float64 mm, ``complete``; ``count``.

    Raises
    ------
    SurfaceError
        When the vertices are not finite (n, 3) numbers, the faces not (m, 3) integers in range, or
        ``max_pairs`` is below 1.
    """
    v = _checked_vertices(vertices_mm)
    f = _checked_faces(faces, v.shape[0])
    m = f.shape[0]
    if max_pairs is not None and max_pairs < 1:
        raise SurfaceError(f"max_pairs is {max_pairs}: give a number >= 1 or None")
    if m < 2:
        return _empty()
    cap = _PAIRS_PER_FACE * m if max_pairs is None else int(max_pairs)
    budget = _WORK_PER_FACE * m + _WORK_BASE if max_work is None else int(max_work)

    corners = v[f]  # (m, 3, 3)
    # Centred on the median vertex (robust to a few far vertices), so rounding does not depend on where
    # the surface is.
    centre = np.median(corners.reshape(-1, 3), axis=0)
    corners -= centre
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    longest = np.sqrt(np.max(np.sum((corners - np.roll(corners, 1, axis=1)) ** 2, axis=2), axis=1))
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    flat = np.sqrt(np.einsum("ij,ij->i", normals, normals)) <= _DEGENERATE * longest**2
    live = np.flatnonzero(~(repeated | flat))
    if live.size < 2:
        return _empty()
    search = _Search(_Faces(corners[live], normals[live], longest[live], f[live]), cap, budget)
    search.run()
    return search.result(live, centre)


def _empty(complete: bool = True) -> SelfIntersections:
    return SelfIntersections(np.zeros((0, 2), dtype=np.int64), np.zeros((0, 3)), complete)


def _checked_vertices(vertices_mm) -> np.ndarray:
    v = np.asarray(vertices_mm, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SurfaceError(f"vertices have shape {v.shape}: expected (n, 3) coordinates in mm")
    if not np.all(np.isfinite(v)):
        raise SurfaceError("some vertices have NaN or infinite coordinates: expected finite coordinates in mm")
    return v


def _checked_faces(faces, n: int) -> np.ndarray:
    f = np.asarray(faces)
    if f.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise SurfaceError(f"faces have shape {f.shape} and type {f.dtype}: expected (m, 3) integer vertex indices")
    if f.min() < 0 or f.max() >= n:
        raise SurfaceError(f"face vertex indices run from {f.min()} to {f.max()}: expected 0 to {n - 1}")
    return f.astype(np.int64)


class _Faces:
    """The live faces: centred corners (k, 3, 3), normals (k, 3) (cross product of two edges), longest
    edge (k,), the vertex indices as three columns (k,), box lo, hi, centre and half size (3, k)."""

    def __init__(self, corners, normals, longest, vertex_ids):
        self.corners = corners
        self.normals = normals
        self.longest = longest
        self.n = corners.shape[0]
        self.ids = [np.ascontiguousarray(vertex_ids[:, j]) for j in range(3)]
        self.lo = np.ascontiguousarray(corners.min(axis=1).T)
        self.hi = np.ascontiguousarray(corners.max(axis=1).T)
        self.mid = 0.5 * (self.lo + self.hi)
        self.half = 0.5 * (self.hi - self.lo)

    def boxes_overlap(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        lo, hi = self.lo, self.hi
        keep = (lo[0, a] <= hi[0, b]) & (lo[0, b] <= hi[0, a])
        for i in (1, 2):
            keep &= (lo[i, a] <= hi[i, b]) & (lo[i, b] <= hi[i, a])
        return keep

    def share_a_vertex(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        shared = np.zeros(a.size, dtype=bool)
        for ia in self.ids:
            va = ia[a]
            for ib in self.ids:
                shared |= va == ib[b]
        return shared


class _Search:
    """Candidate pairs (large faces, then the grid) fed chunk by chunk to the exact test."""

    def __init__(self, faces: _Faces, cap: int, budget: int):
        self.faces = faces
        self.cap = cap
        self.budget = budget
        self.work = 0
        self.found: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.n_found = 0
        self.complete = True

    def run(self) -> None:
        grid = _Grid(self.faces)
        for a, b, boxed in itertools.chain(self._large_candidates(grid), self._cell_candidates(grid)):
            self._test(a, b, boxed)
            if self.n_found >= self.cap:
                self.complete = False
                return

    def _spend(self, n: int, cost: int = 1) -> int:
        """Charge n pairs of the given cost to the budget: how many of them may be processed."""
        allowed = int(max(0, min(n, (self.budget - self.work) // cost)))
        self.work += allowed * cost
        if allowed < n:
            self.complete = False
        return allowed

    def result(self, live: np.ndarray, centre: np.ndarray) -> SelfIntersections:
        if not self.n_found:
            return _empty(self.complete)
        a, b, points = (np.concatenate(parts) for parts in zip(*self.found))
        a, b = live[a], live[b]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        # sorted by (lo, hi); a pair found twice (two cells with colliding hashes) is kept once
        _, first = np.unique(lo * (int(live[-1]) + 1) + hi, return_index=True)
        pairs = np.column_stack([lo[first], hi[first]]).astype(np.int64)
        return SelfIntersections(pairs, points[first] + centre, self.complete)

    # --- candidates -------------------------------------------------------------------------------

    def _large_candidates(self, grid: "_Grid"):
        """(large face, face) pairs whose boxes overlap and where the large face's plane crosses the
        other's box; a pair of two large faces once. Yields (a, b, boxes_known_to_overlap)."""
        fa = self.faces
        rows = max(1, _CHUNK // fa.n)
        for start in range(0, grid.large_faces.size, rows):
            i = grid.large_faces[start:start + rows]
            r, j = np.nonzero((fa.lo[0, i][:, None] <= fa.hi[0][None, :]) & (fa.lo[0][None, :] <= fa.hi[0, i][:, None]))
            i = i[r]
            keep = ~grid.is_large[j] | (j > i)  # a pair of two large faces once
            for axis in (1, 2):
                keep &= (fa.lo[axis, i] <= fa.hi[axis, j]) & (fa.lo[axis, j] <= fa.hi[axis, i])
            i, j = i[keep], j[keep]
            n, d = fa.normals[i], fa.mid[:, j].T - fa.corners[i, 0]
            offset = np.einsum("ki,ki->k", n, d)
            reach = np.einsum("ki,ik->k", np.abs(n), fa.half[:, j])
            keep = np.abs(offset) <= reach + 1e-9 * np.einsum("ki,ki->k", np.abs(n), np.abs(d))  # plane meets box
            i, j = i[keep], j[keep]
            allowed = self._spend(i.size)
            yield i[:allowed], j[:allowed], True
            if allowed < i.size:
                return

    def _cell_candidates(self, grid: "_Grid"):
        """Pairs of grid faces sharing a cell, each pair once: in the cell at the low corner of the
        overlap of their cell ranges. Yields (a, b, False): their boxes are tested later."""
        key, tri = grid.entries()
        if key.size < 2:
            return
        order = np.argsort(key)
        key, tri = key[order], tri[order]
        new = np.flatnonzero(np.diff(key)) + 1
        group_end = np.repeat(np.append(new, key.size), np.diff(np.concatenate([[0], new, [key.size]])))
        partners = group_end - np.arange(key.size) - 1
        has = np.flatnonzero(partners)  # entries with a later entry in their cell
        if has.size == 0:
            return
        partners = partners[has]
        end = np.cumsum(partners)
        begin = end - partners
        total = int(end[-1])
        for t0 in range(0, total, _CHUNK):
            t1 = t0 + self._spend(min(total, t0 + _CHUNK) - t0)
            if t1 == t0:
                return
            p0 = int(np.searchsorted(end, t0, side="right"))
            p1 = int(np.searchsorted(end, t1 - 1, side="right")) + 1
            counts = np.minimum(end[p0:p1], t1) - np.maximum(begin[p0:p1], t0)
            first = np.repeat(has[p0:p1], counts)
            second = first + 1 + (np.arange(t0, t1) - np.repeat(begin[p0:p1], counts))
            a, b = tri[first], tri[second]
            keep = grid.corner_key(a, b) == key[first]
            yield a[keep], b[keep], False

    # --- exact test -------------------------------------------------------------------------------

    def _test(self, a: np.ndarray, b: np.ndarray, boxed: bool) -> None:
        """Test candidate pairs of live faces (a[i], b[i]); ``boxed``: their boxes are known to overlap."""
        fa = self.faces
        keep = ~fa.share_a_vertex(a, b)  # most candidates are neighbours: the cheapest test first
        a, b = a[keep], b[keep]
        if not boxed:
            keep = fa.boxes_overlap(a, b)
            a, b = a[keep], b[keep]
        allowed = self._spend(a.size, _EXACT_COST)
        a, b = a[:allowed], b[:allowed]
        if a.size == 0:
            return
        ca, cb = fa.corners[a], fa.corners[b]
        # each face's corners against the other's plane: signed volumes (k, 3) and their strict signs
        da, db = ca - cb[:, :1], cb - ca[:, :1]
        sb = np.einsum("kj,kij->ki", fa.normals[a], db)
        sa = np.einsum("kj,kij->ki", fa.normals[b], da)
        sign_b = _strict_sign(sb, fa.longest[a, None] ** 2 * np.sqrt(np.einsum("kij,kij->ki", db, db)))
        sign_a = _strict_sign(sa, fa.longest[b, None] ** 2 * np.sqrt(np.einsum("kij,kij->ki", da, da)))
        split = (sign_b.max(axis=1) > 0) & (sign_b.min(axis=1) < 0)
        split &= (sign_a.max(axis=1) > 0) & (sign_a.min(axis=1) < 0)
        if not split.any():
            return
        k = np.flatnonzero(split)
        a, b, ca, cb, sa, sb, sign_a, sign_b = a[k], b[k], ca[k], cb[k], sa[k], sb[k], sign_a[k], sign_b[k]
        crossed = np.zeros(a.size, dtype=bool)
        point = np.zeros((a.size, 3))
        for corners, s, sign, triangle in ((cb, sb, sign_b, ca), (ca, sa, sign_a, cb)):  # edges of one, other
            for e in range(3):
                e1 = (e + 1) % 3
                through = sign[:, e] * sign[:, e1] < 0
                hit, x = _segment_crosses(corners[:, e], corners[:, e1], s[:, e], s[:, e1], triangle, through)
                new = hit & ~crossed
                point[new] = x[new]
                crossed |= hit
        if crossed.any():
            self.found.append((a[crossed], b[crossed], point[crossed]))
            self.n_found += int(np.count_nonzero(crossed))


def _strict_sign(det: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
    """Signs (-1, 0, +1; int8) of determinants: 0 unless |det| > RELATIVE_TOLERANCE x ``magnitude``.

    ``magnitude`` is a product of lengths that bounds |det| (its rounding error is a few 1e-16 of it),
    so the test is scale-free and a non-zero sign is never a rounding artefact.
    """
    return (np.sign(det) * (np.abs(det) > RELATIVE_TOLERANCE * magnitude)).astype(np.int8)


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ki,ki->k", x, x))


def _orient_sign(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Strict signs of det[q - p, r - p, s - p] (6 x the signed volume of pqrs), rows of points (k, 3)."""
    qp, rp, sp = q - p, r - p, s - p
    det = np.einsum("ki,ki->k", qp, np.cross(rp, sp))
    return _strict_sign(det, _norm(qp) * _norm(rp) * _norm(sp))


def _segment_crosses(p, q, sp, sq, triangle, through):
    """Whether segments pq (k, 3) pass through triangles (k, 3, 3), and where.

    ``through`` (k,) bool: p and q lie strictly on either side of the triangle's plane; ``sp``, ``sq``
    (k,) are their signed volumes against it. Line pq meets the plane at the point whose barycentric
    coordinates are proportional to the orientations of pq with the triangle's three edges: it is in the
    closed triangle when these have one sign, zeros allowed (through an edge or a corner: where two
    symmetric fans cross, the crossing runs along their edges), not all zero.
    """
    hit = through.copy()
    if hit.any():
        k = np.flatnonzero(hit)
        o = np.stack([_orient_sign(p[k], q[k], triangle[k, i], triangle[k, (i + 1) % 3]) for i in range(3)], axis=1)
        hit[k] = ((o.min(axis=1) >= 0) & (o.max(axis=1) > 0)) | ((o.max(axis=1) <= 0) & (o.min(axis=1) < 0))
    t = np.zeros(p.shape[0])
    t[hit] = sp[hit] / (sp[hit] - sq[hit])
    return hit, p + t[:, None] * (q - p)


class _Grid:
    """Uniform grid over the faces' bounding boxes; the cell size grows until the entries fit the budget."""

    def __init__(self, faces: _Faces):
        size = (faces.hi - faces.lo).max(axis=0)
        span = float((faces.hi.max(axis=1) - faces.lo.min(axis=1)).max())
        magnitude = float(np.abs(np.concatenate([faces.lo, faces.hi])).max())
        h = max(_CELL_FACTOR * float(np.median(size)), magnitude * 2.0**-40, np.finfo(float).tiny)
        budget = _ENTRIES_PER_FACE * faces.n
        while True:
            lo_cell, hi_cell = np.floor(faces.lo / h), np.floor(faces.hi / h)
            cells = np.prod(hi_cell - lo_cell + 1, axis=0)  # float: no overflow
            large = cells > _LARGE_CELLS
            n_large = int(np.count_nonzero(large))
            if (cells[~large].sum() <= budget and n_large * faces.n <= _LARGE_TESTS) or h > span:
                break
            h *= 2.0
        self.is_large = large
        self.large_faces = np.flatnonzero(large)
        self.lo_cell = lo_cell.astype(np.int64)  # (3, k); |coordinate| / h <= 2**40
        self.hi_cell = hi_cell.astype(np.int64)
        origin = self.lo_cell.min(axis=1, keepdims=True)
        self.lo_cell -= origin
        self.hi_cell -= origin
        self.dims = [int(d) + 1 for d in self.hi_cell.max(axis=1)]
        self.exact = self.dims[0] * self.dims[1] * self.dims[2] < 2**62

    def key(self, ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
        """One int64 per cell: exact when the grid has fewer than 2**62 cells, else a hash (a collision
        only adds candidates, which the box test removes)."""
        if self.exact:
            return (ix * self.dims[1] + iy) * self.dims[2] + iz
        with np.errstate(over="ignore"):
            h = ix.astype(np.uint64) * np.uint64(73856093) ^ iy.astype(np.uint64) * np.uint64(19349663)
            h ^= iz.astype(np.uint64) * np.uint64(83492791)
        return h.view(np.int64)

    def corner_key(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Key of the cell at the low corner of the overlap of the cell ranges of faces a and b."""
        lo = self.lo_cell
        return self.key(*(np.maximum(lo[i, a], lo[i, b]) for i in range(3)))

    def entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(cell key (E,) int64, face (E,) int32) for each cell that each grid (not large) face's box
        covers; E <= 30 per face."""
        grid = np.flatnonzero(~self.is_large)
        lo, n_cells = self.lo_cell[:, grid], self.hi_cell[:, grid] - self.lo_cell[:, grid] + 1
        counts = n_cells.prod(axis=0)
        face = np.repeat(grid.astype(np.int32), counts)
        local = ranks_within(counts)
        coordinates = []
        for axis in range(3):
            n_axis = np.repeat(n_cells[axis], counts)
            coordinates.append(np.repeat(lo[axis], counts) + local % n_axis)
            local //= n_axis
        return self.key(*coordinates), face
