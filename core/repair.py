"""Checks and safe repairs of an input RV surface (METHOD.md §1, §9), each step reported in plain words.

Repaired: coincident vertices merged (patch seams), degenerate and duplicate faces dropped, unused
vertices dropped, windings made consistent and outward, open boundary loops (valve orifices) capped with
faces labelled as valve faces. Refused with a :class:`SurfaceError`: NaN/inf coordinates, face indices out
of range, non-manifold edges or vertices, several connected components, a non-orientable surface.
The caller's arrays are never modified.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from .errors import SurfaceError
from .topology import row_keys
from .volume import enclosed_volume_ml

DEFAULT_MERGE_TOLERANCE = 1e-6
"""Default merge tolerance, as a fraction of the bounding-box diagonal."""

_SHOW = 3  # how many offending items an error message lists


@dataclass(frozen=True)
class CappedHole:
    """One boundary loop (open valve orifice) closed by a fan of cap faces around a new centre vertex.

    ``diameter_mm`` is the largest distance between two loop vertices (for a finely sampled circle, its
    diameter); ``perimeter_mm`` the loop length. Indices are in the output numbering.
    """

    n_boundary_vertices: int
    diameter_mm: float
    perimeter_mm: float
    loop_vertices: np.ndarray
    centre_vertex: int
    cap_faces: np.ndarray


@dataclass(frozen=True)
class RepairedSurface:
    """A closed, manifold, single-component, outward-oriented surface and what was done to get it.

    ``vertex_map[i]`` is the output index of input vertex ``i`` (-1 if it was dropped as unused);
    ``face_map[f]`` the output index of input face ``f`` (-1 if dropped). Cap centre vertices and cap
    faces come last and are flagged by ``valve_faces``.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray
    vertex_map: np.ndarray
    face_map: np.ndarray
    holes: list[CappedHole]
    report: list[str]
    changed: bool


def check_finite_vertices(vertices_mm: np.ndarray, name: str = "surface") -> np.ndarray:
    """The vertices as a float64 (n, 3) copy; SurfaceError for another shape or NaN/inf coordinates."""
    v = np.array(vertices_mm, dtype=np.float64, copy=True)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SurfaceError(f"{name} vertices have shape {v.shape}: expected (n, 3) coordinates in mm")
    bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
    if bad.size:
        raise SurfaceError(
            f"{name} has {bad.size} vertices with NaN or infinite coordinates (first: {_first(bad)}): "
            "fix or remove them in the exporting software and load again"
        )
    return v


def check_frame_correspondence(ed_vertex_count: int, frame_vertices_mm: np.ndarray, name: str = "frame") -> np.ndarray:
    """The frame's vertices as float64 (n, 3); SurfaceError unless it has the ED vertex count and is finite."""
    v = check_finite_vertices(frame_vertices_mm, name)
    if v.shape[0] != ed_vertex_count:
        raise SurfaceError(
            f"{name} has {v.shape[0]} vertices, ED has {ed_vertex_count}: frames must share the ED topology"
        )
    return v


def check_closed_outward(vertices_mm: np.ndarray, faces: np.ndarray) -> None:
    """SurfaceError unless the surface is closed, consistently oriented and encloses a positive volume.

    The method's input contract (METHOD.md §1); :func:`repair_surface` makes such a surface when it can.
    """
    f = _check_faces(faces, len(vertices_mm))
    edges = _Edges(f)
    directed = row_keys(np.column_stack([edges.tails, edges.heads]))
    open_edges = int(np.sum(edges.counts != 2))
    if open_edges or len(np.unique(directed)) != len(directed):
        problem = f"{open_edges} edges are not shared by exactly two faces" if open_edges else \
            "neighbouring faces have opposite windings"
        raise SurfaceError(f"the surface is not a closed, consistently oriented surface ({problem}): "
                           "repair it first (repair_surface, or rvparc parcellate, which repairs and reports)")
    if enclosed_volume_ml(vertices_mm, f) <= 0:
        raise SurfaceError("the surface is oriented inward (negative enclosed volume): repair it first "
                           "(repair_surface flips it), or reverse the face winding")


def carry_frame_mm(repaired: RepairedSurface, frame_vertices_mm: np.ndarray, name: str = "frame") -> np.ndarray:
    """Output-numbered coordinates (mm) of another frame in vertex correspondence with the repaired input.

    Merged vertices take the coordinates of their first input vertex; cap centres are recomputed on this
    frame from their loops.
    """
    v = check_frame_correspondence(repaired.vertex_map.size, frame_vertices_mm, name)
    used = np.flatnonzero(repaired.vertex_map >= 0)
    out_index, first = np.unique(repaired.vertex_map[used], return_index=True)
    out = np.empty_like(repaired.vertices_mm)
    out[out_index] = v[used[first]]
    for hole in repaired.holes:
        out[hole.centre_vertex] = _loop_centre(out[hole.loop_vertices])
    return out


def repair_surface(
    vertices_mm: np.ndarray, faces: np.ndarray, merge_tolerance_mm: float | None = None
) -> RepairedSurface:
    """Check and repair a triangulated surface (see the module docstring); SurfaceError when unsafe.

    ``merge_tolerance_mm``: vertices closer than this are merged; default 1e-6 x bounding-box diagonal
    (seams of patch surfaces coincide up to rounding); 0 merges exactly coincident vertices only.
    Faces with an area below tolerance²/2 count as zero-area.
    """
    v = check_finite_vertices(vertices_mm)
    f = _check_faces(faces, v.shape[0])
    n_in, m_in = v.shape[0], f.shape[0]
    diagonal_mm = float(np.linalg.norm(v[f.ravel()].max(axis=0) - v[f.ravel()].min(axis=0)))
    tol = DEFAULT_MERGE_TOLERANCE * diagonal_mm if merge_tolerance_mm is None else float(merge_tolerance_mm)
    if not np.isfinite(tol) or tol < 0:
        raise SurfaceError(f"merge_tolerance_mm is {merge_tolerance_mm}: give a distance >= 0 mm or None")
    report: list[str] = []

    representative = _merge_coincident(v, tol)
    n_merged = int(np.count_nonzero(representative != np.arange(n_in)))
    if n_merged:
        report.append(
            f"merged {_n(n_merged, 'vertex', 'vertices')} into another one at the same place "
            f"(within {tol:.3g} mm: seams of patches)"
        )
    f = representative[f]

    keep = _drop_degenerate_and_duplicate_faces(v, f, tol, report)
    face_index = np.flatnonzero(keep)
    f = f[keep]
    if f.shape[0] == 0:
        raise SurfaceError("no faces are left after dropping degenerate ones: the surface is empty")

    used = np.zeros(n_in, dtype=bool)
    used[f.ravel()] = True
    n_unused = int(np.count_nonzero(~used[np.arange(n_in) == representative]))
    if n_unused:
        report.append(f"dropped {_n(n_unused, 'vertex', 'vertices')} that no face uses")
    new_index = np.full(n_in, -1, dtype=np.int64)
    new_index[used] = np.arange(np.count_nonzero(used))
    vertex_map = new_index[representative]
    v = v[used]
    f = new_index[f]

    edges = _Edges(f)
    _check_manifold_edges(v, edges)
    _check_single_component(v, f, edges, tol)
    f = _orient_consistently(f, edges, report)
    edges = _Edges(f)  # the boundary loops follow the re-oriented half-edges

    f_closed, v_closed, holes = _cap_holes(v, f, edges, report)
    volume_ml = enclosed_volume_ml(v_closed, f_closed)
    if volume_ml < 0:
        f_closed = f_closed[:, [0, 2, 1]]
        holes = [_flipped(hole) for hole in holes]
        report.append(
            f"faces were oriented inward (enclosed volume {volume_ml:.3f} ml): flipped all "
            f"{f_closed.shape[0]} faces, now {-volume_ml:.3f} ml"
        )

    face_map = np.full(m_in, -1, dtype=np.int64)
    face_map[face_index] = np.arange(face_index.size)
    valve_faces = np.zeros(f_closed.shape[0], dtype=bool)
    valve_faces[f.shape[0]:] = True
    changed = bool(report)
    if not changed:
        report.append(
            f"nothing to repair: {n_in} vertices, {m_in} faces, closed, manifold, one component, "
            f"oriented outward ({volume_ml:.3f} ml)"
        )
    return RepairedSurface(
        vertices_mm=v_closed,
        faces=f_closed,
        valve_faces=valve_faces,
        vertex_map=vertex_map,
        face_map=face_map,
        holes=holes,
        report=report,
        changed=changed,
    )


class _Edges:
    """Undirected edges of a triangle list: half-edge h = 3 * face + corner goes from corner to corner + 1."""

    def __init__(self, faces: np.ndarray):
        tails = faces.ravel()
        heads = np.roll(faces, -1, axis=1).ravel()
        self.tails, self.heads = tails, heads
        pairs = np.column_stack([np.minimum(tails, heads), np.maximum(tails, heads)])
        _, first, self.of_half, self.counts = np.unique(
            row_keys(pairs), return_index=True, return_inverse=True, return_counts=True
        )
        self.pairs = pairs[first]
        self.half_count = self.counts[self.of_half]


def _n(count: int, singular: str, plural: str) -> str:
    return f"{count} {singular if count == 1 else plural}"


def _first(indices: np.ndarray) -> str:
    shown = ", ".join(str(int(i)) for i in indices[:_SHOW])
    return shown + (", ..." if indices.size > _SHOW else "")


def _points(points_mm: np.ndarray) -> str:
    shown = ", ".join("(" + ", ".join(f"{round(float(c), 1) + 0.0:.1f}" for c in p) + ")" for p in points_mm[:_SHOW])
    return shown + (", ..." if len(points_mm) > _SHOW else "") + " mm"


def _check_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    f = np.array(faces, copy=True)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise SurfaceError(f"faces have shape {f.shape}: expected (m, 3) triangles (triangulate quads first)")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise SurfaceError("faces hold non-integer vertex indices: expected 0-based integer indices")
    f = f.astype(np.int64)
    bad = np.flatnonzero(np.any((f < 0) | (f >= n_vertices), axis=1))
    if bad.size:
        hint = " (they look 1-based: subtract 1)" if f.min() == 1 and f.max() == n_vertices else ""
        raise SurfaceError(
            f"{bad.size} faces refer to vertices outside 0..{n_vertices - 1} (first: face {bad[0]} "
            f"-> {f[bad[0]].tolist()}): faces and vertices do not belong together{hint}"
        )
    return f


def _merge_coincident(v: np.ndarray, tol: float) -> np.ndarray:
    """For each vertex, the lowest index of the cluster of vertices linked by distances <= tol."""
    pairs = cKDTree(v).query_pairs(tol, output_type="ndarray")
    n = v.shape[0]
    if pairs.size == 0:
        return np.arange(n)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    lowest = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(lowest, labels, np.arange(n))
    return lowest[labels]


def _drop_degenerate_and_duplicate_faces(v: np.ndarray, f: np.ndarray, tol: float, report: list[str]) -> np.ndarray:
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    flat = ~repeated & (area <= 0.5 * tol**2)
    keep = ~(repeated | flat)
    _, first = np.unique(row_keys(np.sort(f[keep], axis=1)), return_index=True)
    unique = np.zeros(f.shape[0], dtype=bool)
    unique[np.flatnonzero(keep)[first]] = True
    n_duplicate = int(np.count_nonzero(keep & ~unique))
    for count, what in (
        (int(np.count_nonzero(repeated)), "with a repeated vertex (after merging)"),
        (int(np.count_nonzero(flat)), "of zero area (collinear vertices)"),
        (n_duplicate, "that duplicated another face"),
    ):
        if count:
            report.append(f"dropped {_n(count, 'face', 'faces')} {what}")
    return unique


def _check_manifold_edges(v: np.ndarray, edges: _Edges) -> None:
    bad = np.flatnonzero(edges.counts > 2)
    if bad.size:
        midpoints = v[edges.pairs[bad]].mean(axis=1)
        raise SurfaceError(
            f"{bad.size} non-manifold edges (shared by more than 2 faces), at {_points(midpoints)}: "
            "the surface must be a manifold; fix it in a mesh editor (Blender: Select > Select All by "
            "Trait > Non Manifold) and load again"
        )


def _face_graph(n_faces: int, face_a: np.ndarray, face_b: np.ndarray):
    return coo_matrix((np.ones(face_a.size), (face_a, face_b)), shape=(n_faces, n_faces))


def _interior_half_pairs(edges: _Edges) -> tuple[np.ndarray, np.ndarray]:
    """The two half-edges of every edge shared by two faces."""
    halves = np.flatnonzero(edges.half_count == 2)
    halves = halves[np.argsort(edges.of_half[halves], kind="stable")]
    return halves[0::2], halves[1::2]


def _check_single_component(v: np.ndarray, f: np.ndarray, edges: _Edges, tol: float) -> None:
    ha, hb = _interior_half_pairs(edges)
    n_comp, labels = connected_components(_face_graph(f.shape[0], ha // 3, hb // 3), directed=False)
    if n_comp == 1:
        return
    sizes = np.bincount(labels)
    order = np.argsort(-sizes, kind="stable")
    centroids = np.array([v[f[labels == c]].reshape(-1, 3).mean(axis=0) for c in order])
    raise SurfaceError(
        f"the surface has {n_comp} separate components ({', '.join(str(s) for s in sizes[order][:_SHOW])}"
        f"{', ...' if n_comp > _SHOW else ''} faces; centroids {_points(centroids)}): the RV must be one "
        "connected surface; keep the largest (Blender Edit Mode: select one of its faces, Select Linked "
        "(Ctrl+L), invert the selection, delete) and load again; if they are patches whose seam vertices "
        f"did not merge, raise merge_tolerance_mm (now {tol:.3g} mm)"
    )


def _orient_consistently(f: np.ndarray, edges: _Edges, report: list[str]) -> np.ndarray:
    """Flip the smaller of the two consistently wound face sets, found on the orientation double cover.

    Node f (face as is) and node m + f (face flipped); two faces sharing an edge agree when they traverse
    it in opposite directions. A connected orientable surface gives exactly two components.
    """
    m = f.shape[0]
    ha, hb = _interior_half_pairs(edges)
    fa, fb = ha // 3, hb // 3
    agree = edges.tails[ha] == edges.heads[hb]
    rows = np.concatenate([fa, fa + m])
    cols = np.concatenate([np.where(agree, fb, fb + m), np.where(agree, fb + m, fb)])
    _, labels = connected_components(_face_graph(2 * m, rows, cols), directed=False)
    if np.any(labels[:m] == labels[m:]):
        raise SurfaceError(
            "the surface is not orientable (like a Moebius strip): it cannot enclose a volume; "
            "check the exported mesh"
        )
    flip = labels[:m] != labels[0]
    if np.count_nonzero(flip) > m // 2:
        flip = ~flip
    n_flip = int(np.count_nonzero(flip))
    if n_flip == 0:
        return f
    report.append(f"{n_flip} of {m} faces were wound against their neighbours: flipped them to agree")
    out = f.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out


def _boundary_loops(v: np.ndarray, tails: np.ndarray, heads: np.ndarray) -> list[np.ndarray]:
    """Boundary half-edges chained into loops (vertex lists in face-traversal order)."""
    outgoing = np.bincount(tails, minlength=v.shape[0])
    bad = np.flatnonzero(outgoing > 1)
    if bad.size:
        raise SurfaceError(
            f"{bad.size} non-manifold boundary vertices (where two holes touch), at {_points(v[bad])}: "
            "fix them in a mesh editor (Blender: Select > Select All by Trait > Non Manifold) and load again"
        )
    following = np.full(v.shape[0], -1, dtype=np.int64)
    following[tails] = heads
    seen = np.zeros(v.shape[0], dtype=bool)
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


def _loop_centre(points_mm: np.ndarray) -> np.ndarray:
    """Centre of a closed polyline: edge midpoints weighted by edge length (insensitive to uneven sampling)."""
    nxt = np.roll(points_mm, -1, axis=0)
    lengths = np.linalg.norm(nxt - points_mm, axis=1)
    return ((points_mm + nxt) / 2 * lengths[:, None]).sum(axis=0) / lengths.sum()


def _cap_holes(v: np.ndarray, f: np.ndarray, edges: _Edges, report: list[str]):
    """Close every boundary loop by a new centre vertex and a fan of triangles.

    A centre vertex keeps the cap triangles well shaped (a fan from one loop vertex would make slivers on
    large annuli) and the cap faces easy to flag; each cap face (b, a, centre) traverses the loop edge
    a -> b backwards, so caps inherit the surface orientation.
    """
    boundary = np.flatnonzero(edges.half_count == 1)
    if boundary.size == 0:
        return f, v, []
    loops = _boundary_loops(v, edges.tails[boundary], edges.heads[boundary])
    new_vertices, new_faces, holes = [], [], []
    n_v, n_f = v.shape[0], f.shape[0]
    for loop in loops:
        points = v[loop]
        centre = n_v + len(new_vertices)
        new_vertices.append(_loop_centre(points))
        cap = np.column_stack([np.roll(loop, -1), loop, np.full(loop.size, centre)])
        cap_index = np.arange(n_f, n_f + loop.size)
        n_f += loop.size
        new_faces.append(cap)
        hole = CappedHole(
            n_boundary_vertices=int(loop.size),
            diameter_mm=float(pdist(points).max()) if loop.size > 1 else 0.0,
            perimeter_mm=float(np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1).sum()),
            loop_vertices=loop,
            centre_vertex=int(centre),
            cap_faces=cap_index,
        )
        holes.append(hole)
        report.append(
            f"capped an open boundary loop of {hole.n_boundary_vertices} vertices (diameter "
            f"{hole.diameter_mm:.1f} mm, perimeter {hole.perimeter_mm:.1f} mm) with a centre vertex and "
            f"{loop.size} faces labelled as valve"
        )
    return np.vstack([f, *new_faces]), np.vstack([v, np.array(new_vertices)]), holes


def _flipped(hole: CappedHole) -> CappedHole:
    """The same hole with its loop listed in the flipped traversal order."""
    return replace(hole, loop_vertices=hole.loop_vertices[::-1].copy())
