"""The surface distances d_t, d_p, d_a of a surface as it is, before parcellating: maps to look at.

A front end shows the distances on the user's own mesh (its own vertex numbering), while the method
works on the repaired surface (:func:`.prepare.prepare_surface`: seams merged, valves capped). This module
prepares the surface exactly as a parcellation would, computes the distances there and carries them, the
nearest landmark region and the landmarks back to the input numbering (``RepairedSurface.vertex_map``).

On the surface the fields of the method equal the distances, so the region a vertex falls in is the one
of its smallest distance (tricuspid: inlet, pulmonary: outflow / RVOT, apex: apical).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionError
from ..landmarks import LANDMARK_NAMES, Landmarks
from ..mesh.volume import face_edge_lengths_mm
from ..parcellation.clipping import REGIONS

__all__ = ["DistanceMaps", "distance_maps", "landmarks_in_input_numbering", "region_colours", "SurfaceMaps",
           "surface_maps"]

ISO_SPACING_MM = 10.0
"""Default spacing of the iso-distance lines (mm)."""
LINE_SHADE = 0.35
"""Brightness of the region colour on iso-lines and region borders (1: not darkened)."""


@dataclass(frozen=True)
class DistanceMaps:
    """Distances and nearest region at every vertex of the input surface.

    Attributes
    ----------
    tricuspid_mm, pulmonary_mm, apex_mm : (n_in,) float64 array
        d_t, d_p, d_a (mm) at each input vertex; NaN at a vertex the repair dropped (used by no face).
    nearest : (n_in,) int64 array
        Index into :data:`.clipping.REGIONS` of the smallest distance; -1 where the distances are NaN.
    report : list of str
        The preparation's report (repairs, where the landmarks came from).
    """

    tricuspid_mm: np.ndarray
    pulmonary_mm: np.ndarray
    apex_mm: np.ndarray
    nearest: np.ndarray
    report: list[str] = field(default_factory=list)

    def as_columns(self) -> np.ndarray:
        """(n_in, 3) float64: columns d_t, d_p, d_a (mm), in the order of :data:`.clipping.REGIONS`."""
        return np.column_stack([self.tricuspid_mm, self.pulmonary_mm, self.apex_mm])


def landmarks_in_input_numbering(landmarks: Landmarks, vertex_map: np.ndarray) -> tuple[Landmarks, list[str]]:
    """Landmarks of a repaired surface as input vertices: every input vertex that maps to a landmark.

    Vertices the repair added (valve cap centres) have no input vertex and are left out (reported).

    Parameters
    ----------
    landmarks : Landmarks
        In the repaired numbering.
    vertex_map : (n_in,) int array
        ``RepairedSurface.vertex_map``.

    Returns
    -------
    (Landmarks, list of str)
        Sorted input indices of each set, and one report line per set that lost added vertices.
    """
    vertex_map = np.asarray(vertex_map, dtype=np.int64)
    sets, report = {}, []
    for name in LANDMARK_NAMES:
        wanted = np.asarray(getattr(landmarks, name), dtype=np.int64)
        sets[name] = np.flatnonzero(np.isin(vertex_map, wanted)).astype(np.int64)
        added = np.setdiff1d(wanted, vertex_map)
        if added.size:
            report.append(f"{name}: {added.size} of its {wanted.size} vertices were added by the repair (valve cap "
                          "centres) and are not vertices of the input mesh; repair the mesh to keep them")
    return Landmarks(**sets), report


def _nearest_region(columns: np.ndarray) -> np.ndarray:
    nearest = np.full(len(columns), -1, dtype=np.int64)
    finite = np.all(np.isfinite(columns), axis=1)
    nearest[finite] = np.argmin(columns[finite], axis=1)
    return nearest


def distance_maps(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, method: str = "geodesic",
                  merge_tolerance_mm: float | None = None) -> DistanceMaps:
    """d_t, d_p, d_a and the nearest region at every vertex of a surface, prepared as for parcellation.

    Parameters
    ----------
    vertices_mm : (n_in, 3) float array
        The input surface's vertices (mm).
    faces : (m, 3) int array
        Its triangles, 0-based.
    landmarks : Landmarks
        The landmark sets as input vertex indices.
    method : {'geodesic', 'heat'}
        See :func:`.geodesics.surface_distances`.
    merge_tolerance_mm : float, optional
        See :func:`.repair.repair_surface`.

    Returns
    -------
    DistanceMaps

    Raises
    ------
    SurfaceError, LandmarkError, OptionError
        A surface that cannot be repaired, landmarks that do not fit, an unknown method.
    """
    from ..inputs.prepare import prepare_surface
    from ..mesh.repair import to_input_numbering
    from ..parcellation.geodesics import surface_distances

    prepared = prepare_surface(vertices_mm, faces, landmarks, merge_tolerance_mm)
    distances = surface_distances(prepared.vertices_mm, prepared.faces, prepared.landmarks, method)
    columns = to_input_numbering(distances.as_columns(), prepared.repair.vertex_map)
    return DistanceMaps(columns[:, 0], columns[:, 1], columns[:, 2], _nearest_region(columns), list(prepared.report))


def region_colours(maps: DistanceMaps, palette: dict, iso_spacing_mm: float = ISO_SPACING_MM,
                   line_width_mm: float = 1.0) -> np.ndarray:
    """Per-vertex colours: the nearest region's colour, darkened on iso-distance lines and region borders.

    Parameters
    ----------
    maps : DistanceMaps
        The distances.
    palette : dict
        Region name (:data:`.clipping.REGIONS`) -> RGBA (4 floats, 0..1).
    iso_spacing_mm : float
        Distance between iso-lines of the nearest distance (mm); 0 for none.
    line_width_mm : float
        Half-width of the iso-lines and of the borders (mm): a vertex closer than this to a line is darkened.

    Returns
    -------
    (n_in, 4) float64 array
        RGBA; mid grey where the distances are NaN.

    Raises
    ------
    OptionError
        A negative spacing or line width.
    """
    if iso_spacing_mm < 0 or line_width_mm < 0:
        raise OptionError(f"iso-line spacing {iso_spacing_mm:g} mm and width {line_width_mm:g} mm must not be negative")
    columns = maps.as_columns()
    colours = np.tile([0.5, 0.5, 0.5, 1.0], (len(columns), 1))
    known = maps.nearest >= 0
    table = np.array([palette[region] for region in REGIONS], dtype=np.float64)
    colours[known] = table[maps.nearest[known]]
    ordered = np.sort(columns[known], axis=1)
    on_line = ordered[:, 1] - ordered[:, 0] < 2.0 * line_width_mm  # the bisector between two regions
    if iso_spacing_mm > 0:
        offset = np.mod(ordered[:, 0] + 0.5 * iso_spacing_mm, iso_spacing_mm) - 0.5 * iso_spacing_mm
        on_line |= (np.abs(offset) < line_width_mm) & (ordered[:, 0] > line_width_mm)
    shade = np.where(on_line, LINE_SHADE, 1.0)
    colours[known, :3] *= shade[:, None]
    return colours


@dataclass(frozen=True)
class SurfaceMaps:
    """What the sidebar's Distance Maps shows: the distances, flat region colours and the lines.

    Attributes
    ----------
    maps : DistanceMaps
    colours : (n_in, 4) float array
        RGBA per input vertex: the nearest region's colour (the lines are drawn as lines, not colours).
    lines : :class:`.map_lines.MapLines`
        Iso-lines of the nearest distance and the region borders, lifted off the surface a little.
    """

    maps: DistanceMaps
    colours: np.ndarray
    lines: object


def surface_maps(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, palette: dict,
                 method: str = "geodesic", iso_spacing_mm: float = ISO_SPACING_MM) -> SurfaceMaps:
    """:func:`distance_maps`, the region colours and :func:`.map_lines.map_lines` of them, in one call.

    Parameters
    ----------
    vertices_mm, faces, landmarks, method
        As :func:`distance_maps`.
    palette : dict
        Region name -> RGBA (4 floats, 0..1).
    iso_spacing_mm : float
        Distance between iso-lines (mm); 0: the borders only.

    Returns
    -------
    SurfaceMaps
        The lines are lifted by a twentieth of the median edge along the faces' normals.

    Raises
    ------
    SurfaceError, LandmarkError, OptionError
        As :func:`distance_maps`; a negative spacing.
    """
    from .map_lines import map_lines

    if iso_spacing_mm < 0:
        raise OptionError(f"iso-line spacing {iso_spacing_mm:g} mm must not be negative")
    maps = distance_maps(vertices_mm, faces, landmarks, method)
    edge_mm = float(np.median(face_edge_lengths_mm(vertices_mm, faces)))
    lines = map_lines(vertices_mm, faces, maps.as_columns(), iso_spacing_mm, lift_mm=0.05 * edge_mm)
    return SurfaceMaps(maps, region_colours(maps, palette, 0.0, 0.0), lines)
