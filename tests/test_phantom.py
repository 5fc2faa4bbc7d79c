"""The RV phantom: topology, geometry, motion, landmarks, valve caps, regions and midpoint subdivision."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import rv_parcellation.core.inputs.phantom as phantom_module
from rv_parcellation.core.inputs.phantom import (
    Phantom,
    PhantomShape,
    make_phantom,
    subdivide_midpoint,
    subdivide_phantom,
)
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation.geodesics import geodesic_distance_mm


@pytest.fixture(scope="module")
def phantom() -> Phantom:
    return make_phantom()


@pytest.fixture(scope="module")
def regions(phantom: Phantom) -> np.ndarray:
    """Face labels 0 tricuspid, 1 pulmonary, 2 apex: smallest mean geodesic distance at the face's vertices."""
    v, f, lm = phantom.ed_vertices_mm, phantom.faces, phantom.landmarks
    d = np.column_stack([geodesic_distance_mm(v, f, s) for s in (lm.tricuspid, lm.pulmonary, lm.apex)])
    return d[f].mean(axis=1).argmin(axis=1)


# ------------------------------------------------------------------------------------------ helpers


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directed half-edges (origin, destination), face-major."""
    return faces.ravel(), np.roll(faces, -1, axis=1).ravel()


def _areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _min_angles_deg(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    angles = []
    for k in range(3):
        p, q, r = t[:, k], t[:, (k + 1) % 3], t[:, (k + 2) % 3]
        a, b = q - p, r - p
        angles.append(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b)))
    return np.degrees(np.min(angles, axis=0))


def _face_components(faces: np.ndarray, n: int) -> np.ndarray:
    """Labels of the edge-connected components of a face set."""
    a, b = _edges(faces)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    f1, f2 = order[:-1][same] // 3, order[1:][same] // 3
    graph = coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(len(faces),) * 2)
    return connected_components(graph, directed=False)[1]


def _boundary_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    a, b = _edges(faces)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    unique, count = np.unique(key, return_counts=True)
    edge = unique[count == 1]
    return np.unique(np.concatenate([edge // n, edge % n]))


def _orient(a, b, c, d) -> np.ndarray:
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))


def _self_intersections(v: np.ndarray, f: np.ndarray) -> int:
    """Edges that properly cross a triangle they do not touch (every intersection of two triangles of a
    surface in general position has such a crossing). Coplanar contacts are not counted: the caps are
    checked for folds separately."""
    a, b = _edges(f)
    edges = np.unique(np.column_stack([np.minimum(a, b), np.maximum(a, b)]), axis=0)
    tri = v[f]
    centre = tri.mean(axis=1)
    reach = np.linalg.norm(tri - centre[:, None], axis=2).max() + 0.5 * np.linalg.norm(
        v[edges[:, 0]] - v[edges[:, 1]], axis=1
    ).max()
    hits = cKDTree(centre).query_ball_point(0.5 * (v[edges[:, 0]] + v[edges[:, 1]]), reach)
    e = np.repeat(np.arange(len(edges)), [len(h) for h in hits])
    t = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])
    apart = ~(f[t][:, :, None] == edges[e][:, None, :]).any(axis=(1, 2))
    e, t = e[apart], t[apart]
    p, q = v[edges[e, 0]], v[edges[e, 1]]
    x, y, z = (v[f[t, k]] for k in range(3))
    twice_area = np.linalg.norm(np.cross(y - x, z - x), axis=1)
    dp, dq = _orient(x, y, z, p) / twice_area, _orient(x, y, z, q) / twice_area  # signed distances (mm)
    crosses_plane = ((dp < -1e-6) & (dq > 1e-6)) | ((dp > 1e-6) & (dq < -1e-6))  # coplanar caps: no
    s = np.column_stack([_orient(p, q, x, y), _orient(p, q, y, z), _orient(p, q, z, x)])
    inside = (s > 0).all(axis=1) | (s < 0).all(axis=1)
    return int((crosses_plane & inside).sum())


def _assert_closed_oriented_manifold(v: np.ndarray, f: np.ndarray) -> None:
    n = len(v)
    a, b = _edges(f)
    assert len(np.unique(a * n + b)) == len(a), "a directed edge occurs twice: orientation inconsistent"
    _, count = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)
    assert (count == 2).all(), "some edge is not in exactly two faces"
    # vertex manifold: the corners round each vertex form one fan. The corner at a of face (a, b, c) is
    # the half-edge a -> b; the next corner round a is the half-edge a -> c of the neighbouring face.
    directed = a * n + b
    order = np.argsort(directed)
    c = np.roll(f, -2, axis=1).ravel()
    nxt = order[np.searchsorted(directed[order], a * n + c)]
    graph = coo_matrix((np.ones(len(a)), (np.arange(len(a)), nxt)), shape=(len(a),) * 2)
    n_fans = connected_components(graph, directed=False)[0]
    assert n_fans == len(np.unique(f)) == n, "a vertex is pinched or unused"
    assert len(f) == 2 * n - 4, "Euler characteristic is not that of a sphere"


# ------------------------------------------------------------------------------------------ topology


def test_closed_oriented_manifold_sphere(phantom: Phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    assert f.dtype == np.int64 and f.shape[1] == 3 and v.dtype == np.float64 and v.shape[1] == 3
    _assert_closed_oriented_manifold(v, f)


def test_one_component(phantom: Phantom):
    f, n = phantom.faces, len(phantom.ed_vertices_mm)
    a, b = _edges(f)
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    assert connected_components(graph, directed=False)[0] == 1


def test_default_size_and_resolution_scaling(phantom: Phantom):
    n = len(phantom.ed_vertices_mm)
    assert 1000 <= n <= 3000
    coarse = make_phantom(resolution=22)
    _assert_closed_oriented_manifold(coarse.ed_vertices_mm, coarse.faces)
    assert 0.25 < len(coarse.ed_vertices_mm) / n < 0.5  # about (22/36)^2
    assert len(coarse.tricuspid_ring) == 22
    with pytest.raises(ValueError, match="resolution"):
        make_phantom(resolution=8)


ARRAYS = ("ed_vertices_mm", "es_vertices_mm", "faces", "valve_faces", "tricuspid_ring", "pulmonary_ring")


def test_deterministic(phantom: Phantom):
    again = phantom_module._built(36, PhantomShape(), 12, "phantom")  # built again, not the process's memo
    for name in ARRAYS:
        assert np.array_equal(getattr(phantom, name), getattr(again, name)), name
    for name in ("apex", "tricuspid", "pulmonary"):
        assert np.array_equal(getattr(phantom.landmarks, name), getattr(again.landmarks, name)), name


@pytest.mark.parametrize("resolution", [16.0, "16", None, True, 7])
def test_a_resolution_that_is_no_whole_number_of_at_least_8_is_refused_in_words(resolution):
    """16.0 gave an IndexError (or, once 16 was built, the phantom of 16), None a TypeError."""
    from rv_parcellation.core.errors import OptionError

    with pytest.raises(OptionError, match="resolution is"):
        make_phantom(resolution=resolution)


def test_each_call_gets_its_own_arrays():
    """make_phantom is built once per process and arguments: what one caller changes, the next does not see."""
    first = make_phantom(resolution=16)
    kept = {name: getattr(first, name).copy() for name in ARRAYS}
    for name in ARRAYS:
        getattr(first, name)[...] = 0
    first.landmarks.apex[...] = 0
    second = make_phantom(resolution=16)
    for name in ARRAYS:
        assert np.array_equal(getattr(second, name), kept[name]), name
    assert second.landmarks.apex.any()
    unhashable = make_phantom(resolution=16, shape=PhantomShape(tricuspid_normal=[1.4, -0.1, 1.0]))  # a list
    assert np.array_equal(unhashable.ed_vertices_mm, second.ed_vertices_mm)


# ------------------------------------------------------------------------------------------ geometry


def test_outward_and_adult_volume(phantom: Phantom):
    edv = enclosed_volume_ml(phantom.ed_vertices_mm, phantom.faces)
    assert 120.0 <= edv <= 180.0
    # outward per face too: the normal of the lowest face points down
    lowest = np.argmin(phantom.ed_vertices_mm[phantom.faces].mean(axis=1)[:, 2])
    assert _normals(phantom.ed_vertices_mm, phantom.faces)[lowest, 2] < 0


def test_triangle_quality(phantom: Phantom):
    for v in (phantom.ed_vertices_mm, phantom.es_vertices_mm):
        assert _min_angles_deg(v, phantom.faces).min() > 15.0
    a, b = _edges(phantom.faces)
    length = np.linalg.norm(phantom.ed_vertices_mm[a] - phantom.ed_vertices_mm[b], axis=1)
    assert length.max() / length.min() < 8.0


def test_no_self_intersections(phantom: Phantom):
    assert _self_intersections(phantom.ed_vertices_mm, phantom.faces) == 0
    assert _self_intersections(phantom.es_vertices_mm, phantom.faces) == 0


def test_self_intersection_check_catches_overlaps(phantom: Phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    two = np.vstack([v, v + np.array([4.0, 3.0, 2.0])])  # the surface and a shifted copy cross each other
    assert _self_intersections(two, np.vstack([f, f + len(v)])) > 100


def test_anatomy(phantom: Phantom):
    v = phantom.ed_vertices_mm
    tv, pv = v[phantom.tricuspid_ring], v[phantom.pulmonary_ring]
    apex = v[phantom.landmarks.apex[0]]

    def diameter(ring):
        centre = ring.mean(axis=0)
        area = 0.5 * np.linalg.norm(np.cross(ring - centre, np.roll(ring, -1, axis=0) - centre).sum(axis=0))
        return 2 * np.sqrt(area / np.pi)

    assert 35.0 <= diameter(tv) <= 40.0
    assert 22.0 <= diameter(pv) <= 25.0
    assert apex[2] == v[:, 2].min()  # the apex is the lowest point; z is the long axis
    base = 0.5 * (tv.mean(axis=0) + pv.mean(axis=0))
    assert 80.0 <= np.linalg.norm(base - apex) <= 95.0
    assert pv.mean(axis=0)[2] > tv.mean(axis=0)[2] + 10.0  # the outflow tract rises above the inlet
    # crescent: at mid-height the septal boundary (largest y for each x) dips in the middle
    mid = np.abs(v[:, 2] - 45.0) < 3.0
    x, y = v[mid, 0], v[mid, 1]
    assert y[np.abs(x) < 5].max() + 5.0 < min(y[x < -20].max(), y[x > 20].max())


# ------------------------------------------------------------------------------------------ motion


def test_end_systole_same_topology_no_inversion(phantom: Phantom):
    ed, es = phantom.ed_vertices_mm, phantom.es_vertices_mm
    assert es.shape == ed.shape and es.dtype == np.float64
    cos = np.einsum("ij,ij->i", _normals(ed, phantom.faces), _normals(es, phantom.faces))
    assert cos.min() > np.cos(np.radians(60.0))  # nothing close to 90 degrees, let alone inverted
    assert enclosed_volume_ml(es, phantom.faces) > 0


def test_ejection_fraction(phantom: Phantom):
    edv = enclosed_volume_ml(phantom.ed_vertices_mm, phantom.faces)
    esv = enclosed_volume_ml(phantom.es_vertices_mm, phantom.faces)
    assert 40.0 <= 100.0 * (edv - esv) / edv <= 55.0


def test_valves_move_a_little(phantom: Phantom):
    for ring in (phantom.tricuspid_ring, phantom.pulmonary_ring):
        shift = np.linalg.norm(phantom.es_vertices_mm[ring].mean(0) - phantom.ed_vertices_mm[ring].mean(0))
        assert 0.5 < shift < 10.0


def test_regional_ejection_fractions_differ(phantom: Phantom, regions: np.ndarray):
    """Proxy: cone volumes of each region's faces from a common interior point, ED vs ES."""
    f = phantom.faces
    centre = phantom.ed_vertices_mm.mean(axis=0)

    def cones(v):
        t = v[f] - centre
        return np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0

    ed, es = cones(phantom.ed_vertices_mm), cones(phantom.es_vertices_mm)
    ef = np.array([100 * (1 - es[regions == k].sum() / ed[regions == k].sum()) for k in range(3)])
    assert ef[2] > ef[:2].max() + 10.0  # the apex contracts most
    assert abs(ef[0] - ef[1]) > 3.0


# ------------------------------------------------------------------------------------------ landmarks


def test_landmarks(phantom: Phantom):
    n = len(phantom.ed_vertices_mm)
    sets = [phantom.landmarks.apex, phantom.landmarks.tricuspid, phantom.landmarks.pulmonary]
    for s in sets:
        assert s.dtype == np.int64 and len(s) > 0 and s.min() >= 0 and s.max() < n
        assert len(np.unique(s)) == len(s)
    union = np.concatenate(sets)
    assert len(np.unique(union)) == len(union), "landmark sets overlap"
    assert len(phantom.landmarks.apex) <= 3


def test_valve_caps_are_two_planar_patches_bounded_by_the_rings(phantom: Phantom):
    v, f, n = phantom.ed_vertices_mm, phantom.faces, len(phantom.ed_vertices_mm)
    valve = f[phantom.valve_faces]
    label = _face_components(valve, n)
    assert label.max() == 1, "valve faces do not form exactly two patches"
    for landmark, ring in (
        (phantom.landmarks.tricuspid, phantom.tricuspid_ring),
        (phantom.landmarks.pulmonary, phantom.pulmonary_ring),
    ):
        patch = valve[label == label[np.flatnonzero(np.isin(valve, ring).any(axis=1))[0]]]
        assert np.array_equal(np.unique(patch), np.sort(landmark)), "landmark != vertices of its valve patch"
        assert np.array_equal(_boundary_vertices(patch, n), np.sort(ring)), "patch boundary != annulus ring"
        a, b = _edges(f)
        directed = set((a * n + b).tolist())
        succ = np.roll(ring, -1)
        assert all(((r * n + s) in directed) or ((s * n + r) in directed) for r, s in zip(ring, succ))
        pts = v[landmark]
        centre = pts.mean(axis=0)
        normal = np.linalg.svd(pts - centre)[2][2]
        assert np.abs((pts - centre) @ normal).max() < 1e-6, "valve cap not planar"
    # the wall never touches the cap interiors, nor spans an orifice with a face of annulus vertices
    for ring in (phantom.tricuspid_ring, phantom.pulmonary_ring):
        assert not np.isin(f[~phantom.valve_faces], ring).all(axis=1).any()
    wall_vertices = np.unique(f[~phantom.valve_faces])
    interior = np.setdiff1d(np.concatenate([phantom.landmarks.tricuspid, phantom.landmarks.pulmonary]),
                            np.concatenate([phantom.tricuspid_ring, phantom.pulmonary_ring]))
    assert not np.isin(interior, wall_vertices).any()


def test_geodesic_regions_are_non_trivial(phantom: Phantom, regions: np.ndarray):
    area = _areas(phantom.ed_vertices_mm, phantom.faces)
    share = np.array([area[regions == k].sum() for k in range(3)]) / area.sum()
    assert (share >= 0.15).all(), share


# ------------------------------------------------------------------------------------------ subdivision


def test_midpoint_subdivision_keeps_geometry(phantom: Phantom):
    v, f = phantom.ed_vertices_mm, phantom.faces
    sub = subdivide_midpoint(v, f, phantom.valve_faces)
    assert len(sub.faces) == 4 * len(f)
    assert np.array_equal(sub.vertices_mm[: len(v)], v)
    assert len(sub.vertices_mm) == len(v) + len(f) * 3 // 2
    assert np.allclose(sub.vertices_mm[len(v):], v[sub.parents].mean(axis=1))
    _assert_closed_oriented_manifold(sub.vertices_mm, sub.faces)
    before, after = enclosed_volume_ml(v, f), enclosed_volume_ml(sub.vertices_mm, sub.faces)
    assert abs(after - before) <= 1e-9 * before
    assert sub.valve_faces.sum() == 4 * phantom.valve_faces.sum()
    assert np.isclose(_areas(sub.vertices_mm, sub.faces)[sub.valve_faces].sum(),
                      _areas(v, f)[phantom.valve_faces].sum())
    plain = subdivide_midpoint(v, f)
    assert plain.valve_faces is None and np.array_equal(plain.faces, sub.faces)
    vertices, faces = plain[:2]  # also unpacks like a tuple
    assert vertices is plain.vertices_mm and faces is plain.faces
    es = sub.carry(phantom.es_vertices_mm)
    assert np.array_equal(es[: len(v)], phantom.es_vertices_mm)
    assert np.allclose(es[len(v):], phantom.es_vertices_mm[sub.parents].mean(axis=1))
    edge = f[0, :2]
    assert np.array_equal(sub.parents[sub.midpoint(edge[1:], edge[:1]) - len(v)][0], np.sort(edge))


def test_subdivided_phantom_carries_frames_and_landmarks(phantom: Phantom):
    fine = subdivide_phantom(phantom, levels=2)
    n = len(fine.ed_vertices_mm)
    assert len(fine.faces) == 16 * len(phantom.faces)
    frames = ((fine.ed_vertices_mm, phantom.ed_vertices_mm), (fine.es_vertices_mm, phantom.es_vertices_mm))
    for frame, coarse in frames:
        before = enclosed_volume_ml(coarse, phantom.faces)
        assert abs(enclosed_volume_ml(frame, fine.faces) - before) <= 1e-9 * before
    assert np.array_equal(fine.landmarks.apex, phantom.landmarks.apex)
    for landmark, ring, old, old_ring in (
        (fine.landmarks.tricuspid, fine.tricuspid_ring, phantom.landmarks.tricuspid, phantom.tricuspid_ring),
        (fine.landmarks.pulmonary, fine.pulmonary_ring, phantom.landmarks.pulmonary, phantom.pulmonary_ring),
    ):
        assert np.isin(old, landmark).all() and np.array_equal(ring[::4], old_ring)
        own = fine.valve_faces & np.isin(fine.faces, landmark).all(axis=1)
        assert np.array_equal(np.sort(landmark), np.unique(fine.faces[own]))
        points = fine.ed_vertices_mm[ring]
        step = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
        assert len(ring) == 4 * len(old_ring) and step.max() < 2.0  # ordered: steps are quarter edges
    assert n == 16 * len(phantom.ed_vertices_mm) - 30
