"""How much each triangle is stretched between two positions of one mesh: its principal stretches."""
from __future__ import annotations

import numpy as np

__all__ = ["principal_stretches", "largest_stretch"]


def principal_stretches(reference_mm: np.ndarray, deformed_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 2) the smaller and larger principal stretch of each face (dimensionless; 1: unchanged).

    The squares of the stretches are the eigenvalues of the deformed metric against the reference one
    (G⁻¹H, with G = EᵀE and H = DᵀD of two edge vectors), so no frame is needed: the roots of
    det(H − μG) = 0.

    Parameters
    ----------
    reference_mm, deformed_mm : (n, 3) float arrays
        The two positions of the vertices (mm).
    faces : (m, 3) int array
        The triangles; a face of zero reference area gets NaN.

    Examples
    --------
    >>> v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> principal_stretches(v, v * [2.0, 1.0, 1.0], np.array([[0, 1, 2]]))   # twice as long along x
    array([[1., 2.]])
    """
    v, w, f = (np.asarray(reference_mm, dtype=np.float64), np.asarray(deformed_mm, dtype=np.float64),
               np.asarray(faces, dtype=np.int64))
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    d1, d2 = w[f[:, 1]] - w[f[:, 0]], w[f[:, 2]] - w[f[:, 0]]
    g00, g01, g11 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    h00, h01, h11 = (d1 * d1).sum(1), (d1 * d2).sum(1), (d2 * d2).sum(1)
    a = g00 * g11 - g01**2
    b = -(g00 * h11 + g11 * h00 - 2.0 * g01 * h01)
    c = h00 * h11 - h01**2
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
        small, large = (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)
        out = np.sqrt(np.maximum(np.column_stack([small, large]), 0.0))
    out[~(a > 1e-300)] = np.nan
    return out


def largest_stretch(reference_mm: np.ndarray, deformed_mm: np.ndarray, faces: np.ndarray,
                    chosen: np.ndarray | None = None) -> float:
    """The largest |principal stretch − 1| over the ``chosen`` faces (all by default); 0.0 for none."""
    stretches = principal_stretches(reference_mm, deformed_mm, faces)
    if chosen is not None:
        stretches = stretches[np.asarray(chosen, dtype=bool)]
    finite = stretches[np.isfinite(stretches)]
    return float(np.abs(finite - 1.0).max()) if finite.size else 0.0
