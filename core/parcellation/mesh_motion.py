"""One volume mesh for a whole sequence: the ED tetrahedra carried to every frame (METHOD.md §5).

Frames of a tracked sequence share the ED surface's vertices and faces. The ED volume mesh is tied to
the ED surface once: each of its boundary points to the closest point of the ED surface (a face and
barycentric weights). On another frame a boundary point goes to the same weights on the same face, and
the interior points follow the boundary by a harmonic extension of the displacement (the ED mesh's P1
Laplacian, factorised once for all frames). Where that would turn tetrahedra inside out, the interior
points near them are moved to turn them back (:mod:`.untangling`); a frame on which the tetrahedra that
stay inverted (those with all four points on the surface, and some one ring of free points cannot turn
back) hold too much of the cavity is reported, so that the caller meshes it afresh.

The carried mesh keeps each boundary point on the frame's surface where the ED point was on the ED
surface, so the surface distances carried by correspondence give the same boundary values on every
frame (the ED fields at the boundary points, :meth:`.cycle._Beat.boundary_values`).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..mesh.closest_points import closest_points
from ..mesh.volume import tetra_volumes_mm3
from .harmonic import factorise_spd, stiffness_matrix
from .tetrahedralise import TetRefinement, VolumeMesh, refinement_of
from .untangling import untangle

__all__ = ["MeshAnchors", "MovedMesh", "CarriedMesh", "anchor_volume_mesh", "move_volume_mesh", "carry_mesh"]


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
    ed_volumes_mm3 : (t,) float64 array
        The tetrahedra's ED volumes (mm³), against which folds are counted.
    ed_vertices_mm : (n, 3) float64 array
        The ED surface the mesh was tied to (mm).
    faces : (m, 3) int64 array
        Its triangles.
    """

    mesh: VolumeMesh
    boundary_nodes: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    interior_nodes: np.ndarray
    ed_volumes_mm3: np.ndarray
    _solve: object
    _coupling: object
    ed_vertices_mm: np.ndarray | None = None
    faces: np.ndarray | None = None

    def on_surface(self, vertex_values: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Per-vertex values (n, c) of the surface, interpolated at the anchors: (b, c)."""
        return _interpolated(vertex_values, faces, self.face, self.barycentric)

    def __getstate__(self) -> dict:
        """Pickled without the factorisation (SuperLU's does not pickle): it is made again when unpickled,
        so that a beat's frames can be carried in another process (:mod:`.cycle`)."""
        return {k: v for k, v in self.__dict__.items() if k != "_solve"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_solve", _interior_solve(stiffness_matrix(self.mesh), self.interior_nodes))


def _interior_solve(stiffness, interior: np.ndarray):
    """The solve of a stiffness matrix's block on the interior points (None without interior points)."""
    return factorise_spd(stiffness[interior][:, interior]).solve if len(interior) else None


def _interpolated(vertex_values: np.ndarray, faces: np.ndarray, face: np.ndarray, barycentric: np.ndarray):
    """Per-vertex values (n, c) at points given by a face (b,) and barycentric weights (b, 3): (b, c)."""
    corners = np.asarray(vertex_values, dtype=np.float64)[np.asarray(faces)[face]]  # (b, 3, c)
    return np.einsum("bj,bjc->bc", barycentric, corners)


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

    @property
    def inverted_volume_ml(self) -> float:
        """The inverted tetrahedra's volume (ml): what they can move a region by, at most twice over."""
        return self.inverted_volume_fraction * self.mesh.volume_ml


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
    return MeshAnchors(mesh, nodes, anchors.face, anchors.barycentric, interior,
                       tetra_volumes_mm3(mesh.points_mm, mesh.tets), _interior_solve(K, interior),
                       K[interior][:, nodes].tocsr(),
                       np.asarray(ed_vertices_mm, dtype=np.float64), np.asarray(faces, dtype=np.int64))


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
    return _folds(anchors.mesh.with_points(points), anchors.ed_volumes_mm3)


@dataclass(frozen=True)
class SurfaceAnchors:
    """Points tied to the ED surface: each on one face, at fixed barycentric weights.

    Attributes
    ----------
    nodes : (b,) int64 array
        The points (indices into a volume mesh's points).
    face : (b,) int64 array
        The surface face each lies on.
    barycentric : (b, 3) float64 array
        Its weights on that face.
    """

    nodes: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray

    def positions(self, frame_vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Where the points are on a frame's surface (b, 3), in mm."""
        return _interpolated(frame_vertices_mm, faces, self.face, self.barycentric)


@dataclass(frozen=True)
class CarriedMesh:
    """A coarse ED volume mesh anchored to the ED surface, with refinements replayed after each move.

    The coarse mesh is moved to a frame (:func:`move_volume_mesh`) and refined there by the same fixed
    splits on every frame (:class:`.tetrahedralise.TetRefinement`), so the refined mesh keeps one topology over
    the beat. The new boundary points of each refinement are put on the frame's surface (each at the
    place of the ED surface it was closest to), so the refined boundary converges to the surface; the
    interior midpoints stay at their edges' midpoints. Each level is untangled where it folds
    (:mod:`.untangling`), and the untangled points are kept per frame: a beat moves its frames twice, once
    to choose its ED mesh and once to parcellate them (:mod:`.cycle`). ``levels(...)[L]`` is the mesh
    refined L times; two successive levels give the discretisation estimate of :mod:`.cycle`.

    Attributes
    ----------
    anchors : MeshAnchors
        The coarse mesh tied to the ED surface.
    refinements : tuple of TetRefinement
        The splits, coarsest first.
    surface_anchors : tuple of SurfaceAnchors
        For each refinement, its new boundary points tied to the ED surface.
    """

    anchors: MeshAnchors
    refinements: tuple[TetRefinement, ...] = ()
    surface_anchors: tuple[SurfaceAnchors, ...] = ()
    _untangled: dict = field(default_factory=dict, repr=False, compare=False)

    def levels(self, frame_vertices_mm: np.ndarray, faces: np.ndarray) -> tuple[MovedMesh, list[VolumeMesh]]:
        """The mesh and its refinements (coarsest first) on a frame, and how the finest one folds.

        Parameters
        ----------
        frame_vertices_mm : (n, 3) float array
            The frame's vertices (mm), in correspondence with the ED surface.
        faces : (m, 3) int array
            The shared triangles.

        Returns
        -------
        (MovedMesh, list of VolumeMesh)
            The finest level with its inverted tetrahedra counted (against its ED shape), and every level.
        """
        moved = move_volume_mesh(self.anchors, frame_vertices_mm, faces)
        meshes, finest_mm3 = self._refined(moved.mesh, frame_vertices_mm, faces, untangled=True)
        if meshes[-1] is moved.mesh:  # no refinement, nothing untangled: its folds are counted
            return moved, meshes
        return _folds(meshes[-1], self._ed_volumes_mm3(len(meshes) - 1), finest_mm3), meshes

    def _refined(self, coarse: VolumeMesh, frame_vertices_mm, faces,
                 untangled: bool) -> tuple[list[VolumeMesh], np.ndarray | None]:
        """``coarse`` and its refinements on a frame, the new boundary points put on its surface; each level
        :func:`.untangling.untangle`-d where it folds (before the next is made of it) when ``untangled``.
        With them the finest level's tetrahedron volumes (mm³) where they were worked out on its points
        (the untangling's check, not made again for its folds), else None."""
        frame = hashlib.blake2b(np.ascontiguousarray(frame_vertices_mm, dtype=np.float64)).hexdigest()
        meshes, volumes_mm3 = [coarse], None
        if untangled:
            meshes[0], volumes_mm3 = self._untangled_level(coarse, frame, 0)
        for level, (refinement, tied) in enumerate(zip(self.refinements, self.surface_anchors), start=1):
            mesh = refinement.apply(meshes[-1].points_mm)
            mesh.points_mm[tied.nodes] = tied.positions(frame_vertices_mm, faces)
            mesh, volumes_mm3 = self._untangled_level(mesh, frame, level) if untangled else (mesh, None)
            meshes.append(mesh)
        return meshes, volumes_mm3

    def _untangled_level(self, mesh: VolumeMesh, frame: str, level: int) -> tuple[VolumeMesh, np.ndarray | None]:
        """``mesh``, refinement ``level`` on the frame hashed ``frame``, untangled (once per frame and level),
        and its tetrahedron volumes (mm³) when ``mesh`` comes back as it is (None otherwise)."""
        if (frame, level) in self._untangled:  # a copy: the caller may move the points it gets
            return mesh.with_points(self._untangled[frame, level].copy()), None
        volumes_mm3 = tetra_volumes_mm3(mesh.points_mm, mesh.tets) if np.isfinite(mesh.points_mm).all() else None
        untangled = untangle(mesh, self._ed_volumes_mm3(level), volumes_mm3)
        if untangled is mesh:
            return mesh, volumes_mm3
        self._untangled[frame, level] = untangled.points_mm.copy()
        return untangled, None

    def _at_ed(self) -> list[VolumeMesh]:
        """Every level on the ED surface."""
        ed, faces = self.anchors.ed_vertices_mm, self.anchors.faces
        return self._refined(move_volume_mesh(self.anchors, ed, faces).mesh, ed, faces, untangled=False)[0]

    def _ed_volumes_mm3(self, level: int) -> np.ndarray:
        """The tetrahedron volumes of refinement ``level`` (0: the coarse mesh) on the ED surface (mm³),
        worked out once."""
        if level == 0:
            return self.anchors.ed_volumes_mm3
        cache = self.refinements[level - 1].cache
        if cache.ed_volumes_mm3 is None:
            mesh = self._at_ed()[level]
            cache.ed_volumes_mm3 = tetra_volumes_mm3(mesh.points_mm, mesh.tets)
        return cache.ed_volumes_mm3

    def refined_once_more(self) -> "CarriedMesh":
        """The same, with one more uniform refinement (chosen on the ED positions)."""
        ed, faces = self.anchors.ed_vertices_mm, self.anchors.faces
        meshes = self._at_ed()
        refinement = refinement_of(meshes[-1])
        refined = refinement.apply(meshes[-1].points_mm)
        new = np.arange(len(meshes[-1].points_mm), len(refined.points_mm))
        boundary = np.intersect1d(refined.boundary_nodes(), new)
        closest = closest_points(refined.points_mm[boundary], ed, faces)
        tied = SurfaceAnchors(boundary, closest.face, closest.barycentric)
        # its coarser levels are this mesh's, so the untangled points kept for them still hold
        return CarriedMesh(self.anchors, self.refinements + (refinement,), self.surface_anchors + (tied,),
                           dict(self._untangled))

    @property
    def finest_tetrahedra(self) -> int:
        """Tetrahedra of the finest level."""
        return len(self.anchors.mesh.tets) * 8 ** len(self.refinements)


def _folds(mesh: VolumeMesh, ed_volumes_mm3: np.ndarray, volumes_mm3: np.ndarray | None = None) -> MovedMesh:
    """``mesh`` with its tetrahedra that turned over against their ED volumes counted (``volumes_mm3``: its
    tetrahedron volumes, where already worked out)."""
    edge = np.linalg.norm(mesh.points_mm[mesh.tets[:, 1]] - mesh.points_mm[mesh.tets[:, 0]], axis=1).mean()
    solid = ed_volumes_mm3 > 1e-9 * edge**3
    moved = tetra_volumes_mm3(mesh.points_mm, mesh.tets[solid]) if volumes_mm3 is None else volumes_mm3[solid]
    ratio = moved / ed_volumes_mm3[solid]
    inverted = ratio <= 0
    fraction = max(0.0, float(-moved[inverted].sum() / max(moved.sum(), 1e-300)))  # not -0.0 (printed '-0')
    return MovedMesh(mesh, int(np.count_nonzero(inverted)), float(ratio.min(initial=np.inf)), fraction)


def carry_mesh(mesh: VolumeMesh, ed_vertices_mm: np.ndarray, faces: np.ndarray, refinements: int = 1) -> CarriedMesh:
    """Anchor a coarse ED volume mesh to the ED surface and fix ``refinements`` uniform refinements.

    Parameters
    ----------
    mesh : VolumeMesh
        Coarse tetrahedra of the ED cavity (mm).
    ed_vertices_mm : (n, 3) float array
        The ED surface (mm).
    faces : (m, 3) int array
        Its triangles, shared by every frame.
    refinements : int
        How many times the moved mesh is split uniformly (each time 8x the tetrahedra).

    Returns
    -------
    CarriedMesh
    """
    carried = CarriedMesh(anchor_volume_mesh(mesh, ed_vertices_mm, faces))
    for _ in range(refinements):
        carried = carried.refined_once_more()
    return carried
