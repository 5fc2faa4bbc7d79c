"""Checks of a surface against the method's input contract (METHOD.md §1): each failure one clear line.

A surface the method can measure has finite coordinates in mm within a plausible range, valid triangles,
one connected component, every edge shared by two faces wound in opposite directions, a positive
enclosed volume that is not negligible for its area, and no face crossing another.
:func:`check_surface` tests all of it (the parcellation's entry check, for every frame);
:func:`.repair.repair_surface` repairs what is safe and uses the same checks for the rest.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import SurfaceError, counted, listed, listed_points
from .intersections import find_self_intersections
from .topology import HalfEdges, row_keys
from .volume import enclosed_volume_ml, surface_area_mm2

MAX_COORDINATE_MM = 1.0e4
"""Coordinates beyond 10 m are not a heart in mm: the file is corrupt or in other units."""
MIN_VOLUME_RATIO = 0.01
"""A closed surface must enclose at least this fraction of the volume of a sphere of the same area: an RV
is about 0.3-0.6 of it, a flat or doubly covered sheet ~0."""
_SHOW = 3


def check_finite_vertices(vertices_mm: np.ndarray, name: str = "surface") -> np.ndarray:
    """The vertices as a float64 (n, 3) copy, checked.

    Raises
    ------
    SurfaceError
        Another shape, NaN/inf coordinates, or coordinates beyond :data:`MAX_COORDINATE_MM`.
    """
    v = np.array(vertices_mm, dtype=np.float64, copy=True)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SurfaceError(f"{name} vertices have shape {v.shape}: expected (n, 3) coordinates in mm")
    bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
    if bad.size:
        raise SurfaceError(
            f"{name} has {bad.size} vertices with NaN or infinite coordinates (first: {listed(bad)}): "
            "fix or remove them in the exporting software and load again"
        )
    far = np.flatnonzero(np.abs(v).max(axis=1, initial=0.0) > MAX_COORDINATE_MM)
    if far.size:
        raise SurfaceError(
            f"{name} has {far.size} vertices more than {MAX_COORDINATE_MM / 1000:g} m from the origin (first: "
            f"vertex {far[0]} at {np.array2string(v[far[0]], precision=3)}): coordinates are read as mm; "
            "the file is corrupt or in other units"
        )
    return v


def check_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """The faces as an int64 (m, 3) copy; SurfaceError for another shape or indices that are not vertices."""
    f = np.array(faces, copy=True)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise SurfaceError(f"faces have shape {f.shape}: expected (m, 3) triangles (triangulate quads first)")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.issubdtype(f.dtype, np.number) or not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise SurfaceError("faces hold non-integer vertex indices: expected 0-based integer indices")
        if np.abs(f).max() >= 2**62:
            raise SurfaceError("faces hold vertex indices beyond any mesh size: the faces are corrupt")
    f = f.astype(np.int64)
    bad = np.flatnonzero(np.any((f < 0) | (f >= n_vertices), axis=1))
    if bad.size:
        hint = " (they look 1-based: subtract 1)" if f.min() == 1 and f.max() == n_vertices else ""
        raise SurfaceError(
            f"{bad.size} faces refer to vertices outside 0..{n_vertices - 1} (first: face {bad[0]} "
            f"-> {f[bad[0]].tolist()}): faces and vertices do not belong together{hint}"
        )
    return f


def check_frame_correspondence(ed_vertex_count: int, frame_vertices_mm: np.ndarray, name: str = "frame") -> np.ndarray:
    """The frame's vertices as float64 (n, 3); SurfaceError unless it has the ED vertex count and is finite."""
    v = check_finite_vertices(frame_vertices_mm, name)
    if v.shape[0] != ed_vertex_count:
        raise SurfaceError(
            f"{name} has {v.shape[0]} vertices, ED has {ed_vertex_count}: frames must share the ED topology"
        )
    return v


def check_manifold_edges(v: np.ndarray, edges: HalfEdges) -> None:
    """SurfaceError naming where edges are shared by more than two faces."""
    bad = np.flatnonzero(edges.counts > 2)
    if bad.size:
        midpoints = v[edges.pairs[bad]].mean(axis=1)
        raise SurfaceError(
            f"{bad.size} non-manifold edges (shared by more than 2 faces), at {listed_points(midpoints)}: "
            "the surface must be a manifold; fix it in a mesh editor (Blender: Select > Select All by "
            "Trait > Non Manifold) and load again"
        )


def face_components(n_faces: int, edges: HalfEdges) -> tuple[int, np.ndarray]:
    """(number of components, label per face) of faces joined across edges shared by two faces."""
    ha, hb = edges.interior_pairs()
    graph = coo_matrix((np.ones(ha.size), (ha // 3, hb // 3)), shape=(n_faces, n_faces))
    return connected_components(graph, directed=False)


def check_single_component(v: np.ndarray, f: np.ndarray, edges: HalfEdges, hint: str = "") -> None:
    """SurfaceError with the components' sizes and centroids unless the faces form one component."""
    n_comp, labels = face_components(f.shape[0], edges)
    if n_comp == 1:
        return
    sizes = np.bincount(labels)
    order = np.argsort(-sizes, kind="stable")[:_SHOW]
    corner_labels = np.repeat(labels, 3)
    sums = np.column_stack([np.bincount(corner_labels, weights=v[f.ravel(), k], minlength=n_comp) for k in range(3)])
    centroids = sums[order] / (3.0 * sizes[order, None])
    raise SurfaceError(
        f"the surface has {n_comp} separate components ({', '.join(str(s) for s in sizes[order])}"
        f"{', ...' if n_comp > _SHOW else ''} faces; centroids {listed_points(centroids)}): the RV must be one "
        "connected surface; keep the largest (Blender Edit Mode: select one of its faces, Select Linked "
        f"(Ctrl+L), invert the selection, delete) and load again{hint}"
    )


def check_encloses_volume(v: np.ndarray, f: np.ndarray, name: str = "the surface") -> float:
    """The enclosed volume (ml, signed); SurfaceError if it is negligible for the surface's area."""
    volume_ml = enclosed_volume_ml(v, f)
    area_mm2 = surface_area_mm2(v, f)
    sphere_ml = area_mm2**1.5 / (6.0 * np.sqrt(np.pi)) / 1000.0
    if not (area_mm2 > 0 and abs(volume_ml) >= MIN_VOLUME_RATIO * sphere_ml):  # a point has no area, 0 >= 0
        raise SurfaceError(
            f"{name} encloses almost no volume ({volume_ml:.3g} ml inside {area_mm2:.4g} mm² of surface, "
            f"{100 * abs(volume_ml) / max(sphere_ml, 1e-300):.2g}% of a sphere of that area): a flat, collapsed or "
            "doubly covered sheet is not a ventricle; check the export"
        )
    return volume_ml


def check_no_self_intersections(v: np.ndarray, f: np.ndarray, name: str = "the surface") -> None:
    """SurfaceError with the number of crossing face pairs and a location if faces cross each other."""
    found = find_self_intersections(v, f, max_pairs=1000)
    if found.count:
        more = "" if found.complete else "at least "
        a, b = found.pairs[0]
        raise SurfaceError(
            f"{name} intersects itself: {more}{counted(found.count, 'pair', 'pairs')} of faces cross (e.g. faces "
            f"{a} and {b} at {listed_points(found.points_mm[:1])}): its volume is not defined; fix it in a mesh "
            "editor (Blender: 3D-Print Toolbox > Check > Intersections) or re-export it"
        )


def check_surface(vertices_mm: np.ndarray, faces: np.ndarray, name: str = "the surface",
                  carried: bool = False, intersections: bool = True) -> None:
    """SurfaceError unless the surface meets the method's input contract (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    name : str
        What the surface is ("the ES frame"), for messages.
    carried : bool
        True for a frame that uses another frame's faces (frames of a sequence are not repaired on their
        own): the messages say so instead of suggesting a repair.
    intersections : bool
        Look for faces that cross each other (a frame parcellated on a carried mesh whose folds were
        measured instead skips this: :mod:`.cycle`).

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> check_surface(p.ed_vertices_mm, p.faces)              # meets the contract: nothing happens
    >>> check_surface(p.ed_vertices_mm, p.faces[:-1])         # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    rv_parcellation.core.errors.SurfaceError: the surface is not a closed, consistently oriented surface ...
    """
    fix = ("frames of a sequence share the ED surface's repair and are not repaired on their own: check the "
           "export of that frame") if carried else \
        "repair it first (repair_surface, or rvparc parcellate, which repairs and reports)"
    v = check_finite_vertices(vertices_mm, name)
    f = check_faces(faces, len(v))
    edges = HalfEdges(f, len(v))
    directed = row_keys(np.column_stack([edges.tails, edges.heads]))
    open_edges = int(np.sum(edges.counts != 2))
    if open_edges or len(np.unique(directed)) != len(directed):
        problem = f"{open_edges} edges are not shared by exactly two faces" if open_edges else \
            "neighbouring faces have opposite windings"
        raise SurfaceError(f"{name} is not a closed, consistently oriented surface ({problem}): {fix}")
    check_single_component(v, f, edges)
    volume_ml = check_encloses_volume(v, f, name)
    if volume_ml < 0:
        if carried:
            raise SurfaceError(f"{name} encloses a negative volume ({volume_ml:.3g} ml) with the ED faces: it is "
                               f"mirrored or turned inside out; {fix}")
        raise SurfaceError(f"{name} is oriented inward (negative enclosed volume): repair it first "
                           "(repair_surface flips it), or reverse the face winding")
    if intersections:
        check_no_self_intersections(v, f, name)
