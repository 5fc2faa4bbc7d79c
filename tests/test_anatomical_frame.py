"""The anatomical frame (METHOD.md §6): u, the longitudinal, circumferential and normal directions, the axis."""
from __future__ import annotations

import numpy as np
import pytest
from support.shapes import cap_landmarks, capsule, rotation, sphere_with_polar_landmarks

from rv_parcellation.core.errors import LandmarkError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.mesh.cotangent import cotangent_laplacian, face_gradients
from rv_parcellation.core.mesh.surface_meshing import jitter_tangentially
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame


def test_on_a_sphere_l_follows_the_meridians_and_the_frame_is_orthonormal():
    v, f, lm = sphere_with_polar_landmarks()
    frame = anatomical_frame(v, f, lm)
    ok = frame.myocardial
    assert ok.sum() > 0.9 * len(f) and not frame.undefined[~frame.valve_faces].any()
    centroid = v[f].mean(axis=1)
    north = np.array([0.0, 0.0, 1.0])
    meridian = north - (centroid @ north)[:, None] * centroid / np.linalg.norm(centroid, axis=1, keepdims=True) ** 2
    meridian /= np.linalg.norm(meridian, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", frame.longitudinal[ok], meridian[ok]), -1, 1)))
    assert angle.mean() < 1.0
    long, circ, normal = frame.longitudinal[ok], frame.circumferential[ok], frame.normal[ok]
    for a in (long, circ, normal):
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
    for a, b in ((long, normal), (circ, normal), (long, circ)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, b), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(long, circ), -normal, atol=1e-12)  # c = l x n
    assert np.all(np.einsum("ij,ij->i", frame.normal, centroid) > 0)  # outward
    assert frame.u.min() == 0.0 and frame.u.max() == 1.0 and frame.u[lm.apex[0]] == 0.0
    assert frame.global_longitudinal @ north > 0.9999
    for axis in frame.global_circumferential:
        assert abs(axis @ frame.global_longitudinal) < 1e-12 and np.linalg.norm(axis) == pytest.approx(1, abs=1e-12)
    assert frame.global_circumferential[0][0] < -0.99  # towards the tricuspid (x < 0) side of the pulmonary


def test_rigid_motion_rotates_the_directions_with_the_mesh():
    v, f, lm = sphere_with_polar_landmarks(48, 24)
    v = jitter_tangentially(v, f, 0.2, seed=2)
    frame = anatomical_frame(v, f, lm)
    r = rotation((0.3, -1.1, 2.0))
    moved = anatomical_frame(v @ r.T + [5.0, -40.0, 12.0], f, lm)
    np.testing.assert_allclose(moved.u, frame.u, atol=1e-12)
    ok = frame.myocardial
    for name in ("longitudinal", "circumferential", "normal"):
        np.testing.assert_allclose(getattr(moved, name)[ok], getattr(frame, name)[ok] @ r.T, atol=1e-10)
    np.testing.assert_allclose(moved.global_longitudinal, r @ frame.global_longitudinal, atol=1e-12)


def test_cotangent_laplacian_and_gradients_are_exact_for_linear_fields():
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(9.0), np.arange(7.0), indexing="ij"), axis=-1).reshape(-1, 2)
    interior = (grid[:, 0] > 0) & (grid[:, 0] < 8) & (grid[:, 1] > 0) & (grid[:, 1] < 6)
    grid[interior] += rng.uniform(-0.3, 0.3, (interior.sum(), 2))  # irregular, some obtuse triangles
    from scipy.spatial import Delaunay

    faces = Delaunay(grid).simplices
    v = np.column_stack([grid, np.zeros(len(grid))]) @ rotation((0.4, 0.2, -0.7)).T  # a tilted plane
    L = cotangent_laplacian(v, faces)
    assert abs(L - L.T).max() < 1e-14 and np.abs(L.sum(axis=1)).max() < 1e-12
    linear = v @ np.array([0.3, -1.2, 2.0])
    assert np.abs((L @ linear)[interior]).max() < 1e-11  # linear precision
    gradient = face_gradients(v, faces, linear)
    normal = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    g = np.array([0.3, -1.2, 2.0])
    tangential = g - (normal @ g)[:, None] * normal  # the in-plane part of the 3D gradient
    np.testing.assert_allclose(gradient, tangential, atol=1e-12)


def test_valve_faces_and_flat_faces_are_flagged_not_given_a_direction():
    v, f, side = capsule()
    lm = cap_landmarks(v, 30.0 + 20.0 * np.cos(np.pi / 4))
    labelled = np.zeros(len(f), dtype=bool)
    labelled[:5] = True  # 'labelled as valve by the repair': kept out of the myocardium even off the valves
    frame = anatomical_frame(v, f, lm, labelled)
    top = np.isin(f, np.concatenate([lm.tricuspid, lm.pulmonary])).all(axis=1)
    np.testing.assert_array_equal(frame.valve_faces, top | labelled)
    # beyond the valve sets u is 1 everywhere: no direction there, flagged and NaN, never a random one
    assert frame.undefined[top].all() and np.isnan(frame.longitudinal[frame.undefined]).all()
    assert not frame.undefined[side].any()
    assert not frame.myocardial[labelled].any()


def test_a_surface_with_no_myocardium_is_refused():
    v, f, lm = sphere_with_polar_landmarks(24, 12)
    with pytest.raises(LandmarkError, match="no face of the surface is myocardium"):
        anatomical_frame(v, f, lm, np.ones(len(f), dtype=bool))  # every face labelled as valve


def axis_and_apex_to_valves(vertices, faces, landmarks, valve_faces):
    frame = anatomical_frame(vertices, faces, landmarks, valve_faces)
    valves = vertices[np.concatenate([landmarks.tricuspid, landmarks.pulmonary])].mean(axis=0)
    towards = valves - vertices[landmarks.apex].mean(axis=0)
    return frame.global_longitudinal, towards / np.linalg.norm(towards)


def test_the_global_axis_points_from_the_apex_to_the_valves_on_the_phantom_and_the_tomtec_pair(shared_data):
    phantom = make_phantom()
    for frame in (phantom.ed_vertices_mm, phantom.es_vertices_mm):
        axis, towards = axis_and_apex_to_valves(frame, phantom.faces, phantom.landmarks, phantom.valve_faces)
        assert axis @ towards > 0.95
    from rv_parcellation.core.io import read_mesh

    folder = shared_data / "tomtec_synthetic"
    for name in ("synthetic_ed.vtk", "synthetic_es.vtk"):
        mesh = read_mesh(folder / name)
        surface = prepare_surface(mesh.vertices_mm, mesh.faces, str(folder / "landmarks.json"))
        axis, towards = axis_and_apex_to_valves(surface.vertices_mm, surface.faces, surface.landmarks,
                                                surface.valve_faces)
        assert axis @ towards > 0.95, name
