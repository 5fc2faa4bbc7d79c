"""Analytic test surfaces built with numpy (no files)."""
import numpy as np

from rv_parcellation.core.landmarks import Landmarks


def uv_sphere(radius_mm: float = 30.0, n_lon: int = 48, n_lat: int = 24):
    """Closed outward UV sphere: (vertices_mm, faces). n_lat even gives an equator ring (row n_lat/2)."""
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]  # polar angle of the rings
    phi = np.arange(n_lon) * 2 * np.pi / n_lon
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.column_stack([np.sin(t).ravel() * np.cos(p).ravel(), np.sin(t).ravel() * np.sin(p).ravel(), np.cos(t).ravel()])
    vertices = radius_mm * np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    faces = [(0, idx(0, j), idx(0, j + 1)) for j in range(n_lon)]
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    south = len(vertices) - 1
    faces += [(south, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)) for j in range(n_lon)]
    return vertices, np.array(faces, dtype=np.int64)


def equator_landmarks(n_lon: int = 48, n_lat: int = 24) -> Landmarks:
    """Single-vertex landmarks 120° apart on the equator of ``uv_sphere`` (n_lon divisible by 3)."""
    row = n_lat // 2 - 1
    at = lambda k: np.array([1 + row * n_lon + k * n_lon // 3])  # noqa: E731
    return Landmarks(apex=at(0), tricuspid=at(1), pulmonary=at(2))
