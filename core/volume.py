"""Volumes by the divergence theorem (surfaces) and by summing tetrahedra (volume meshes)."""
from __future__ import annotations

import numpy as np

MM3_PER_ML = 1000.0


def enclosed_volume_ml(vertices_mm: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (ml) enclosed by a closed triangulated surface; positive when oriented outward."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    a, b, c = (v[np.asarray(faces)[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0 / MM3_PER_ML)


def tetra_volumes_mm3(points_mm: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume (mm³) of each tetrahedron (positive for the right-handed ordering)."""
    p = np.asarray(points_mm, dtype=np.float64)
    t = np.asarray(tets)
    a = p[t[:, 0]]
    return np.einsum("ij,ij->i", p[t[:, 1]] - a, np.cross(p[t[:, 2]] - a, p[t[:, 3]] - a)) / 6.0


def surface_area_mm2(vertices_mm: np.ndarray, faces: np.ndarray) -> float:
    """Area (mm²) of a triangulated surface."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    a, b, c = (v[np.asarray(faces)[:, i]] for i in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
