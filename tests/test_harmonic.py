"""Harmonic extension (METHOD.md §3): P1 patch test, closest-point boundary values."""
import numpy as np
import pytest
from rv_parcellation.core.harmonic import closest_points, harmonic_extension, surface_values_at
from rv_parcellation.core.tetrahedralise import tetrahedralise
from shapes import uv_sphere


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
    """fTetWild (unoptimised) can leave the highest-numbered point on flat slivers only; scikit-fem would
    then size the matrix one short (one run in about 400 failed with 'inconsistent shapes')."""
    from rv_parcellation.core.harmonic import harmonic_extension, stiffness_matrix
    from rv_parcellation.core.tetrahedralise import VolumeMesh

    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, 0.3, 0.0]], dtype=float)
    tets = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])  # the second is flat (point 4 in the plane z = 0)
    mesh = VolumeMesh(points, tets)
    K = stiffness_matrix(mesh)
    assert K.shape == (5, 5)
    np.testing.assert_allclose(K @ np.ones(5), 0.0, atol=1e-12)  # constants are harmonic
    assert K[4, 4] > 0  # attached by the tiny graph Laplacian
    u = harmonic_extension(mesh, np.array([0, 1, 2, 3]), np.array([[0.0], [1.0], [2.0], [3.0]]))
    assert u[4, 0] == pytest.approx(np.mean([0.0, 2.0, 1.0]), rel=1e-6)  # the mean of its neighbours 0, 2, 1
