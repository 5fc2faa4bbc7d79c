"""Safe repairs of an input RV surface (METHOD.md §1, §9), each step reported in plain words.

Repaired: coincident vertices merged (patch seams), faces with a repeated vertex and duplicate faces
dropped, zero-area faces with three distinct collinear vertices re-triangulated (the neighbour across the
long edge is split at the middle vertex: the surface does not move), unused vertices dropped, windings
made consistent and outward, open boundary loops (valve orifices) capped with faces labelled as valve
faces. Refused with a :class:`SurfaceError` (see :mod:`.surface_checks`): NaN/inf or implausible
coordinates, face indices out of range, non-manifold edges or vertices, several connected components, a
non-orientable surface, a surface that encloses almost no volume, faces that cross each other.
The caller's arrays are never modified.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from ..errors import SurfaceError, counted, listed_points
from .surface_checks import (
    check_encloses_volume,
    check_faces,
    check_finite_vertices,
    check_frame_correspondence,
    check_manifold_edges,
    check_no_self_intersections,
    check_single_component,
)
from .topology import HalfEdges, boundary_loops, row_keys
from .volume import face_areas_mm2, face_edge_lengths_mm

__all__ = ["CappedHole", "RepairedSurface", "repair_surface", "carry_frame_mm", "to_input_numbering",
           "DEFAULT_MERGE_TOLERANCE"]

DEFAULT_MERGE_TOLERANCE = 1e-6
"""Default merge tolerance, as a fraction of the bounding-box diagonal."""
MAX_FLAT_FACES, MAX_FLAT_FRACTION = 1000, 0.05
"""More zero-area faces than both of these (a count, a fraction of the faces) are refused, not re-triangulated."""
MAX_CLOSE_PAIRS_PER_VERTEX = 50
"""More distinct vertex pairs than this per vertex within the merge tolerance: refused (clumped vertices)."""


@dataclass(frozen=True)
class CappedHole:
    """One boundary loop (open valve orifice) closed by a fan of cap faces around a new centre vertex.

    Indices are in the output numbering (``RepairedSurface``).

    Attributes
    ----------
    n_boundary_vertices : int
        Vertices on the loop.
    diameter_mm : float
        The largest distance between two loop vertices (mm; for a finely sampled circle, its diameter).
    perimeter_mm : float
        The loop length (mm).
    loop_vertices : (k,) int64 array
        The loop's vertices in order, the direction in which the wall faces run along it.
    centre_vertex : int
        The new vertex: the loop's edge midpoints weighted by edge length.
    cap_faces : (k,) int64 array
        Indices of the cap faces in ``RepairedSurface.faces``.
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

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        Output vertices (mm); cap centre vertices come last.
    faces : (m, 3) int64 array
        Output triangles, 0-based, oriented outward; cap faces come last.
    valve_faces : (m,) bool array
        True for the cap faces.
    vertex_map : (n_in,) int64 array
        ``vertex_map[i]`` is the output index of input vertex ``i`` (merged vertices share one; -1 if it
        was dropped as unused).
    face_map : (m_in,) int64 array
        ``face_map[f]`` is the output index of input face ``f`` (-1 if dropped).
    holes : list of CappedHole
        The capped loops, in the order of their centre vertices.
    report : list of str
        One line per repair, in plain words (one 'nothing to repair' line when nothing was needed).
    changed : bool
        Whether anything was repaired.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    valve_faces: np.ndarray
    vertex_map: np.ndarray
    face_map: np.ndarray
    holes: list[CappedHole]
    report: list[str]
    changed: bool


def carry_frame_mm(repaired: RepairedSurface, frame_vertices_mm: np.ndarray, name: str = "frame") -> np.ndarray:
    """Output-numbered coordinates (mm) of another frame in vertex correspondence with the repaired input.

    Merged vertices take the coordinates of their first input vertex; cap centres are recomputed on this
    frame from their loops.

    Parameters
    ----------
    repaired : RepairedSurface
        The repair of the reference frame.
    frame_vertices_mm : (n_in, 3) float array
        The other frame's vertices (mm), in the input numbering.
    name : str
        The frame's name, for messages.

    Returns
    -------
    (n, 3) float64 array
        The frame's vertices (mm) in the output numbering, for ``repaired.faces``.

    Raises
    ------
    SurfaceError
        The frame is not (n_in, 3), or has a coordinate that is not finite or beyond
        :data:`.surface_checks.MAX_COORDINATE_MM`.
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
    """Check and repair a triangulated surface (see the module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    merge_tolerance_mm : float, optional
        Vertices closer than this are merged; default 1e-6 x bounding-box diagonal (seams of patch
        surfaces coincide up to rounding); 0 merges exactly coincident vertices only. Faces with an area
        below tolerance²/2 count as zero-area.

    Returns
    -------
    RepairedSurface

    Raises
    ------
    SurfaceError
        What cannot be repaired safely, with where and what to do.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> from rv_parcellation.core.mesh.volume import enclosed_volume_ml
    >>> p = make_phantom(resolution=16)
    >>> repaired = repair_surface(p.ed_vertices_mm, p.faces[:, ::-1])   # turned inside out
    >>> before = enclosed_volume_ml(p.ed_vertices_mm, p.faces)     # ml, outward
    >>> repaired.changed, abs(enclosed_volume_ml(repaired.vertices_mm, repaired.faces) - before) < 1e-9
    (True, True)
    """
    v = check_finite_vertices(vertices_mm)
    f = check_faces(faces, v.shape[0])
    n_in, m_in = v.shape[0], f.shape[0]
    diagonal_mm = float(np.linalg.norm(v[f.ravel()].max(axis=0) - v[f.ravel()].min(axis=0)))
    tol = DEFAULT_MERGE_TOLERANCE * diagonal_mm if merge_tolerance_mm is None else float(merge_tolerance_mm)
    if not np.isfinite(tol) or tol < 0:
        raise SurfaceError(f"merge_tolerance_mm is {merge_tolerance_mm}: give a distance >= 0 mm or None")
    report: list[str] = []

    representative = merge_coincident_vertices(v, tol)
    n_merged = int(np.count_nonzero(representative != np.arange(n_in)))
    if n_merged:
        report.append(
            f"merged {counted(n_merged, 'vertex', 'vertices')} into another one at the same place "
            f"(within {tol:.3g} mm: seams of patches)"
        )
    f, origin = _clean_faces(v, representative[f], tol, report)
    if f.shape[0] == 0:
        raise SurfaceError("no faces are left after dropping degenerate ones: the surface is empty")

    used = np.zeros(n_in, dtype=bool)
    used[f.ravel()] = True
    n_unused = int(np.count_nonzero(~used[np.arange(n_in) == representative]))
    if n_unused:
        report.append(f"dropped {counted(n_unused, 'vertex', 'vertices')} that no face uses")
    new_index = np.full(n_in, -1, dtype=np.int64)
    new_index[used] = np.arange(np.count_nonzero(used))
    vertex_map = new_index[representative]
    v = v[used]
    f = new_index[f]

    edges = HalfEdges(f, len(v))
    check_manifold_edges(v, edges)
    check_single_component(v, f, edges, hint="; if they are patches whose seam vertices did not merge, raise "
                                             f"merge_tolerance_mm (now {tol:.3g} mm)")
    f = _orient_consistently(f, edges, report)
    edges = HalfEdges(f, len(v))  # the boundary loops follow the re-oriented half-edges

    f_closed, v_closed, holes = _cap_holes(v, f, edges, report)
    volume_ml = check_encloses_volume(v_closed, f_closed)
    if volume_ml < 0:
        f_closed = f_closed[:, [0, 2, 1]]
        holes = [_flipped(hole) for hole in holes]
        report.append(
            f"faces were oriented inward (enclosed volume {volume_ml:.3f} ml): flipped all "
            f"{f_closed.shape[0]} faces, now {-volume_ml:.3f} ml"
        )
    check_no_self_intersections(v_closed, f_closed)

    face_map = np.full(m_in, -1, dtype=np.int64)
    kept = np.flatnonzero(origin >= 0)
    face_map[origin[kept]] = kept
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


def merge_coincident_vertices(v: np.ndarray, tol: float) -> np.ndarray:
    """For each vertex, the lowest index of the cluster of vertices linked by distances <= tol.

    Exact duplicates are merged first (cheaply, however many copies); SurfaceError if the remaining
    vertices are clumped so densely that the close pairs would not fit in memory.
    """
    n = v.shape[0]
    unique, first, inverse = np.unique(v, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    lowest = np.full(len(unique), n, dtype=np.int64)
    np.minimum.at(lowest, inverse, np.arange(n))
    if tol > 0 and len(unique) > 1:
        tree = cKDTree(unique)
        n_close = (tree.count_neighbors(tree, tol) - len(unique)) // 2
        if n_close > MAX_CLOSE_PAIRS_PER_VERTEX * len(unique):
            raise SurfaceError(f"{n_close:,} pairs of distinct vertices lie within the merge tolerance "
                               f"({tol:.3g} mm) of each other: the vertices are clumped, not a surface; "
                               "re-export it or give a smaller merge tolerance")
        pairs = tree.query_pairs(tol, output_type="ndarray")
        if pairs.size:
            graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(unique),) * 2)
            _, labels = connected_components(graph, directed=False)
            cluster_lowest = np.full(labels.max() + 1, n, dtype=np.int64)
            np.minimum.at(cluster_lowest, labels, lowest)
            lowest = cluster_lowest[labels]
    return lowest[inverse]


def _clean_faces(v: np.ndarray, f: np.ndarray, tol: float, report: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Faces without repeated vertices, zero-area faces or duplicates, and each face's input index.

    Returns (faces (k, 3), origin (k,)): origin is the input face each face comes from, -1 for a face
    made by re-triangulating a zero-area face's neighbour.
    """
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    origin = np.flatnonzero(~repeated)
    f = f[~repeated]
    f, origin, n_split, n_dropped = retriangulate_flat_faces(v, f, origin, tol)
    _, first = np.unique(row_keys(np.sort(f, axis=1)), return_index=True)
    unique = np.zeros(f.shape[0], dtype=bool)
    unique[first] = True
    for count, what in (
        (int(np.count_nonzero(repeated)), "dropped {} with a repeated vertex (after merging)"),
        (n_split, "re-triangulated {} of zero area (three collinear vertices): the neighbour across the long "
                  "edge was split at the middle vertex, the surface did not move"),
        (n_dropped, "dropped {} of zero area (collinear vertices) on a hole's border or on an edge two other "
                    "faces share"),
        (int(np.count_nonzero(~unique)), "dropped {} that duplicated another face"),
    ):
        if count:
            report.append(what.format(counted(count, "face", "faces")))
    return f[unique], origin[unique]


def _flat(v: np.ndarray, f: np.ndarray, tol: float) -> np.ndarray:
    return face_areas_mm2(v, f) <= 0.5 * tol**2


def retriangulate_flat_faces(v: np.ndarray, f: np.ndarray, origin: np.ndarray, tol: float, max_rounds: int = 20,
                             refuse_many: bool = True):
    """Remove zero-area faces (a, b, c), b on the segment ac, without opening a hole.

    The face G across the long edge ac is split at b into two faces with G's winding, so the edges ab and
    bc of the removed face are still shared by two faces and the surface does not change. Rounds of
    independent splits (each G used once per round) until no zero-area face is left; a zero-area face
    whose long edge has no other face (a hole's border) or two (an extra sliver) is dropped. With
    ``refuse_many`` (an input surface), so many flat faces that the surface is degenerate are refused.
    Returns (faces, origin, number split, number dropped).
    """
    n_split = n_dropped = 0
    for _ in range(max_rounds):
        flat = np.flatnonzero(_flat(v, f, tol))
        if flat.size == 0:
            break
        if refuse_many and flat.size > max(MAX_FLAT_FACES, MAX_FLAT_FRACTION * len(f)):
            raise SurfaceError(f"{flat.size} of {len(f)} faces have zero area (collinear vertices): the surface is "
                               "degenerate, not a ventricle; re-export it")
        long_edge = np.argmax(face_edge_lengths_mm(v, f[flat]), axis=1)  # edge k runs corner k -> k + 1
        p, q = f[flat, long_edge], f[flat, (long_edge + 1) % 3]
        middle = f[flat, (long_edge + 2) % 3]
        edges = HalfEdges(f, len(v))
        wanted = np.minimum(p, q) * max(len(v), 1) + np.maximum(p, q)
        order = np.argsort(edges.keys, kind="stable")
        start = np.searchsorted(edges.keys[order], wanted, side="left")
        stop = np.searchsorted(edges.keys[order], wanted, side="right")
        first, second = (order[np.minimum(start + k, len(order) - 1)] // 3 for k in (0, 1))
        # The one other face on the long edge; -1 when there is none or more (the face is then dropped:
        # on a hole's border it closes nothing, on an edge two other faces share it is an extra sliver).
        neighbour = np.where(stop - start == 2, np.where(first == flat, second, first), -1)
        is_flat = np.zeros(len(f), dtype=bool)
        is_flat[flat] = True
        ok = (neighbour >= 0) & ~is_flat[np.maximum(neighbour, 0)]
        _, first_use = np.unique(neighbour[ok], return_index=True)  # each neighbour split once per round
        take = np.flatnonzero(ok)[first_use]
        drop = flat[neighbour == -1]  # on a boundary: nothing to split
        if take.size == 0 and drop.size == 0:
            break  # what is left is non-manifold or waits on another flat face: the checks will say
        g = neighbour[take]
        shift = np.argmax(f[g] == p[take][:, None], axis=1)  # rotate G to start at one end of the long edge
        rolled = np.take_along_axis(f[g], (shift[:, None] + np.arange(3)) % 3, axis=1)
        first_end, second_end, apex = rolled.T
        if not np.all((second_end == q[take]) | (rolled[:, 2] == q[take])):
            break  # defensive: G does not hold the long edge
        # G's winding: (first, second, apex) when it runs p -> q, else its edge runs q -> p (apex = q).
        runs_pq = second_end == q[take]
        x, y, z = (np.where(runs_pq, first_end, rolled[:, 2]), np.where(runs_pq, second_end, first_end),
                   np.where(runs_pq, apex, second_end))
        b = middle[take]
        f = f.copy()
        f[g] = np.column_stack([x, b, z])
        removed = np.zeros(len(f), dtype=bool)
        removed[flat[take]] = True
        removed[drop] = True
        f = np.vstack([f[~removed], np.column_stack([b, y, z])])
        origin = np.concatenate([origin[~removed], np.full(take.size, -1, dtype=np.int64)])
        n_split += take.size
        n_dropped += drop.size
    return f, origin, n_split, n_dropped


def _orient_consistently(f: np.ndarray, edges: HalfEdges, report: list[str]) -> np.ndarray:
    """Flip the smaller of the two consistently wound face sets, found on the orientation double cover.

    Node f (face as is) and node m + f (face flipped); two faces sharing an edge agree when they traverse
    it in opposite directions. A connected orientable surface gives exactly two components.
    """
    m = f.shape[0]
    ha, hb = edges.interior_pairs()
    fa, fb = ha // 3, hb // 3
    agree = edges.tails[ha] == edges.heads[hb]
    rows = np.concatenate([fa, fa + m])
    cols = np.concatenate([np.where(agree, fb, fb + m), np.where(agree, fb + m, fb)])
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(2 * m, 2 * m))
    _, labels = connected_components(graph, directed=False)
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


def _loop_centre(points_mm: np.ndarray) -> np.ndarray:
    """Centre of a closed polyline: edge midpoints weighted by edge length (insensitive to uneven sampling)."""
    nxt = np.roll(points_mm, -1, axis=0)
    lengths = np.linalg.norm(nxt - points_mm, axis=1)
    return ((points_mm + nxt) / 2 * lengths[:, None]).sum(axis=0) / lengths.sum()


def _cap_holes(v: np.ndarray, f: np.ndarray, edges: HalfEdges, report: list[str]):
    """Close every boundary loop by a new centre vertex and a fan of triangles.

    A centre vertex keeps the cap triangles well shaped (a fan from one loop vertex would make slivers on
    large annuli) and the cap faces easy to flag; each cap face (b, a, centre) traverses the loop edge
    a -> b backwards, so caps inherit the surface orientation.
    """
    boundary = edges.boundary()
    if boundary.size == 0:
        return f, v, []
    tails, heads = edges.tails[boundary], edges.heads[boundary]
    touching = np.flatnonzero(np.bincount(tails, minlength=v.shape[0]) > 1)
    if touching.size:
        raise SurfaceError(
            f"{touching.size} non-manifold boundary vertices (where two holes touch), at {listed_points(v[touching])}: "
            "fix them in a mesh editor (Blender: Select > Select All by Trait > Non Manifold) and load again"
        )
    loops = boundary_loops(tails, heads, v.shape[0])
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


def to_input_numbering(values: np.ndarray, vertex_map: np.ndarray, fill=np.nan) -> np.ndarray:
    """Per-vertex values of a repaired surface read at each input vertex.

    Parameters
    ----------
    values : (n_out, ...) array
        One value (or row) per repaired vertex.
    vertex_map : (n_in,) int array
        Repaired index of each input vertex, -1 for a dropped one (``RepairedSurface.vertex_map``).
    fill : float or (n_in, ...) array
        The value of dropped vertices: one for all, or each input vertex's own.

    Returns
    -------
    (n_in, ...) float64 array
    """
    vertex_map = np.asarray(vertex_map, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    out = np.broadcast_to(np.asarray(fill, dtype=np.float64), (len(vertex_map),) + values.shape[1:]).copy()
    kept = vertex_map >= 0
    out[kept] = values[vertex_map[kept]]
    return out
