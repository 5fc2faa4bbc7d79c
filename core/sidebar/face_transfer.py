"""Per-face results of a prepared surface carried back to the mesh it was prepared from, and their colours.

A front end (the Blender extension) holds a mesh of polygons; core works on its triangles after
:func:`.prepare.prepare_surface`, whose repair may merge, drop, reorder or add (valve cap) faces. Its
``face_map`` gives the prepared face of each input triangle, and each polygon is represented by its
largest triangle (on a quad the two triangles are nearly coplanar), so every per-face quantity (region,
strain, directions) is shown on a polygon exactly as core computed it for one of its faces; polygons
whose triangles were all dropped get no value.

Colours are sRGB in 0..1 (RGBA): regions as in :mod:`.figure` (inlet blue, RVOT orange, apical green),
valve faces and faces without a value grey, strain on a symmetric blue-white-red scale.
"""
from __future__ import annotations

import numpy as np

from ..errors import FrameError
from ..outputs.figure import REGION_RGB, VALVE_RGB
from ..parcellation.clipping import REGIONS

__all__ = ["NO_FACE", "polygon_faces", "take_faces", "face_regions", "region_rgba", "symmetric_limit",
           "diverging_rgba"]

NO_FACE = -1
"""The prepared-face index (and region) of a polygon that has none (all its triangles were dropped)."""
LIMIT_PERCENTILE = 98.0
"""An automatic colour range spans this percentile of |value|, so a few extreme faces do not wash it out
(as :func:`.plots.plot_face_maps`)."""
_BLUE, _WHITE, _RED = np.array([0.13, 0.40, 0.67]), np.ones(3), np.array([0.70, 0.09, 0.17])


def _triangle_areas(vertices_mm: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices_mm, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)


def polygon_faces(face_map: np.ndarray, triangle_polygon: np.ndarray, vertices_mm: np.ndarray,
                  triangles: np.ndarray, n_polygons: int) -> np.ndarray:
    """The prepared face that stands for each polygon: the one its largest kept triangle became.

    Parameters
    ----------
    face_map : (t,) int array
        Prepared face of each input triangle, -1 where the repair dropped it
        (:attr:`.repair.RepairedSurface.face_map`).
    triangle_polygon : (t,) int array
        The polygon each input triangle belongs to (Blender's ``loop_triangles[i].polygon_index``).
    vertices_mm : (n, 3) float array
        Input vertices (mm), for the triangle areas.
    triangles : (t, 3) int array
        Input triangles.
    n_polygons : int
        Number of polygons.

    Returns
    -------
    (n_polygons,) int64 array
        Prepared face index per polygon, :data:`NO_FACE` where none of its triangles was kept.

    Raises
    ------
    FrameError
        Arrays of different lengths, or a polygon index out of range.
    """
    face_map = np.asarray(face_map, dtype=np.int64)
    triangle_polygon = np.asarray(triangle_polygon, dtype=np.int64)
    if not len(face_map) == len(triangle_polygon) == len(triangles):
        raise FrameError(f"{len(face_map)} mapped faces, {len(triangle_polygon)} polygon indices and "
                         f"{len(triangles)} triangles: they must be the same triangles")
    if triangle_polygon.size and not 0 <= triangle_polygon.min() <= triangle_polygon.max() < n_polygons:
        raise FrameError(f"a triangle names a polygon outside 0..{n_polygons - 1}")
    area = np.where(face_map >= 0, _triangle_areas(vertices_mm, triangles), -1.0)
    order = np.lexsort((area, triangle_polygon))  # by polygon, then by area: each polygon's largest last
    last = np.ones(len(order), dtype=bool)
    last[:-1] = triangle_polygon[order][1:] != triangle_polygon[order][:-1]
    chosen = order[last]
    out = np.full(n_polygons, NO_FACE, dtype=np.int64)
    out[triangle_polygon[chosen]] = face_map[chosen]
    return out


def take_faces(values: np.ndarray, faces: np.ndarray, fill) -> np.ndarray:
    """``values[faces]`` (per-face rows of any shape), with ``fill`` where a face is :data:`NO_FACE`."""
    values = np.asarray(values)
    faces = np.asarray(faces, dtype=np.int64)
    out = np.empty((len(faces), *values.shape[1:]), dtype=np.result_type(values, np.asarray(fill)))
    out[...] = fill
    kept = faces != NO_FACE
    out[kept] = values[faces[kept]]
    return out


def face_regions(region_fractions: np.ndarray) -> np.ndarray:
    """(m,) int64 region of each face: the one holding most of its area (0 inlet, 1 RVOT, 2 apical), as the
    ``region`` cell data of strain.vtk; ties go to the first region.

    Parameters
    ----------
    region_fractions : (m, 3) float array
        :func:`.triangle_split.region_area_fractions`.
    """
    return np.argmax(np.asarray(region_fractions, dtype=np.float64), axis=1).astype(np.int64)


def _rgba(rgb_255, n: int) -> np.ndarray:
    return np.tile(np.append(np.asarray(rgb_255, dtype=np.float64) / 255.0, 1.0), (n, 1))


def region_rgba(regions: np.ndarray, valve: np.ndarray | None = None) -> np.ndarray:
    """(m, 4) sRGB colours (0..1) of face regions; valve faces and :data:`NO_FACE` grey."""
    regions = np.asarray(regions, dtype=np.int64)
    palette = np.vstack([_rgba(REGION_RGB[r], 1) for r in REGIONS] + [_rgba(VALVE_RGB, 1)])
    index = np.where((regions >= 0) & (regions < len(REGIONS)), regions, len(REGIONS))
    if valve is not None:
        index = np.where(np.asarray(valve, dtype=bool), len(REGIONS), index)
    return palette[index]


def symmetric_limit(values: np.ndarray) -> float:
    """The automatic colour range: the 98th percentile of |value| over finite values (at least 1e-6)."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.abs(values[np.isfinite(values)])
    return max(float(np.percentile(finite, LIMIT_PERCENTILE)) if finite.size else 1.0, 1e-6)


def diverging_rgba(values: np.ndarray, limit: float, valve: np.ndarray | None = None) -> np.ndarray:
    """(m, 4) sRGB colours (0..1) on a symmetric scale: −limit blue, 0 white, +limit red (clipped beyond).

    Parameters
    ----------
    values : (m,) float array
        Per-face values (NaN: no value).
    limit : float
        Half the range (> 0).
    valve : (m,) bool array, optional
        Faces drawn grey whatever their value.

    Raises
    ------
    FrameError
        A range that is not positive and finite.
    """
    if not (np.isfinite(limit) and limit > 0):
        raise FrameError(f"colour range {limit}: give a positive number")
    values = np.asarray(values, dtype=np.float64)
    t = np.clip(np.nan_to_num(values / limit), -1.0, 1.0)[:, None]
    rgb = np.where(t < 0, _WHITE + (-t) * (_BLUE - _WHITE), _WHITE + t * (_RED - _WHITE))
    grey = ~np.isfinite(values) if valve is None else ~np.isfinite(values) | np.asarray(valve, dtype=bool)
    rgba = np.column_stack([rgb, np.ones(len(values))])
    rgba[grey] = _rgba(VALVE_RGB, 1)[0]
    return rgba
