"""Isotropic surface remeshing (Botsch & Kobbelt 2004) and landmarks carried to the new mesh (paper §3.4).

The paper tested the parcellation's robustness to the meshing by remeshing each surface (ACVD, Valette
et al. 2008) and comparing the regional volumes. This module is our remesher, in numpy, with a target
edge length L (mm). Each iteration:

1. **split** every edge longer than 4/3 L at its midpoint (rounds of :func:`.surface_meshing.bisect_edges`);
2. **collapse** edges shorter than 4/5 L, and interior vertices of valence 3 into a neighbour, in rounds
   of independent collapses (no end of one a neighbour of an end of another), each refused if it breaks the link
   condition, folds or nearly folds a face (normal turned by more than ~70°), or makes an edge longer
   than 4/3 L; an interior edge collapses to its midpoint, an edge with one boundary vertex onto that
   vertex, a boundary edge onto one of its ends, an interior edge joining two boundary vertices never;
3. **flip** interior edges that bring the valences of their four vertices nearer 6 (4 on a boundary),
   in rounds of vertex-disjoint flips; never across a crease (faces' normals more than 30° apart),
   never folding a face, never making an existing edge;
4. **tangential smoothing**: each vertex moves half-way towards the area-weighted centroid of its faces,
   within its tangent plane; a boundary vertex towards the midpoint of its two boundary neighbours;
5. **projection** onto the *original* surface: interior vertices to their exact closest point
   (:func:`.closest_points.closest_points`), boundary vertices to the closest point of their own original
   boundary loop (a polyline), so open valve rims stay where they were.

All of it is vectorised over the mesh (the topology is rebuilt as :class:`.topology.HalfEdges` after each
round), with no randomness: two runs give identical arrays.

Landmarks are carried to the new mesh by :func:`.landmark_transfer.transfer_landmarks` (a point to the
nearest new vertex; a ring to the chain of new vertices nearest to it; an area to the new vertices inside
it; a whole open rim to the new rim).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionError, SurfaceError
from .closest_points import SurfaceSearch, closest_points
from .cost import check_surface_size
from .intersections import find_self_intersections
from .surface_checks import check_faces, check_finite_vertices, check_manifold_edges
from .surface_meshing import bisect_edges, centroid_targets
from .topology import HalfEdges, boundary_loops, edge_keys, row_keys
from .volume import surface_area_mm2

__all__ = ["RemeshResult", "RemeshError", "remesh", "edge_lengths_mm", "min_angles_deg",
           "estimated_vertices", "MAX_OUTPUT_VERTICES", "DEFAULT_ITERATIONS"]

DEFAULT_ITERATIONS = 8
MAX_OUTPUT_VERTICES = 1_000_000
"""A remeshing expected to give more vertices than this is refused (the edge length is too small)."""
MIN_OUTPUT_VERTICES = 20
"""A remeshing expected to give fewer vertices than this is refused (the edge length is too large)."""
MAX_ROUNDS = 30
"""Most rounds of splits, collapses or flips per iteration (each round does all the independent ones)."""
SMOOTHING = 0.5
"""Fraction of the way to its smoothing target each vertex moves per iteration."""
MIN_COLLAPSE_COSINE = 0.3
"""A collapse may turn a face's normal by at most arccos(0.3) ≈ 73°."""
CREASE_COSINE = np.cos(np.radians(30.0))
"""No flip across an edge whose two faces' normals differ by more than 30°."""
MIN_FLIP_COSINE = 0.5
"""A flip's new faces must keep their normals within 60° of the old pair's."""
_NONE = np.iinfo(np.int64).max
_KEY_BASE = 2**31


class RemeshError(OptionError):
    """A remeshing that cannot be done: the edge length makes no sense for the surface, or the surface is unfit."""


@dataclass(frozen=True)
class RemeshResult:
    """A remeshed surface and how well it meets its target.

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        New vertices (mm), on the original surface (boundary vertices on its boundary).
    faces : (m, 3) int64 array
        New triangles, 0-based, wound as the original.
    target_edge_mm : float
        The target edge length L (mm).
    edge_length_mm : dict
        Edge length statistics (mm): min, p05, median, mean, p95, max; and ``within_half`` the fraction
        of edges within [0.5, 1.5] L.
    min_angle_deg : dict
        The smallest angle of a face (deg) of the input and of the output: ``{"input", "output"}`` with
        their minimum and 1st percentile.
    max_distance_mm : float
        Hausdorff-like distance to the original surface: the largest of the new vertices' distances to the
        original surface and the original vertices' distances to the new one (mm).
    boundary_loops : int
        Open boundary loops (the same as the input's).
    border_loops : int
        Closed borders between face groups kept as lines (valve rims closed by faces).
    iterations : int
        Iterations run.
    face_groups : (m,) array or None
        The group of each new face (with ``face_groups`` given).
    self_intersections : int
        Pairs of new faces that cross (0 unless the surface folded where two sheets of the original lie
        closer than about an edge; counted up to about 100).
    timings_s : dict
        Seconds per stage (split, collapse, flip, smooth, project, checks).
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    target_edge_mm: float
    edge_length_mm: dict
    min_angle_deg: dict
    max_distance_mm: float
    boundary_loops: int
    border_loops: int
    iterations: int
    face_groups: np.ndarray | None
    self_intersections: int
    timings_s: dict = field(default_factory=dict)

    def document(self) -> dict:
        """The figures (no arrays) for JSON."""
        return {"target_edge_mm": self.target_edge_mm, "vertices": int(len(self.vertices_mm)),
                "faces": int(len(self.faces)), "edge_length_mm": self.edge_length_mm,
                "min_angle_deg": self.min_angle_deg, "max_distance_mm": self.max_distance_mm,
                "boundary_loops": self.boundary_loops, "border_loops": self.border_loops,
                "iterations": self.iterations, "self_intersections": self.self_intersections,
                "timings_s": self.timings_s}


# ---------------------------------------------------------------- measures


def edge_lengths_mm(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Length (mm) of each undirected edge, (E,) float64, in :class:`.topology.HalfEdges` ``pairs`` order."""
    pairs = HalfEdges(faces, len(vertices_mm)).pairs
    return np.linalg.norm(vertices_mm[pairs[:, 1]] - vertices_mm[pairs[:, 0]], axis=1)


def min_angles_deg(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The smallest interior angle (deg) of each face, (m,) float64."""
    tri = np.asarray(vertices_mm, dtype=np.float64)[np.asarray(faces)]
    angles = []
    for k in range(3):
        u, w = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        angles.append(np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w)))
    return np.degrees(np.min(angles, axis=0))


def estimated_vertices(area_mm2: float, edge_mm: float) -> float:
    """Vertices of an isotropic mesh of equilateral triangles of edge ``edge_mm`` covering ``area_mm2``."""
    return 2.0 * area_mm2 / (np.sqrt(3.0) * edge_mm**2)


def _length_stats(lengths: np.ndarray, target: float) -> dict:
    p = np.percentile(lengths, [5, 50, 95])
    return {"min": float(lengths.min()), "p05": float(p[0]), "median": float(p[1]), "mean": float(lengths.mean()),
            "p95": float(p[2]), "max": float(lengths.max()),
            "within_half": float(np.mean((lengths >= 0.5 * target) & (lengths <= 1.5 * target)))}


def _angle_stats(angles: np.ndarray) -> dict:
    return {"min": float(angles.min()), "p01": float(np.percentile(angles, 1))}


# ---------------------------------------------------------------- the mesh being remeshed


@dataclass
class _Mesh:
    """Mutable state: positions x (n, 3) mm, faces (m, 3), each vertex's line (-1: free) and the line edges.

    A line is a closed polyline of the original that the remeshing keeps: a boundary loop or a crease. Its
    vertices stay on it; ``lined`` (k, 2) are the edges along the lines (smaller vertex first).
    """

    x: np.ndarray
    faces: np.ndarray
    loop: np.ndarray
    lined: np.ndarray

    def lined_keys(self) -> np.ndarray:
        """Sorted edge keys (base 2**31) of the line edges."""
        return np.sort(edge_keys(self.lined[:, 0], self.lined[:, 1], _KEY_BASE))

    def is_lined(self, pairs: np.ndarray) -> np.ndarray:
        """Whether each edge (e, 2) runs along a line."""
        keys = self.lined_keys()
        query = edge_keys(pairs[:, 0], pairs[:, 1], _KEY_BASE)
        at = np.minimum(np.searchsorted(keys, query), max(len(keys) - 1, 0))
        return keys[at] == query if len(keys) else np.zeros(len(pairs), dtype=bool)

    def relabel_lined(self, index: np.ndarray) -> None:
        """Line edges renumbered by ``index`` (old -> new vertex); edges collapsed to a point dropped."""
        lined = np.sort(index[self.lined], axis=1)
        self.lined = np.unique(lined[lined[:, 0] != lined[:, 1]], axis=0).reshape(-1, 2)

    def drop_unused(self) -> None:
        """Remove vertices no face uses, renumbering the faces and line edges."""
        used = np.zeros(len(self.x), dtype=bool)
        used[self.faces.ravel()] = True
        if used.all():
            return
        index = np.cumsum(used) - 1
        self.x, self.loop, self.faces = self.x[used], self.loop[used], index[self.faces]
        self.relabel_lined(index)


def _face_normals(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalised normals (m, 3): twice the area times the unit normal."""
    tri = x[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _ring_min(values: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """Per vertex, the minimum of ``values`` over its closed 1-ring (the vertices of its faces)."""
    face_min = values[faces].min(axis=1)
    out = values.copy()
    np.minimum.at(out, faces.ravel(), np.repeat(face_min, 3))
    return out[:n]


# ---------------------------------------------------------------- projection


class _Projector:
    """Closest points on the original surface and on its boundary loops (polylines)."""

    def __init__(self, vertices_mm: np.ndarray, faces: np.ndarray, loops: list[np.ndarray]):
        self.search = SurfaceSearch(vertices_mm, faces)  # built once: the original surface does not move
        self.loops = [vertices_mm[loop] for loop in loops]

    def to_surface(self, points: np.ndarray) -> np.ndarray:
        """The closest point (q, 3) on the original surface of each point (q, 3)."""
        if not len(points):
            return points
        return self.search.points(self.search.closest(points))

    def to_loop(self, points: np.ndarray, loop_id: np.ndarray) -> np.ndarray:
        """The closest point (q, 3) of each point on the original boundary loop ``loop_id`` (q,) names."""
        out = points.copy()
        for lid, polyline in enumerate(self.loops):
            chosen = np.flatnonzero(loop_id == lid)
            if chosen.size:
                out[chosen] = _closest_on_polyline(points[chosen], polyline)
        return out


def _closest_on_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Closest points (q, 3) on the closed polyline (s, 3) (its segments p_i p_i+1 and p_s-1 p_0)."""
    a = polyline
    d = np.roll(polyline, -1, axis=0) - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    out = np.empty_like(points)
    step = max(1, 2_000_000 // len(a))
    for start in range(0, len(points), step):
        q = points[start:start + step]
        t = np.clip(np.einsum("qsk,sk->qs", q[:, None, :] - a[None], d) / dd, 0.0, 1.0)
        foot = a[None] + t[:, :, None] * d[None]
        best = np.argmin(((q[:, None, :] - foot) ** 2).sum(axis=2), axis=1)
        out[start:start + step] = foot[np.arange(len(q)), best]
    return out


# ---------------------------------------------------------------- the four operations


def _split_long(mesh: _Mesh, high: float, projector: _Projector) -> int:
    """Split edges longer than ``high`` at their midpoints until none is left; returns the splits made."""
    made = 0
    for _ in range(MAX_ROUNDS):
        half = HalfEdges(mesh.faces, len(mesh.x))
        pairs = half.pairs
        split = np.linalg.norm(mesh.x[pairs[:, 1]] - mesh.x[pairs[:, 0]], axis=1) > high
        if not split.any():
            break
        on_line = mesh.is_lined(pairs[split])
        refined = bisect_edges(mesh.x, mesh.faces, split)
        new_loop = np.where(on_line, mesh.loop[pairs[split, 0]], -1)
        n_old = len(mesh.x)
        mesh.x, mesh.faces = refined.vertices_mm, refined.faces
        mesh.loop = np.concatenate([mesh.loop, new_loop])
        middle = n_old + np.flatnonzero(on_line)  # a chord's midpoint goes back onto its line
        halves = pairs[split][on_line]
        kept = mesh.lined
        mesh.lined = np.vstack([kept[~np.isin(edge_keys(kept[:, 0], kept[:, 1], _KEY_BASE),
                                              edge_keys(halves[:, 0], halves[:, 1], _KEY_BASE))],
                                np.sort(np.column_stack([halves[:, 0], middle]), axis=1),
                                np.sort(np.column_stack([middle, halves[:, 1]]), axis=1)])
        mesh.x[middle] = projector.to_loop(mesh.x[middle], mesh.loop[middle])
        made += int(split.sum())
    return made


def _independent(priority: np.ndarray, ends: np.ndarray, faces: np.ndarray, n: int, hops: int) -> np.ndarray:
    """Candidates (rows of ``ends``, (k, w) vertices) whose priority is the lowest within ``hops`` rings.

    ``priority`` (k,) are distinct int64 (lower first). A candidate is chosen when no other candidate with
    a vertex within ``hops`` rings of one of its vertices has a lower priority, so that chosen candidates
    are that far apart. Returns the chosen rows.
    """
    best = np.full(n, _NONE, dtype=np.int64)
    np.minimum.at(best, ends.ravel(), np.repeat(priority, ends.shape[1]))
    for _ in range(hops):
        best = _ring_min(best, faces, n)
    return np.flatnonzero(best[ends].min(axis=1) == priority)


def _common_neighbours(pairs: np.ndarray, a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """For each edge (a_k, b_k), how many vertices are neighbours of both a_k and b_k, (k,) int64."""
    owner = np.full(n, -1, dtype=np.int64)
    side = np.zeros(n, dtype=np.int64)
    owner[a], owner[b], side[b] = np.arange(len(a)), np.arange(len(a)), 1
    rows = []
    for u, w in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
        hit = (owner[u] >= 0) & (owner[w] != owner[u])
        rows.append(np.column_stack([owner[u[hit]], w[hit], side[u[hit]]]))
    rows = np.unique(np.vstack(rows), axis=0)  # (edge, neighbour, side)
    key = row_keys(rows[:, :2])
    shared = np.unique(key, return_counts=True)
    both = np.isin(key, shared[0][shared[1] == 2]) & (rows[:, 2] == 0)
    return np.bincount(rows[both, 0], minlength=len(a))


def _collapse_short(mesh: _Mesh, low: float, high: float) -> int:
    """Collapse edges shorter than ``low`` in rounds of independent, checked collapses; returns how many."""
    made = 0
    for _ in range(MAX_ROUNDS):
        n = len(mesh.x)
        half = HalfEdges(mesh.faces, n)
        pairs, rim_edge = half.pairs, half.counts == 1
        length = np.linalg.norm(mesh.x[pairs[:, 1]] - mesh.x[pairs[:, 0]], axis=1)
        rim = mesh.loop >= 0
        loop_size = np.bincount(mesh.loop[rim], minlength=max(int(mesh.loop.max(initial=-1)) + 1, 1))
        lonely = (np.bincount(pairs.ravel(), minlength=n) == 3) & ~rim  # interior valence 3: always removed
        drop = np.where(lonely[pairs[:, 0]], 0, np.where(lonely[pairs[:, 1]], 1, -1))
        along = mesh.is_lined(pairs)
        candidate = ((length < low) | (drop >= 0)) & ~(rim[pairs[:, 0]] & rim[pairs[:, 1]] & ~along)
        candidate &= ~along | (loop_size[np.maximum(mesh.loop[pairs[:, 0]], 0)] > 4)
        candidate = np.flatnonzero(candidate)
        if not candidate.size or n <= 8:
            break
        priority = np.empty(len(candidate), dtype=np.int64)
        priority[np.lexsort((candidate, length[candidate], drop[candidate] < 0))] = np.arange(len(candidate))
        chosen = candidate[_independent(priority, pairs[candidate], mesh.faces, n, hops=1)]
        done = _apply_collapses(mesh, pairs[chosen], rim_edge[chosen], drop[chosen], high)
        made += done
        if not done:
            break
    return made


def _collapse_targets(mesh: _Mesh, ends: np.ndarray, drop: np.ndarray):
    """(survivor, removed, new position) of each collapse (k, 2): a boundary vertex stays where it is, and so
    does the other end of a valence-3 vertex (``drop``: 0 or 1 the end to remove, -1 neither)."""
    a, b = ends[:, 0], ends[:, 1]
    keep_b = ((mesh.loop[b] >= 0) & (mesh.loop[a] < 0)) | (drop == 0)
    survivor, removed = np.where(keep_b, b, a), np.where(keep_b, a, b)
    on_rim = (mesh.loop[a] >= 0) | (mesh.loop[b] >= 0) | (drop >= 0)
    position = np.where(on_rim[:, None], mesh.x[survivor], 0.5 * (mesh.x[a] + mesh.x[b]))
    return survivor, removed, position


def _apply_collapses(mesh: _Mesh, ends: np.ndarray, rim_edge: np.ndarray, drop: np.ndarray, high: float) -> int:
    """Check and make the independent collapses of edges ``ends`` (k, 2); returns how many were made."""
    n, faces = len(mesh.x), mesh.faces
    survivor, removed, position = _collapse_targets(mesh, ends, drop)
    owner = np.full(n, -1, dtype=np.int64)
    owner[ends[:, 0]] = owner[ends[:, 1]] = np.arange(len(ends))
    corner_owner = owner[faces]
    touched = corner_owner.max(axis=1)  # the one collapse (if any) each face is near
    n_owned = (corner_owner >= 0).sum(axis=1)
    ok = _common_neighbours(HalfEdges(faces, n).pairs, ends[:, 0], ends[:, 1], n) == np.where(rim_edge, 1, 2)
    moved = np.flatnonzero(n_owned == 1)  # faces that keep existing, one corner moved to the new position
    k = touched[moved]
    new_x = mesh.x[faces[moved]]
    corner = np.argmax(corner_owner[moved] >= 0, axis=1)
    new_x[np.arange(len(moved)), corner] = position[k]
    old_normal = _face_normals(mesh.x, faces[moved])
    new_normal = np.cross(new_x[:, 1] - new_x[:, 0], new_x[:, 2] - new_x[:, 0])
    old_len, new_len = np.linalg.norm(old_normal, axis=1), np.linalg.norm(new_normal, axis=1)
    cosine = np.einsum("ij,ij->i", old_normal, new_normal) / np.maximum(old_len * new_len, 1e-300)
    good = (new_len > 1e-12 * high**2) & ((cosine > MIN_COLLAPSE_COSINE) | (old_len <= 1e-12 * high**2))
    for j in (1, 2):  # the two edges from the moved corner
        other = new_x[np.arange(len(moved)), (corner + j) % 3]
        good &= np.linalg.norm(other - position[k], axis=1) <= high
    bad = np.zeros(len(ends), dtype=bool)
    bad[k[~good]] = True
    ok &= ~bad
    if not ok.any():
        return 0
    mesh.x[survivor[ok]] = position[ok]
    relabel = np.arange(n)
    relabel[removed[ok]] = survivor[ok]
    gone = (n_owned == 2) & ok[np.maximum(touched, 0)]
    mesh.faces = relabel[faces[~gone]]
    mesh.relabel_lined(relabel)
    mesh.drop_unused()
    return int(ok.sum())


def _flip_candidates(x: np.ndarray, half: HalfEdges, target: np.ndarray, lined: np.ndarray):
    """Interior edges whose flip lowers the valence excess and is safe: (h1, h2, a, b, c, d, gain) arrays.

    The edge runs a -> b in h1's face (a, b, c) and b -> a in h2's face (b, a, d); the flip makes c–d.
    """
    h1, h2 = half.interior_pairs()
    a, b, c, d = half.tails[h1], half.heads[h1], half.opposite[h1], half.opposite[h2]
    val = np.bincount(half.pairs.ravel(), minlength=len(x))
    excess = lambda v, change: np.abs(val[v] + change - target[v])  # noqa: E731
    gain = (excess(a, 0) + excess(b, 0) + excess(c, 0) + excess(d, 0)
            - excess(a, -1) - excess(b, -1) - excess(c, 1) - excess(d, 1))
    keep = np.flatnonzero((gain > 0) & (c != d) & (val[a] > target[a] // 2) & (val[b] > target[b] // 2)
                          & ~lined[half.edge[h1]])
    h1, h2, a, b, c, d, gain = (arr[keep] for arr in (h1, h2, a, b, c, d, gain))
    n1 = _unit(_face_normals(x, np.column_stack([a, b, c])))
    n2 = _unit(_face_normals(x, np.column_stack([b, a, d])))
    mean = _unit(n1 + n2)
    safe = np.einsum("ij,ij->i", n1, n2) > CREASE_COSINE
    for face in (np.column_stack([a, d, c]), np.column_stack([b, c, d])):
        safe &= np.einsum("ij,ij->i", _unit(_face_normals(x, face)), mean) > MIN_FLIP_COSINE
    safe[safe] = ~np.isin(edge_keys(c[safe], d[safe], len(x)), half.keys)
    return tuple(arr[safe] for arr in (h1, h2, a, b, c, d, gain))


def _flip_valences(mesh: _Mesh) -> int:
    """Flip interior edges that bring valences nearer their targets, in rounds; returns how many."""
    made = 0
    for _ in range(MAX_ROUNDS):
        n = len(mesh.x)
        half = HalfEdges(mesh.faces, n)
        target = np.full(n, 6)
        target[half.tails[half.boundary()]] = 4
        h1, h2, a, b, c, d, gain = _flip_candidates(mesh.x, half, target, mesh.is_lined(half.pairs))
        if not len(h1):
            break
        priority = np.empty(len(h1), dtype=np.int64)
        priority[np.lexsort((h1, -gain))] = np.arange(len(h1))
        chosen = _independent(priority, np.column_stack([a, b, c, d]), mesh.faces, n, hops=0)
        mesh.faces[h1[chosen] // 3] = np.column_stack([a[chosen], d[chosen], c[chosen]])
        mesh.faces[h2[chosen] // 3] = np.column_stack([b[chosen], c[chosen], d[chosen]])
        made += len(chosen)
    return made


def _vertex_normals(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    normal = _face_normals(x, faces)
    out = np.column_stack([np.bincount(faces.ravel(), weights=np.repeat(normal[:, k], 3), minlength=len(x))
                           for k in range(3)])
    return _unit(out)


def _smooth_and_project(mesh: _Mesh, projector: _Projector, clock: dict) -> None:
    """Tangential area-weighted smoothing, then projection onto the original surface and boundary loops."""
    start = time.perf_counter()
    x, faces = mesh.x, mesh.faces
    step = centroid_targets(x, faces) - x
    normal = _vertex_normals(x, faces)
    step -= np.einsum("ij,ij->i", step, normal)[:, None] * normal
    moved = x + SMOOTHING * step
    rim = np.flatnonzero(mesh.loop >= 0)
    if rim.size:  # along the line: towards the midpoint of its two line neighbours
        ends = np.concatenate([mesh.lined[:, 0], mesh.lined[:, 1]])
        others = np.concatenate([mesh.lined[:, 1], mesh.lined[:, 0]])
        count = np.bincount(ends, minlength=len(x))
        middle = np.column_stack([np.bincount(ends, weights=x[others, k], minlength=len(x)) for k in range(3)])
        middle = middle[rim] / np.maximum(count[rim], 1)[:, None]
        moved[rim] = x[rim] + SMOOTHING * np.where((count[rim] == 2)[:, None], middle - x[rim], 0.0)
    clock["smooth"] = clock.get("smooth", 0.0) + time.perf_counter() - start
    start = time.perf_counter()
    inner = np.flatnonzero(mesh.loop < 0)
    moved[inner] = projector.to_surface(moved[inner])
    moved[rim] = projector.to_loop(moved[rim], mesh.loop[rim])
    mesh.x = moved
    clock["project"] = clock.get("project", 0.0) + time.perf_counter() - start


# ---------------------------------------------------------------- lines kept: boundaries and group borders


def _border_loops(v: np.ndarray, half: HalfEdges, groups: np.ndarray | None) -> list[np.ndarray]:
    """Closed loops of the edges between faces of different groups (valve rims closed by faces).

    Such edges at a vertex with other than two line edges (on a boundary, where three groups meet, at the
    end of an open border) are dropped until none is left, so that only closed, simple loops remain.
    """
    if groups is None:
        return []
    h1, h2 = half.interior_pairs()
    pairs = half.pairs[half.edge[h1][groups[h1 // 3] != groups[h2 // 3]]]
    boundary_degree = 2 * np.bincount(half.tails[half.boundary()], minlength=len(v))
    while len(pairs):
        keep = ((boundary_degree + np.bincount(pairs.ravel(), minlength=len(v)))[pairs] == 2).all(axis=1)
        if keep.all():
            break
        pairs = pairs[keep]
    ends, others = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(ends, kind="stable")
    ends, others = ends[order], others[order]
    neighbours = np.full((len(v), 2), -1, dtype=np.int64)
    neighbours[ends[0::2], 0], neighbours[ends[1::2], 1] = others[0::2], others[1::2]
    seen, loops = np.zeros(len(v), dtype=bool), []
    for start in np.unique(ends):
        if seen[start]:
            continue
        loop, previous, current = [start], -1, start
        seen[start] = True
        while True:
            following = neighbours[current, 0] if neighbours[current, 0] != previous else neighbours[current, 1]
            if following == start or seen[following]:
                break
            loop.append(following)
            seen[following] = True
            previous, current = current, following
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _new_groups(mesh: "_Mesh", v: np.ndarray, f: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Each new face's group: the commonest original group under the faces of its patch between lines."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    half = HalfEdges(mesh.faces, len(mesh.x))
    h1, h2 = half.interior_pairs()
    free = ~mesh.is_lined(half.pairs)[half.edge[h1]]
    m = len(mesh.faces)
    graph = coo_matrix((np.ones(int(free.sum())), (h1[free] // 3, h2[free] // 3)), shape=(m, m))
    _, patch = connected_components(graph, directed=False)
    under = groups[closest_points(mesh.x[mesh.faces].mean(axis=1), v, f).face]
    values, code = np.unique(under, return_inverse=True)
    votes = np.zeros((patch.max() + 1, len(values)), dtype=np.int64)
    np.add.at(votes, (patch, code.ravel()), 1)
    return values[votes.argmax(axis=1)][patch]


def _lined_edges(loops: list[np.ndarray]) -> np.ndarray:
    """The edges (k, 2) along closed vertex loops, smaller vertex first."""
    if not loops:
        return np.zeros((0, 2), dtype=np.int64)
    return np.sort(np.vstack([np.column_stack([loop, np.roll(loop, -1)]) for loop in loops]), axis=1)


# ---------------------------------------------------------------- checks of the input


def _checked_input(vertices_mm, faces, target_edge_mm):
    """(vertices, faces, half-edges, boundary loops) of a remeshable surface, or a clear error."""
    try:
        edge = float(target_edge_mm)
    except (TypeError, ValueError):
        raise RemeshError(f"the target edge length {target_edge_mm!r} is not a number: give it in mm") from None
    if not np.isfinite(edge) or edge <= 0:
        raise RemeshError(f"the target edge length is {edge:g} mm: give a length > 0 mm (an RV surface: 1-5 mm)")
    if np.size(vertices_mm) == 0 or np.size(faces) == 0:
        raise SurfaceError("the surface to remesh is empty (no vertices or no faces)")
    v = check_finite_vertices(vertices_mm, "the surface to remesh")
    f = check_faces(faces, len(v)).astype(np.int64)
    if np.any((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])):
        raise SurfaceError("the surface to remesh has faces with a repeated vertex: repair it first "
                           "(prepare_surface, or rvparc remesh, which repairs and reports)")
    used = np.unique(f)
    v, f = v[used], np.searchsorted(used, f)
    half = HalfEdges(f, len(v))
    check_manifold_edges(v, half)
    directed = row_keys(np.column_stack([half.tails, half.heads]))
    if len(np.unique(directed)) != len(directed):
        raise SurfaceError("the surface to remesh is not consistently oriented (neighbouring faces have opposite "
                           "windings): repair it first (prepare_surface, or rvparc remesh, which repairs)")
    border = half.boundary()
    if np.any(np.bincount(half.tails[border], minlength=len(v)) > 1):
        raise SurfaceError("the surface to remesh has vertices where two boundary loops touch (non-manifold): fix "
                           "them in a mesh editor (Blender: Select > Select All by Trait > Non Manifold)")
    loops = boundary_loops(half.tails[border], half.heads[border], len(v))
    if len(v) >= _KEY_BASE:
        raise SurfaceError(f"the surface to remesh has {len(v):,} vertices: too many")
    area = surface_area_mm2(v, f)
    expected = estimated_vertices(area, edge)
    if not area > 0:
        raise SurfaceError("the surface to remesh has no area (all its faces are degenerate)")
    if expected > MAX_OUTPUT_VERTICES:
        smallest = np.sqrt(2.0 * area / (np.sqrt(3.0) * MAX_OUTPUT_VERTICES))
        raise RemeshError(f"a target edge of {edge:g} mm would give about {expected:,.0f} vertices on "
                          f"{area:,.0f} mm² of surface (at most {MAX_OUTPUT_VERTICES:,}): give an edge length of "
                          f"at least {smallest:.3g} mm")
    if expected < MIN_OUTPUT_VERTICES:
        largest = np.sqrt(2.0 * area / (np.sqrt(3.0) * MIN_OUTPUT_VERTICES))
        raise RemeshError(f"a target edge of {edge:g} mm would leave about {expected:.0f} vertices on {area:,.0f} mm² "
                          f"of surface: too coarse to keep its shape; give an edge length of at most {largest:.3g} mm")
    check_surface_size(int(expected), f"the surface remeshed to {edge:g} mm edges")  # before the remeshing's cost
    return edge, v, f, loops, used


def remesh(vertices_mm: np.ndarray, faces: np.ndarray, target_edge_mm: float,
           iterations: int = DEFAULT_ITERATIONS, face_groups: np.ndarray | None = None) -> RemeshResult:
    """Isotropic remeshing of a triangle surface to edges of about ``target_edge_mm`` (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm) of a manifold, consistently oriented surface, closed or with open boundary loops.
    faces : (m, 3) int array
        Triangles, 0-based.
    target_edge_mm : float
        The target edge length L (mm); edges end between 4/5 L and 4/3 L but for those a check kept.
    iterations : int
        Split-collapse-flip-smooth-project iterations (Botsch & Kobbelt use 5-10).
    face_groups : (m,) int or bool array, optional
        A label per face (valve faces True, say): the closed borders between groups are kept like open
        boundaries (the new vertices on them stay on them), and the new faces get the groups back.

    Returns
    -------
    RemeshResult

    Raises
    ------
    RemeshError
        An edge length that is not a positive number, or that would give more than
        :data:`MAX_OUTPUT_VERTICES` or fewer than :data:`MIN_OUTPUT_VERTICES` vertices.
    SurfaceError
        An empty, non-manifold or inconsistently oriented surface, or faces with a repeated vertex.
    """
    clock: dict = {}
    start = time.perf_counter()
    if not isinstance(iterations, (int, np.integer)) or not 1 <= iterations <= 100:
        raise RemeshError(f"iterations is {iterations!r}: give a whole number from 1 to 100")
    edge, v, f, loops, _ = _checked_input(vertices_mm, faces, target_edge_mm)
    groups = None
    if face_groups is not None:
        groups = np.asarray(face_groups)
        if groups.shape != (len(np.asarray(faces)),):
            raise RemeshError(f"face_groups has shape {groups.shape}: give one label per face ({len(f)})")
    lines = loops + _border_loops(v, HalfEdges(f, len(v)), groups)
    loop = np.full(len(v), -1, dtype=np.int64)
    for lid, members in enumerate(lines):
        loop[members] = lid
    projector = _Projector(v, f, lines)
    mesh = _Mesh(v.copy(), f.copy(), loop, _lined_edges(lines))
    clock["checks"] = time.perf_counter() - start
    low, high = 0.8 * edge, 4.0 * edge / 3.0
    for _ in range(int(iterations)):
        for name, operation in (("split", lambda: _split_long(mesh, high, projector)),
                                ("collapse", lambda: _collapse_short(mesh, low, high)),
                                ("flip", lambda: _flip_valences(mesh))):
            t0 = time.perf_counter()
            operation()
            clock[name] = clock.get(name, 0.0) + time.perf_counter() - t0
        _smooth_and_project(mesh, projector, clock)
    t0 = time.perf_counter()
    to_original = closest_points(mesh.x, v, f).distance_mm.max()
    to_new = closest_points(v, mesh.x, mesh.faces).distance_mm.max()
    new_groups = None if groups is None else _new_groups(mesh, v, f, groups)
    crossing = find_self_intersections(mesh.x, mesh.faces, max_pairs=100).count
    result = RemeshResult(mesh.x, mesh.faces, edge, _length_stats(edge_lengths_mm(mesh.x, mesh.faces), edge),
                          {"input": _angle_stats(min_angles_deg(v, f)),
                           "output": _angle_stats(min_angles_deg(mesh.x, mesh.faces))},
                          float(max(to_original, to_new)), len(loops), len(lines) - len(loops), int(iterations),
                          new_groups, int(crossing), clock)
    clock["measures"] = time.perf_counter() - t0
    clock["total"] = time.perf_counter() - start
    return result





