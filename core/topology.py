"""Small helpers on index arrays shared by the mesh steps."""
from __future__ import annotations

import numpy as np


def row_keys(rows: np.ndarray) -> np.ndarray:
    """One int64 per row of a non-negative int array, equal for equal rows (1-D unique is much faster)."""
    if rows.size == 0:
        return np.zeros(rows.shape[0], dtype=np.int64)
    base = int(rows.max()) + 1
    if base ** rows.shape[1] >= 2**63:
        return np.unique(rows, axis=0, return_inverse=True)[1].ravel()
    keys = np.zeros(rows.shape[0], dtype=np.int64)
    for column in rows.T:
        keys = keys * base + column
    return keys
