"""Where a camera goes to see a ventricle whole: a mm-scale object is ~100 mm across and ~60 mm from the
origin, out of the default camera's view (11 m away in Blender units of 1 mm, clip end 100 mm)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CameraFraming", "camera_framing", "sees_box", "RegionsView", "regions_view", "surface_camera",
           "narrower_field_of_view"]

MARGIN = 1.15
"""The bounding sphere is framed with this much room around it."""


@dataclass(frozen=True)
class CameraFraming:
    """A camera that sees a box whole: its location and the point it looks at (mm), its clip range (mm),
    and the unit vector up in its image."""

    location_mm: np.ndarray
    target_mm: np.ndarray
    clip_start_mm: float
    clip_end_mm: float
    up: np.ndarray


def camera_framing(corners_mm: np.ndarray, fov_rad: float, direction=(0.0, -1.0, 0.35),
                   up=(0.0, 0.0, 1.0)) -> CameraFraming:
    """The camera that sees the bounding sphere of ``corners_mm`` (k, 3) within a field of view ``fov_rad``
    (the smaller of the two), looking from ``direction`` (towards the centre), ``up`` (made perpendicular
    to ``direction``) up in its image."""
    corners = np.asarray(corners_mm, dtype=np.float64)
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    radius = max(float(np.linalg.norm(corners - centre, axis=1).max()), 1e-6)
    distance = MARGIN * radius / np.sin(0.5 * fov_rad)
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    u = np.asarray(up, dtype=np.float64) - (np.asarray(up, dtype=np.float64) @ d) * d
    location = centre + distance * d
    return CameraFraming(location, centre, max(0.01 * (distance - radius), 1e-3), 2.0 * (distance + radius),
                         u / np.linalg.norm(u))


def narrower_field_of_view(fov_rad: float, fitted_px: float, width_px: float, height_px: float) -> float:
    """The field of view (radians) across the image's shorter side, given ``fov_rad`` across the side of
    ``fitted_px`` pixels (Blender's sensor fit: the width, the height, or for 'AUTO' the longer side)."""
    return 2.0 * float(np.arctan(np.tan(0.5 * fov_rad) * min(width_px, height_px) / fitted_px))


def surface_camera(vertices_mm: np.ndarray, faces: np.ndarray, landmarks, fov_rad: float) -> CameraFraming:
    """The camera that sees a ventricle whole as the region figures do, from the side that shows its
    three regions most evenly (:func:`regions_view`; the apex at the bottom).

    Parameters
    ----------
    vertices_mm : (n, 3) ndarray
        The surface (mm, in the scene's coordinates).
    faces : (m, 3) int ndarray
        Its triangles, oriented outward.
    landmarks : Landmarks
        Apex, tricuspid and pulmonary vertex sets.
    fov_rad : float
        The camera's smaller field of view (radians).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    view = regions_view(v, faces, landmarks)
    return camera_framing(np.array([v.min(axis=0), v.max(axis=0)]), fov_rad, view.direction, view.up)


def sees_box(points_in_view: np.ndarray) -> bool:
    """Whether every projected corner (k, 3: x, y in the frame's [0, 1], z the depth in front) is in view."""
    p = np.asarray(points_in_view, dtype=np.float64)
    return bool(np.all((p[:, 0] >= 0) & (p[:, 0] <= 1) & (p[:, 1] >= 0) & (p[:, 1] <= 1) & (p[:, 2] > 0)))


@dataclass(frozen=True)
class RegionsView:
    """A direction to look at a ventricle from, and the image's up.

    Attributes
    ----------
    direction : (3,) ndarray
        Unit vector from the surface's centre towards the viewer.
    up : (3,) ndarray
        Unit vector, perpendicular to ``direction``: up in the image (apex at the bottom).
    shares : (3,) ndarray
        The seen area's fractions nearest to the apex, tricuspid and pulmonary landmarks (Euclidean: a
        cheap stand-in for the regions, which are not known yet when the view is chosen).
    """

    direction: np.ndarray
    up: np.ndarray
    shares: np.ndarray


def regions_view(vertices_mm: np.ndarray, faces: np.ndarray, landmarks) -> RegionsView:
    """The view of the region figures (:func:`.figure.render_regions`: along the surface's thinnest axis,
    its long axis up, the apex at the bottom) from the side that shows the three regions most evenly.

    The regions are each landmark's nearest points (Euclidean, per face centre); of the two sides, the one
    whose smallest seen share is larger is taken (on the hard synthetic beat the outflow tract is 20% of
    one side and 31% of the other). Orthographic, with the faces turned away left out (no occlusion).

    Parameters
    ----------
    vertices_mm : (n, 3) ndarray
        The surface (mm).
    faces : (m, 3) int ndarray
        Its triangles, oriented outward.
    landmarks : Landmarks
        Apex, tricuspid and pulmonary vertex sets.

    Returns
    -------
    RegionsView

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom()
    >>> view = regions_view(p.ed_vertices_mm, p.faces, p.landmarks)
    >>> bool(abs(view.direction @ view.up) < 1e-9 and view.shares.min() > 0.1)
    True
    """
    from scipy.spatial import cKDTree

    from ..outputs.figure import view_frame

    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    apex = np.asarray(landmarks.apex, dtype=np.int64)
    _, up, towards = view_frame(v, apex)
    tri = v[f]
    centre, normal = tri.mean(axis=1), 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nearest = np.argmin(np.stack([cKDTree(v[np.asarray(s, dtype=np.int64)]).query(centre)[0]
                                  for s in (apex, landmarks.tricuspid, landmarks.pulmonary)]), axis=0)
    best = None
    for direction in (towards, -towards):
        seen = np.maximum(normal @ direction, 0.0)  # projected area of the faces turned towards the viewer
        shares = np.bincount(nearest, weights=seen, minlength=3) / max(seen.sum(), 1e-300)
        if best is None or shares.min() > best.shares.min():
            best = RegionsView(direction, up, shares)
    return best
