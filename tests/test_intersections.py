"""Tests of core/mesh/intersections.py: no false positives on valid surfaces, the crossings of surfaces that
pass through themselves (counts and locations), invariance, and hostile inputs."""
from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.transform import Rotation
from support.shapes import uv_sphere

from rv_parcellation.core.errors import SurfaceError
from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_midpoint, subdivide_phantom
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.mesh.intersections import SelfIntersections, find_self_intersections
from rv_parcellation.core.mesh.repair import repair_surface

RADIUS_MM = 30.0
N_LON, N_LAT = 48, 24


# --- surfaces ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def phantom():
    return make_phantom()


def x_axis_sphere(centre_x_mm: float = 0.0, twist_rad: float = 0.0, facing_minus_x: bool = False):
    """``uv_sphere`` with its poles on the x axis (north pole at +x, or at -x when ``facing_minus_x``),
    turned by ``twist_rad`` about that axis."""
    v, f = uv_sphere(RADIUS_MM, N_LON, N_LAT)
    c, s = np.cos(twist_rad), np.sin(twist_rad)
    v = (v @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]))[:, [2, 0, 1]]
    if facing_minus_x:
        v[:, 0], f = -v[:, 0], f[:, [0, 2, 1]]
    return v + [centre_x_mm, 0.0, 0.0], f


def sphere_gap_mm() -> float:
    """Centre distance of two overlapping spheres whose circle of intersection (the plane x = d/2) lies
    half-way between two rings of each sphere (rings 8 and 9 of 23), so each sphere crosses the circle
    in one band of triangles only."""
    polar = np.arange(8, 10) * np.pi / N_LAT
    return float(RADIUS_MM * np.cos(polar).sum())


def overlapping_spheres():
    """Two closed spheres (two components), the second turned by half a meridian step so that no edge of
    one meets an edge of the other; their polyhedral circle of intersection then crosses 2 N_LON edges
    of each (the meridians and the diagonals of one band), so it is cut into exactly 4 N_LON pieces, one
    per crossing pair of faces."""
    d = sphere_gap_mm()
    va, fa = x_axis_sphere()
    vb, fb = x_axis_sphere(d, np.pi / N_LON, facing_minus_x=True)
    return np.vstack([va, vb]), np.vstack([fa, fb + len(va)]), d


def spheres_joined_by_tube(segments: int = 6):
    """The overlapping spheres with their facing polar fans removed and the two rings joined by a
    cylinder: one closed component. The cylinder runs inside both spheres (from x = +29.7 mm on the
    first sphere back to x = -3.3 mm on the second), so the only crossings are the spheres' circle."""
    d = sphere_gap_mm()
    va, fa = x_axis_sphere()
    vb, fb = x_axis_sphere(d, np.pi / N_LON, facing_minus_x=True)
    fa, fb = fa[~np.any(fa == 0, axis=1)], fb[~np.any(fb == 0, axis=1)]  # open the north pole fans
    ring_a, ring_b = va[1:N_LON + 1], vb[1:N_LON + 1]
    t = np.linspace(0.0, 1.0, segments + 1)[1:-1]
    middle = ((1 - t)[:, None, None] * ring_a + t[:, None, None] * ring_b).reshape(-1, 3)
    vertices = np.vstack([va, vb, middle])
    nb, nm = len(va), len(va) + len(vb)
    rings = [np.arange(1, N_LON + 1)] + [nm + k * N_LON + np.arange(N_LON) for k in range(segments - 1)]
    rings.append(nb + np.arange(1, N_LON + 1))
    tube = []
    for r0, r1 in zip(rings[:-1], rings[1:]):
        r0n, r1n = np.roll(r0, -1), np.roll(r1, -1)
        tube += [np.column_stack([r0, r0n, r1]), np.column_stack([r0n, r1n, r1])]
    faces = np.vstack([fa, fb + nb] + tube)
    used = np.unique(faces)
    renumber = np.full(len(vertices), -1)
    renumber[used] = np.arange(used.size)
    return vertices[used], renumber[faces], d


def box_surface(size_mm, divisions):
    """Closed outward triangulated box [-s/2, s/2] with a regular grid of vertices on each side."""
    n = np.asarray(divisions)
    size = np.asarray(size_mm, dtype=float)
    lattice, faces = [], []
    for axis in range(3):
        u, w = [i for i in range(3) if i != axis]
        for level in (0, n[axis]):
            gu, gw = np.meshgrid(np.arange(n[u] + 1), np.arange(n[w] + 1), indexing="ij")
            points = np.zeros((gu.size, 3), dtype=np.int64)
            points[:, axis], points[:, u], points[:, w] = level, gu.ravel(), gw.ravel()
            grid = np.arange(gu.size).reshape(gu.shape) + sum(len(p) for p in lattice)
            a, b, c, d = grid[:-1, :-1].ravel(), grid[1:, :-1].ravel(), grid[1:, 1:].ravel(), grid[:-1, 1:].ravel()
            faces += [np.column_stack([a, b, c]), np.column_stack([a, c, d])]
            lattice.append(points)
    points, weld = np.unique(np.vstack(lattice), axis=0, return_inverse=True)
    faces = weld.ravel()[np.vstack(faces)]
    vertices = (points / n - 0.5) * size
    corners = vertices[faces]
    inward = np.einsum("ij,ij->i", np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                       corners.mean(axis=1)) < 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return vertices, faces


def icosphere(levels: int = 4, radius_mm: float = RADIUS_MM):
    g = (1 + 5**0.5) / 2
    v = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g], [0, -1, -g], [0, 1, -g],
                  [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(levels):
        finer = subdivide_midpoint(v, f)
        v, f = finer.vertices_mm, finer.faces
    return radius_mm * v / np.linalg.norm(v, axis=1, keepdims=True), f


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, f[:, k], n)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def shortest_edge_at(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    lengths = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2)
    out = np.full(len(v), np.inf)
    for k in range(3):
        np.minimum.at(out, f[:, k], lengths[:, k])
        np.minimum.at(out, np.roll(f, 1, axis=1)[:, k], lengths[:, k])
    return out


def one_component(f: np.ndarray, n: int) -> bool:
    edges = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[0] == 1


def closed_manifold(f: np.ndarray) -> bool:
    edges = np.sort(np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return bool(np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2))


def count(v, f, **kwargs) -> int:
    return find_self_intersections(v, f, **kwargs).count


def pair_set(result: SelfIntersections) -> set:
    return set(map(tuple, result.pairs.tolist()))


# --- no false positives --------------------------------------------------------------------------------

def test_uv_sphere_and_icosphere_have_none():
    assert count(*uv_sphere()) == 0
    assert count(*uv_sphere(RADIUS_MM, 12, 6)) == 0
    assert count(*icosphere()) == 0


def test_phantom_frames_have_none(phantom):
    assert count(phantom.ed_vertices_mm, phantom.faces) == 0
    assert count(phantom.es_vertices_mm, phantom.faces) == 0
    finer = subdivide_phantom(phantom, levels=1)
    assert count(finer.ed_vertices_mm, finer.faces) == 0
    assert count(finer.es_vertices_mm, finer.faces) == 0


def test_tangentially_jittered_phantom_has_none(phantom):
    rng = np.random.default_rng(3)
    v, f = phantom.ed_vertices_mm, phantom.faces
    step = rng.normal(size=v.shape)
    normal = vertex_normals(v, f)
    step -= np.sum(step * normal, axis=1, keepdims=True) * normal
    step *= (0.2 * shortest_edge_at(v, f) / np.linalg.norm(step, axis=1))[:, None]
    assert count(v + step, f) == 0


def test_fan_capped_valve_holes_have_none(phantom):
    """Valve faces removed, each hole closed by a fan from a centre vertex (repair's caps): long thin
    triangles (27 mm on a 3.6 mm mesh) lying in the plane of their fan."""
    repaired = repair_surface(phantom.ed_vertices_mm, phantom.faces[~phantom.valve_faces])
    assert len(repaired.holes) == 2
    v, f = repaired.vertices_mm, repaired.faces
    lengths = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2)
    assert lengths[repaired.valve_faces].max() > 5 * np.median(lengths)
    assert count(v, f) == 0
    es = repair_surface(phantom.es_vertices_mm, phantom.faces[~phantom.valve_faces])
    assert count(es.vertices_mm, es.faces) == 0


def test_thin_closed_box_has_none():
    assert count(*box_surface((50.0, 50.0, 0.5), (20, 20, 1))) == 0
    assert count(*box_surface((50.0, 50.0, 0.01), (40, 40, 1))) == 0
    v, f = box_surface((50.0, 50.0, 0.5), (20, 20, 1))
    assert count(v @ Rotation.from_euler("xyz", [0.3, 0.7, 1.1]).as_matrix().T, f) == 0


def test_shared_tomtec_frames_have_none(shared_data):
    for frame in ("ed", "es"):
        mesh = read_mesh(shared_data / "tomtec_synthetic" / f"synthetic_{frame}.vtk")
        assert count(mesh.vertices_mm, mesh.faces) == 0


def test_touching_neighbours_with_unshared_vertices_have_none(phantom):
    """A triangle soup (every face its own three vertices): neighbours touch along edges and at corners
    without sharing an index, so they are paired and must be told apart from crossings."""
    for v, f in (uv_sphere(), (phantom.ed_vertices_mm, phantom.faces)):
        soup = v[f].reshape(-1, 3)
        assert count(soup, np.arange(len(soup)).reshape(-1, 3)) == 0


# --- true positives ------------------------------------------------------------------------------------

def test_sphere_with_pole_pushed_through():
    v, f = uv_sphere(RADIUS_MM, N_LON, N_LAT)
    v[0] = [0.0, 0.0, -1.3 * RADIUS_MM]
    result = find_self_intersections(v, f)
    # each of the 48 cone faces round the pushed pole passes through the south polar fan: its own
    # face there and the two beside it (it crosses them where their edges are, as the fans are symmetric)
    assert result.count == 3 * N_LON
    assert np.all(np.any(f[result.pairs[:, 0]] == 0, axis=1) | np.any(f[result.pairs[:, 1]] == 0, axis=1))
    assert np.all(np.linalg.norm(result.points_mm - [0.0, 0.0, -RADIUS_MM], axis=1) < 2.0)
    assert result.complete


def test_overlapping_spheres_cross_on_their_circle():
    v, f, d = overlapping_spheres()
    result = find_self_intersections(v, f)
    assert result.count == 4 * N_LON
    first = len(v) // 2
    assert np.all(np.sort(np.any(f[result.pairs] >= first, axis=2), axis=1) == [False, True])  # one of each
    circle_radius = np.sqrt(RADIUS_MM**2 - d**2 / 4)
    p = result.points_mm
    off_circle = np.hypot(p[:, 0] - d / 2, np.hypot(p[:, 1], p[:, 2]) - circle_radius)
    assert off_circle.max() < 0.25  # facets are within 0.1 mm of their spheres, which meet at 52 degrees
    assert np.all(np.abs(p[:, 0] - d / 2) < 0.25)


def test_spheres_joined_by_tube_one_component():
    v, f, d = spheres_joined_by_tube()
    assert closed_manifold(f) and one_component(f, len(v))
    result = find_self_intersections(v, f)
    assert result.count == 4 * N_LON
    p = result.points_mm
    circle_radius = np.sqrt(RADIUS_MM**2 - d**2 / 4)
    assert np.hypot(p[:, 0] - d / 2, np.hypot(p[:, 1], p[:, 2]) - circle_radius).max() < 0.25


def test_vertex_pulled_through_the_opposite_wall(phantom):
    v, f = phantom.ed_vertices_mm.copy(), phantom.faces
    wall = np.setdiff1d(np.arange(len(v)), np.unique(f[phantom.valve_faces]))
    k = wall[np.argmax(v[wall, 1])]
    v[k, 1] = v[:, 1].min() - 5.0  # straight across the cavity and out through the far wall
    result = find_self_intersections(v, f)
    assert result.count > 0
    star = np.any(f == k, axis=1)
    assert np.all(star[result.pairs[:, 0]] | star[result.pairs[:, 1]])  # every crossing is a moved face's
    moved = np.where(star[result.pairs[:, 0]], result.pairs[:, 0], result.pairs[:, 1])
    a, b, c = (v[f[moved, i]] for i in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    assert np.abs(np.sum((result.points_mm - a) * normal, axis=1)).max() < 1e-6  # the points are on them


def test_closed_box_folded_onto_itself():
    """A 4 mm thick plate folded by 150 degrees about its mid-plane: near the hinge the inner skins pass
    through each other (the half-plates overlap within ~2 thicknesses of the hinge)."""
    thickness = 4.0
    v, f = box_surface((50.0, 50.0, thickness), (20, 20, 2))
    assert count(v, f) == 0
    right = v[:, 0] > 0
    a = np.radians(150.0)
    x, z = v[right, 0], v[right, 2]
    v[right, 0], v[right, 2] = x * np.cos(a) - z * np.sin(a), x * np.sin(a) + z * np.cos(a)
    result = find_self_intersections(v, f)
    assert result.count > 0
    assert np.all(np.hypot(result.points_mm[:, 0], result.points_mm[:, 2]) < 3 * thickness)


def test_two_crossing_triangles_and_touching_ones():
    v = np.array([[0, 0, 0], [4, 0, 0], [0, 4, 0], [1, 1, -1], [1, 1, 1], [3, 3, 0.5]], dtype=float)
    result = find_self_intersections(v, [[0, 1, 2], [3, 4, 5]])
    assert result.count == 1 and result.pairs.tolist() == [[0, 1]]
    assert np.allclose(result.points_mm, [[1, 1, 0]])  # the edge (1,1,-1)-(1,1,1) pierces the first face
    touching = v.copy()
    touching[3] = [1, 1, 0]  # a corner on the other face, no crossing
    assert count(touching, [[0, 1, 2], [3, 4, 5]]) == 0
    coplanar = v.copy()
    coplanar[3:, 2] = 0.0  # overlapping in one plane: not reported (documented limitation)
    assert count(coplanar, [[0, 1, 2], [3, 4, 5]]) == 0
    hinge = np.array([[0, 0, 0], [4, 0, 0], [0, 4, 0], [2, 2, 3]], dtype=float)
    assert count(hinge, [[0, 1, 2], [1, 3, 2]]) == 0  # neighbours sharing an edge are never paired


# --- the candidate search misses nothing; the predicate agrees with an independent one ------------------

def crumpled_sphere(seed: int = 5, noise_mm: float = 4.0):
    """A coarse sphere (edges about 8 mm) with vertices moved at random by about noise_mm, and a few
    pulled far across it (long faces): many crossings, between faces of all sizes."""
    v, f = uv_sphere(RADIUS_MM, 24, 12)
    v = v + np.random.default_rng(seed).normal(scale=noise_mm, size=v.shape)
    v[[5, 40, 77]] *= [[3.0], [-2.0], [2.5]]
    return v, f


def test_grid_finds_what_testing_all_pairs_finds(monkeypatch):
    from rv_parcellation.core.mesh import intersections

    v, f = crumpled_sphere()
    reference = find_self_intersections(v, f)
    assert reference.count > 100
    with monkeypatch.context() as patch:  # every face 'large': each one tested against all the others
        patch.setattr(intersections, "_LARGE_CELLS", -1)
        patch.setattr(intersections, "_LARGE_TESTS", 10**9)
        assert pair_set(find_self_intersections(v, f)) == pair_set(reference)
    for factor in (0.05, 0.3, 3.0, 1e3):  # other cell sizes: more entries per face, or one big cell
        with monkeypatch.context() as patch:
            patch.setattr(intersections, "_CELL_FACTOR", factor)
            patch.setattr(intersections, "_ENTRIES_PER_FACE", 10**4)
            assert pair_set(find_self_intersections(v, f)) == pair_set(reference)
    original = intersections._Grid.__init__

    def hashed(self, faces):
        original(self, faces)
        self.exact = False

    with monkeypatch.context() as patch:  # hashed cell keys, as for a grid of more than 2**62 cells
        patch.setattr(intersections._Grid, "__init__", hashed)
        assert pair_set(find_self_intersections(v, f)) == pair_set(reference)


def moller_trumbore(p, q, a, b, c) -> bool:
    """Does segment pq pass through triangle abc (general position)? Independent of the module's test."""
    d, e1, e2 = q - p, b - a, c - a
    h = np.cross(d, e2)
    det = e1 @ h
    s = p - a
    u = (s @ h) / det
    qv = np.cross(s, e1)
    w = (d @ qv) / det
    t = (e2 @ qv) / det
    return bool(0 < u < 1 and 0 < w and u + w < 1 and 0 < t < 1)


def test_predicate_agrees_with_moller_trumbore():
    rng = np.random.default_rng(11)
    agree = crossing = 0
    for _ in range(400):
        t1, t2 = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)) + rng.normal(scale=0.5, size=3)
        expected = any(moller_trumbore(e[i], e[(i + 1) % 3], *t) for e, t in ((t1, t2), (t2, t1)) for i in range(3))
        got = count(np.vstack([t1, t2]), [[0, 1, 2], [3, 4, 5]]) == 1
        agree += expected == got
        crossing += expected
    assert agree == 400 and 50 < crossing < 350


# --- invariance ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_counts_invariant_under_rigid_motion_and_scaling(scale):
    rotation = Rotation.from_euler("zyx", [0.4, -1.2, 2.5]).as_matrix()
    shift = np.array([120.0, -75.0, 300.0])
    v, f, _ = overlapping_spheres()
    moved = scale * (v @ rotation.T + shift)
    result = find_self_intersections(moved, f)
    assert pair_set(result) == pair_set(find_self_intersections(v, f))
    sphere_v, sphere_f = uv_sphere(RADIUS_MM, N_LON, N_LAT)
    sphere_v[0] = [0.0, 0.0, -1.3 * RADIUS_MM]
    assert count(scale * (sphere_v @ rotation.T + shift), sphere_f) == 3 * N_LON
    assert count(scale * (uv_sphere()[0] @ rotation.T + shift), uv_sphere()[1]) == 0


def test_counts_invariant_under_permutation():
    rng = np.random.default_rng(7)
    v, f, _ = spheres_joined_by_tube()
    reference = find_self_intersections(v, f)
    vertex_order = rng.permutation(len(v))
    new_index = np.argsort(vertex_order)  # old vertex i is new vertex new_index[i]
    face_order = rng.permutation(len(f))
    f2 = np.roll(new_index[f], 1, axis=1)[face_order]
    result = find_self_intersections(v[vertex_order], f2)
    old_face = face_order[result.pairs]
    assert set(map(tuple, np.sort(old_face, axis=1).tolist())) == pair_set(reference)


# --- result format and early stops ---------------------------------------------------------------------

def test_result_arrays():
    v, f, _ = overlapping_spheres()
    result = find_self_intersections(v, f)
    assert result.pairs.dtype == np.int64 and result.pairs.shape == (result.count, 2)
    assert result.points_mm.dtype == np.float64 and result.points_mm.shape == (result.count, 3)
    assert np.all(result.pairs[:, 0] < result.pairs[:, 1])
    assert len(pair_set(result)) == result.count
    order = np.lexsort((result.pairs[:, 1], result.pairs[:, 0]))
    assert np.array_equal(order, np.arange(result.count))
    with pytest.raises(AttributeError):
        result.pairs = None  # frozen


def test_max_pairs_stops_early_and_keeps_what_was_found():
    v, f, _ = overlapping_spheres()
    everything = pair_set(find_self_intersections(v, f))
    some = find_self_intersections(v, f, max_pairs=1)
    assert 1 <= some.count <= len(everything)
    assert pair_set(some) <= everything
    assert not some.complete or some.count == len(everything)
    assert find_self_intersections(v, f, max_pairs=10**6).complete
    capped = find_self_intersections(v, f, max_work=10)
    assert not capped.complete and pair_set(capped) <= everything


# --- hostile inputs ------------------------------------------------------------------------------------

def test_all_vertices_at_one_point(phantom):
    v = np.zeros_like(phantom.ed_vertices_mm) + 12.5
    start = time.perf_counter()
    assert count(v, phantom.faces) == 0
    assert time.perf_counter() - start < 1.0


def test_surface_crumpled_into_a_ball_stops_in_bounded_time(phantom):
    """Every face overlaps every other (4.7 million candidate pairs, most of them crossing): the search
    stops at the work budget or at 10 crossings per face, whichever comes first."""
    v = np.random.default_rng(0).normal(size=phantom.ed_vertices_mm.shape)
    start = time.perf_counter()
    result = find_self_intersections(v, phantom.faces)
    assert time.perf_counter() - start < 3.0
    assert result.count > 0 and not result.complete


@pytest.mark.parametrize("size", [3.0, 1e6])
def test_one_giant_triangle(phantom, size):
    finer = subdivide_phantom(phantom, levels=1)
    v, f = finer.ed_vertices_mm, finer.faces
    centre, extent = v.mean(axis=0), np.ptp(v, axis=0).max()
    giant = centre + size * extent * np.array([[-1.0, -1.0, -0.3], [1.1, -0.2, 0.4], [-0.1, 1.2, -0.1]])
    v2, f2 = np.vstack([v, giant]), np.vstack([f, len(v) + np.arange(3)])
    start = time.perf_counter()
    result = find_self_intersections(v2, f2)
    assert time.perf_counter() - start < 2.0
    assert result.count > 50  # the giant's plane cuts the ventricle: every face across it crosses the giant
    assert np.all(result.pairs[:, 1] == len(f))


def test_faces_with_repeated_vertices_are_skipped():
    v, f = uv_sphere(RADIUS_MM, N_LON, N_LAT)
    junk = np.array([[5, 5, 700], [300, 9, 300], [4, 4, 4]])
    assert count(v, np.vstack([f, junk])) == 0
    v[0] = [0.0, 0.0, -1.3 * RADIUS_MM]
    assert count(v, np.vstack([junk, f])) == 3 * N_LON


def test_tiny_and_empty_inputs():
    v = np.eye(3)
    assert count(v, np.array([[0, 1, 2]])) == 0
    assert count(np.vstack([v, v + 0.1]), np.array([[0, 1, 2], [3, 4, 5]])) == 0  # parallel
    assert count(v, np.zeros((0, 3), dtype=np.int64)) == 0
    empty = find_self_intersections(np.zeros((0, 3)), [])
    assert empty.count == 0 and empty.pairs.shape == (0, 2) and empty.points_mm.shape == (0, 3) and empty.complete


def test_bad_input_is_a_surface_error():
    v = np.eye(3)
    with pytest.raises(SurfaceError):
        find_self_intersections(v[:, :2], [[0, 1, 2]])
    with pytest.raises(SurfaceError):
        find_self_intersections(np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]])
    with pytest.raises(SurfaceError):
        find_self_intersections(v, [[0, 1, 3]])
    with pytest.raises(SurfaceError):
        find_self_intersections(v, [[0, 1]])
    with pytest.raises(SurfaceError):
        find_self_intersections(v, [[0.0, 1.0, 2.0]])
    with pytest.raises(SurfaceError):
        find_self_intersections(v, [[0, 1, 2]], max_pairs=0)
