"""Harmonic extension (METHOD.md §3): P1 patch test, closest-point boundary values."""
import numpy as np
import pytest
from support.shapes import uv_sphere

from rv_parcellation.core.mesh.closest_points import closest_points, surface_values_at
from rv_parcellation.core.parcellation.harmonic import harmonic_extension
from rv_parcellation.core.parcellation.tetrahedralise import tetrahedralise


def test_linear_boundary_values_are_reproduced_inside_despite_flat_slivers():
    vertices, faces = uv_sphere(20.0, 24, 12)  # cospherical points: fTetWild leaves exactly flat tetrahedra
    mesh = tetrahedralise(vertices, faces)
    nodes = mesh.boundary_nodes()
    linear = np.array([[1.0, -2.0, 0.5], [0.3, 0.0, 2.0], [-1.0, 1.0, 1.0]])
    values = mesh.points_mm @ linear + [5.0, -1.0, 0.0]
    u = harmonic_extension(mesh, nodes, values[nodes])
    np.testing.assert_allclose(u, values, atol=1e-6 * np.abs(values).max())


def test_boundary_values_come_from_the_closest_surface_point_not_the_nearest_vertex():
    vertices, faces = uv_sphere(20.0, 24, 12)
    rng = np.random.default_rng(0)
    face = rng.integers(len(faces), size=50)
    weights = rng.dirichlet(np.ones(3), size=50)
    on_surface = np.einsum("qj,qji->qi", weights, vertices[faces[face]])
    normals = np.cross(*(vertices[faces[face, k]] - vertices[faces[face, 0]] for k in (1, 2)))
    query = on_surface + 1e-3 * normals / np.linalg.norm(normals, axis=1)[:, None]  # just off the surface
    cp = closest_points(query, vertices, faces)
    np.testing.assert_allclose(cp.distance_mm, 1e-3, rtol=1e-6)
    field = vertices @ [1.0, 2.0, 3.0]  # linear on the surface: interpolation is exact
    np.testing.assert_allclose(surface_values_at(query, vertices, faces, field[:, None])[:, 0],
                               on_surface @ [1.0, 2.0, 3.0], atol=1e-9)


def test_the_last_point_used_only_by_a_flat_tetrahedron_keeps_the_matrix_size():
    """fTetWild (unoptimised) can leave the highest-numbered point on flat slivers only; scikit-fem sized
    the matrix one short then (one run in about 400 failed with 'inconsistent shapes')."""
    from rv_parcellation.core.parcellation.harmonic import harmonic_extension, stiffness_matrix
    from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh

    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, 0.3, 0.0]], dtype=float)
    tets = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])  # the second is flat (point 4 in the plane z = 0)
    mesh = VolumeMesh(points, tets)
    K = stiffness_matrix(mesh)
    assert K.shape == (5, 5)
    np.testing.assert_allclose(K @ np.ones(5), 0.0, atol=1e-12)  # constants are harmonic
    assert K[4, 4] > 0  # held by the flat tetrahedron's stiff penalty
    u = harmonic_extension(mesh, np.array([0, 1, 2, 3]), np.array([[0.0], [1.0], [2.0], [3.0]]))
    # the flat tetrahedron's four values are those of one linear function: u = x + 2y on the face 0, 1, 2
    assert u[4, 0] == pytest.approx(0.3 + 2 * 0.3, rel=1e-6)


def test_closest_points_are_exact_on_a_surface_with_long_fan_triangles():
    """Fan-capped valves put 15 mm triangles beside 2 mm ones: the radius classes must stay exact."""
    from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.mesh.closest_points import _closest_on_triangles

    surface = prepare_surface(*open_two_patch_export(make_phantom()), "auto")
    v, f = surface.vertices_mm, surface.faces
    rng = np.random.default_rng(0)
    queries = v[rng.integers(0, len(v), 400)] + rng.normal(scale=3.0, size=(400, 3))
    found = closest_points(queries, v, f)
    tri = v[f]
    w = _closest_on_triangles(queries[:, None, :], tri[None, :, 0], tri[None, :, 1], tri[None, :, 2])
    brute = np.linalg.norm(np.einsum("qmj,mji->qmi", w, tri) - queries[:, None, :], axis=2).min(axis=1)
    np.testing.assert_allclose(found.distance_mm, brute, rtol=0, atol=1e-12)
    points = np.einsum("qj,qji->qi", found.barycentric, tri[found.face])
    np.testing.assert_allclose(np.linalg.norm(points - queries, axis=1), found.distance_mm, atol=1e-12)


def test_p1_stiffness_equals_scikit_fems_on_a_real_mesh():
    """scikit-fem, an independent finite-element library, is the reference for our own assembly."""
    from skfem import Basis, ElementTetP1, MeshTet
    from skfem.models.poisson import laplace

    from rv_parcellation.core.parcellation.harmonic import P1Stiffness
    from rv_parcellation.core.parcellation.tetrahedralise import MeshSettings

    vertices, faces = uv_sphere(20.0, 24, 12)
    mesh = tetrahedralise(vertices, faces, MeshSettings(optimize=True))  # no flat tetrahedra
    ours = P1Stiffness(mesh.tets, len(mesh.points_mm)).matrix(mesh.points_mm)
    theirs = laplace.assemble(Basis(MeshTet(mesh.points_mm.T.copy(), mesh.tets.T.copy()), ElementTetP1())).tocsr()
    scale = abs(theirs).max()
    assert abs(ours - theirs).max() <= 1e-8 * scale  # the 1e-10 graph Laplacian (x degree) is the only difference
    moved = mesh.points_mm * [1.1, 0.9, 1.0]  # the same connectivity on other points: the structure is reused
    theirs = laplace.assemble(Basis(MeshTet(moved.T.copy(), mesh.tets.T.copy()), ElementTetP1())).tocsr()
    assert abs(P1Stiffness(mesh.tets, len(moved)).matrix(moved) - theirs).max() <= 1e-8 * scale
