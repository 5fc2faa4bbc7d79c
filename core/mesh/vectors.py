"""Row-wise 3-vector products for the hot loops (per tetrahedron, per face)."""
from __future__ import annotations

import numpy as np

__all__ = ["cross"]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of the rows of two (..., 3) arrays, (..., 3).

    The same products and differences as ``np.cross`` (the same floats), without its axis handling, which
    made it about 10x slower on (n, 3) arrays: it was the largest part of assembling a stiffness matrix.

    Examples
    --------
    >>> cross(np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]))
    array([[0., 0., 1.]])
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
