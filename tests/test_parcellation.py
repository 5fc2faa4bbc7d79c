"""The method on analytic cases: symmetry, scaling law, rigid invariance (METHOD.md §2-4)."""
import os
from pathlib import Path

import numpy as np
import pytest
from support.shapes import equator_landmarks, uv_sphere

from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import forget_meshes, tetrahedralise


@pytest.fixture(scope="module")
def sphere():
    vertices, faces = uv_sphere(30.0, 48, 24)
    landmarks = equator_landmarks(48, 24)
    return vertices, faces, landmarks, parcellate(vertices, faces, landmarks)


def volumes(result):
    return np.array([result.volumes_ml[r] for r in REGIONS])


def test_three_landmarks_120_degrees_apart_split_a_sphere_in_thirds(sphere):
    *_, result = sphere
    v = volumes(result)
    np.testing.assert_allclose(v / v.sum(), 1 / 3, rtol=5e-3)
    assert v.sum() == pytest.approx(result.volume_mesh_volume_ml, rel=1e-12)
    assert abs(result.relative_volume_difference) < 2e-3
    assert result.enclosed_volume_ml == pytest.approx(4 / 3 * np.pi * 30**3 / 1000, rel=1e-2)


def test_scaling_scales_every_regional_volume_by_the_cube(sphere):
    vertices, faces, landmarks, result = sphere
    s = 1.7
    scaled = parcellate(s * vertices, faces, landmarks, volume_mesh=result.volume_mesh.transformed(s * np.eye(3)))
    np.testing.assert_allclose(volumes(scaled), s**3 * volumes(result), rtol=1e-6)
    np.testing.assert_allclose(scaled.distances.apex_mm, s * result.distances.apex_mm, rtol=1e-9, atol=1e-9)


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_rigid_motion_changes_nothing(sphere):
    vertices, faces, landmarks, result = sphere
    rotation, shift = random_rotation(3), np.array([12.0, -40.0, 7.5])
    moved = vertices @ rotation.T + shift
    same_mesh = parcellate(moved, faces, landmarks, volume_mesh=result.volume_mesh.transformed(rotation, shift))
    np.testing.assert_allclose(volumes(same_mesh), volumes(result), rtol=1e-9)
    # A fresh tetrahedralisation of the moved surface agrees to the discretisation error.
    fresh = parcellate(moved, faces, landmarks)
    np.testing.assert_allclose(volumes(fresh), volumes(result), rtol=1e-3)


def test_result_reports_stages_and_closed_region_meshes(sphere):
    *_, result = sphere
    assert set(result.timings_s) == {"checks", "geodesics", "tetrahedralise", "boundary_values", "laplace", "clipping"}
    for name in REGIONS:
        region = result.region(name)
        assert region.volume_ml == pytest.approx(result.volumes_ml[name], rel=1e-12)
        vertices, faces = region.boundary_surface()
        assert faces.max() < len(vertices)


def test_distances_or_landmarks_not_both(sphere):
    vertices, faces, landmarks, result = sphere
    with pytest.raises(ValueError, match="either landmarks"):
        parcellate(vertices, faces, landmarks, distances=result.distances)


def test_volume_mesh_boundary_values_come_from_the_closest_surface_point(sphere):
    vertices, faces, landmarks, result = sphere
    # On the boundary the harmonic field equals the surface distance at the closest point, which for
    # the apex distance on a sphere is close to the great-circle distance (the mesh is polyhedral).
    from rv_parcellation.core.mesh.closest_points import surface_values_at

    nodes = result.volume_mesh.boundary_nodes()
    p = result.volume_mesh.points_mm[nodes]
    exact = surface_values_at(p, vertices, faces, result.distances.as_columns())
    np.testing.assert_allclose(result.fields[nodes], exact, rtol=0, atol=1e-9)
    apex = vertices[landmarks.apex[0]]
    cosine = np.clip(p @ apex / (np.linalg.norm(p, axis=1) * 30.0), -1, 1)
    great_circle = 30.0 * np.arccos(cosine)
    # away from the apex (a cone point) and its antipode (a cusp), where linear interpolation on the
    # faces departs from the smooth great-circle distance
    smooth = (great_circle > 10.0) & (great_circle < 0.85 * np.pi * 30.0)
    np.testing.assert_allclose(result.fields[nodes, 2][smooth], great_circle[smooth], atol=0.6)


def test_tetrahedralisation_leaves_the_working_folder_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    forget_meshes()  # fTetWild runs here, not a mesh kept from another test of the same sphere
    vertices, faces = uv_sphere(10.0, 12, 6)
    mesh = tetrahedralise(vertices, faces)
    assert mesh.volume_ml > 0
    assert list(tmp_path.iterdir()) == []  # fTetWild's own '__tracked_surface.stl' went to a scratch folder
    assert np.all(np.isin(np.arange(len(mesh.points_mm)), mesh.tets))  # no unused points


@pytest.mark.skipif(not Path("/proc/self/cwd").exists(), reason="reads the process's folder from /proc (Linux)")
def test_tetrahedralisation_never_moves_the_process_working_folder(tmp_path, monkeypatch):
    """fTetWild writes its scratch file into the working folder; only the meshing thread's may change.

    Before, the whole process (every thread's relative paths) was moved into a scratch folder for the call.
    """
    import pytetwild

    monkeypatch.chdir(tmp_path)
    forget_meshes()  # fTetWild runs, not a mesh an earlier test made of the same sphere
    seen = {}
    original = pytetwild.tetrahedralize

    def watched(*args, **kwargs):
        seen["thread"], seen["process"] = os.getcwd(), os.readlink("/proc/self/cwd")
        return original(*args, **kwargs)

    monkeypatch.setattr(pytetwild, "tetrahedralize", watched)
    mesh = tetrahedralise(*uv_sphere(10.0, 12, 6))
    assert mesh.volume_ml > 0
    assert seen["thread"] != str(tmp_path) and "rvparc-tetwild-" in seen["thread"]
    assert seen["process"] == str(tmp_path), "the process's working folder moved during the meshing"
    assert os.getcwd() == str(tmp_path) and list(tmp_path.iterdir()) == []


def test_tetrahedralisation_where_a_thread_cannot_have_its_own_folder(tmp_path, monkeypatch):
    """macOS, Windows and sandboxes that refuse ``unshare``: the folder is changed for the call and put back."""
    from rv_parcellation.core.parcellation import tetrahedralise as module

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(module, "_own_working_folder", lambda: False)
    forget_meshes()
    same = module.tetrahedralise(*uv_sphere(10.0, 12, 6))
    assert same.volume_ml > 0 and os.getcwd() == str(tmp_path) and list(tmp_path.iterdir()) == []


def test_a_surface_meshed_again_with_the_same_settings_gets_the_same_tetrahedra_without_ftetwild(monkeypatch):
    import pytetwild

    from rv_parcellation.core.errors import MeshingError
    from rv_parcellation.core.parcellation import tetrahedralise as module
    from rv_parcellation.core.parcellation.mesh_settings import MeshSettings

    forget_meshes()
    runs = []
    original = pytetwild.tetrahedralize
    monkeypatch.setattr(pytetwild, "tetrahedralize", lambda *a, **k: runs.append(1) or original(*a, **k))
    vertices, faces = uv_sphere(10.0, 12, 6)
    first = tetrahedralise(vertices, faces)
    again = tetrahedralise(vertices.copy(), faces.astype(np.int32))  # equal arrays, other objects and dtype
    assert len(runs) == 1
    assert np.array_equal(first.points_mm, again.points_mm) and np.array_equal(first.tets, again.tets)
    first.points_mm[:] = 0  # a caller's arrays are its own
    assert np.array_equal(tetrahedralise(vertices, faces).points_mm, again.points_mm) and len(runs) == 1
    tetrahedralise(vertices, faces, MeshSettings(optimize=True))  # other settings: fTetWild runs
    moved = vertices + [0.0, 0.0, 1e-9]  # another surface, however close
    tetrahedralise(moved, faces)
    assert len(runs) == 3
    forget_meshes()
    tetrahedralise(vertices, faces)
    assert len(runs) == 4
    monkeypatch.setattr(module._KeptMeshes, "COUNT", 2)  # the least recently used goes first
    tetrahedralise(moved, faces)  # kept: the sphere, moved
    tetrahedralise(vertices, faces)  # kept: moved, the sphere
    assert len(runs) == 5
    tetrahedralise(vertices * 2, faces)  # kept: the sphere, twice the sphere
    tetrahedralise(vertices, faces)
    assert len(runs) == 6
    tetrahedralise(moved, faces)
    assert len(runs) == 7
    flat = vertices * [1.0, 1.0, 0.0]  # refused every time: a failure is not kept
    for _ in range(2):
        with pytest.raises(MeshingError):
            tetrahedralise(flat, faces)
    assert len(runs) == 9


def test_bad_landmarks_and_mismatched_distances_are_refused(sphere):
    from rv_parcellation.core.landmarks import LandmarkError, Landmarks

    vertices, faces, landmarks, result = sphere
    empty = Landmarks(apex=np.array([], dtype=int), tricuspid=landmarks.tricuspid, pulmonary=landmarks.pulmonary)
    with pytest.raises(LandmarkError, match="apex"):
        parcellate(vertices, faces, empty)
    too_far = Landmarks(apex=np.array([len(vertices)]), tricuspid=landmarks.tricuspid, pulmonary=landmarks.pulmonary)
    with pytest.raises(LandmarkError, match=str(len(vertices))):
        parcellate(vertices, faces, too_far)
    with pytest.raises(ValueError, match="share the ED topology"):
        parcellate(*uv_sphere(30.0, 24, 12), distances=result.distances)


def test_open_or_inward_surfaces_are_refused_with_the_fix(sphere):
    from rv_parcellation.core.mesh.repair import SurfaceError

    vertices, faces, landmarks, _ = sphere
    with pytest.raises(SurfaceError, match=r"not a closed.*\(4 edges.*repair it first"):
        parcellate(vertices, faces[2:], landmarks)
    with pytest.raises(SurfaceError, match="oriented inward"):
        parcellate(vertices, faces[:, ::-1], landmarks)


def test_a_subdivided_copy_changes_regional_volumes_by_less_than_half_a_percent():
    from rv_parcellation.core.inputs.phantom import make_phantom, subdivide_midpoint

    phantom = make_phantom(resolution=24)
    fine = subdivide_midpoint(phantom.ed_vertices_mm, phantom.faces)  # same geometry, old vertices keep their index
    coarse_result = parcellate(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks)
    fine_result = parcellate(fine.vertices_mm, fine.faces, phantom.landmarks)
    assert len(fine.faces) == 4 * len(phantom.faces)
    np.testing.assert_allclose(volumes(fine_result), volumes(coarse_result), rtol=5e-3)
    # Exact geodesics on the same polyhedron: the old vertices' distances do not change.
    n = len(phantom.ed_vertices_mm)
    np.testing.assert_allclose(fine_result.distances.as_columns()[:n], coarse_result.distances.as_columns(), atol=1e-6)
