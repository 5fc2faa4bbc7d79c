"""Strain between two surfaces in correspondence (paper §2.3; METHOD.md §7), per triangle and per region.

For each triangle, the deformation gradient F (3 x 2) maps the reference triangle's edges, written in its
tangent basis (l, c) of the anatomical frame, to the deformed triangle's edges. From C = FᵀF (2 x 2):
Green–Lagrange E = (C − I)/2; the stretch U = √C (the polar decomposition F = R U) and the small-strain
tensor with the rigid rotation removed, ε = U − I (it equals (F + Fᵀ)/2 − I once F is written without its
rotation); the area strain det(U) − 1. Components in the reference frame: longitudinal ll, circumferential
cc and shear lc; all dimensionless (not percent).

Regional means are exact area-weighted means: each triangle is split between the three regions by the
rule the volumes use (d_t, d_p, d_a interpolated linearly on the triangle, cut along the bisector lines;
ties go to the first region), so a triangle contributes the area of each of its parts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FrameError
from ..landmarks import Landmarks
from ..parcellation.clipping import REGIONS
from ..parcellation.geodesics import SurfaceDistances, landmark_distances
from ..parcellation.triangle_split import region_area_fractions
from .anatomical_frame import AnatomicalFrame, anatomical_frame

__all__ = ["COMPONENTS", "MEASURES", "StrainField", "RegionalStrain", "strain_between", "regional_means",
           "mean_strain", "regional_strain"]

COMPONENTS = ("longitudinal", "circumferential", "shear", "area")
"""The strain components reported: ε_ll, ε_cc, ε_lc and the area strain."""
MEASURES = ("small", "green_lagrange")
"""The two strain measures: U − I (rotation removed) and Green–Lagrange (FᵀF − I)/2."""


@dataclass(frozen=True)
class StrainField:
    """Per-triangle strain of a deformed surface against a reference (m faces, dimensionless).

    Attributes
    ----------
    deformation_gradient : (m, 3, 2) float64 array
        F: reference (l, c) coordinates -> deformed positions.
    small : (m, 2, 2) float64 array
        ε = U − I in the reference (l, c) basis.
    green_lagrange : (m, 2, 2) float64 array
        E = (FᵀF − I)/2 in the same basis.
    area_ratio : (m,) float64 array
        Deformed area / reference area (det U).
    defined : (m,) bool array
        Faces with a reference direction and a non-degenerate triangle (others are NaN).
    """

    deformation_gradient: np.ndarray
    small: np.ndarray
    green_lagrange: np.ndarray
    area_ratio: np.ndarray
    defined: np.ndarray

    def components(self, measure: str = "small") -> dict[str, np.ndarray]:
        """{'longitudinal', 'circumferential', 'shear', 'area'} -> (m,) values of 'small' or 'green_lagrange'.

        The area strain is det(U) − 1 for 'small' and (det(U)² − 1)/2 for 'green_lagrange'.
        """
        if measure not in MEASURES:
            raise FrameError(f"strain measure {measure!r}: use 'small' or 'green_lagrange'")
        tensor = self.small if measure == "small" else self.green_lagrange
        area = self.area_ratio - 1.0 if measure == "small" else 0.5 * (self.area_ratio**2 - 1.0)
        return {"longitudinal": tensor[:, 0, 0], "circumferential": tensor[:, 1, 1], "shear": tensor[:, 0, 1],
                "area": area}


def _sqrt_spd_2x2(c: np.ndarray) -> np.ndarray:
    """√C of symmetric positive definite 2 x 2 matrices (…, 2, 2): (C + √det C · I) / √(tr C + 2√det C)."""
    root_det = np.sqrt(np.maximum(c[:, 0, 0] * c[:, 1, 1] - c[:, 0, 1] * c[:, 1, 0], 0.0))
    scale = np.sqrt(c[:, 0, 0] + c[:, 1, 1] + 2.0 * root_det)
    u = c.copy()
    u[:, 0, 0] += root_det
    u[:, 1, 1] += root_det
    with np.errstate(invalid="ignore", divide="ignore"):  # C = 0 (a triangle collapsed to a point): NaN
        return u / scale[:, None, None]


def strain_between(reference_mm: np.ndarray, deformed_mm: np.ndarray, faces: np.ndarray,
                   frame: AnatomicalFrame) -> StrainField:
    """The strain of ``deformed_mm`` against ``reference_mm`` (same vertex numbering and faces).

    Parameters
    ----------
    reference_mm, deformed_mm : (n, 3) float arrays
        The two frames' vertices (mm), in vertex correspondence.
    faces : (m, 3) int array
        The shared triangles.
    frame : AnatomicalFrame
        The anatomical frame of the reference surface (its l and c give the basis).

    Returns
    -------
    StrainField

    Raises
    ------
    FrameError
        Frames of another vertex count, or a frame computed for other faces.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
    >>> frame = anatomical_frame(p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces)
    >>> field = strain_between(p.ed_vertices_mm, 1.1 * p.ed_vertices_mm, p.faces, frame)
    >>> bool(np.allclose(field.area_ratio[field.defined], 1.21))     # 1.1 in every direction of the wall
    True
    """
    x, y = np.asarray(reference_mm, dtype=np.float64), np.asarray(deformed_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise FrameError(f"the frames have shapes {x.shape} and {y.shape}: they must be the same (n, 3) vertices")
    if len(frame.longitudinal) != len(f):
        raise FrameError(f"the anatomical frame is for {len(frame.longitudinal)} faces, the surface has {len(f)}")
    edges_ref = np.stack([x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]], axis=2)  # (m, 3, 2)
    edges_def = np.stack([y[f[:, 1]] - y[f[:, 0]], y[f[:, 2]] - y[f[:, 0]]], axis=2)
    basis = np.stack([frame.longitudinal, frame.circumferential], axis=1)  # (m, 2, 3): rows l, c
    local = basis @ edges_ref  # (m, 2, 2): reference edges in (l, c) coordinates
    det = local[:, 0, 0] * local[:, 1, 1] - local[:, 0, 1] * local[:, 1, 0]
    defined = np.isfinite(det) & (np.abs(det) > 1e-12 * np.einsum("mij,mij->m", local, local).clip(min=1e-300))
    inverse = np.full_like(local, np.nan)
    d = det[defined]
    inverse[defined, 0, 0], inverse[defined, 1, 1] = local[defined, 1, 1] / d, local[defined, 0, 0] / d
    inverse[defined, 0, 1], inverse[defined, 1, 0] = -local[defined, 0, 1] / d, -local[defined, 1, 0] / d
    gradient = edges_def @ inverse  # (m, 3, 2)
    cauchy_green = np.transpose(gradient, (0, 2, 1)) @ gradient
    stretch = np.full_like(cauchy_green, np.nan)
    stretch[defined] = _sqrt_spd_2x2(cauchy_green[defined])
    identity = np.eye(2)
    area_ratio = stretch[:, 0, 0] * stretch[:, 1, 1] - stretch[:, 0, 1] * stretch[:, 1, 0]
    return StrainField(gradient, stretch - identity, 0.5 * (cauchy_green - identity), area_ratio, defined)


def regional_means(values: np.ndarray, area_mm2: np.ndarray, fractions: np.ndarray,
                   include: np.ndarray) -> dict[str, float]:
    """Area-weighted means of a per-face quantity over each region and over the whole surface.

    Parameters
    ----------
    values : (m,) float array
        The quantity per face.
    area_mm2 : (m,) float array
        Face areas (mm²).
    fractions : (m, 3) float array
        :func:`region_area_fractions`.
    include : (m,) bool array
        Faces that count (myocardial faces with a defined value).

    Returns
    -------
    dict
        {'inlet', 'outflow', 'apical', 'whole'} -> mean (NaN for a region with no area).
    """
    ok = include & np.isfinite(values)
    weights = area_mm2[ok, None] * fractions[ok]
    sums = weights.sum(axis=0)
    means = (weights * values[ok, None]).sum(axis=0) / np.where(sums > 0, sums, np.nan)
    whole = float((area_mm2[ok] * values[ok]).sum() / area_mm2[ok].sum()) if ok.any() else float("nan")
    return {**{r: float(means[i]) for i, r in enumerate(REGIONS)}, "whole": whole}


def mean_strain(field: StrainField, frame: AnatomicalFrame, fractions: np.ndarray,
                measures: tuple[str, ...] = MEASURES) -> dict:
    """Regional and whole-surface means of every component of each measure (dimensionless).

    Means are weighted by the reference area of each triangle's part in the region, over the myocardial
    faces whose strain is defined.

    Returns
    -------
    dict
        {measure: {component: {'inlet', 'outflow', 'apical', 'whole': float}}} for ``measures`` (default
        :data:`MEASURES`) and :data:`COMPONENTS`.
    """
    include = frame.myocardial & field.defined
    return {measure: {name: regional_means(values, frame.area_mm2, fractions, include)
                      for name, values in field.components(measure).items()} for measure in measures}


@dataclass(frozen=True)
class RegionalStrain:
    """The strain of one frame against a reference: per face, per region, and what it was computed on.

    Attributes
    ----------
    frame : AnatomicalFrame
        The reference surface's anatomical frame.
    field : StrainField
        Per-face strain.
    region_fractions : (m, 3) float64 array
        Each face's area share in each region (:func:`.triangle_split.region_area_fractions`).
    mean_strain : dict
        :func:`mean_strain`.
    """

    frame: AnatomicalFrame
    field: StrainField
    region_fractions: np.ndarray
    mean_strain: dict

    def document(self) -> dict:
        """strain.json's content: ``mean_strain`` and the ``global_axis`` (unit, apex towards the valves)."""
        return {"mean_strain": self.mean_strain, "global_axis": [float(x) for x in self.frame.global_longitudinal]}


def regional_strain(reference_mm: np.ndarray, deformed_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                    valve_faces: np.ndarray | None = None,
                    distances: SurfaceDistances | None = None) -> RegionalStrain:
    """Strain of ``deformed_mm`` against ``reference_mm``, per face and as regional means (the whole step).

    Parameters
    ----------
    reference_mm, deformed_mm : (n, 3) float arrays
        Two frames of a closed, outward surface in vertex correspondence (mm).
    faces : (m, 3) int array
        Their triangles.
    landmarks : Landmarks
        The reference frame's landmark sets (apex, valves).
    valve_faces : (m,) bool array, optional
        Faces labelled as valve by the repair or a preset.
    distances : SurfaceDistances, optional
        d_t, d_p, d_a on the reference (from its parcellation); computed here when not given.

    Returns
    -------
    RegionalStrain

    Raises
    ------
    FrameError, LandmarkError
        Frames that do not correspond; landmarks that leave no myocardium.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> same = regional_strain(p.ed_vertices_mm, p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces)
    >>> abs(same.mean_strain["small"]["area"]["whole"]) < 1e-12     # no motion, no strain
    True
    >>> shrunk = regional_strain(p.ed_vertices_mm, 0.9 * p.ed_vertices_mm, p.faces, p.landmarks, p.valve_faces)
    >>> round(shrunk.mean_strain["small"]["circumferential"]["whole"], 6)   # a 10% shrink everywhere
    -0.1
    """
    frame = anatomical_frame(reference_mm, faces, landmarks, valve_faces)
    field = strain_between(reference_mm, deformed_mm, faces, frame)
    if distances is None:
        distances = landmark_distances(reference_mm, faces, landmarks)
    fractions = region_area_fractions(distances.as_columns(), faces)
    return RegionalStrain(frame, field, fractions, mean_strain(field, frame, fractions))
