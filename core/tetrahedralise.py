"""Step 2 (paper §2.1): tetrahedral mesh of the cavity enclosed by the surface (fTetWild)."""
from __future__ import annotations

import os
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .errors import MeshingError, quoted
from .topology import compact, row_keys
from .volume import MM3_PER_ML, tetra_volumes_mm3


@dataclass(frozen=True)
class VolumeMesh:
    """Tetrahedral mesh of a cavity.

    Attributes
    ----------
    points_mm : (k, 3) float64 array
        Points (mm).
    tets : (t, 4) int64 array
        0-based point indices of each tetrahedron, positively oriented (see
        :func:`.volume.tetra_volumes_mm3`).
    """

    points_mm: np.ndarray
    tets: np.ndarray

    @property
    def volume_ml(self) -> float:
        """Volume of the mesh (ml): the sum of its tetrahedra's signed volumes."""
        return float(tetra_volumes_mm3(self.points_mm, self.tets).sum() / MM3_PER_ML)

    def boundary_faces(self) -> np.ndarray:
        """Triangles that belong to one tetrahedron only, oriented outward.

        Returns
        -------
        (f, 3) int64 array
            0-based point indices of the boundary triangles, normals pointing out of the mesh.
        """
        t = self.tets
        # Faces opposite each vertex, ordered so that their normals point away from that vertex.
        faces = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 3, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 1]]])
        _, inverse, counts = np.unique(row_keys(np.sort(faces, axis=1)), return_inverse=True, return_counts=True)
        return faces[counts[inverse.reshape(-1)] == 1]

    def boundary_nodes(self) -> np.ndarray:
        """Indices of the points on the boundary surface.

        Returns
        -------
        (b,) int64 array
            Sorted, distinct 0-based point indices used by :meth:`boundary_faces`.
        """
        return np.unique(self.boundary_faces())

    def transformed(self, matrix: np.ndarray, offset_mm=(0.0, 0.0, 0.0)) -> "VolumeMesh":
        """This mesh with points x -> matrix @ x + offset (orientation kept positive).

        Parameters
        ----------
        matrix : (3, 3) float array
            Linear part; when its determinant is not positive (a reflection) two vertices of every
            tetrahedron are swapped.
        offset_mm : (3,) float array
            Translation (mm).

        Returns
        -------
        VolumeMesh
            Points (k, 3) float64 (mm) and tetrahedra (t, 4), in the same numbering.
        """
        points = self.points_mm @ np.asarray(matrix, dtype=np.float64).T + np.asarray(offset_mm)
        tets = self.tets if np.linalg.det(matrix) > 0 else self.tets[:, [1, 0, 2, 3]]
        return VolumeMesh(points, tets)


_CWD_LOCK = threading.Lock()


@contextmanager
def _in_scratch_folder():
    """Run in a temporary working folder: fTetWild writes '__tracked_surface.stl' into the current one."""
    with _CWD_LOCK, tempfile.TemporaryDirectory(prefix="rvparc-tetwild-") as scratch:
        previous = os.getcwd()
        os.chdir(scratch)
        try:
            yield
        finally:
            os.chdir(previous)


def tetrahedralise(
    vertices_mm: np.ndarray,
    faces: np.ndarray,
    edge_length_fraction: float = 0.05,
    envelope_fraction: float = 1e-3,
    optimize: bool = False,
) -> VolumeMesh:
    """fTetWild tetrahedra of the volume enclosed by a closed surface.

    fTetWild does not keep the input vertices. Its surface simplification is off: on finely subdivided
    surfaces it takes minutes (158 s of 171 s on a 40k-vertex surface) and it is slower on 1k-vertex ones
    too. It runs in a temporary working folder (it writes a scratch file into the current one), so calls
    from several threads take turns.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices of the closed surface (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    edge_length_fraction : float
        Target edge length as a fraction of the bounding-box diagonal (fTetWild refines towards it only
        when it optimises; otherwise the surface sets the size).
    envelope_fraction : float
        How far (fraction of the diagonal) the mesh boundary may lie from the surface.
    optimize : bool
        Run fTetWild's quality optimisation. False (the default) is several times faster, and the P1
        fields and region volumes do not need it.

    Returns
    -------
    VolumeMesh
        Points (k, 3) float64 (mm), only those the tetrahedra use, and tetrahedra (t, 4) int64, all
        flipped together if needed so that their total volume is positive.

    Raises
    ------
    MeshingError
        fTetWild fails on the surface, or makes no tetrahedra.
    """
    import pytetwild

    with _in_scratch_folder():
        try:
            points, tets = pytetwild.tetrahedralize(
                np.ascontiguousarray(vertices_mm, dtype=np.float64),
                np.ascontiguousarray(faces, dtype=np.int32),
                edge_length_fac=edge_length_fraction,
                epsilon=envelope_fraction,
                optimize=optimize,
                simplify=False,
                quiet=True,
            )
        except RuntimeError as error:  # fTetWild's own failures come back as RuntimeError
            raise MeshingError(f"fTetWild could not tetrahedralise the surface ({quoted(error)}): check that it is "
                               "closed and does not intersect itself") from error
    tets = np.asarray(tets, dtype=np.int64).reshape(-1, 4)
    if len(tets) == 0:
        raise MeshingError("fTetWild produced no tetrahedra: is the surface closed and does it enclose a volume?")
    used, tets = compact(tets)
    points = np.asarray(points, dtype=np.float64)[used]
    # fTetWild orients all tetrahedra alike; flip them all, never one by one: the sign of a sliver's
    # rounded volume says nothing about its orientation.
    if tetra_volumes_mm3(points, tets).sum() < 0:
        tets = tets[:, [1, 0, 2, 3]]
    return VolumeMesh(points, tets)
