"""Iso-lines and region borders as segments (core/sidebar/map_lines.py): where the interpolated distances
say, exactly, on an analytic field and on the phantom's geodesic distances."""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.parcellation.geodesics import landmark_distances
from rv_parcellation.core.sidebar.map_lines import BORDER, _interpolate, level_segments, map_lines


def _plane(n: int = 12, size_mm: float = 30.0):
    """A triangulated square in z = 0, with diagonals alternating (irregular orientation of the cuts)."""
    xs = np.linspace(0.0, size_mm, n + 1)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = index[i, j], index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]
            faces += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    return vertices, np.array(faces)


def _values_at(vertices, faces, values, points, face):
    return _interpolate(vertices[faces[face]], values[faces[face]], points)


def test_iso_segments_lie_on_their_level_and_join_into_the_level_line():
    vertices, faces = _plane()
    values = np.hypot(vertices[:, 0] - 4.0, vertices[:, 1] - 7.0)  # interpolated: a polygonal circle
    ends, face = level_segments(vertices, faces, values, 13.0)
    for e in range(2):
        np.testing.assert_allclose(_values_at(vertices, faces, values, ends[:, e], face), 13.0, atol=1e-9)
    # each end is shared by exactly two segments, or lies on the square's edge: a connected line
    keys, counts = np.unique(np.round(ends.reshape(-1, 3), 9), axis=0, return_counts=True)
    on_rim = np.isclose(keys[:, 0], 0) | np.isclose(keys[:, 0], 30) | np.isclose(keys[:, 1], 0) | np.isclose(
        keys[:, 1], 30)
    assert np.all((counts == 2) | (on_rim & (counts == 1)))


def test_borders_are_where_the_two_smallest_distances_meet_and_iso_lines_carry_their_region():
    vertices, faces = _plane()
    landmarks = np.array([[0.0, 0.0], [30.0, 0.0], [15.0, 30.0]])
    d = np.stack([np.hypot(*(vertices[:, :2] - p).T) for p in landmarks], axis=1)
    lines = map_lines(vertices, faces, d, spacing_mm=5.0)
    ends = lines.points_mm.reshape(-1, 2, 3)
    border = lines.kind == BORDER
    # A border end: two distances equal (interpolated) and the third not smaller.
    centre = ends[border].mean(axis=1)
    tri = np.array([faces[np.argmin([np.linalg.norm(vertices[f].mean(0) - c) for f in faces])] for c in centre[:40]])
    at = np.stack([_interpolate(vertices[tri], d[tri, r], centre[:40]) for r in range(3)], axis=1)
    ordered = np.sort(at, axis=1)
    assert np.median(ordered[:, 1] - ordered[:, 0]) < 0.3  # mm: on the bisector (nearest face, not its own)
    # Iso-lines: every level between 5 mm and the largest nearest distance, each in its region.
    assert set(np.unique(lines.level_mm[~border])) == {5.0, 10.0, 15.0}
    assert set(np.unique(lines.kind[~border])) == {0, 1, 2}
    with pytest.raises(OptionError, match="must not be negative"):
        map_lines(vertices, faces, d, spacing_mm=-1.0)


def test_on_the_phantom_lines_are_lifted_off_the_surface_by_the_asked_distance():
    phantom = make_phantom(resolution=16)
    v, f = phantom.ed_vertices_mm, phantom.faces
    d = landmark_distances(v, f, phantom.landmarks).as_columns()
    flat = map_lines(v, f, d, 10.0)
    lifted = map_lines(v, f, d, 10.0, lift_mm=0.2)
    assert len(flat.kind) == len(lifted.kind) > 100
    shift = np.linalg.norm(lifted.points_mm - flat.points_mm, axis=1)
    np.testing.assert_allclose(shift, 0.2, rtol=1e-9)
    # lifted outward: farther from the centroid on average
    centre = v.mean(axis=0)
    assert np.mean(np.linalg.norm(lifted.points_mm - centre, axis=1)) > np.mean(
        np.linalg.norm(flat.points_mm - centre, axis=1))
    assert np.count_nonzero(flat.kind == BORDER) > 20
