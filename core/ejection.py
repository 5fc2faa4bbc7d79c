"""Step 5 (paper §2.1, last paragraph): end-systole by correspondence and regional ejection fraction."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .clipping import REGIONS
from .landmarks import Landmarks
from .parcellation import Parcellation, parcellate
from .repair import check_frame_correspondence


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
        return {k: 100.0 * (ed[k] - es[k]) / ed[k] for k in (*REGIONS, "total")}


def ejection_fraction_percent(edv_ml: float, esv_ml: float) -> float:
    """(EDV − ESV) / EDV in percent."""
    return 100.0 * (edv_ml - esv_ml) / edv_ml


def pick_ed_es(total_volumes_ml) -> tuple[int, int]:
    """Frames to use when neither the file nor the user names them: ED = largest, ES = smallest volume."""
    v = np.asarray(total_volumes_ml, dtype=np.float64)
    return int(np.argmax(v)), int(np.argmin(v))


def parcellate_ed_es(
    ed_vertices_mm: np.ndarray, es_vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
    progress: Callable[[str, Parcellation], None] | None = None, **options
) -> EjectionResult:
    """Parcellate ED with the landmarks, then ES with the ED distances carried by correspondence.

    ``progress('ed' | 'es', result)`` is called as each frame is done; ``options`` go to parcellate.
    """
    es_vertices_mm = check_frame_correspondence(len(ed_vertices_mm), es_vertices_mm, "ES frame")
    ed = parcellate(ed_vertices_mm, faces, landmarks, **options)
    if progress:
        progress("ed", ed)
    es = parcellate(es_vertices_mm, faces, distances=ed.distances, **options)
    if progress:
        progress("es", es)
    return EjectionResult(ed, es)
