"""Step 5 (paper §2.1, last paragraph): regional ejection fraction from the ED and ES volumes."""
from __future__ import annotations

from dataclasses import dataclass

from .clipping import REGIONS
from .single_frame import Parcellation

__all__ = ["EjectionResult", "ejection_fraction_percent", "regional_ejection_fraction", "negative_ef_warnings"]


def ejection_fraction_percent(edv_ml: float, esv_ml: float) -> float:
    """(EDV − ESV) / EDV in percent (NaN when EDV is 0)."""
    return 100.0 * (edv_ml - esv_ml) / edv_ml if edv_ml else float("nan")


def regional_ejection_fraction(ed_ml: dict[str, float], es_ml: dict[str, float]) -> dict[str, float]:
    """EF_k = (EDV_k − ESV_k) / EDV_k in percent, per region and for their sum ('total').

    Parameters
    ----------
    ed_ml, es_ml : dict
        Regional volumes (ml) at ED and ES, keyed by :data:`.clipping.REGIONS`.
    """
    ed, es = dict(ed_ml), dict(es_ml)
    ed["total"], es["total"] = sum(ed_ml[r] for r in REGIONS), sum(es_ml[r] for r in REGIONS)
    return {k: ejection_fraction_percent(ed[k], es[k]) for k in (*REGIONS, "total")}


def negative_ef_warnings(ed_ml: float, es_ml: float, frames_hint: str = "--ed N --es N for a sequence") -> list[str]:
    """A warning line when the ES volume (ml) exceeds the ED volume (every EF is then negative)."""
    if es_ml <= ed_ml:
        return []
    return [f"warning: the ES frame ({es_ml:.2f} ml) is larger than the ED frame ({ed_ml:.2f} ml), so every "
            f"ejection fraction is negative (total {ejection_fraction_percent(ed_ml, es_ml):.1f}%): the frames "
            f"may be swapped; give them in the other order, or name them ({frames_hint})"]


@dataclass(frozen=True)
class EjectionResult:
    """ED and ES parcellations of one beat; ES used the ED surface distances (vertex correspondence).

    Attributes
    ----------
    ed, es : Parcellation
        The two frames' parcellations.
    report : list of str
        How each frame was meshed (the ES frame carries the ED volume mesh unless it would invert).
    """

    ed: Parcellation
    es: Parcellation
    report: tuple[str, ...] = ()

    @property
    def ejection_fraction_percent(self) -> dict[str, float]:
        """EF_k = (EDV_k − ESV_k) / EDV_k in percent, per region and for their sum ('total')."""
        return regional_ejection_fraction(self.ed.volumes_ml, self.es.volumes_ml)

    @property
    def warnings(self) -> list[str]:
        """Results that call for a look: an ES volume larger than the ED one (negative EF)."""
        return negative_ef_warnings(sum(self.ed.volumes_ml.values()), sum(self.es.volumes_ml.values()))
