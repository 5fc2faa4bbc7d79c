"""Tests of core/mesh/repair.py on surfaces built here (spheres, a cube of patches, a Moebius strip)."""
from __future__ import annotations

import time

import numpy as np
import pytest
from support.shapes import HOLES, RADIUS_MM, cube_patches, read_shared_mesh, sphere, sphere_with_holes

from rv_parcellation.core.mesh.repair import (
    SurfaceError,
    carry_frame_mm,
    check_frame_correspondence,
    repair_surface,
)
from rv_parcellation.core.mesh.volume import enclosed_volume_ml

# --- surfaces ------------------------------------------------------------------------------------------


def moebius_strip(n: int = 12):
    """A triangulated Moebius strip (non-orientable), 3 vertices across."""
    t = 2 * np.pi * np.arange(n) / n
    vertices = []
    for s in (-1.0, 0.0, 1.0):
        r = 10 + 3 * s * np.cos(t / 2)
        vertices.append(np.column_stack([r * np.cos(t), r * np.sin(t), 3 * s * np.sin(t / 2)]))
    vertices = np.vstack(vertices)  # index j * n + i
    faces = []
    for i in range(n):
        i1 = (i + 1) % n
        for j in range(2):
            a, b = j * n + i, (j + 1) * n + i
            c, d = ((j * n + i1, (j + 1) * n + i1) if i1 else ((2 - j) * n, (1 - j) * n))
            faces += [(a, c, b), (b, c, d)]
    return vertices, np.array(faces)


def edge_counts(faces: np.ndarray) -> np.ndarray:
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]


def cap_volume_ml(radius_mm: float, angle_deg: float) -> float:
    h = radius_mm * (1 - np.cos(np.radians(angle_deg)))
    return np.pi * h**2 * (3 * radius_mm - h) / 3 / 1000


# --- clean input ---------------------------------------------------------------------------------------

def test_closed_sphere_needs_nothing():
    v, f = sphere()
    result = repair_surface(v, f)
    assert not result.changed
    assert result.holes == [] and not result.valve_faces.any()
    assert np.array_equal(result.faces, f) and np.array_equal(result.vertices_mm, v)
    assert np.array_equal(result.vertex_map, np.arange(len(v)))
    assert np.array_equal(result.face_map, np.arange(len(f)))
    assert len(result.report) == 1 and result.report[0].startswith("nothing to repair")


# --- refusals ------------------------------------------------------------------------------------------

def test_nan_vertices_refused_with_count_and_indices():
    v, f = sphere()
    v[[3, 7]] = np.nan
    v[11, 2] = np.inf
    with pytest.raises(SurfaceError, match=r"3 vertices with NaN or infinite coordinates \(first: 3, 7, 11\)"):
        repair_surface(v, f)


def test_face_indices_out_of_range_refused():
    v, f = sphere()
    with pytest.raises(SurfaceError, match=r"faces refer to vertices outside 0\.\.499 .*look 1-based"):
        repair_surface(v, f + 1)
    f[5, 1] = -2
    with pytest.raises(SurfaceError, match=r"1 faces refer to vertices outside 0\.\.499 \(first: face 5"):
        repair_surface(v, f)


def test_non_manifold_edge_refused_with_count_and_place():
    v, f = sphere()
    a, b = f[0, 0], f[0, 1]
    fin_tip = (v[a] + v[b]) / 2 * 1.5
    v2 = np.vstack([v, fin_tip])
    f2 = np.vstack([f, [a, b, len(v)]])
    midpoint = (v[a] + v[b]) / 2
    where = "(" + ", ".join(f"{round(c, 1) + 0.0:.1f}" for c in midpoint) + ") mm"
    with pytest.raises(SurfaceError, match=r"^1 non-manifold edges") as info:
        repair_surface(v2, f2)
    assert where in str(info.value)


def test_two_components_refused_with_sizes_and_centroids():
    v1, f1 = sphere(500)
    v2, f2 = sphere(100, radius_mm=5.0, centre_mm=(100.0, 0.0, 0.0))
    with pytest.raises(SurfaceError) as info:
        repair_surface(np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)]))
    message = str(info.value)
    assert "2 separate components" in message
    assert f"({len(f1)}, {len(f2)} faces" in message
    assert "centroids (0.0, 0.0, 0.0), (100.0, 0.0, 0.0) mm" in message
    assert "keep the largest" in message


def test_non_orientable_surface_refused():
    v, f = moebius_strip()
    with pytest.raises(SurfaceError, match="not orientable"):
        repair_surface(v, f)


def test_bad_shapes_refused():
    v, f = sphere()
    with pytest.raises(SurfaceError, match=r"expected \(n, 3\)"):
        repair_surface(v[:, :2], f)
    with pytest.raises(SurfaceError, match="triangulate"):
        repair_surface(v, np.column_stack([f, f[:, 0]]))
    with pytest.raises(SurfaceError, match="merge_tolerance_mm"):
        repair_surface(v, f, merge_tolerance_mm=-1.0)


# --- repairs -------------------------------------------------------------------------------------------

def test_inward_sphere_flipped_and_reported():
    v, f = sphere()
    inward = f[:, [0, 2, 1]]
    volume_before = enclosed_volume_ml(v, inward)
    assert volume_before < 0
    result = repair_surface(v, inward)
    assert result.changed
    assert any(line.startswith("faces were oriented inward") and "flipped all" in line for line in result.report)
    volume_after = enclosed_volume_ml(result.vertices_mm, result.faces)
    assert volume_after > 0
    assert volume_after == pytest.approx(-volume_before, rel=1e-12)


@pytest.mark.parametrize("around_face", [0, 100])
def test_inconsistent_windings_made_to_agree(around_face):
    v, f = sphere()
    centroids = v[f].mean(axis=1)
    patch = np.linalg.norm(centroids - centroids[around_face], axis=1) < 20.0
    f_mixed = f.copy()
    f_mixed[patch] = f_mixed[patch][:, [0, 2, 1]]
    result = repair_surface(v, f_mixed)
    # The smaller set is the one reported as flipped to agree; the result is outward again.
    expected = f"{patch.sum()} of {len(f)} faces were wound against their neighbours: flipped them to agree"
    assert expected in result.report
    assert np.array_equal(result.faces, f)


def test_cube_of_patches_merged_oriented_one_component():
    side, k = 20.0, 4
    v, f = cube_patches(side, k)
    result = repair_surface(v, f)
    assert len(result.vertices_mm) == 6 * k**2 + 2
    assert len(result.faces) == len(f) == 12 * k**2
    assert np.all(edge_counts(result.faces) == 2)
    assert result.holes == []
    assert enclosed_volume_ml(result.vertices_mm, result.faces) == pytest.approx(side**3 / 1000, rel=1e-6)
    n_duplicates = len(v) - (6 * k**2 + 2)
    assert any(line.startswith(f"merged {n_duplicates} vertices") for line in result.report)
    assert any("faces were wound against their neighbours" in line for line in result.report)
    # Every input vertex keeps its place through vertex_map.
    np.testing.assert_allclose(result.vertices_mm[result.vertex_map], v, atol=1e-6)


def test_degenerate_duplicate_faces_and_unused_vertices_dropped():
    v, f = sphere()
    extra = np.array([[f[0, 0], f[0, 0], f[0, 1]], f[3], f[4][[1, 2, 0]]])
    v2 = np.vstack([v, [[99.0, 0.0, 0.0]]])
    result = repair_surface(v2, np.vstack([f, extra]))
    assert "dropped 1 face with a repeated vertex (after merging)" in result.report
    assert "dropped 2 faces that duplicated another face" in result.report
    assert "dropped 1 vertex that no face uses" in result.report
    assert result.vertex_map[-1] == -1 and np.array_equal(result.vertex_map[:-1], np.arange(len(v)))
    assert np.array_equal(result.face_map, np.r_[np.arange(len(f)), -1, -1, -1])
    assert np.array_equal(result.faces, f)


def test_zero_area_face_dropped():
    v, f = sphere()
    a, b = f[0, 0], f[0, 1]
    v2 = np.vstack([v, v[a], v[a] + 0.5 * (v[b] - v[a])])  # a duplicate of a and the midpoint of a-b
    sliver = [[len(v), b, len(v) + 1]]
    result = repair_surface(v2, np.vstack([f, sliver]))
    assert any(line.startswith("dropped 1 face of zero area (collinear vertices)") for line in result.report)
    assert result.vertex_map[len(v)] == a
    assert result.vertex_map[len(v) + 1] == -1


def test_two_holes_capped_with_diameters():
    v, f, rings = sphere_with_holes()
    result = repair_surface(v, f)
    assert result.changed
    assert len(result.holes) == 2
    assert np.all(edge_counts(result.faces) == 2)
    for (_, _, angle, count), ring in zip(HOLES, rings):
        hole = next(h for h in result.holes if h.n_boundary_vertices == count)
        diameter = 2 * RADIUS_MM * np.sin(np.radians(angle))
        assert hole.diameter_mm == pytest.approx(diameter, rel=0.02)
        assert hole.perimeter_mm == pytest.approx(np.pi * diameter, rel=0.02)
        assert set(hole.loop_vertices.tolist()) == set(result.vertex_map[ring].tolist())
        assert hole.centre_vertex == len(result.vertices_mm) - 2 + result.holes.index(hole)
        assert np.all(result.valve_faces[hole.cap_faces])
        assert np.all(np.any(result.faces[hole.cap_faces] == hole.centre_vertex, axis=1))
        assert any(f"loop of {count} vertices (diameter {hole.diameter_mm:.1f} mm" in line for line in result.report)
    assert result.valve_faces.sum() == sum(h[3] for h in HOLES)
    expected_ml = 4 / 3 * np.pi * RADIUS_MM**3 / 1000 - sum(cap_volume_ml(RADIUS_MM, h[2]) for h in HOLES)
    assert enclosed_volume_ml(result.vertices_mm, result.faces) == pytest.approx(expected_ml, rel=0.02)


def test_holes_capped_when_windings_disagree():
    """Boundary loops must follow the re-oriented faces, not the input windings."""
    v, f, _ = sphere_with_holes()
    mixed = f.copy()
    mixed[::5] = mixed[::5, ::-1]
    reference, result = repair_surface(v, f), repair_surface(v, mixed)
    assert len(result.holes) == 2
    assert any("opposite" in line or "flipped" in line for line in result.report)
    assert np.all(edge_counts(result.faces) == 2)
    assert enclosed_volume_ml(result.vertices_mm, result.faces) == pytest.approx(
        enclosed_volume_ml(reference.vertices_mm, reference.faces), rel=1e-12)


def test_open_inward_surface_capped_then_flipped():
    v, f, _ = sphere_with_holes()
    result = repair_surface(v, f[:, [0, 2, 1]])
    assert any(line.startswith("faces were oriented inward") for line in result.report)
    assert enclosed_volume_ml(result.vertices_mm, result.faces) > 0
    assert np.all(edge_counts(result.faces) == 2)


def test_input_arrays_unchanged():
    for v, f in (cube_patches(), sphere_with_holes()[:2], (sphere()[0], sphere()[1][:, [0, 2, 1]])):
        v_before, f_before = v.copy(), f.copy()
        result = repair_surface(v, f)
        assert result.changed
        assert np.array_equal(v, v_before) and np.array_equal(f, f_before)
        assert not np.shares_memory(result.vertices_mm, v) and not np.shares_memory(result.faces, f)


def test_fast_on_a_thousand_vertices():
    v, f, _ = sphere_with_holes(n=1000)
    f = f[:, [0, 2, 1]]  # inward too, so that every step runs
    best = min(_timed(repair_surface, v, f) for _ in range(3))
    assert best < 0.2, f"repair took {best:.3f} s on {len(v)} vertices"


def _timed(function, *args) -> float:
    start = time.perf_counter()
    function(*args)
    return time.perf_counter() - start


# --- frames --------------------------------------------------------------------------------------------

def test_frame_correspondence_message():
    expected = "^ES frame has 940 vertices, ED has 938: frames must share the ED topology$"
    with pytest.raises(SurfaceError, match=expected):
        check_frame_correspondence(938, np.zeros((940, 3)), "ES frame")
    frame = np.zeros((938, 3))
    frame[5, 0] = np.nan
    with pytest.raises(SurfaceError, match="ES frame has 1 vertex|ES frame has 1 vertices"):
        check_frame_correspondence(938, frame, "ES frame")
    assert check_frame_correspondence(938, np.ones((938, 3)), "ES frame").shape == (938, 3)


def test_carry_frame_to_repaired_numbering():
    v, f = cube_patches()
    v_open, f_open, _ = sphere_with_holes()
    for vertices, faces in ((v, f), (v_open, f_open)):
        result = repair_surface(vertices, faces)
        carried = carry_frame_mm(result, 2.0 * vertices + 1.0, "ES frame")
        np.testing.assert_allclose(carried, 2.0 * result.vertices_mm + 1.0, atol=1e-6)
    with pytest.raises(SurfaceError, match="ES frame has"):
        carry_frame_mm(result, vertices[:-1], "ES frame")


# --- shared TomTec data --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["synthetic_ed.vtk", "synthetic_es.vtk"])
def test_shared_tomtec_surface_needs_nothing(name):
    v, f = read_shared_mesh(name)
    result = repair_surface(v, f)
    assert not result.changed, result.report
    assert result.holes == []
    assert len(result.vertices_mm) == 938 and len(result.faces) == 1872
