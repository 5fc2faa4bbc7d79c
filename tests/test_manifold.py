"""Region surfaces for display (core/mesh/manifold.py): closed, every edge on two faces, one fan per vertex,
no slivers, and still the region's volume.

The hard synthetic beat's ED frame (fan-capped valves, thin anisotropic triangles) gives region boundaries
with edges on four faces, pinched vertices and hundreds of slivers: Blender's region objects were made
from them.
"""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.inputs.phantom import hard_beat
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.mesh.manifold import SLIVER_AREA_FRACTION, clean_closed_surface, split_non_manifold
from rv_parcellation.core.mesh.topology import HalfEdges
from rv_parcellation.core.mesh.volume import enclosed_volume_ml, face_areas_mm2
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.single_frame import parcellate


def _defects(vertices_mm, faces) -> dict:
    half = HalfEdges(faces, len(vertices_mm))
    areas = face_areas_mm2(vertices_mm, faces)
    keys = np.sort(np.asarray(faces), axis=1)
    return {"edges not on two faces": int(np.count_nonzero(half.counts != 2)),
            "vertices with two fans": split_non_manifold(vertices_mm, faces).n_split_vertices,
            # two faces on the same vertices, turned opposite ways: Blender's Mesh.validate removed one of a
            # pair now and then, which left a hole (the region objects' test failed about one run in ten)
            "pillow faces": len(keys) - len(np.unique(keys, axis=0)),
            "slivers": int(np.count_nonzero(areas < SLIVER_AREA_FRACTION * np.median(areas)))}


@pytest.fixture(scope="module")
def hard_ed():
    frames, faces, _, _ = hard_beat(n_frames=3)
    prepared = prepare_surface(frames[0], faces, "auto")
    return parcellate(prepared.vertices_mm, prepared.faces, prepared.landmarks)


def test_the_hard_beats_region_surfaces_are_manifold_without_slivers_and_keep_their_volume(hard_ed):
    raw = {r: _defects(*hard_ed.region(r).boundary_surface()) for r in REGIONS}
    assert sum(d["slivers"] for d in raw.values()) > 100  # what the region objects were made of
    for region in REGIONS:
        vertices, faces = hard_ed.display_surface(region)
        defects = _defects(vertices, faces)
        assert defects["edges not on two faces"] == 0 and defects["vertices with two fans"] == 0, (region, defects)
        assert defects["pillow faces"] == 0, (region, defects)
        assert defects["slivers"] <= 0.002 * len(faces), (region, defects, raw[region])
        assert enclosed_volume_ml(vertices, faces) == pytest.approx(hard_ed.volumes_ml[region], rel=1e-3), region


def test_two_solids_touching_along_an_edge_or_at_a_vertex_are_split_into_sheets():
    tetra = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    base = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)
    along_edge = (np.vstack([base, [[-1, 0, 0], [0, -1, 0]]]),
                  np.vstack([tetra, [[0, 4, 1], [0, 1, 5], [0, 5, 4], [1, 4, 5]]]))
    mirrored = -base[[0, 2, 1, 3]]  # a copy through the origin, wound outward too, touching at vertex 0 only
    at_vertex = (np.vstack([base, mirrored[1:]]), np.vstack([tetra, np.where(tetra == 0, 0, tetra + 3)]))
    for (vertices, faces), copies in ((along_edge, 2), (at_vertex, 1)):
        assert _defects(vertices, faces)["vertices with two fans"] + _defects(vertices, faces)[
            "edges not on two faces"] > 0
        clean = clean_closed_surface(vertices, faces)
        assert clean.n_split_vertices == copies
        assert _defects(clean.vertices_mm, clean.faces) == {"edges not on two faces": 0, "pillow faces": 0,
                                                            "vertices with two fans": 0, "slivers": 0}
        assert enclosed_volume_ml(clean.vertices_mm, clean.faces) == pytest.approx(2 / 6 / 1000)


def test_a_sliver_is_removed_by_splitting_its_neighbour_and_the_surface_hardly_moves():
    # An octahedron whose face (0, 2, 4) is split at a point m a hair inside it, next to its edge 0-4:
    # the face (4, 0, m) is a sliver; the face across 0-4, (3, 0, 4), is split at m instead.
    vertices = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    faces = np.array([[2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    middle = 0.5 * (vertices[0] + vertices[4])
    m = middle + 1e-6 * (vertices[2] - middle)
    vertices = np.vstack([vertices, m])
    faces = np.vstack([faces, [[0, 2, 6], [2, 4, 6], [4, 0, 6]]])
    assert _defects(vertices, faces)["slivers"] == 1
    clean = clean_closed_surface(vertices, faces)
    assert clean.n_slivers == 1
    assert _defects(clean.vertices_mm, clean.faces) == {"edges not on two faces": 0, "pillow faces": 0,
                                                        "vertices with two fans": 0,
                                                        "slivers": 0}
    octahedron_ml = 4 / 3 / 1000
    assert enclosed_volume_ml(clean.vertices_mm, clean.faces) == pytest.approx(octahedron_ml, rel=1e-5)

