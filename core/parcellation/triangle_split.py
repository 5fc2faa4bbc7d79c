"""The exact split of surface triangles between the three regions (the surface analogue of :mod:`.clipping`).

On a triangle the interpolated distances d_t, d_p, d_a are linear, so region k = {d_k <= d_j for both
other fields j} is a convex polygon: the triangle clipped by the region's two bisector lines. Clipping is
done in barycentric coordinates (Sutherland–Hodgman), vectorised over all triangles; ties go to the first
region in :data:`.clipping.REGIONS` order, so the three parts tile the triangle exactly.
"""
from __future__ import annotations

import numpy as np

__all__ = ["region_area_fractions"]


def region_area_fractions(distances_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) share of each triangle's area in each region (rows sum to 1), split exactly.

    Region k of a triangle is where d_k, interpolated linearly, is below the other two (ties to the
    first region); each triangle is clipped by the region's two bisector lines in barycentric
    coordinates, vectorised.

    Parameters
    ----------
    distances_mm : (n, 3) float array
        d_t, d_p, d_a per vertex (mm), columns in :data:`.clipping.REGIONS` order.
    faces : (m, 3) int array
        Triangles.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.parcellation.geodesics import landmark_distances
    >>> d = landmark_distances(p.ed_vertices_mm, p.faces, p.landmarks)
    >>> shares = region_area_fractions(d.as_columns(), p.faces)
    >>> shares.shape == (len(p.faces), 3), bool(np.allclose(shares.sum(axis=1), 1))
    (True, True)
    >>> region_area_fractions(np.array([[0.0, 1, 1], [1, 0, 1], [1, 1, 0]]), np.array([[0, 1, 2]])).round(3)
    array([[0.333, 0.333, 0.333]])
    """
    d = np.asarray(distances_mm, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]  # (m, 3 corners, 3 fields)
    m = len(d)
    corners = np.broadcast_to(np.eye(3), (m, 3, 3))  # barycentric coordinates of the corners
    fractions = np.zeros((m, 3))
    for k in range(3):
        polygon = np.concatenate([corners, np.full((m, 3, 3), np.nan)], axis=1)  # up to 6 vertices, NaN-padded
        count = np.full(m, 3)
        for j in (j for j in range(3) if j != k):
            level_at_corners = d[:, :, k] - d[:, :, j]  # (m, 3): linear on the triangle
            polygon, count = _clip(polygon, count, level_at_corners, inclusive=j > k)
        fractions[:, k] = _polygon_area(polygon, count)
    return fractions


def _clip(polygon, count, level_corners, inclusive):
    """Keep the part of each polygon (barycentric vertices, (m, p, 3)) where the linear level is < 0
    (<= 0 when ``inclusive``); Sutherland–Hodgman, vectorised over the triangles."""
    m, p, _ = polygon.shape
    level = np.einsum("mpi,mi->mp", np.nan_to_num(polygon), level_corners)  # at each polygon vertex
    valid = np.arange(p)[None, :] < count[:, None]
    inside = (level <= 0 if inclusive else level < 0) & valid
    out = np.full((m, p + 3, 3), np.nan)
    out_count = np.zeros(m, dtype=np.int64)
    for i in range(p):
        nxt = (i + 1) % np.maximum(count, 1)
        a_in, a_valid = inside[:, i], valid[:, i]
        b_in = np.take_along_axis(inside, nxt[:, None], axis=1)[:, 0]
        la, lb = level[:, i], np.take_along_axis(level, nxt[:, None], axis=1)[:, 0]
        pa, pb = polygon[:, i], np.take_along_axis(polygon, nxt[:, None, None].repeat(3, axis=2), axis=1)[:, 0]
        keep = a_valid & a_in
        out[keep, out_count[keep]] = pa[keep]
        out_count += keep
        crossing = a_valid & (a_in != b_in)
        t = np.where(crossing, la / np.where(crossing, la - lb, 1.0), 0.0)
        point = pa + t[:, None] * (pb - pa)
        out[crossing, out_count[crossing]] = point[crossing]
        out_count += crossing
    return out, out_count


def _polygon_area(polygon, count) -> np.ndarray:
    """Area of each polygon in barycentric coordinates, as a fraction of its triangle's area."""
    xy = np.nan_to_num(polygon[:, :, 1:])  # barycentric (b1, b2) map affinely onto the triangle, area x 1/2
    m, p, _ = xy.shape
    total = np.zeros(m)
    for i in range(1, p - 1):
        ok = (i + 1) < count
        cross = ((xy[:, i, 0] - xy[:, 0, 0]) * (xy[:, i + 1, 1] - xy[:, 0, 1])
                 - (xy[:, i, 1] - xy[:, 0, 1]) * (xy[:, i + 1, 0] - xy[:, 0, 0]))
        total += np.where(ok, cross, 0.0)
    return np.abs(total)  # twice the area in (b1, b2), whose triangle has area 1/2: the fraction
