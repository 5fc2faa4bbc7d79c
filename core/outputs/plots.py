"""Plots a person would rather look at than read: regional volume and strain curves over the beat, strain
maps on the surface, regional EF of a cohort, as PNG files.

Drawn with numpy (:mod:`.canvas`, :mod:`.charts`), not with a plotting library, so that ``rvparc`` and
Blender (which ships none) write the same figures; the colours are the regions' everywhere (:mod:`.figure`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..parcellation.clipping import REGION_LABELS, REGIONS
from .canvas import Canvas
from .charts import TEXT_RGB, TITLE_PX, Axes, colour_bar, colour_map, legend
from .figure import REGION_RGB, VALVE_RGB, face_colour_views, scale_bar

__all__ = ["plot_volume_curves", "plot_cohort_ef", "plot_strain_curves", "plot_strain_maps", "plot_face_maps",
           "STRAIN_PANELS"]

TOTAL_RGB = (60, 60, 60)
REFERENCE_RGB = (170, 70, 160)
"""The other software's total volume curve (TomTec's), dashed beside ours."""
CURVE_RGB = [REGION_RGB[r] for r in REGIONS] + [TOTAL_RGB]


def _x_axis(n: int, times_ms) -> tuple[np.ndarray, str]:
    """The x values (times, else frame numbers) and the axis label."""
    if times_ms is None:
        return np.arange(n, dtype=np.float64), "frame"
    return np.asarray(times_ms, dtype=np.float64), "time (ms)"


def _limits(values: np.ndarray, include_zero: bool = True, room: float = 0.08) -> tuple[float, float]:
    """Data limits round the finite values, with some room (0 included when asked)."""
    finite = values[np.isfinite(values)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if not include_zero:
        span = high - low or max(abs(high), 1.0)
        return low - room * span, high + room * span
    low, high = min(low, 0.0), max(high, 0.0)
    span = high - low or max(abs(high), 1.0)
    return low - room * span * (low < 0), high + room * span


def plot_volume_curves(path, volumes_ml: np.ndarray, ed: int, es: int, times_ms=None, title: str = "",
                       reference: tuple | None = None) -> Path:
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
    reference : (times_ms (K,), volumes_ml (K,), label), optional
        Another total volume curve over the same times (TomTec's, from its report), drawn dashed beside
        ours; only with ``times_ms``.

    Returns
    -------
    Path
    """
    volumes_ml = np.asarray(volumes_ml, dtype=np.float64)
    x, xlabel = _x_axis(len(volumes_ml), times_ms)
    total = volumes_ml.sum(axis=1)
    canvas = Canvas(840, 504)
    if reference is not None and times_ms is not None:  # over our frames' times only
        reference_ms, reference_ml = (np.asarray(a, dtype=np.float64) for a in reference[:2])
        inside = (reference_ms >= np.min(x)) & (reference_ms <= np.max(x))
        reference = (reference_ms[inside], reference_ml[inside], reference[2])
    else:
        reference = None
    drawn = np.concatenate([total, reference[1] if reference is not None else []])
    largest = float(np.nanmax(drawn)) if np.isfinite(drawn).any() else 1.0  # a frame left out is NaN
    axes = Axes(canvas, (78, 44, 812, 420), _limits(x, include_zero=False, room=0.02), (0.0, 1.12 * max(largest, 1e-9)))
    axes.frame(xlabel, "volume (ml)", title or "Regional volumes over the beat")
    for frame in (ed, es):
        axes.vline(x[frame])
    for k, region in enumerate(REGIONS):
        axes.curve(x, volumes_ml[:, k], REGION_RGB[region])
    axes.curve(x, total, TOTAL_RGB, width_px=2.2)
    if reference is not None:  # on top of ours, dashed: where the two agree, both show
        axes.curve(reference[0], reference[1], REFERENCE_RGB, width_px=1.4, marker_px=None, dash_px=(6, 4))
    for frame, label in ((ed, "ED"), (es, "ES")):  # ED the largest volume, ES the smallest
        axes.note(x[frame], total[frame], f"{label} ({total[frame]:.1f} ml)", below=label == "ES")
    entries = [("Total", TOTAL_RGB)] + [(REGION_LABELS[r], REGION_RGB[r]) for r in REGIONS]
    legend(canvas, 445, 482, entries + ([(reference[2], REFERENCE_RGB)] if reference is not None else []))
    return canvas.save(path)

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
    ef = np.asarray(ef_percent, dtype=np.float64).reshape(len(subjects), 4)
    n, width = len(subjects), 0.2
    turned = n > 6
    canvas = Canvas(max(720, 72 * n + 160), 560 if turned else 504)
    right, bottom = canvas.width_px - 24, 380 if turned else 420
    axes = Axes(canvas, (78, 44, right, bottom), (-0.6, n - 0.4), _limits(ef.ravel()))
    axes.frame("", "ejection fraction (%)", "Regional ejection fraction per subject", xticks=[])
    for k in range(4):
        axes.bars(np.arange(n) + (k - 1.5) * width, ef[:, k], width, CURVE_RGB[k])
    axes.hline(0.0)
    for k, subject in enumerate(subjects):
        px = float(axes.x(k))
        if turned:
            canvas.text(px, bottom + 6, subject, 10, TEXT_RGB, "right", "middle", vertical=True)
        else:
            canvas.text(px, bottom + 6, subject, 10, TEXT_RGB, "center", "top")
    legend(canvas, 0.5 * (78 + right), canvas.height_px - 20,
           [(REGION_LABELS[r], REGION_RGB[r]) for r in REGIONS] + [("Total", TOTAL_RGB)], bars=True)
    return canvas.save(path)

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
    n = len(next(iter(curves.values())))
    x, xlabel = _x_axis(n, times_ms)
    canvas = Canvas(1320, 456)
    labels = [REGION_LABELS[r] for r in REGIONS] + ["Whole"]
    for panel, component in enumerate(STRAIN_PANELS):
        values = 100.0 * np.asarray(curves[component], dtype=np.float64)
        left = 78 + panel * 420
        axes = Axes(canvas, (left, 72, left + 340, 380), _limits(x, include_zero=False, room=0.02),
                    _limits(values, room=0.1))
        axes.frame(xlabel, "strain vs ED (%)" if panel == 0 else "", f"{component} strain")
        axes.hline(0.0)
        for frame, label in ((ed, "ED"), (es, "ES")):
            axes.vline(x[frame], label=label)
        for k in range(values.shape[1]):
            axes.curve(x, values[:, k], CURVE_RGB[k], width_px=2.2 if k == 3 else 1.5, marker_px=1.8)
            others = np.where(np.arange(n) != ed, np.abs(values[:, k]), np.nan)
            if not np.isnan(others).all():
                peak = int(np.nanargmax(others))
                axes.ring(x[peak], values[peak, k], CURVE_RGB[k])
    canvas.text(660, 20, title or "Regional strain over the beat (circles: peaks)", TITLE_PX, TEXT_RGB, "center",
                "middle")
    legend(canvas, 660, 440, list(zip(labels, CURVE_RGB)))
    return canvas.save(path)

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
    rows = []
    for label, values in maps.items():
        values = np.asarray(values, dtype=np.float64)
        finite = np.isfinite(values)
        limit = max(float(np.percentile(np.abs(values[finite]), 98)) if finite.any() else 1.0, 1e-6)
        low = -limit if symmetric else 0.0
        rgb = np.tile(np.asarray(VALVE_RGB, dtype=np.float64), (len(values), 1))
        rgb[finite] = colour_map((values[finite] - low) / (limit - low), "diverging" if symmetric else "viridis")
        rows.append((label, face_colour_views(vertices_mm, faces, rgb, apex_vertex), low, limit))
    height, width = rows[0][1].image.shape[:2]
    top = 40 if title else 12
    row_px = height + 34
    canvas = Canvas(width + 130, top + row_px * len(rows) + 10)  # the last row's scale bar
    if title:
        canvas.text(0.5 * canvas.width_px, 22, title, TITLE_PX, TEXT_RGB, "center", "middle")
    for k, (label, views, low, limit) in enumerate(rows):
        y = top + k * row_px
        canvas.text(0.5 * width, y + 14, label, TITLE_PX - 1, TEXT_RGB, "center", "middle")
        canvas.image(0, y + 28, views.image)
        scale_bar(canvas, width - 12, y + 28 + height + 6, views.px_per_mm, width / 2)  # below the views
        colour_bar(canvas, (width + 12, y + 48, width + 28, y + 28 + height - 20), low, limit,
                   "diverging" if symmetric else "viridis", unit)
    return canvas.save(path)

