"""Where a camera goes to see a ventricle whole: a mm-scale object is ~100 mm across and ~60 mm from the
origin, out of the default camera's view (11 m away in Blender units of 1 mm, clip end 100 mm)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CameraFraming", "camera_framing", "sees_box"]

MARGIN = 1.15
"""The bounding sphere is framed with this much room around it."""


@dataclass(frozen=True)
class CameraFraming:
    """A camera that sees a box whole: its location and the point it looks at (mm), its clip range (mm)."""

    location_mm: np.ndarray
    target_mm: np.ndarray
    clip_start_mm: float
    clip_end_mm: float


def camera_framing(corners_mm: np.ndarray, fov_rad: float, direction=(0.0, -1.0, 0.35)) -> CameraFraming:
    """The camera that sees the bounding sphere of ``corners_mm`` (k, 3) within a field of view ``fov_rad``
    (the smaller of the two), looking from ``direction`` (towards the centre)."""
    corners = np.asarray(corners_mm, dtype=np.float64)
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    radius = max(float(np.linalg.norm(corners - centre, axis=1).max()), 1e-6)
    distance = MARGIN * radius / np.sin(0.5 * fov_rad)
    d = np.asarray(direction, dtype=np.float64)
    location = centre + distance * d / np.linalg.norm(d)
    return CameraFraming(location, centre, max(0.01 * (distance - radius), 1e-3), 2.0 * (distance + radius))


def sees_box(points_in_view: np.ndarray) -> bool:
    """Whether every projected corner (k, 3: x, y in the frame's [0, 1], z the depth in front) is in view."""
    p = np.asarray(points_in_view, dtype=np.float64)
    return bool(np.all((p[:, 0] >= 0) & (p[:, 0] <= 1) & (p[:, 1] >= 0) & (p[:, 1] <= 1) & (p[:, 2] > 0)))
