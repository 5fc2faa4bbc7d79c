"""Exactness of the region clipping (METHOD.md §4) on single tetrahedra and on a real volume mesh."""
import numpy as np
import pytest
from support.shapes import uv_sphere

from rv_parcellation.core.mesh.volume import enclosed_volume_ml, tetra_volumes_mm3
from rv_parcellation.core.parcellation.clipping import REGIONS, partition_volume, point_regions
from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh, tetrahedralise


def random_tet(rng):
    points = rng.normal(size=(4, 3)) * 10.0
    tets = np.array([[0, 1, 2, 3]])
    if tetra_volumes_mm3(points, tets)[0] < 0:
        tets = tets[:, [1, 0, 2, 3]]
    return points, tets


@pytest.mark.parametrize("seed", range(20))
def test_random_linear_fields_partition_one_tetrahedron_exactly(seed):
    rng = np.random.default_rng(seed)
    points, tets = random_tet(rng)
    fields = rng.normal(size=(4, 3))
    total_ml = tetra_volumes_mm3(points, tets).sum() / 1000
    parts = partition_volume(points, tets, fields)
    volumes = np.array([parts.volumes_ml()[r] for r in REGIONS])
    assert abs(volumes.sum() - total_ml) <= 1e-12 * total_ml
    assert np.all(tetra_volumes_mm3(parts.points_mm, parts.tets) >= -1e-12)
    # Monte Carlo: uniform points in the tetrahedron, labelled by the smallest field.
    weights = rng.dirichlet(np.ones(4), size=200_000)
    share = np.bincount(np.argmin(weights @ fields, axis=1), minlength=3) / len(weights)
    np.testing.assert_allclose(volumes / total_ml, share, atol=5e-3)
    # Every cut point lies on a bisector: two of its fields are tied.
    f = parts.fields[4:]
    gaps = np.abs(f[:, [0, 0, 1]] - f[:, [1, 2, 2]]).min(axis=1)
    assert np.all(gaps < 1e-12)


@pytest.mark.parametrize("winner", range(3))
def test_tetrahedron_inside_one_region_is_returned_whole(winner):
    rng = np.random.default_rng(winner)
    points, tets = random_tet(rng)
    fields = rng.uniform(1, 2, size=(4, 3))
    fields[:, winner] = rng.uniform(0, 0.9, size=4)
    parts = partition_volume(points, tets, fields)
    assert parts.tets.shape == (1, 4)
    assert sorted(parts.tets[0]) == [0, 1, 2, 3]
    assert parts.region.tolist() == [winner]
    assert len(parts.points_mm) == 4


def test_regions_of_a_volume_mesh_are_closed_and_their_surfaces_enclose_their_volumes():
    vertices, faces = uv_sphere(20.0, 24, 12)
    mesh = tetrahedralise(vertices, faces)
    p = mesh.points_mm
    fields = np.column_stack([np.linalg.norm(p - c, axis=1) for c in ([20, 0, 0], [-10, 17, 0], [0, 0, -20])])
    parts = partition_volume(p, mesh.tets, fields)
    volumes = parts.volumes_ml()
    assert abs(sum(volumes.values()) - mesh.volume_ml) <= 1e-12 * mesh.volume_ml
    for label, name in enumerate(REGIONS):
        region = VolumeMesh(parts.points_mm, parts.tets[parts.region == label])
        surface = region.boundary_faces()
        edges = np.sort(np.concatenate([surface[:, [0, 1]], surface[:, [1, 2]], surface[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2), f"{name}: the region surface is not closed (the cut is not conforming)"
        assert enclosed_volume_ml(parts.points_mm, surface) == pytest.approx(volumes[name], rel=1e-9)


def test_each_points_region_is_its_smallest_field_ties_to_the_first():
    """The per-point region that sorts whole tetrahedra from cut ones follows the partition's tie rule."""
    fields = np.array([[1, 2, 3], [2, 1, 3], [3, 2, 1], [1, 1, 2], [2, 1, 1], [1, 2, 1], [1, 1, 1], [5, 5, 4.0]])
    assert point_regions(fields).tolist() == [0, 1, 2, 0, 1, 0, 0, 2]


@pytest.mark.parametrize("apex_values", [[5.0, 5.0, 5.0, 5.0], [-1.0, 2.0, 0.5, 3.0]])
def test_fields_tied_over_a_whole_tetrahedron_go_to_the_first_region_once(apex_values):
    """u_t == u_p at all four vertices: that part belongs to the inlet only (ties go to the first region);
    a crossing third field still takes its share, and the regions add up to the tetrahedron."""
    rng = np.random.default_rng(3)
    points, tets = random_tet(rng)
    tied = rng.normal(size=4)
    fields = np.column_stack([tied, tied, apex_values])
    parts = partition_volume(points, tets, fields)
    volumes = parts.volumes_ml()
    total_ml = tetra_volumes_mm3(points, tets).sum() / 1000
    assert sum(volumes.values()) == pytest.approx(total_ml, rel=1e-12)
    assert volumes["outflow"] == 0.0
    weights = rng.dirichlet(np.ones(4), size=200_000)
    apical_share = np.mean((weights @ fields)[:, 2] < (weights @ fields)[:, 0])
    assert volumes["apical"] / total_ml == pytest.approx(apical_share, abs=5e-3)


def test_rounded_fields_with_many_ties_still_partition_a_mesh_exactly():
    vertices, faces = uv_sphere(20.0, 24, 12)
    mesh = tetrahedralise(vertices, faces)
    rng = np.random.default_rng(0)
    fields = np.round(rng.normal(size=(len(mesh.points_mm), 3)), 0)  # values -3..3: ties everywhere
    parts = partition_volume(mesh.points_mm, mesh.tets, fields)
    assert sum(parts.volumes_ml().values()) == pytest.approx(mesh.volume_ml, rel=1e-12)
    assert np.all(tetra_volumes_mm3(parts.points_mm, parts.tets) >= -1e-9)
