"""One volume mesh for a whole sequence: the ED tetrahedra carried to every frame (METHOD.md §5).

Frames of a tracked sequence share the ED surface's vertices and faces. The ED volume mesh is tied to
the ED surface once: each of its boundary points to the closest point of the ED surface (a face and
barycentric weights). On another frame a boundary point goes to the same weights on the same face, and
the interior points follow the boundary by a harmonic extension of the displacement (the ED mesh's P1
Laplacian, factorised once for all frames). A frame on which any tetrahedron would turn inside out is
reported, so that the caller meshes it afresh.

The carried mesh keeps each boundary point on the frame's surface where the ED point was on the ED
surface, so the surface distances carried by correspondence give the same boundary values on every
frame (:attr:`MeshAnchors.boundary_values`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .harmonic import closest_points, factorise_spd, stiffness_matrix
from .tetrahedralise import VolumeMesh
from .volume import tetra_volumes_mm3

__all__ = ["MeshAnchors", "MovedMesh", "anchor_volume_mesh", "move_volume_mesh"]


@dataclass(frozen=True)
class MeshAnchors:
    """An ED volume mesh tied to the ED surface, ready to be moved to other frames.

    Attributes
    ----------
    mesh : VolumeMesh
        The ED volume mesh (mm).
    boundary_nodes : (b,) int64 array
        Its boundary points.
    face : (b,) int64 array
        The ED surface face each boundary point is closest to.
    barycentric : (b, 3) float64 array
        The weights of that closest point on its face.
    interior_nodes : (i,) int64 array
        The other points.
    solid : (t,) bool array
        Tetrahedra with a volume on ED (flat slivers are not checked for inversion).
    solid_volume_mm3 : (s,) float64 array
        Their ED volumes (mm³).
    """

    mesh: VolumeMesh
    boundary_nodes: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    interior_nodes: np.ndarray
    solid: np.ndarray
    solid_volume_mm3: np.ndarray
    _solve: object
    _coupling: object

    def on_surface(self, vertex_values: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Per-vertex values (n, c) of the surface, interpolated at the anchors: (b, c)."""
        corners = np.asarray(vertex_values, dtype=np.float64)[np.asarray(faces)[self.face]]  # (b, 3, c)
        return np.einsum("bj,bjc->bc", self.barycentric, corners)


@dataclass(frozen=True)
class MovedMesh:
    """The ED volume mesh moved to a frame.

    Attributes
    ----------
    mesh : VolumeMesh
        Same tetrahedra, points moved (mm).
    n_inverted : int
        Tetrahedra that turned inside out (or flat): the mesh is not usable for this frame when > 0.
    min_volume_ratio : float
        Smallest (moved volume / ED volume) over the tetrahedra with a volume on ED.
    inverted_volume_fraction : float
        The inverted tetrahedra's volume over the mesh's: what they can change a region by, at most twice.
    """

    mesh: VolumeMesh
    n_inverted: int
    min_volume_ratio: float
    inverted_volume_fraction: float = 0.0


def anchor_volume_mesh(mesh: VolumeMesh, ed_vertices_mm: np.ndarray, faces: np.ndarray) -> MeshAnchors:
    """Tie a volume mesh of the ED surface to that surface (see the module docstring).

    Parameters
    ----------
    mesh : VolumeMesh
        Tetrahedra of the ED cavity.
    ed_vertices_mm : (n, 3) float array
        The ED surface (mm).
    faces : (m, 3) int array
        Its triangles, shared by every frame.

    Returns
    -------
    MeshAnchors
    """
    nodes = mesh.boundary_nodes()
    anchors = closest_points(mesh.points_mm[nodes], ed_vertices_mm, faces)
    interior = np.setdiff1d(np.arange(len(mesh.points_mm)), nodes)
    K = stiffness_matrix(mesh)
    solve = factorise_spd(K[interior][:, interior]).solve if len(interior) else None
    edge = np.linalg.norm(mesh.points_mm[mesh.tets[:, 1]] - mesh.points_mm[mesh.tets[:, 0]], axis=1).mean()
    volume = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
    solid = volume > 1e-9 * edge**3
    return MeshAnchors(mesh, nodes, anchors.face, anchors.barycentric, interior, solid, volume[solid], solve,
                       K[interior][:, nodes].tocsr())


def move_volume_mesh(anchors: MeshAnchors, frame_vertices_mm: np.ndarray, faces: np.ndarray) -> MovedMesh:
    """The anchored ED mesh moved to a frame in vertex correspondence with the ED surface.

    Parameters
    ----------
    anchors : MeshAnchors
        From :func:`anchor_volume_mesh` on the ED surface.
    frame_vertices_mm : (n, 3) float array
        The frame's vertices (mm), same numbering and faces as ED.
    faces : (m, 3) int array
        The shared triangles.

    Returns
    -------
    MovedMesh
        The moved mesh and how many tetrahedra it inverts.
    """
    ed = anchors.mesh.points_mm
    points = ed.copy()
    points[anchors.boundary_nodes] = anchors.on_surface(frame_vertices_mm, faces)
    if anchors._solve is not None:
        displacement = points[anchors.boundary_nodes] - ed[anchors.boundary_nodes]
        points[anchors.interior_nodes] += anchors._solve(-(anchors._coupling @ displacement))
    mesh = anchors.mesh.with_points(points)
    solid = anchors.solid
    moved = tetra_volumes_mm3(points, mesh.tets[solid])
    ratio = moved / anchors.solid_volume_mm3
    inverted = ratio <= 0
    fraction = float(-moved[inverted].sum() / max(moved.sum(), 1e-300))
    return MovedMesh(mesh, int(np.count_nonzero(inverted)), float(ratio.min(initial=np.inf)), fraction)
