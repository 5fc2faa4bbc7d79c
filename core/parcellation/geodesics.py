"""Step 1 (paper §2.1, eq. 1): exact geodesic distances on the surface to each landmark set.

Exact polyhedral geodesics (Surazhsky et al. 2005) through ``pygeodesic``; not Euclidean, not Dijkstra.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SurfaceError
from ..landmarks import Landmarks


@dataclass(frozen=True)
class SurfaceDistances:
    """Geodesic distance (mm) from every surface vertex to the nearest vertex of each landmark set.

    Attributes
    ----------
    tricuspid_mm, pulmonary_mm, apex_mm : (n,) float64 array
        d_t, d_p, d_a of eq. 1 at each surface vertex (mm).
    """

    tricuspid_mm: np.ndarray
    pulmonary_mm: np.ndarray
    apex_mm: np.ndarray

    def as_columns(self) -> np.ndarray:
        """The three distances side by side.

        Returns
        -------
        (n, 3) float64 array
            Columns tricuspid, pulmonary, apex (mm).
        """
        return np.column_stack([self.tricuspid_mm, self.pulmonary_mm, self.apex_mm])


def geodesic_distance_mm(vertices_mm: np.ndarray, faces: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Exact geodesic distance (mm) from every vertex to the nearest of ``sources``.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    sources : (k,) int array
        0-based indices of the source vertices.

    Returns
    -------
    (n,) float64 array
        Distance along the surface to the nearest source (mm); 0 at the sources.

    Raises
    ------
    SurfaceError
        Some vertices cannot be reached from the sources (the surface is not one connected piece).
    """
    from pygeodesic.geodesic import PyGeodesicAlgorithmExact

    algorithm = PyGeodesicAlgorithmExact(
        np.ascontiguousarray(vertices_mm, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int32)
    )
    distances, _ = algorithm.geodesicDistances(np.asarray(sources, dtype=np.int32), None)
    distances = np.asarray(distances, dtype=np.float64)
    if not np.all(np.isfinite(distances)):
        raise SurfaceError(f"{np.count_nonzero(~np.isfinite(distances))} vertices cannot be reached along the "
                           "surface from the landmark set: the surface is not one connected piece (check it with "
                           "check_surface)")
    return distances


def landmark_distances(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks) -> SurfaceDistances:
    """The three distance fields d_t, d_p, d_a of eq. 1 (mm).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    landmarks : Landmarks
        The three vertex index sets, in the numbering of ``vertices_mm``.

    Returns
    -------
    SurfaceDistances
        Per-vertex geodesic distance (mm) to the nearest vertex of each set.

    Raises
    ------
    SurfaceError
        A vertex cannot be reached along the surface from a landmark set.
    """
    return SurfaceDistances(
        tricuspid_mm=geodesic_distance_mm(vertices_mm, faces, landmarks.tricuspid),
        pulmonary_mm=geodesic_distance_mm(vertices_mm, faces, landmarks.pulmonary),
        apex_mm=geodesic_distance_mm(vertices_mm, faces, landmarks.apex),
    )


DISTANCE_METHODS = ("geodesic", "heat")


def surface_distances(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                      method: str = "geodesic") -> SurfaceDistances:
    """d_t, d_p, d_a by ``method``: 'geodesic' (:func:`landmark_distances`) or 'heat'
    (:func:`.heat_distances.heat_landmark_distances`).

    Raises
    ------
    OptionError
        An unknown method.
    """
    if method == "geodesic":
        return landmark_distances(vertices_mm, faces, landmarks)
    if method == "heat":
        from .heat_distances import heat_landmark_distances

        return heat_landmark_distances(vertices_mm, faces, landmarks)
    from ..errors import OptionError

    raise OptionError(f"distance method {method!r}: use {' or '.join(DISTANCE_METHODS)}")
