"""Plots a person would rather look at than read: regional volume curves over the beat, regional EF of a
cohort. matplotlib (the field's plotting library), drawn off-screen (Agg) into PNG files; imported only
when a plot is made, so the numerics never need it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .clipping import REGION_LABELS, REGIONS
from .errors import OptionError
from .figure import REGION_RGB

__all__ = ["plot_volume_curves", "plot_cohort_ef"]

TOTAL_RGB = (60, 60, 60)


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise OptionError("plots need matplotlib: pip install matplotlib") from None
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _colour(rgb) -> tuple[float, float, float]:
    return tuple(c / 255 for c in rgb)


def plot_volume_curves(path, volumes_ml: np.ndarray, ed: int, es: int, times_ms=None, title: str = "") -> Path:
    """Regional and total volume over the beat, ED and ES marked, as a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    volumes_ml : (F, 3) float array
        Regional volumes per frame (ml), columns in :data:`.clipping.REGIONS` order.
    ed, es : int
        The ED and ES frames.
    times_ms : (F,) float array, optional
        Frame times (ms) for the x axis; frame numbers otherwise.
    title : str
        A title (the subject's name).

    Returns
    -------
    Path
    """
    plt = _pyplot()
    volumes_ml = np.asarray(volumes_ml, dtype=np.float64)
    x = np.arange(len(volumes_ml)) if times_ms is None else np.asarray(times_ms, dtype=np.float64)
    figure, axes = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    total = volumes_ml.sum(axis=1)
    axes.plot(x, total, "-o", color=_colour(TOTAL_RGB), lw=2, ms=3, label="Total")
    for k, region in enumerate(REGIONS):
        axes.plot(x, volumes_ml[:, k], "-o", color=_colour(REGION_RGB[region]), lw=1.6, ms=3,
                  label=REGION_LABELS[region])
    for frame, label in ((ed, "ED"), (es, "ES")):
        axes.axvline(x[frame], color="0.55", ls="--", lw=1)
        axes.annotate(f"{label} ({total[frame]:.1f} ml)", (x[frame], total[frame]), xytext=(4, 6),
                      textcoords="offset points", fontsize=8, color="0.25")
    axes.set_xlabel("time (ms)" if times_ms is not None else "frame")
    axes.set_ylabel("volume (ml)")
    axes.set_ylim(0, 1.12 * max(float(total.max()), 1e-9))  # room for the ED label above the curve
    axes.set_title(title or "Regional volumes over the beat", fontsize=10)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path)
    plt.close(figure)
    return path


def plot_cohort_ef(path, subjects: list[str], ef_percent: np.ndarray) -> Path:
    """Regional and total EF per subject (grouped bars), as a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    subjects : list of str
        Subject names, one per row of ``ef_percent``.
    ef_percent : (S, 4) float array
        EF per subject: inlet, outflow, apical, total (%).

    Returns
    -------
    Path
    """
    plt = _pyplot()
    ef = np.asarray(ef_percent, dtype=np.float64).reshape(len(subjects), 4)
    x = np.arange(len(subjects))
    width = 0.2
    figure, axes = plt.subplots(figsize=(max(6.0, 0.6 * len(subjects) + 2), 4.2), dpi=120)
    colours = [_colour(REGION_RGB[r]) for r in REGIONS] + [_colour(TOTAL_RGB)]
    labels = [REGION_LABELS[r] for r in REGIONS] + ["Total"]
    for k in range(4):
        axes.bar(x + (k - 1.5) * width, ef[:, k], width, color=colours[k], label=labels[k])
    axes.set_xticks(x, subjects, rotation=45 if len(subjects) > 6 else 0, ha="right" if len(subjects) > 6 else "center",
                    fontsize=8)
    axes.set_ylabel("ejection fraction (%)")
    axes.axhline(0, color="0.3", lw=0.8)
    axes.set_title("Regional ejection fraction per subject", fontsize=10)
    axes.grid(axis="y", alpha=0.3)
    axes.legend(fontsize=8, ncol=4, frameon=False)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path)
    plt.close(figure)
    return path
