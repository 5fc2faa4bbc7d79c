"""Analytic test surfaces built with numpy (no files)."""
import numpy as np

from rv_parcellation.core.landmarks import Landmarks


def uv_sphere(radius_mm: float = 30.0, n_lon: int = 48, n_lat: int = 24):
    """Closed outward UV sphere: (vertices_mm, faces). n_lat even gives an equator ring (row n_lat/2)."""
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]  # polar angle of the rings
    phi = np.arange(n_lon) * 2 * np.pi / n_lon
    t, p = np.meshgrid(theta, phi, indexing="ij")
    t, p = t.ravel(), p.ravel()
    ring = np.column_stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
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


def write_tomtec_zip(path, frames_mm, faces, times_ms, ed_ms=None, es_ms=None, stem="subject"):
    """A TomTec-style *.UCD.data.zip of frames in correspondence: a header and one AVS UCD per frame."""
    import zipfile

    header = [f"# General\nNumber of frames\t{len(frames_mm)}"]
    header += [f"Enddiastole time\t{ed_ms}"] if ed_ms is not None else []
    header += [f"Endsystole time\t{es_ms}"] if es_ms is not None else []
    header += ["# Timestamps"] + [f"{t:g}" for t in times_ms]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(f"{stem}_header.txt", "\n".join(header) + "\n")
        for k, vertices in enumerate(frames_mm):
            rows = [f"{len(vertices)} {len(faces)} 0 0 0"]
            rows += [f"{i + 1} {x!r} {y!r} {z!r}" for i, (x, y, z) in enumerate(np.asarray(vertices).tolist())]
            rows += [f"{j + 1} 0 tri {a + 1} {b + 1} {c + 1}" for j, (a, b, c) in enumerate(np.asarray(faces).tolist())]
            z.writestr(f"{stem}_{k:02d}.ucd", "\n".join(rows) + "\n")
    return path
