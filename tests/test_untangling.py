"""Untangling a carried mesh: interior points moved until no tetrahedron they touch is turned over."""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from rv_parcellation.core.mesh.volume import tetra_volumes_mm3
from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh
from rv_parcellation.core.parcellation.untangling import KEPT_VOLUME_FRACTION, LEFT_BELOW, untangle


def cube_grid(n: int = 4, size_mm: float = 10.0) -> VolumeMesh:
    """A cube of n³ cells, each split into the 6 tetrahedra around its main diagonal (Kuhn), all positive."""
    index = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    points = np.stack(np.meshgrid(*[np.linspace(0, size_mm, n + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    tets = []
    for i, j, k in itertools.product(range(n), repeat=3):
        for order in itertools.permutations(range(3)):
            corner, path = np.array([i, j, k]), [index[i, j, k]]
            for axis in order:
                corner[axis] += 1
                path.append(index[tuple(corner)])
            tets.append(path)
    tets = np.array(tets)
    flip = tetra_volumes_mm3(points, tets) < 0
    tets[flip] = tets[flip][:, [1, 0, 2, 3]]
    return VolumeMesh(points, tets)


def test_a_point_pushed_through_its_neighbours_is_brought_back_and_nothing_else_moves():
    mesh = cube_grid(10, 25.0)  # cells of 2.5 mm
    ed_volumes = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
    centre = int(np.argmin(np.linalg.norm(mesh.points_mm - 12.5, axis=1)))
    far = np.abs(mesh.points_mm - 12.5).max(axis=1) > 3.5 * 2.5  # beyond the fold's star and two rings
    assert np.count_nonzero(far & ~np.isin(np.arange(len(far)), mesh.boundary_nodes())) > 100
    tangled = mesh.points_mm.copy()
    tangled[centre] += [4.0, 3.0, 0.0]  # 2 cells: through the faces of its star
    before = tetra_volumes_mm3(tangled, mesh.tets)
    assert np.count_nonzero(before <= 0) >= 4
    fixed = untangle(mesh.with_points(tangled), ed_volumes)
    after = tetra_volumes_mm3(fixed.points_mm, mesh.tets)
    # every one turned back, to its floor (a tenth of its ED volume) within what the stop leaves (0.4% here)
    assert after.min() >= 0.95 * KEPT_VOLUME_FRACTION * ed_volumes.min()
    boundary = mesh.boundary_nodes()
    np.testing.assert_array_equal(fixed.points_mm[boundary], tangled[boundary])  # the surface is not touched
    np.testing.assert_array_equal(fixed.points_mm[far], tangled[far])  # nor anything away from the fold
    assert after.sum() == pytest.approx(before.sum(), rel=1e-12)  # the enclosed volume is the boundary's


def test_a_mesh_that_does_not_fold_or_cannot_be_helped_is_returned_as_it_is():
    mesh = cube_grid(2)
    ed_volumes = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
    assert untangle(mesh, ed_volumes) is mesh
    # a single tetrahedron turned over: all four points are on the boundary, none is free to move
    one = VolumeMesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1]]), np.array([[0, 1, 2, 3]]))
    assert untangle(one, np.array([1 / 6])) is one
    # a frame with points at infinity or NaN is for the surface checks to refuse, not for L-BFGS to chew on
    for bad in (np.inf, np.nan):
        points = mesh.points_mm.copy()
        points[13] = bad  # the centre, an interior point
        broken = mesh.with_points(points)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert untangle(broken, ed_volumes) is broken


def test_slivers_turned_over_by_less_than_a_millionth_of_the_volume_are_left_for_the_estimate():
    mesh = cube_grid(6, 15.0)
    ed_volumes = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
    centre = int(np.argmin(np.linalg.norm(mesh.points_mm - 7.5, axis=1)))

    def pushed(by_mm):
        points = mesh.points_mm.copy()
        points[centre, 0] += by_mm
        return mesh.with_points(points)

    low, high = 0.0, 2.5  # where the point leaves its star (bisection on the smallest volume's sign)
    for _ in range(60):
        middle = (low + high) / 2
        inside = tetra_volumes_mm3(pushed(middle).points_mm, mesh.tets).min() > 0
        low, high = (middle, high) if inside else (low, middle)
    sliver = pushed(high + 1e-6)
    volumes = tetra_volumes_mm3(sliver.points_mm, mesh.tets)
    assert 0 < -volumes[volumes <= 0].sum() <= LEFT_BELOW * volumes.sum()
    assert untangle(sliver, ed_volumes) is sliver
    beyond = pushed(high + 0.5)  # half a millimetre beyond: untangled
    assert tetra_volumes_mm3(untangle(beyond, ed_volumes).points_mm, mesh.tets).min() > 0


def test_the_result_does_not_depend_on_the_units():
    """scipy's stop is absolute below 1 (mm⁶ here): a fold of small tetrahedra stopped after a few steps."""
    mesh = cube_grid(10, 25.0)
    ed_volumes = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
    centre = int(np.argmin(np.linalg.norm(mesh.points_mm - 12.5, axis=1)))
    tangled = mesh.points_mm.copy()
    tangled[centre] += [4.0, 3.0, 0.0]
    in_mm = untangle(mesh.with_points(tangled), ed_volumes).points_mm
    for scale in (1e-3, 1e3):  # metres, micrometres
        scaled = untangle(mesh.with_points(tangled * scale), ed_volumes * scale**3).points_mm / scale
        np.testing.assert_allclose(scaled, in_mm, rtol=0, atol=1e-9)


def test_the_beat_does_not_import_the_optimiser_until_it_untangles():
    """scipy.optimize costs 60 ms of imports; a single frame (nothing to untangle) never needs it."""
    import subprocess
    import sys

    code = ("import sys; import rv_parcellation.core.parcellation.cycle, rv_parcellation.core.jobs.parcellate_job; "
            "print('scipy.optimize' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr
