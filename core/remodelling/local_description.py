"""The local description of a surface (paper §2.4; METHOD.md §8): what remodelling edits and rebuilds from.

Per face t, the in-triangle coordinates a_t,i of its three corners in the face's own frame: corner 0 at the
origin, edge 0 (corner 0 to corner 1) along x, the triangle in the xy-plane, counter-clockwise seen from
outside (y > 0 for corner 2); they follow from the three edge lengths alone. Per interior edge, shared by
faces i and j: the dihedral angle ψ_ij, the angles θ_i, θ_j of the shared edge in each face's frame, and
the rotation R_ij = φ_z(θ_j) φ_x(ψ_ij) φ_z(−θ_i) that takes the frame of face j to the frame of face i:
f_i = f_j R_ij for the frames f_t = [e1, e2, n] (3 x 3, columns) of the surface described. Written this
way the paper's φ_z(θ′) φ_x(ψ) φ_z(θ) has θ′ = θ_j and θ = −θ_i; the sign convention is ours (the paper
does not fix one), checked by the round trip f_i = f_j R_ij.

A remodelled description changes the in-triangle coordinates (a_t,i − a_t,0 → (I + ε_t)(a_t,i − a_t,0))
and keeps every ψ; the angles θ are then read off the new coordinates (:func:`with_strain`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import SurfaceError
from ..mesh.topology import HalfEdges

__all__ = ["LocalDescription", "describe", "face_frames", "edge_rotations", "with_strain", "rotation_x",
           "rotation_z"]


@dataclass(frozen=True)
class LocalDescription:
    """A surface's intrinsic description (m faces, E interior edges).

    Attributes
    ----------
    faces : (m, 3) int64 array
        The triangles described.
    coords_mm : (m, 3, 2) float64 array
        a_t,i: corner i of face t in the face's frame (mm); corner 0 at the origin.
    edge_faces : (E, 2) int64 array
        Faces (i, j) on either side of each interior edge; face i holds the edge in the order of
        ``edge_corners[:, 0]``.
    edge_corners : (E, 2, 2) int64 array
        For each edge, the corner positions (0-2) of its two vertices in face i (row 0) and in face j
        (row 1), in the same vertex order (the edge's first vertex, then its second).
    dihedral_rad : (E,) float64 array
        ψ: the signed angle about the shared edge from face j's normal to face i's normal (rad).
    rotation : (E, 3, 3) float64 array
        R_ij = φ_z(θ_j) φ_x(ψ) φ_z(−θ_i).
    face_weight : (m,) float64 array or None
        Weights of each face's terms in the reconstruction energy (its edge terms, and the frame terms of
        its edges, by the larger of the two faces'); None: all 1, the paper's energy.
    """

    faces: np.ndarray
    coords_mm: np.ndarray
    edge_faces: np.ndarray
    edge_corners: np.ndarray
    dihedral_rad: np.ndarray
    rotation: np.ndarray
    face_weight: np.ndarray | None = None

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(m,) face and (E,) edge weights of the energy's terms."""
        w = np.ones(len(self.faces)) if self.face_weight is None else np.asarray(self.face_weight, dtype=np.float64)
        return w, np.maximum(w[self.edge_faces[:, 0]], w[self.edge_faces[:, 1]])


def rotation_z(angle_rad: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about z by ``angle_rad`` (k,)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    r = np.zeros((len(c), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def rotation_x(angle_rad: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about x by ``angle_rad`` (k,)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    r = np.zeros((len(c), 3, 3))
    r[:, 0, 0], r[:, 1, 1], r[:, 1, 2], r[:, 2, 1], r[:, 2, 2] = 1.0, c, -s, s, c
    return r


def face_frames(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3, 3) frames f_t = [e1, e2, n] (columns): e1 along edge 0, n the unit normal, e2 = n × e1.

    Raises
    ------
    SurfaceError
        A face of zero area (its frame is undefined).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    edge = v[f[:, 1]] - v[f[:, 0]]
    normal = np.cross(edge, v[f[:, 2]] - v[f[:, 0]])
    length, twice_area = np.linalg.norm(edge, axis=1), np.linalg.norm(normal, axis=1)
    bad = ~(twice_area > 1e-12 * np.maximum(length, 1e-300) ** 2)
    if bad.any():
        raise SurfaceError(f"{int(bad.sum())} faces have (almost) zero area, e.g. face {int(np.flatnonzero(bad)[0])}: "
                           "a surface to remodel needs every triangle proper (repair it, or remesh)")
    e1 = edge / length[:, None]
    n = normal / twice_area[:, None]
    return np.stack([e1, np.cross(n, e1), n], axis=2)


def _shared_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(E, 2) faces and (E, 2, 2) corner positions of every edge of a closed manifold surface, or None when
    an edge is not shared by exactly two faces."""
    edges = HalfEdges(faces)
    if len(edges.counts) == 0 or (edges.counts != 2).any():
        return None
    order = np.argsort(edges.edge, kind="stable").reshape(-1, 2)  # the two half-edges of each edge
    first, second = order[:, 0], order[:, 1]
    face_i, corner_i = first // 3, first % 3
    face_j, corner_j = second // 3, second % 3
    # half-edge h runs from corner h % 3 to the next corner; in a consistently oriented surface its twin
    # runs the other way, so the edge's first vertex is the twin's head
    corners = np.stack([np.stack([corner_i, (corner_i + 1) % 3], axis=1),
                        np.stack([(corner_j + 1) % 3, corner_j], axis=1)], axis=1)
    return np.stack([face_i, face_j], axis=1), corners


def _edge_angles(coords: np.ndarray, faces_of_edge: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(E,) angle of the edge (first vertex to second) in the frame of each given face."""
    a = coords[faces_of_edge, corners[:, 1]] - coords[faces_of_edge, corners[:, 0]]
    return np.arctan2(a[:, 1], a[:, 0])


def edge_rotations(coords_mm: np.ndarray, edge_faces: np.ndarray, edge_corners: np.ndarray,
                   dihedral_rad: np.ndarray) -> np.ndarray:
    """(E, 3, 3) R_ij = φ_z(θ_j) φ_x(ψ) φ_z(−θ_i) from in-triangle coordinates and dihedral angles."""
    theta_i = _edge_angles(coords_mm, edge_faces[:, 0], edge_corners[:, 0])
    theta_j = _edge_angles(coords_mm, edge_faces[:, 1], edge_corners[:, 1])
    return rotation_z(theta_j) @ rotation_x(dihedral_rad) @ rotation_z(-theta_i)


def describe(vertices_mm: np.ndarray, faces: np.ndarray) -> LocalDescription:
    """The local description of a closed, oriented surface (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, consistently oriented, every edge shared by two faces.

    Returns
    -------
    LocalDescription

    Raises
    ------
    SurfaceError
        Zero-area faces, or edges not shared by exactly two faces.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> d = describe(p.ed_vertices_mm, p.faces)
    >>> d.coords_mm.shape[0] == len(p.faces)
    True
    >>> twice = describe(2 * p.ed_vertices_mm, p.faces)        # lengths scale, angles do not
    >>> bool(np.allclose(twice.coords_mm, 2 * d.coords_mm) and np.allclose(twice.dihedral_rad, d.dihedral_rad))
    True
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    frames = face_frames(v, f)
    # a_t,i = f_tᵀ (x_i − x_0): exact in-plane coordinates (z = 0 to rounding)
    local = np.einsum("mki,mjk->mji", frames, v[f] - v[f[:, :1]])
    coords = local[:, :, :2].copy()
    coords[:, 0] = 0.0
    coords[:, 1, 1] = 0.0
    shared = _shared_edges(f)
    if shared is None:
        raise SurfaceError("the surface has open or non-manifold edges: remodelling needs a closed surface "
                           "(cap the valves first, e.g. with prepare_surface)")
    edge_faces, corners = shared
    if (f[edge_faces[:, 0], corners[:, 0, 0]] != f[edge_faces[:, 1], corners[:, 1, 0]]).any():
        raise SurfaceError("the faces are not consistently oriented: repair the surface first (prepare_surface)")
    ni, nj = frames[edge_faces[:, 0], :, 2], frames[edge_faces[:, 1], :, 2]
    edge = v[f[edge_faces[:, 0], corners[:, 0, 1]]] - v[f[edge_faces[:, 0], corners[:, 0, 0]]]
    edge /= np.linalg.norm(edge, axis=1, keepdims=True)
    psi = np.arctan2(np.einsum("ij,ij->i", edge, np.cross(nj, ni)), np.einsum("ij,ij->i", nj, ni))
    return LocalDescription(f, coords, edge_faces, corners, psi, edge_rotations(coords, edge_faces, corners, psi))


def with_strain(description: LocalDescription, strain_local: np.ndarray) -> LocalDescription:
    """The description after the in-plane strain ε_t: a_t,i − a_t,0 → (I + ε_t)(a_t,i − a_t,0), ψ kept.

    Parameters
    ----------
    description : LocalDescription
        The reference description.
    strain_local : (m, 2, 2) float array
        ε_t in each face's own frame (x along edge 0), dimensionless.

    Returns
    -------
    LocalDescription
        New coordinates and rotations (the θ read off the new coordinates).
    """
    stretch = np.eye(2) + np.asarray(strain_local, dtype=np.float64)
    coords = np.einsum("mab,mib->mia", stretch, description.coords_mm)
    return replace(description, coords_mm=coords,
                   rotation=edge_rotations(coords, description.edge_faces, description.edge_corners,
                                           description.dihedral_rad))
