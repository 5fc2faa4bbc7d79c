"""Step 5 (paper §2.1, last paragraph): end-systole by correspondence and regional ejection fraction."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .clipping import REGIONS
from .landmarks import Landmarks
from .parcellation import Parcellation, parcellate
from .surface_checks import check_frame_correspondence


@dataclass(frozen=True)
class EjectionResult:
    """ED and ES parcellations of one beat; ES used the ED surface distances (vertex correspondence)."""

    ed: Parcellation
    es: Parcellation

    @property
    def ejection_fraction_percent(self) -> dict[str, float]:
        """EF_k = (EDV_k − ESV_k) / EDV_k in percent, per region and for their sum ('total')."""
        ed, es = dict(self.ed.volumes_ml), dict(self.es.volumes_ml)
        ed["total"], es["total"] = sum(ed.values()), sum(es.values())
        return {k: ejection_fraction_percent(ed[k], es[k]) for k in (*REGIONS, "total")}

    @property
    def warnings(self) -> list[str]:
        """Results that call for a look: an ES volume larger than the ED one (negative EF)."""
        ed_ml, es_ml = sum(self.ed.volumes_ml.values()), sum(self.es.volumes_ml.values())
        if es_ml <= ed_ml:
            return []
        return [f"warning: the ES frame ({es_ml:.2f} ml) is larger than the ED frame ({ed_ml:.2f} ml), so every "
                f"ejection fraction is negative (total {self.ejection_fraction_percent['total']:.1f}%): the frames "
                "may be swapped; give them in the other order, or name them (--ed N --es N for a sequence)"]


def ejection_fraction_percent(edv_ml: float, esv_ml: float) -> float:
    """(EDV − ESV) / EDV in percent (NaN when EDV is 0)."""
    return 100.0 * (edv_ml - esv_ml) / edv_ml if edv_ml else float("nan")


def parcellate_ed_es(
    ed_vertices_mm: np.ndarray, es_vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
    progress: Callable[[str, Parcellation], None] | None = None, **options
) -> EjectionResult:
    """Parcellate ED with the landmarks, then ES with the ED distances carried by correspondence.

    Parameters
    ----------
    ed_vertices_mm, es_vertices_mm : (n, 3) float arrays
        The two frames (mm), in vertex correspondence, on the same ``faces`` (m, 3).
    landmarks : Landmarks
        Landmark vertex sets of the ED frame.
    progress : callable, optional
        ``progress('ed' | 'es', result)`` is called as each frame is done.
    **options
        Passed to :func:`.parcellation.parcellate`.
    """
    es_vertices_mm = check_frame_correspondence(len(ed_vertices_mm), es_vertices_mm, "ES frame")
    ed = parcellate(ed_vertices_mm, faces, landmarks, name="the ED frame", **options)
    if progress:
        progress("ed", ed)
    es = parcellate(es_vertices_mm, faces, distances=ed.distances, name="the ES frame", **options)
    if progress:
        progress("es", es)
    return EjectionResult(ed, es)


__all__ = ["EjectionResult", "parcellate_ed_es", "ejection_fraction_percent"]
