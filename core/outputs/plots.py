"""Plots a person would rather look at than read: regional volume and strain curves over the beat, strain
maps on the surface, regional EF of a cohort. matplotlib (the field's plotting library), drawn off-screen
(Agg) into PNG files; imported only when a plot is made, so the numerics never need it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import OptionError
from ..parcellation.clipping import REGION_LABELS, REGIONS
from .figure import REGION_RGB, VALVE_RGB, render_face_colours

__all__ = ["plot_volume_curves", "plot_cohort_ef", "plot_strain_curves", "plot_strain_maps", "PLOT_FILES",
           "can_plot", "drawable", "NOT_DRAWN"]

TOTAL_RGB = (60, 60, 60)
PLOT_FILES = frozenset({"volumes.png", "strain.png", "compare.png", "cohort_ef.png"})
"""The output files drawn with matplotlib (the region pictures are drawn by :mod:`.figure`, with numpy)."""
NOT_DRAWN = ("warning: {files} not drawn: plots need matplotlib, which this Python does not have (Blender ships "
             "none); the tables and the other files are written. pip install matplotlib, or run rvparc outside "
             "Blender, for the plots")


def can_plot() -> bool:
    """Whether matplotlib can be imported here (it is a dependency of the package, but not in Blender)."""
    from importlib.util import find_spec

    try:
        return find_spec("matplotlib") is not None
    except (ImportError, ValueError):
        return False


def drawable(names: list[str]) -> list[str]:
    """``names`` without the :data:`PLOT_FILES` when matplotlib is missing (the files a run will write)."""
    return list(names) if can_plot() else [name for name in names if name not in PLOT_FILES]


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise OptionError("plots need matplotlib: pip install matplotlib") from None
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(plt, figure, path) -> Path:
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path)
    plt.close(figure)
    return path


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
    largest = float(np.nanmax(total)) if np.isfinite(total).any() else 0.0  # a frame left out is NaN
    axes.set_ylim(0, 1.12 * max(largest, 1e-9))  # room for the ED label above the curve
    axes.set_title(title or "Regional volumes over the beat", fontsize=10)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    return _save(plt, figure, path)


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
    return _save(plt, figure, path)


STRAIN_PANELS = ("longitudinal", "circumferential", "area")
"""The components :func:`plot_strain_curves` draws, one panel each."""


def plot_strain_curves(path, curves: dict[str, np.ndarray], ed: int, es: int, times_ms=None, title: str = "") -> Path:
    """Regional mean strain over the beat (one panel per component, in %), ED and ES marked, peaks circled.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    curves : dict of str to (F, 4) float array
        Per component in :data:`STRAIN_PANELS`: mean strain (dimensionless) per frame, columns inlet,
        outflow, apical, whole myocardium.
    ed, es : int
        The ED (reference) and ES frames.
    times_ms : (F,) float array, optional
        Frame times (ms) for the x axis; frame numbers otherwise.
    title : str
        A title (the subject's name).

    Returns
    -------
    Path
    """
    plt = _pyplot()
    n = len(next(iter(curves.values())))
    x = np.arange(n) if times_ms is None else np.asarray(times_ms, dtype=np.float64)
    figure, axes = plt.subplots(1, len(STRAIN_PANELS), figsize=(11.0, 3.8), dpi=120, sharex=True)
    colours = [_colour(REGION_RGB[r]) for r in REGIONS] + [_colour(TOTAL_RGB)]
    labels = [REGION_LABELS[r] for r in REGIONS] + ["Whole"]
    for ax, component in zip(axes, STRAIN_PANELS):
        values = 100.0 * np.asarray(curves[component], dtype=np.float64)
        for k in range(values.shape[1]):
            ax.plot(x, values[:, k], "-o", color=colours[k], lw=2 if k == 3 else 1.4, ms=2.5, label=labels[k])
            others = np.where(np.arange(n) != ed, np.abs(values[:, k]), np.nan)
            if not np.isnan(others).all():
                peak = int(np.nanargmax(others))
                ax.plot(x[peak], values[peak, k], "o", ms=8, mfc="none", mec=colours[k], mew=1.4)
        for frame, label in ((ed, "ED"), (es, "ES")):
            ax.axvline(x[frame], color="0.55", ls="--", lw=1)
            ax.annotate(label, (x[frame], 0), xytext=(3, 4), textcoords="offset points", fontsize=8, color="0.25")
        ax.axhline(0, color="0.3", lw=0.8)
        ax.set_title(f"{component} strain", fontsize=10)
        ax.set_xlabel("time (ms)" if times_ms is not None else "frame")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("strain vs ED (%)")
    axes[1].legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False)
    figure.suptitle(title or "Regional strain over the beat (circles: peaks)", fontsize=10)
    return _save(plt, figure, path)


def plot_strain_maps(path, vertices_mm: np.ndarray, faces: np.ndarray, maps: dict[str, np.ndarray], apex_vertex: int,
                     title: str = "") -> Path:
    """The surface coloured by per-face strain, one row per map (both sides), each with its colour bar (%).

    The colour scale is symmetric about 0 (blue shortening, red stretching) and spans the 98th percentile
    of |strain| of the map, so a few extreme faces do not wash it out; faces without a value (valves,
    no direction: NaN) are grey.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    vertices_mm : (n, 3) float array
        The surface drawn (the reference frame), mm.
    faces : (m, 3) int array
        Its triangles, oriented outward.
    maps : dict of str to (m,) float array
        Title -> strain per face (dimensionless).
    apex_vertex : int
        The vertex drawn at the bottom.
    title : str
        A title above the maps.

    Returns
    -------
    Path
    """
    percent = {label: 100.0 * np.asarray(values, dtype=np.float64) for label, values in maps.items()}
    return plot_face_maps(path, vertices_mm, faces, percent, apex_vertex, title, "strain (%)", symmetric=True)


def plot_face_maps(path, vertices_mm: np.ndarray, faces: np.ndarray, maps: dict[str, np.ndarray], apex_vertex: int,
                   title: str = "", unit: str = "", symmetric: bool = False) -> Path:
    """The surface coloured by per-face values, one row per map (both sides), each with its colour bar.

    The scale spans the 98th percentile of |value| (symmetric about 0 in blue-white-red when
    ``symmetric``, else 0 to it in viridis); NaN faces are grey.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    vertices_mm : (n, 3) float array
        The surface drawn (mm).
    faces : (m, 3) int array
        Its triangles, oriented outward.
    maps : dict of str to (m,) float array
        Title -> value per face, in ``unit``.
    apex_vertex : int
        The vertex drawn at the bottom.
    title : str
        A title above the maps.
    unit : str
        The colour bars' label.
    symmetric : bool
        A diverging scale about 0.

    Returns
    -------
    Path
    """
    plt = _pyplot()
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    cmap = colormaps["RdBu_r" if symmetric else "viridis"]
    rows = []
    for label, values in maps.items():
        values = np.asarray(values, dtype=np.float64)
        finite = np.isfinite(values)
        limit = max(float(np.percentile(np.abs(values[finite]), 98)) if finite.any() else 1.0, 1e-6)
        norm = Normalize(-limit, limit) if symmetric else Normalize(0.0, limit)
        rgb = np.tile(np.asarray(VALVE_RGB, dtype=np.float64), (len(values), 1))
        rgb[finite] = 255.0 * cmap(norm(values[finite]))[:, :3]
        rows.append((label, render_face_colours(vertices_mm, faces, rgb, apex_vertex), norm))
    height, width = rows[0][1].shape[:2]
    figure, axes = plt.subplots(len(rows), 1, figsize=(1.2 + 3.6 * width / height, 3.6 * len(rows)), dpi=120,
                                squeeze=False)
    for ax, (label, image, norm) in zip(axes[:, 0], rows):
        ax.imshow(image)
        ax.set_axis_off()
        ax.set_title(label, fontsize=10)
        figure.colorbar(ScalarMappable(norm, cmap), ax=ax, fraction=0.04, pad=0.02, label=unit)
    if title:
        figure.suptitle(title, fontsize=10)
    return _save(plt, figure, path)
