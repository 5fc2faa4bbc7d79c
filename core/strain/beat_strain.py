"""Strain over the beat: every frame of a sequence against the reference (ED), as regional mean curves.

The reference's anatomical frame and region split are computed once; each further frame costs one
vectorised strain evaluation and the area-weighted means. The peak of a curve is its value of largest
magnitude over the frames other than the reference (signed: a shortening peak is negative), with the
frame where it occurs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FrameError
from ..parcellation.clipping import REGIONS
from .anatomical_frame import AnatomicalFrame
from .surface_strain import COMPONENTS, mean_strain, strain_between

__all__ = ["BeatStrain", "CURVE_REGIONS", "strain_over_beat"]

CURVE_REGIONS = (*REGIONS, "whole")
"""The columns of the last axis of :attr:`BeatStrain.curves`: the three regions and the whole myocardium."""


@dataclass(frozen=True)
class BeatStrain:
    """Regional mean small strain (U − I) of every frame against the reference frame (dimensionless).

    Attributes
    ----------
    reference : int
        The reference frame (ED); its row is zero.
    curves : (F, 4, 4) float64 array
        Mean strain per frame, component (:data:`.surface_strain.COMPONENTS` order) and region
        (:data:`CURVE_REGIONS` order); NaN where a region has no myocardial area.
    frame : AnatomicalFrame
        The reference's anatomical frame.
    """

    reference: int
    curves: np.ndarray
    frame: AnatomicalFrame

    def curve(self, component: str, region: str = "whole") -> np.ndarray:
        """(F,) mean ``component`` strain over the beat in ``region`` ('whole' for the myocardium)."""
        if component not in COMPONENTS or region not in CURVE_REGIONS:
            raise FrameError(f"no strain curve {component!r} in {region!r}: components {', '.join(COMPONENTS)}; "
                             f"regions {', '.join(CURVE_REGIONS)}")
        return self.curves[:, COMPONENTS.index(component), CURVE_REGIONS.index(region)]

    def peaks(self) -> dict:
        """{component: {region: {'value': peak strain, 'frame': its frame}}}; None where a curve is all NaN."""
        others = np.arange(len(self.curves)) != self.reference
        out = {}
        for c, component in enumerate(COMPONENTS):
            out[component] = {}
            for r, region in enumerate(CURVE_REGIONS):
                values = np.where(others, self.curves[:, c, r], np.nan)
                if np.isnan(values).all():
                    out[component][region] = None
                    continue
                k = int(np.nanargmax(np.abs(values)))
                out[component][region] = {"value": float(values[k]), "frame": k}
        return out


def strain_over_beat(frames_mm: np.ndarray, faces: np.ndarray, frame: AnatomicalFrame, fractions: np.ndarray,
                     reference: int, left_out: tuple[int, ...] = ()) -> BeatStrain:
    """Regional mean strain of every frame against ``frames_mm[reference]``.

    Parameters
    ----------
    frames_mm : (F, n, 3) float array
        The frames, in vertex correspondence (mm).
    faces : (m, 3) int array
        Their triangles.
    frame : AnatomicalFrame
        The reference frame's anatomical frame (:func:`.anatomical_frame.anatomical_frame`).
    fractions : (m, 3) float array
        The reference's region split (:func:`.triangle_split.region_area_fractions`).
    reference : int
        The reference frame's position.
    left_out : tuple of int
        Frames that are not valid surfaces (a beat's frames left out, :class:`..parcellation.cycle.FrameVolumes`
        'failed'): their rows are NaN, so that no peak is taken from them.

    Returns
    -------
    BeatStrain

    Raises
    ------
    FrameError
        ``reference`` is not a frame of the sequence.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.inputs.phantom import phantom_sequence
    >>> from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
    >>> from rv_parcellation.core.parcellation.triangle_split import region_area_fractions
    >>> from rv_parcellation.core.parcellation.geodesics import landmark_distances
    >>> frames, _ = phantom_sequence(p, 4)
    >>> frame = anatomical_frame(frames[0], p.faces, p.landmarks, p.valve_faces)
    >>> d = landmark_distances(frames[0], p.faces, p.landmarks)
    >>> shares = region_area_fractions(d.as_columns(), p.faces)
    >>> beat = strain_over_beat(frames, p.faces, frame, shares, reference=0)
    >>> beat.curves.shape                                        # frames, components, regions
    (4, 4, 4)
    >>> bool(np.all(beat.curves[0] == 0))                       # the reference against itself
    True
    """
    frames_mm = np.asarray(frames_mm, dtype=np.float64)
    if not 0 <= reference < len(frames_mm):
        raise FrameError(f"reference frame {reference} is not one of the {len(frames_mm)} frames (0-based)")
    curves = np.empty((len(frames_mm), len(COMPONENTS), len(CURVE_REGIONS)))
    for k, deformed in enumerate(frames_mm):
        if k in left_out and k != reference:
            curves[k] = np.nan
            continue
        field = strain_between(frames_mm[reference], deformed, faces, frame)
        small = mean_strain(field, frame, fractions, ("small",))["small"]
        curves[k] = [[small[c][r] for r in CURVE_REGIONS] for c in COMPONENTS]
    curves[reference] = np.where(np.isnan(curves[reference]), np.nan, 0.0)  # exactly, not to rounding
    return BeatStrain(reference, curves, frame)
