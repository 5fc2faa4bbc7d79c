"""Volumes by the divergence theorem (surfaces) and by summing tetrahedra (volume meshes)."""
from __future__ import annotations

import numpy as np

from .vectors import cross

MM3_PER_ML = 1000.0


def enclosed_volume_ml(vertices_mm: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by a closed triangulated surface (divergence theorem).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based, consistently wound.

    Returns
    -------
    float
        Volume (ml); positive when the faces are oriented outward.

    Examples
    --------
    >>> cube = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0],
    ...                  [0, 0, 10], [10, 0, 10], [10, 10, 10], [0, 10, 10]], dtype=float)
    >>> faces = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
    ...                   [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    >>> enclosed_volume_ml(cube, faces)   # 1000 mm³
    1.0
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    a, b, c = (v[np.asarray(faces)[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, cross(b, c)).sum() / 6.0 / MM3_PER_ML)


def tetra_volumes_mm3(points_mm: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of each tetrahedron.

    Parameters
    ----------
    points_mm : (k, 3) float array
        Points (mm).
    tets : (t, 4) int array
        0-based point indices.

    Returns
    -------
    (t,) float64 array
        (p1 - p0) . ((p2 - p0) x (p3 - p0)) / 6 (mm³): positive for the right-handed ordering.
    """
    p = np.asarray(points_mm, dtype=np.float64)
    t = np.asarray(tets)
    a = p[t[:, 0]]
    return np.einsum("ij,ij->i", p[t[:, 1]] - a, cross(p[t[:, 2]] - a, p[t[:, 3]] - a)) / 6.0


def surface_area_mm2(vertices_mm: np.ndarray, faces: np.ndarray) -> float:
    """Area of a triangulated surface.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.

    Returns
    -------
    float
        Sum of the triangle areas (mm²).
    """
    return float(face_areas_mm2(vertices_mm, faces).sum())


def face_edge_lengths_mm(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) float64: each triangle's edge lengths (mm), edge k running from corner k to corner k + 1."""
    tri = np.asarray(vertices_mm, dtype=np.float64)[np.asarray(faces)]
    return np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2)


def face_areas_mm2(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) float64: each triangle's area (mm²)."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    a, b, c = (v[np.asarray(faces)[:, i]] for i in range(3))
    return 0.5 * np.linalg.norm(cross(b - a, c - a), axis=1)


def volume_centroid_mm(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centroid (3,) in mm of the volume a closed, outward surface encloses (signed tetrahedra)."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    a, b, c = (v[np.asarray(faces)[:, i]] for i in range(3))
    volume = np.einsum("ij,ij->i", a, cross(b, c))
    return (volume[:, None] * (a + b + c)).sum(axis=0) / (4.0 * volume.sum())
