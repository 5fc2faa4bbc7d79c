"""Chart pieces on a :class:`.canvas.Canvas`: axes with round ticks, curves, bars, legends, colour bars.

Just what the project's figures need (:mod:`.plots`), drawn with numpy so that the command line and
Blender write the same PNG files.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .canvas import Canvas, text_width_px

__all__ = ["Axes", "nice_ticks", "colour_map", "legend", "legend_width_px", "colour_bar",
           "GRID_RGB", "TEXT_RGB"]

TEXT_RGB = (40, 40, 40)
GRID_RGB = (225, 225, 225)
FRAME_RGB = (120, 120, 120)
MARK_RGB = (140, 140, 140)
FONT_PX = 11.0
TITLE_PX = 13.0
_MAPS = {  # 11 samples of matplotlib's viridis and RdBu_r (0-255), linearly interpolated
    "viridis": [[68, 1, 84], [72, 36, 117], [65, 68, 135], [53, 95, 141], [42, 120, 142], [33, 145, 140],
                [34, 168, 132], [68, 191, 112], [122, 209, 81], [189, 223, 38], [253, 231, 37]],
    "diverging": [[5, 48, 97], [32, 101, 171], [67, 147, 195], [144, 196, 221], [209, 229, 240],
                  [247, 246, 246], [253, 219, 199], [243, 164, 129], [214, 96, 77], [177, 24, 43], [103, 0, 31]],
}


def nice_ticks(low: float, high: float, most: int = 6) -> np.ndarray:
    """Round tick values (1, 2 or 5 times a power of ten apart) covering [low, high], at most ``most``+1."""
    if not (np.isfinite(low) and np.isfinite(high)) or high <= low:
        return np.array([low]) if np.isfinite(low) else np.array([0.0])
    raw = (high - low) / max(most, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 2.5, 5, 10) if m * power >= raw)
    first = math.ceil(low / step - 1e-9) * step
    return np.arange(first, high + 1e-9 * step, step)


def _label(value: float, step: float) -> str:
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
    text = f"{value:.{decimals}f}"
    return "0" if float(text) == 0 else text.replace("-", "−")


def colour_map(values: np.ndarray, name: str = "viridis") -> np.ndarray:
    """RGB (k, 3) 0-255 of ``values`` in [0, 1] (clipped) on the named map ('viridis' or 'diverging')."""
    table = np.asarray(_MAPS[name], dtype=np.float64)
    t = np.clip(np.asarray(values, dtype=np.float64), 0, 1) * (len(table) - 1)
    k = np.minimum(np.floor(t).astype(int), len(table) - 2)
    f = (t - k)[:, None]
    return table[k] * (1 - f) + table[k + 1] * f


@dataclass
class Axes:
    """A plot area on a canvas: ``box`` = (left, top, right, bottom) output pixels, data limits xlim, ylim."""

    canvas: Canvas
    box: tuple[float, float, float, float]
    xlim: tuple[float, float]
    ylim: tuple[float, float]

    def x(self, values) -> np.ndarray:
        left, _, right, _ = self.box
        lo, hi = self.xlim
        return left + (np.asarray(values, dtype=np.float64) - lo) / (hi - lo or 1.0) * (right - left)

    def y(self, values) -> np.ndarray:
        _, top, _, bottom = self.box
        lo, hi = self.ylim
        return bottom - (np.asarray(values, dtype=np.float64) - lo) / (hi - lo or 1.0) * (bottom - top)

    def frame(self, xlabel: str = "", ylabel: str = "", title: str = "", xticks=None, yticks=None,
              grid: bool = True) -> None:
        """Grid, the box, tick labels, axis labels and the title."""
        c, (left, top, right, bottom) = self.canvas, self.box
        xticks = nice_ticks(*self.xlim) if xticks is None else np.asarray(xticks, dtype=np.float64)
        yticks = nice_ticks(*self.ylim) if yticks is None else np.asarray(yticks, dtype=np.float64)
        xstep = float(np.diff(xticks).min()) if len(xticks) > 1 else 1.0
        ystep = float(np.diff(yticks).min()) if len(yticks) > 1 else 1.0
        for value in xticks:
            px = float(self.x(value))
            if grid:
                c.polyline([px, px], [top, bottom], GRID_RGB, 1.0)
            c.polyline([px, px], [bottom, bottom + 4], FRAME_RGB, 1.0)
            c.text(px, bottom + 6, _label(value, xstep), FONT_PX, TEXT_RGB, "center", "top")
        for value in yticks:
            py = float(self.y(value))
            if grid:
                c.polyline([left, right], [py, py], GRID_RGB, 1.0)
            c.polyline([left - 4, left], [py, py], FRAME_RGB, 1.0)
            c.text(left - 6, py, _label(value, ystep), FONT_PX, TEXT_RGB, "right", "middle")
        c.polyline([left, right, right, left, left], [top, top, bottom, bottom, top], FRAME_RGB, 1.0)
        if xlabel:
            c.text(0.5 * (left + right), bottom + 22, xlabel, FONT_PX, TEXT_RGB, "center", "top")
        if ylabel:
            widest = max((text_width_px(_label(v, ystep), FONT_PX) for v in yticks), default=0.0)
            c.text(left - 12 - widest, 0.5 * (top + bottom), ylabel, FONT_PX, TEXT_RGB, "center", "bottom",
                   vertical=True)
        if title:
            c.text(0.5 * (left + right), top - 8, title, TITLE_PX, TEXT_RGB, "center", "bottom")

    def curve(self, x, y, rgb, width_px: float = 1.6, marker_px: float | None = 2.2,
              dash_px: tuple[float, float] | None = None) -> None:
        """A curve through (x, y) data points (NaN: a gap), dots at the points unless ``marker_px`` is None,
        dashed with ``dash_px`` = (on, off)."""
        px, py = self.x(x), self.y(y)
        self.canvas.polyline(px, py, rgb, width_px, dash_px=dash_px)
        if marker_px:
            self.canvas.markers(px, py, rgb, marker_px)

    def ring(self, x: float, y: float, rgb, radius_px: float = 5.0) -> None:
        """A circle round the data point (x, y) (a peak)."""
        self.canvas.markers(self.x([x]), self.y([y]), rgb, radius_px, ring_px=1.4)

    def vline(self, x: float, rgb=MARK_RGB, label: str = "") -> None:
        """A dashed vertical line at data x, labelled near the top."""
        _, top, _, bottom = self.box
        px = float(self.x(x))
        self.canvas.polyline([px, px], [top, bottom], rgb, 1.0, dash_px=(4, 3))
        if label:
            self.canvas.text(px + 4, top + 12, label, FONT_PX - 1, TEXT_RGB)

    def note(self, x: float, y: float, text: str, below: bool = False) -> None:
        """``text`` just above (or below) and right of the data point (x, y), on white (draw it after the
        curves; below a minimum, above a maximum, it hides none of them); left of it where it would pass
        the axes' right edge (ED or ES the last frame)."""
        width = text_width_px(text, FONT_PX - 1)
        px, py = float(self.x(x)) + 4, float(self.y(y)) + (18 if below else -7)
        if px + width + 2 > self.box[2]:
            px = float(self.x(x)) - 4 - width
        self.canvas.fill_rect(px - 2, py - 10, px + 2 + width, py + 3, (255, 255, 255))
        self.canvas.text(px, py, text, FONT_PX - 1, TEXT_RGB)

    def hline(self, y: float, rgb=FRAME_RGB, width_px: float = 1.0) -> None:
        left, _, right, _ = self.box
        py = float(self.y(y))
        self.canvas.polyline([left, right], [py, py], rgb, width_px)

    def bars(self, x, heights, width: float, rgb) -> None:
        """Bars of data width ``width`` centred at x, from 0 to ``heights`` (NaN: none)."""
        zero = float(self.y(0.0))
        for xk, hk in zip(np.asarray(x, dtype=float), np.asarray(heights, dtype=float)):
            if np.isfinite(hk):
                self.canvas.fill_rect(float(self.x(xk - width / 2)), zero, float(self.x(xk + width / 2)),
                                      float(self.y(hk)), rgb)


def legend_width_px(entries: list[tuple[str, tuple]]) -> float:
    """The width of a :func:`legend` row of these entries (output pixels)."""
    return sum(_entry_widths(entries))


def _entry_widths(entries) -> list[float]:
    return [28 + text_width_px(label, FONT_PX) + 14 for label, _ in entries]


def legend(canvas: Canvas, centre_x: float, y: float, entries: list[tuple[str, tuple]], bars: bool = False) -> None:
    """One row of (label, colour) entries centred at ``centre_x``: a short line (or a square) and the label."""
    widths = _entry_widths(entries)
    x = centre_x - 0.5 * sum(widths)
    for (label, rgb), width in zip(entries, widths):
        if bars:
            canvas.fill_rect(x + 6, y - 5, x + 18, y + 5, rgb)
        else:
            canvas.polyline([x, x + 22], [y, y], rgb, 2.0)
            canvas.markers([x + 11], [y], rgb, 2.2)
        canvas.text(x + 28, y, label, FONT_PX, TEXT_RGB, "left", "middle")
        x += width


def colour_bar(canvas: Canvas, box: tuple[float, float, float, float], low: float, high: float,
               name: str, label: str = "") -> None:
    """A vertical colour bar in ``box`` (left, top, right, bottom) for values low..high, ticks on the right."""
    left, top, right, bottom = box
    n = max(int(bottom - top), 2)
    rgb = colour_map(np.linspace(1, 0, n), name)
    strip = np.repeat(rgb[:, None, :], max(int(right - left), 1), axis=1)
    canvas.image(left, top, np.clip(np.round(strip), 0, 255).astype(np.uint8))
    canvas.polyline([left, right, right, left, left], [top, top, bottom, bottom, top], FRAME_RGB, 1.0)
    ticks = nice_ticks(low, high, 4)
    step = float(np.diff(ticks).min()) if len(ticks) > 1 else 1.0
    for value in ticks:
        py = bottom - (value - low) / (high - low or 1.0) * (bottom - top)
        canvas.polyline([right, right + 3], [py, py], FRAME_RGB, 1.0)
        canvas.text(right + 5, py, _label(value, step), FONT_PX - 1, TEXT_RGB, "left", "middle")
    if label:
        canvas.text(right + 40, 0.5 * (top + bottom), label, FONT_PX, TEXT_RGB, "center", "top", vertical=True)
