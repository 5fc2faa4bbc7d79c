"""Landmark vertex sets: apex, tricuspid valve, pulmonary valve (METHOD.md §1)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LANDMARK_NAMES = ("apex", "tricuspid", "pulmonary")


@dataclass(frozen=True)
class Landmarks:
    """0-based vertex index arrays of the three landmark sets."""

    apex: np.ndarray
    tricuspid: np.ndarray
    pulmonary: np.ndarray
