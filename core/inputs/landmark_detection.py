"""Landmarks found on a surface whose two valve orifices were open (capped by the repair).

Which hole is which valve: the tricuspid annulus is normally the larger, and where the two holes differ
in diameter by 15% or more the larger is taken as the tricuspid. Where they are of similar size (as in
TomTec's model, whose valve rims measure 17 and 20 mm), a second cue decides: the tricuspid orifice opens
straight onto the cavity, while the outflow tract carries the pulmonary orifice away from it, so the
tricuspid is the hole whose centre is nearer the centroid of the enclosed volume. Measured on 66 open
surfaces (TomTec frames with their valve faces removed, phantoms of 19 shapes, an independently built
RV-like shape), that cue picked the tricuspid every time; where the two distances differ by less than
10% of their mean (shapes without an outflow tube) it is weak, and the choice is reported as uncertain.
Every choice is reported, with what to do when it is wrong. Each landmark set is the annulus loop and
the cap centre; the apex is the vertex geodesically farthest from both valves.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ..errors import LandmarkError
from ..landmarks import Landmarks, validate_landmarks
from ..mesh.volume import volume_centroid_mm
from ..parcellation.geodesics import geodesic_distance_mm

if TYPE_CHECKING:
    from ..mesh.repair import CappedHole

SIMILAR_DIAMETERS = 1.15
"""Diameter ratio (larger / smaller) below which the sizes do not tell the valves apart."""
CENTROID_MARGIN = 0.10
"""Relative difference of the centre-to-centroid distances above which that cue is trusted."""
GIVE_LANDMARKS = "give the landmarks explicitly (--landmarks FILE.json, or the vertex groups in Blender)"


@dataclass(frozen=True)
class DetectedLandmarks:
    """Landmarks found from the two capped valve holes, and how (report lines; 'warning: ...' lines)."""

    landmarks: Landmarks
    report: list[str]


def _assign_valves(vertices_mm, faces, holes) -> tuple["CappedHole", "CappedHole", list[str]]:
    """(tricuspid hole, pulmonary hole, report lines)."""
    large, small = sorted(holes, key=lambda h: (h.diameter_mm, h.perimeter_mm), reverse=True)
    centroid = volume_centroid_mm(vertices_mm, faces)
    distance = {id(h): float(np.linalg.norm(vertices_mm[h.centre_vertex] - centroid)) for h in holes}
    near, far = sorted(holes, key=lambda h: distance[id(h)])
    margin = (distance[id(far)] - distance[id(near)]) / (0.5 * (distance[id(near)] + distance[id(far)]))
    sizes = f"{large.diameter_mm:.1f} and {small.diameter_mm:.1f} mm across"
    centres = (f"centres {distance[id(near)]:.1f} and {distance[id(far)]:.1f} mm from the cavity's centroid, "
               f"margin {100 * margin:.0f}%")
    if large.diameter_mm >= SIMILAR_DIAMETERS * small.diameter_mm:
        report = [f"tricuspid and pulmonary valves: the larger and the smaller hole ({sizes})"]
        if margin >= CENTROID_MARGIN and near is small:
            report.append(f"warning: the smaller hole is nearer the cavity's centroid ({centres}), as a tricuspid "
                          f"valve would be: check that the valves are not swapped, or {GIVE_LANDMARKS}")
        return large, small, report
    report = [f"tricuspid valve: the hole nearer the cavity's centroid, the pulmonary the one farther ({centres}); "
              f"the holes have similar sizes ({sizes})"]
    if margin < CENTROID_MARGIN:
        report.append(f"warning: tricuspid and pulmonary are uncertain: the holes have similar sizes ({sizes}) and "
                      f"lie about equally far from the cavity's centroid ({centres}); if they are swapped, the inlet "
                      f"and RVOT volumes trade places: check the picture, or {GIVE_LANDMARKS}")
    return near, far, report


def detect_landmarks(vertices_mm: np.ndarray, faces: np.ndarray, holes: Sequence["CappedHole"]) -> DetectedLandmarks:
    """Landmarks of a surface whose two valve orifices were open and capped by the repair.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The repaired, closed surface (mm).
    faces : (m, 3) int array
        Its triangles, caps included.
    holes : sequence of CappedHole
        The capped holes (:attr:`.repair.RepairedSurface.holes`); exactly two.

    Returns
    -------
    DetectedLandmarks
        Landmarks in the repaired numbering and report lines saying how each was chosen.

    Raises
    ------
    LandmarkError
        Not exactly two holes.
    """
    if len(holes) != 2:
        raise LandmarkError(
            f"found {len(holes)} open valve holes; detection needs exactly 2 (tricuspid and pulmonary): "
            "landmarks must be given (a landmarks file or vertex groups)"
        )
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    tricuspid_hole, pulmonary_hole, report = _assign_valves(vertices_mm, faces, holes)
    tricuspid = np.append(tricuspid_hole.loop_vertices, tricuspid_hole.centre_vertex).astype(np.int64)
    pulmonary = np.append(pulmonary_hole.loop_vertices, pulmonary_hole.centre_vertex).astype(np.int64)
    distance_mm = geodesic_distance_mm(vertices_mm, faces, np.concatenate([tricuspid, pulmonary]))
    apex = int(np.argmax(distance_mm))
    landmarks = Landmarks(apex=np.array([apex], dtype=np.int64), tricuspid=tricuspid, pulmonary=pulmonary)
    validate_landmarks(landmarks, len(vertices_mm))
    report += [
        f"tricuspid: {tricuspid_hole.n_boundary_vertices} annulus vertices and the cap centre "
        f"({tricuspid_hole.diameter_mm:.1f} mm across); pulmonary: {pulmonary_hole.n_boundary_vertices} and the cap "
        f"centre ({pulmonary_hole.diameter_mm:.1f} mm across)",
        f"apex: vertex {apex}, the farthest from both valves ({distance_mm[apex]:.1f} mm along the surface)",
    ]
    return DetectedLandmarks(landmarks=landmarks, report=report)
