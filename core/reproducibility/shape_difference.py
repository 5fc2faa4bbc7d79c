"""Shape differences between two surfaces of one RV (paper §3.3–3.4; METHOD.md §11).

- **Volumes**: the enclosed volumes' difference (ml, % of the first).
- **Dice** of the two enclosed volumes, 2|A ∩ B| / (|A| + |B|), computed by columns: on a grid of (x, y)
  columns over both surfaces, each column is cut exactly along z by each surface (the ray's crossings,
  paired by parity into inside intervals), and the intervals' common length is summed. Exact along z,
  midpoint quadrature over (x, y) (second order): the grid is refined until two successive estimates
  agree to ``tolerance`` (default 1e-3).
- **Node-to-node** distance (same vertex count: the i-th vertices correspond).
- **Node-to-surface** distances, exact closest points, both directions: mean and maximum, and per vertex.
- **Meeting points** of the three regions on a surface: where the interpolated d_t = d_p = d_a inside a
  face (two linear equations per face); the displacement between the two surfaces' nearest such points.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SurfaceError
from ..mesh.closest_points import closest_points
from ..mesh.volume import enclosed_volume_ml

__all__ = ["ShapeDifference", "dice", "node_to_surface_mm", "meeting_points", "shape_difference", "landmark_points",
           "best_fit_transform", "align_by_landmarks"]


@dataclass(frozen=True)
class ShapeDifference:
    """The differences of surface B against surface A (lengths in mm, volumes in ml).

    Attributes
    ----------
    volume_a_ml, volume_b_ml, volume_difference_ml, volume_difference_percent : float
        Enclosed volumes and B − A (ml, and % of A).
    dice : float
        Dice coefficient of the enclosed volumes (1 = identical).
    node_to_node_mean_mm : float or None
        Mean distance between corresponding vertices (None when the vertex counts differ).
    a_to_b_mm, b_to_a_mm : (n_a,), (n_b,) float64 arrays
        Each vertex's distance to the other surface.
    """

    volume_a_ml: float
    volume_b_ml: float
    volume_difference_ml: float
    volume_difference_percent: float
    dice: float
    node_to_node_mean_mm: float | None
    a_to_b_mm: np.ndarray
    b_to_a_mm: np.ndarray

    def document(self) -> dict:
        """The figures (no per-vertex arrays) for JSON."""
        both = np.concatenate([self.a_to_b_mm, self.b_to_a_mm])
        return {"volume_a_ml": self.volume_a_ml, "volume_b_ml": self.volume_b_ml,
                "volume_difference_ml": self.volume_difference_ml,
                "volume_difference_percent": self.volume_difference_percent, "dice": self.dice,
                "node_to_node_mean_mm": self.node_to_node_mean_mm,
                "node_to_surface_mm": {"a_to_b_mean": float(self.a_to_b_mm.mean()),
                                       "a_to_b_max": float(self.a_to_b_mm.max()),
                                       "b_to_a_mean": float(self.b_to_a_mm.mean()),
                                       "b_to_a_max": float(self.b_to_a_mm.max()),
                                       "symmetric_mean": float(both.mean())}}


def _column_crossings(vertices_mm, faces, xs, ys):
    """Per column (x_i, y_j), the sorted z of the ray's crossings with the surface: a list of arrays."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    tri = v[np.asarray(faces, dtype=np.int64)]
    nx, ny = len(xs), len(ys)
    hits_column, hits_z = [], []
    dx, dy = xs[1] - xs[0], ys[1] - ys[0]
    lo = np.floor((tri[:, :, 0].min(axis=1) - xs[0]) / dx).astype(np.int64)
    hi = np.ceil((tri[:, :, 0].max(axis=1) - xs[0]) / dx).astype(np.int64)
    lo_y = np.floor((tri[:, :, 1].min(axis=1) - ys[0]) / dy).astype(np.int64)
    hi_y = np.ceil((tri[:, :, 1].max(axis=1) - ys[0]) / dy).astype(np.int64)
    lo, hi = np.clip(lo, 0, nx - 1), np.clip(hi, 0, nx - 1)
    lo_y, hi_y = np.clip(lo_y, 0, ny - 1), np.clip(hi_y, 0, ny - 1)
    spans = (hi - lo + 1) * (hi_y - lo_y + 1)
    # candidate (face, column) pairs from each face's bounding box, vectorised in chunks of pairs
    order = np.argsort(spans)
    for chunk in np.array_split(order, max(1, int(spans.sum() // 2_000_000) + 1)):
        counts = spans[chunk]
        face = np.repeat(chunk, counts)
        start = np.cumsum(counts) - counts
        k = np.arange(counts.sum()) - np.repeat(start, counts)
        width = hi_y[face] - lo_y[face] + 1
        i = lo[face] + k // width
        j = lo_y[face] + k % width
        a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
        px, py = xs[i], ys[j]
        # barycentric coordinates of the column's (x, y) in the projected triangle. A column exactly through
        # a shared edge or vertex would be counted in both faces and break the parity: the grid is offset
        # by odd fractions of a cell so that this does not happen on regular meshes (a measure-zero event
        # on others)
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        ok = det != 0
        safe = np.where(ok, det, 1.0)
        w1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / safe
        w2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / safe
        w0 = 1.0 - w1 - w2
        inside = ok & (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        z = w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2]
        hits_column.append((i * ny + j)[inside])
        hits_z.append(z[inside])
    column = np.concatenate(hits_column) if hits_column else np.zeros(0, dtype=np.int64)
    z = np.concatenate(hits_z) if hits_z else np.zeros(0)
    order = np.lexsort((z, column))
    return column[order], z[order]


def _inside_length(column_a, z_a, column_b, z_b, n_columns):
    """Per column, the length of z inside A, inside B and inside both (crossings paired by parity)."""
    events_col = np.concatenate([column_a, column_b])
    events_z = np.concatenate([z_a, z_b])
    which = np.concatenate([np.zeros(len(z_a), dtype=np.int8), np.ones(len(z_b), dtype=np.int8)])
    order = np.lexsort((events_z, events_col))
    events_col, events_z, which = events_col[order], events_z[order], which[order]
    # the running parity of each surface along each column
    inside_a = np.zeros(len(events_z), dtype=bool)
    inside_b = np.zeros(len(events_z), dtype=bool)
    first = np.r_[True, events_col[1:] != events_col[:-1]]
    group = np.cumsum(first) - 1
    for flag, target in ((0, inside_a), (1, inside_b)):
        toggles = (which == flag).astype(np.int64)
        running = np.cumsum(toggles)
        base = running[first][group] - toggles[first][group]
        target[:] = (running - base) % 2 == 1
    gap = np.r_[events_z[1:] - events_z[:-1], 0.0]
    same_column = np.r_[events_col[1:] == events_col[:-1], False]
    gap = np.where(same_column, gap, 0.0)
    both = np.bincount(events_col, weights=gap * (inside_a & inside_b), minlength=n_columns)
    length_a = np.bincount(events_col, weights=gap * inside_a, minlength=n_columns)
    length_b = np.bincount(events_col, weights=gap * inside_b, minlength=n_columns)
    return length_a, length_b, both


def _dice_on_grid(a, b, n):
    lo = np.minimum(a[0].min(axis=0), b[0].min(axis=0))
    hi = np.maximum(a[0].max(axis=0), b[0].max(axis=0))
    # irrational offsets keep the columns off the vertices of regular meshes
    xs = lo[0] + (np.arange(n) + 0.5 + 0.0137) * (hi[0] - lo[0]) / n
    ys = lo[1] + (np.arange(n) + 0.5 + 0.0291) * (hi[1] - lo[1]) / n
    ca, za = _column_crossings(*a, xs, ys)
    cb, zb = _column_crossings(*b, xs, ys)
    la, lb, both = _inside_length(ca, za, cb, zb, n * n)
    total = la.sum() + lb.sum()
    return 2.0 * both.sum() / total if total > 0 else float("nan")


def dice(vertices_a_mm, faces_a, vertices_b_mm, faces_b, tolerance: float = 1e-3, largest_grid: int = 1600) -> float:
    """Dice coefficient of two closed surfaces' enclosed volumes (module docstring), converged to ``tolerance``.

    Raises
    ------
    SurfaceError
        The estimate does not settle on grids up to ``largest_grid`` columns a side.
    """
    a = (np.asarray(vertices_a_mm, dtype=np.float64), np.asarray(faces_a, dtype=np.int64))
    b = (np.asarray(vertices_b_mm, dtype=np.float64), np.asarray(faces_b, dtype=np.int64))
    n, previous = 100, None
    while n <= largest_grid:
        value = _dice_on_grid(a, b, n)
        if previous is not None and abs(value - previous) <= tolerance / 3:
            return float(value)
        previous, n = value, n * 2
    raise SurfaceError(f"the Dice coefficient did not settle to {tolerance:g} on grids up to {largest_grid}² "
                       "columns (surfaces far apart in size, or not closed)")


def node_to_surface_mm(query_mm: np.ndarray, vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(q,) exact distances from points to a triangle surface (mm)."""
    return closest_points(np.asarray(query_mm, dtype=np.float64), vertices_mm, faces).distance_mm


def meeting_points(vertices_mm: np.ndarray, faces: np.ndarray, distances_mm: np.ndarray) -> np.ndarray:
    """(k, 3) points on the surface where d_t = d_p = d_a (linear on each face), one per face that holds one."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    d = np.asarray(distances_mm, dtype=np.float64)[f]  # (m, 3 corners, 3 fields)
    g1 = d[:, :, 0] - d[:, :, 1]  # d_t − d_p at the corners
    g2 = d[:, :, 0] - d[:, :, 2]  # d_t − d_a
    # solve w1, w2 (w0 = 1 − w1 − w2) with Σ w_k g(k) = 0 for both
    m11, m12 = g1[:, 1] - g1[:, 0], g1[:, 2] - g1[:, 0]
    m21, m22 = g2[:, 1] - g2[:, 0], g2[:, 2] - g2[:, 0]
    det = m11 * m22 - m12 * m21
    ok = np.abs(det) > 1e-12
    safe = np.where(ok, det, 1.0)
    w1 = (-g1[:, 0] * m22 + g2[:, 0] * m12) / safe
    w2 = (-g2[:, 0] * m11 + g1[:, 0] * m21) / safe
    w0 = 1.0 - w1 - w2
    inside = ok & (w0 >= -1e-12) & (w1 >= -1e-12) & (w2 >= -1e-12)
    w = np.stack([w0, w1, w2], axis=1)[inside]
    points = np.einsum("mk,mkx->mx", w, v[f[inside]])
    if len(points) < 2:
        return points
    keep = [0]  # a point on a shared edge or vertex is found in each face: keep one of each cluster
    for k in range(1, len(points)):
        if np.linalg.norm(points[keep] - points[k], axis=1).min() > 1e-6:
            keep.append(k)
    return points[keep]


def landmark_points(vertices_mm: np.ndarray, landmarks) -> np.ndarray:
    """(3, 3) the apex, tricuspid and pulmonary centroids of a surface's landmark sets (mm)."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    return np.stack([v[landmarks.apex].mean(axis=0), v[landmarks.tricuspid].mean(axis=0),
                     v[landmarks.pulmonary].mean(axis=0)])


def best_fit_transform(source: np.ndarray, target: np.ndarray, with_scale: bool):
    """The rotation R, scale s and centroids that best map points ``source`` (k, 3) onto ``target`` (k, 3):
    x -> s (x − c_source) R + c_target, least squares (Kabsch; Umeyama's scale when ``with_scale``, else 1).

    Returns
    -------
    (scale, rotation (3, 3), c_source (3,), c_target (3,))
    """
    c_source, c_target = source.mean(axis=0), target.mean(axis=0)
    s, t = source - c_source, target - c_target
    u, sigma, vt = np.linalg.svd(s.T @ t)
    correction = np.array([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = (u * correction) @ vt
    scale = float((sigma * correction).sum() / np.einsum("ij,ij->", s, s)) if with_scale else 1.0
    return scale, rotation, c_source, c_target


def align_by_landmarks(vertices_mm: np.ndarray, landmarks, target_vertices_mm: np.ndarray,
                       target_landmarks) -> np.ndarray:
    """The surface moved rigidly (rotation and translation, no scale) so that its apex and valve centres best
    fit those of the target surface (Kabsch), as the paper aligns test/retest acquisitions."""
    scale, rotation, c_source, c_target = best_fit_transform(
        landmark_points(vertices_mm, landmarks), landmark_points(target_vertices_mm, target_landmarks), False)
    return (np.asarray(vertices_mm, dtype=np.float64) - c_source) @ rotation + c_target


def shape_difference(vertices_a_mm, faces_a, vertices_b_mm, faces_b,
                     dice_tolerance: float = 1e-3) -> ShapeDifference:
    """Volumes, Dice, node-to-node and node-to-surface distances of surface B against surface A.

    Parameters
    ----------
    vertices_a_mm, vertices_b_mm : (n_a, 3), (n_b, 3) float arrays
        The two closed, outward surfaces (mm).
    faces_a, faces_b : (m_a, 3), (m_b, 3) int arrays
        Their triangles.
    dice_tolerance : float
        See :func:`dice`.

    Returns
    -------
    ShapeDifference
    """
    a = np.asarray(vertices_a_mm, dtype=np.float64)
    b = np.asarray(vertices_b_mm, dtype=np.float64)
    va, vb = enclosed_volume_ml(a, faces_a), enclosed_volume_ml(b, faces_b)
    same = a.shape == b.shape and np.array_equal(np.asarray(faces_a), np.asarray(faces_b))
    return ShapeDifference(va, vb, vb - va, 100.0 * (vb - va) / va,
                           dice(a, faces_a, b, faces_b, dice_tolerance),
                           float(np.linalg.norm(a - b, axis=1).mean()) if same else None,
                           node_to_surface_mm(a, b, faces_b), node_to_surface_mm(b, a, faces_a))
