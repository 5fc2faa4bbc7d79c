"""Iso-distance lines and region borders as line segments on the surface: lines that stay crisp.

Darkening the vertices near a line (:func:`.distance_maps.region_colours`) draws it as broken dashes on a
coarse mesh: a colour per vertex cannot follow a line through the faces. These are the lines themselves,
cut through each triangle from the distances interpolated linearly over it (marching triangles):

- **iso-lines** of the nearest distance min(d_t, d_p, d_a), every ``spacing_mm``;
- **region borders**, where the two smallest distances are equal: in each triangle the zero set of
  d_i − d_j, kept where the third distance is not smaller (exact for the linear interpolants, so the
  borders meet in the point where all three are equal).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OptionError

__all__ = ["MapLines", "map_lines", "level_segments"]

BORDER = 3
"""``MapLines.kind`` of a region-border segment (0, 1, 2: an iso-line in that region)."""


@dataclass(frozen=True)
class MapLines:
    """Line segments on a surface.

    Attributes
    ----------
    points_mm : (2k, 3) float array
        Segment ends, two per segment (segment s runs from point 2s to 2s + 1).
    kind : (k,) int64 array
        0, 1, 2: an iso-line of the distance of that region (:data:`.clipping.REGIONS`); :data:`BORDER`: a
        region border.
    level_mm : (k,) float array
        The iso-line's distance (mm); NaN on borders.
    """

    points_mm: np.ndarray
    kind: np.ndarray
    level_mm: np.ndarray

    @property
    def edges(self) -> np.ndarray:
        """(k, 2) int64: the point indices of each segment."""
        return np.arange(len(self.points_mm), dtype=np.int64).reshape(-1, 2)


def level_segments(vertices_mm: np.ndarray, faces: np.ndarray, values: np.ndarray, level: float):
    """The segments of ``values`` = ``level`` through the faces (values linear over each triangle).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
    faces : (m, 3) int array
    values : (n,) float array
        NaN at a vertex: its faces have no segment.
    level : float

    Returns
    -------
    (ends (k, 2, 3) float array, face (k,) int64 array)
        Each segment's two ends and the face it crosses.

    Examples
    --------
    A unit square of two triangles, x from 0 to 1: the line x = 0.25 crosses both.

    >>> import numpy as np
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    >>> ends, face = level_segments(v, np.array([[0, 1, 2], [0, 2, 3]]), v[:, 0], 0.25)
    >>> sorted(face.tolist()), np.allclose(ends[..., 0], 0.25)
    ([0, 1], True)
    """
    faces = np.asarray(faces, dtype=np.int64)
    f = np.asarray(values, dtype=np.float64)[faces] - level  # (m, 3)
    f = np.where(f == 0.0, 1e-12, f)  # a vertex on the level counts as above it: no double segments
    crossing = np.stack([f[:, k] * f[:, (k + 1) % 3] < 0 for k in range(3)], axis=1)  # edge k: corner k -> k+1
    take = np.flatnonzero(crossing.sum(axis=1) == 2)
    if take.size == 0:
        return np.zeros((0, 2, 3)), np.zeros(0, dtype=np.int64)
    corners = np.asarray(vertices_mm, dtype=np.float64)[faces[take]]  # (k, 3, 3)
    values_k, crossing_k = f[take], crossing[take]
    ends = []
    for k in range(3):
        a, b = corners[:, k], corners[:, (k + 1) % 3]
        fa, fb = values_k[:, k], values_k[:, (k + 1) % 3]
        t = np.where(crossing_k[:, k], fa / np.where(crossing_k[:, k], fa - fb, 1.0), 0.0)
        ends.append(a + t[:, None] * (b - a))
    ends = np.stack(ends, axis=1)  # (k, 3 edges, 3)
    order = np.argsort(~crossing_k, axis=1, kind="stable")[:, :2]  # the two crossed edges, in order
    return np.take_along_axis(ends, order[:, :, None], axis=1), take


def map_lines(vertices_mm: np.ndarray, faces: np.ndarray, distances_mm: np.ndarray,
              spacing_mm: float = 10.0, lift_mm: float = 0.0) -> MapLines:
    """Iso-lines of the nearest distance every ``spacing_mm`` and the region borders (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The surface (mm).
    faces : (m, 3) int array
        Its triangles.
    distances_mm : (n, 3) float array
        d_t, d_p, d_a per vertex (NaN where unknown).
    spacing_mm : float
        Distance between iso-lines (mm); 0: borders only.
    lift_mm : float
        Each segment is moved this far along its face's outward normal (so that lines drawn with the
        surface do not flicker through it).

    Returns
    -------
    MapLines

    Raises
    ------
    OptionError
        A negative spacing.

    Examples
    --------
    A flat strip along x with d_t = x and d_p = 10 - x (d_a far): the border at x = 5, and the iso-lines
    2 and 4 mm from each landmark.

    >>> import numpy as np
    >>> x = np.repeat(np.arange(11.0), 2)
    >>> v = np.column_stack([x, np.tile([0.0, 1.0], 11), np.zeros(22)])
    >>> f = np.array([[2 * i, 2 * i + 2, 2 * i + 1] for i in range(10)] + [[2 * i + 1, 2 * i + 2, 2 * i + 3]
    ...               for i in range(10)])
    >>> lines = map_lines(v, f, np.column_stack([x, 10 - x, np.full(22, 99.0)]), spacing_mm=2.0)
    >>> sorted(set(np.round(lines.points_mm[:, 0], 6).tolist()))
    [2.0, 4.0, 5.0, 6.0, 8.0]
    """
    if spacing_mm < 0:
        raise OptionError(f"iso-line spacing {spacing_mm:g} mm must not be negative")
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    d = np.asarray(distances_mm, dtype=np.float64)
    pieces, kinds, levels, lifts = [], [], [], []
    if spacing_mm > 0:
        nearest = np.min(np.where(np.isfinite(d), d, np.inf), axis=1)
        nearest[~np.isfinite(nearest)] = np.nan
        for level in np.arange(spacing_mm, np.nanmax(nearest) if np.isfinite(nearest).any() else 0.0, spacing_mm):
            ends, face = level_segments(vertices_mm, faces, nearest, level)
            if len(face):
                tri = np.asarray(faces)[face]
                middle = ends.mean(axis=1)  # the region: the smallest distance there
                at_middle = np.column_stack([_interpolate(vertices_mm[tri], d[tri, r], middle) for r in range(3)])
                pieces.append(ends)
                kinds.append(np.argmin(at_middle, axis=1))
                levels.append(np.full(len(face), level))
                lifts.append(face)
    for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        ends, face = level_segments(vertices_mm, faces, d[:, i] - d[:, j], 0.0)
        if not len(face):
            continue
        clipped, keep = _clip_to_nearer(vertices_mm, np.asarray(faces)[face], ends, d[:, k] - d[:, i])
        pieces.append(clipped)
        kinds.append(np.full(len(clipped), BORDER))
        levels.append(np.full(len(clipped), np.nan))
        lifts.append(face[keep])
    if not pieces:
        return MapLines(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0))
    ends = np.concatenate(pieces)
    if lift_mm:
        tri = vertices_mm[np.asarray(faces)[np.concatenate(lifts)]]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        ends = ends + lift_mm * normal[:, None, :]
    return MapLines(ends.reshape(-1, 3), np.concatenate(kinds).astype(np.int64), np.concatenate(levels))


def _clip_to_nearer(vertices_mm, tri, ends, margin) -> tuple[np.ndarray, np.ndarray]:
    """The part of each segment (in its triangle ``tri``) where the linear ``margin`` is >= 0."""
    corners = vertices_mm[tri]  # (k, 3, 3)
    q = np.stack([_interpolate(corners, margin[tri], ends[:, e]) for e in range(2)], axis=1)  # (k, 2)
    keep = (q >= 0).any(axis=1)
    ends, q = ends[keep], q[keep]
    t = np.clip(q[:, 0] / np.where(q[:, 0] != q[:, 1], q[:, 0] - q[:, 1], 1.0), 0.0, 1.0)
    cut = ends[:, 0] + t[:, None] * (ends[:, 1] - ends[:, 0])
    first = np.where((q[:, 0] >= 0)[:, None], ends[:, 0], cut)
    second = np.where((q[:, 1] >= 0)[:, None], ends[:, 1], cut)
    return np.stack([first, second], axis=1), keep


def _interpolate(corners: np.ndarray, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The linear interpolant of the corner ``values`` (k, 3) of triangles (k, 3, 3) at ``points`` (k, 3)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    det = np.where(d00 * d11 - d01 ** 2 != 0, d00 * d11 - d01 ** 2, 1.0)
    w1 = (d11 * d20 - d01 * d21) / det
    w2 = (d00 * d21 - d01 * d20) / det
    return (1 - w1 - w2) * values[:, 0] + w1 * values[:, 1] + w2 * values[:, 2]
