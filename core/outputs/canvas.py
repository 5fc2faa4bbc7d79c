"""A small raster canvas in numpy: anti-aliased lines, markers, rectangles, text and images, written as PNG.

The figures are drawn with it (:mod:`.charts`, :mod:`.plots`, :mod:`.figure`) so that ``rvparc`` and
Blender, which ships no plotting library, write the same files. Everything is drawn twice as large as
the output and averaged down (:data:`SUPERSAMPLE`), which anti-aliases edges. Text uses the glyphs
of ``glyphs.npz`` (DejaVu Sans coverage, made by ``tools/make_glyphs.py``).

Coordinates are output pixels, x to the right and y down, (0, 0) the top-left corner of the image; colours
are RGB 0-255.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..mesh.topology import ranks_within

__all__ = ["Canvas", "text_width_px"]

SUPERSAMPLE = 2
"""Each output pixel is drawn as SUPERSAMPLE x SUPERSAMPLE samples and averaged (with edges that are
themselves soft over one sample, 2 is as smooth to the eye as 3, at less than half the cost)."""
GLYPHS = Path(__file__).with_name("glyphs.npz")


@dataclass(frozen=True)
class _Font:
    index: dict
    atlas: np.ndarray  # (h, w) float coverage 0..1
    boxes: np.ndarray  # (g, 3) x, width, height in the atlas
    metrics: np.ndarray  # (g, 3) bearing x, bearing y (above the baseline), advance; px at em_px
    em_px: float
    ascender_px: float
    descender_px: float


@lru_cache(maxsize=1)
def _font() -> _Font:
    with np.load(GLYPHS) as data:
        characters = str(data["characters"])
        return _Font({c: k for k, c in enumerate(characters)}, data["atlas"].astype(np.float32) / 255.0,
                     data["boxes"], data["metrics"].astype(np.float64), float(data["em_px"]),
                     float(data["ascender_px"]), float(data["descender_px"]))


def _glyph_index(font: _Font, character: str) -> int:
    return font.index.get(character, font.index["?"])


def text_width_px(text: str, size_px: float) -> float:
    """The width of ``text`` set at ``size_px`` (the em, in output pixels)."""
    font = _font()
    return sum(font.metrics[_glyph_index(font, c), 2] for c in text) * size_px / font.em_px


@lru_cache(maxsize=4096)
def _scaled_glyph(k: int, scale: float) -> np.ndarray:
    """Glyph ``k``'s coverage resampled by ``scale`` (bilinear, the pixel centres mapped back)."""
    font = _font()
    x0, width, height = (int(v) for v in font.boxes[k])
    bitmap = font.atlas[:height, x0:x0 + width]
    out_h, out_w = max(1, int(round(height * scale))), max(1, int(round(width * scale)))
    ys = np.clip((np.arange(out_h) + 0.5) / scale - 0.5, 0, height - 1)
    xs = np.clip((np.arange(out_w) + 0.5) / scale - 0.5, 0, width - 1)
    y0, x0_ = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, height - 1), np.minimum(x0_ + 1, width - 1)
    fy, fx = (ys - y0)[:, None], (xs - x0_)[None, :]
    top = bitmap[y0][:, x0_] * (1 - fx) + bitmap[y0][:, x1] * fx
    bottom = bitmap[y1][:, x0_] * (1 - fx) + bitmap[y1][:, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


class Canvas:
    """An RGB image to draw on.

    Parameters
    ----------
    width_px, height_px : int
        The output image's size (pixels).
    background : tuple of 3 int
        RGB 0-255.
    """

    def __init__(self, width_px: int, height_px: int, background=(255, 255, 255)) -> None:
        self.width_px, self.height_px, self.s = int(width_px), int(height_px), SUPERSAMPLE
        self.rgb = np.empty((self.height_px * self.s, self.width_px * self.s, 3), dtype=np.float32)
        self.rgb[:] = np.asarray(background, dtype=np.float32)

    # --- compositing --------------------------------------------------------------------------------

    def _blend(self, top: int, left: int, coverage: np.ndarray, rgb) -> None:
        """Paint ``rgb`` with ``coverage`` (0..1, samples) whose top-left sample is (top, left); clipped."""
        h, w = coverage.shape
        t0, l0 = max(top, 0), max(left, 0)
        t1, l1 = min(top + h, self.rgb.shape[0]), min(left + w, self.rgb.shape[1])
        if t1 <= t0 or l1 <= l0:
            return
        a = coverage[t0 - top:t1 - top, l0 - left:l1 - left]
        rows, columns = np.nonzero(a > 0)  # a line's box is mostly empty: touch only what it covers
        if rows.size == 0:
            return
        if rows.size > 0.5 * a.size:
            self.rgb[t0:t1, l0:l1] = _mixed(self.rgb[t0:t1, l0:l1], a[:, :, None], rgb)
            return
        self.rgb[rows + t0, columns + l0] = _mixed(self.rgb[rows + t0, columns + l0], a[rows, columns, None], rgb)

    def fill_rect(self, x0: float, y0: float, x1: float, y1: float, rgb) -> None:
        """A filled rectangle from (x0, y0) to (x1, y1) (output pixels, any order)."""
        s = self.s
        (x0, x1), (y0, y1) = sorted((x0 * s, x1 * s)), sorted((y0 * s, y1 * s))
        top, left = int(np.floor(y0)), int(np.floor(x0))
        ys = np.arange(top, int(np.ceil(y1))) + 0.5
        xs = np.arange(left, int(np.ceil(x1))) + 0.5
        cover_y = np.clip(np.minimum(ys + 0.5, y1) - np.maximum(ys - 0.5, y0), 0, 1)
        cover_x = np.clip(np.minimum(xs + 0.5, x1) - np.maximum(xs - 0.5, x0), 0, 1)
        self._blend(top, left, np.outer(cover_y, cover_x), rgb)

    def polyline(self, xs, ys, rgb, width_px: float = 1.5, dash_px: tuple[float, float] | None = None) -> None:
        """A line through the points (round joins and ends); NaN points break it; ``dash_px`` = (on, off)."""
        points = np.column_stack([np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)]) * self.s
        segments = [(points[k], points[k + 1]) for k in range(len(points) - 1)
                    if np.isfinite(points[k]).all() and np.isfinite(points[k + 1]).all()]
        if dash_px is not None:
            segments = list(_dashes(segments, dash_px[0] * self.s, dash_px[1] * self.s))
        if not segments:
            if len(points) == 1 and np.isfinite(points[0]).all():
                self.markers([xs[0]], [ys[0]], rgb, width_px / 2)
            return
        ends = np.array(segments)  # (k, 2, 2)
        rows, columns, coverage = _segments_coverage(ends, 0.5 * width_px * self.s, self.rgb.shape[:2])
        if rows.size:
            self._blend_at(rows, columns, coverage, rgb)

    def _blend_at(self, rows: np.ndarray, columns: np.ndarray, coverage: np.ndarray, rgb) -> None:
        """Paint ``rgb`` with ``coverage`` at the samples (rows, columns), each sample once (its largest)."""
        flat = rows * self.rgb.shape[1] + columns
        order = np.lexsort((-coverage, flat))
        first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
        rows, columns = rows[first], columns[first]
        self.rgb[rows, columns] = _mixed(self.rgb[rows, columns], coverage[first, None], rgb)

    def markers(self, xs, ys, rgb, radius_px: float = 2.5, ring_px: float | None = None) -> None:
        """Discs at the points (NaN skipped); with ``ring_px``, circles of that line width instead."""
        s = self.s
        for x, y in zip(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            cx, cy, r = x * s, y * s, radius_px * s
            top, left = int(np.floor(cy - r - 2)), int(np.floor(cx - r - 2))
            size = int(np.ceil(2 * r + 4))
            gy, gx = np.mgrid[top:top + size, left:left + size] + 0.5
            d = np.hypot(gx - cx, gy - cy)
            if ring_px is None:
                coverage = np.clip(r + 0.5 - d, 0, 1)
            else:
                coverage = np.clip(0.5 * ring_px * s + 0.5 - np.abs(d - r), 0, 1)
            self._blend(top, left, coverage.astype(np.float32), rgb)

    def text(self, x: float, y: float, text: str, size_px: float = 11.0, rgb=(0, 0, 0), align: str = "left",
             valign: str = "baseline", vertical: bool = False) -> float:
        """Write ``text`` at (x, y); its width (output pixels).

        Parameters
        ----------
        align : 'left', 'center' or 'right'
            Where x is along the text.
        valign : 'baseline', 'top', 'middle' or 'bottom'
            Where y is across it.
        vertical : bool
            Read from bottom to top (a y axis's label); x and y then refer to the turned text.
        """
        font, s = _font(), self.s
        scale = size_px * s / font.em_px
        width = text_width_px(text, size_px)
        ascent, descent = font.ascender_px * scale, font.descender_px * scale
        block = np.zeros((int(np.ceil(ascent + descent)) + 2, int(np.ceil(width * s)) + 4), dtype=np.float32)
        pen = 1.0
        for character in text:
            k = _glyph_index(font, character)
            bearing_x, bearing_y, advance = font.metrics[k] * scale
            if character != " ":
                glyph = _scaled_glyph(k, round(scale, 4))
                top, left = int(round(ascent - bearing_y)) + 1, int(round(pen + bearing_x))
                h, w = min(glyph.shape[0], block.shape[0] - top), min(glyph.shape[1], block.shape[1] - left)
                if h > 0 and w > 0 and top >= 0 and left >= 0:
                    view = block[top:top + h, left:left + w]
                    np.maximum(view, glyph[:h, :w], out=view)
            pen += advance
        offset_x = {"left": 0.0, "center": 0.5, "right": 1.0}[align] * width * s
        offset_y = {"baseline": ascent + 1, "top": 0.0, "middle": 0.5 * block.shape[0],
                    "bottom": float(block.shape[0])}[valign]
        if vertical:
            block = np.rot90(block)
            top, left = int(round(y * s - block.shape[0] + offset_x)), int(round(x * s - offset_y))
        else:
            top, left = int(round(y * s - offset_y)), int(round(x * s - offset_x))
        self._blend(top, left, block, rgb)
        return width

    def image(self, x: float, y: float, rgb_image: np.ndarray) -> None:
        """Place an RGB image (h, w, 3) uint8, one pixel per output pixel, its top-left corner at (x, y)."""
        s = self.s
        big = np.repeat(np.repeat(np.asarray(rgb_image, dtype=np.float32), s, axis=0), s, axis=1)
        top, left = int(round(y * s)), int(round(x * s))
        h, w = min(big.shape[0], self.rgb.shape[0] - top), min(big.shape[1], self.rgb.shape[1] - left)
        if h > 0 and w > 0:
            self.rgb[top:top + h, left:left + w] = big[:h, :w]

    def pixels(self) -> np.ndarray:
        """The image: (height_px, width_px, 3) uint8."""
        s, h, w = self.s, self.height_px, self.width_px
        rows = self.rgb.reshape(h, s, w * s * 3).sum(axis=1)  # the samples of each pixel row, then column
        averaged = rows.reshape(h, w, s, 3).sum(axis=2) / (s * s)
        return np.clip(np.round(averaged), 0, 255).astype(np.uint8)

    def save(self, path) -> Path:
        """Write the image as a PNG; the path."""
        from .figure import write_png

        return write_png(path, self.pixels())


def _mixed(covered: np.ndarray, coverage: np.ndarray, rgb) -> np.ndarray:
    """``rgb`` laid over the samples ``covered`` (..., 3) with ``coverage`` (..., 1), 0..1."""
    return covered + coverage * (np.asarray(rgb, dtype=np.float32) - covered)


def _segments_coverage(ends: np.ndarray, half: float, shape: tuple[int, int]):
    """The samples segments (k, 2, 2) of half width ``half`` (samples) cover, with round ends: (rows,
    columns, coverage), vectorised over every (segment, sample of its box) pair; inside ``shape``."""
    ends = _pieces(ends, max(8.0, 4.0 * half))  # short pieces: their boxes hold little but the line
    low = np.floor(ends.min(axis=1) - half - 1).astype(np.int64)
    high = np.ceil(ends.max(axis=1) + half + 1).astype(np.int64)
    low, high = np.maximum(low, 0), np.minimum(high, [shape[1], shape[0]])
    box = np.maximum(high - low, 0)
    count = box[:, 0] * box[:, 1]
    k = np.repeat(np.arange(len(ends)), count)
    local = ranks_within(count)
    columns, rows = low[k, 0] + local % np.maximum(box[k, 0], 1), low[k, 1] + local // np.maximum(box[k, 0], 1)
    a, ab = ends[k, 0], ends[k, 1] - ends[k, 0]
    gx, gy = columns + 0.5 - a[:, 0], rows + 0.5 - a[:, 1]
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip((gx * ab[:, 0] + gy * ab[:, 1]) / np.where(length2 > 0, length2, 1.0), 0, 1)
    coverage = np.clip(half + 0.5 - np.hypot(gx - t * ab[:, 0], gy - t * ab[:, 1]), 0, 1).astype(np.float32)
    keep = coverage > 0
    return rows[keep], columns[keep], coverage[keep]


def _pieces(ends: np.ndarray, longest: float) -> np.ndarray:
    """The segments (k, 2, 2) cut into pieces at most ``longest`` long."""
    lengths = np.hypot(*(ends[:, 1] - ends[:, 0]).T)
    n = np.maximum(np.ceil(lengths / longest).astype(np.int64), 1)
    k = np.repeat(np.arange(len(ends)), n)
    j = ranks_within(n)
    a, d = ends[k, 0], (ends[k, 1] - ends[k, 0]) / n[k, None]
    return np.stack([a + d * j[:, None], a + d * (j[:, None] + 1)], axis=1)


def _dashes(segments, on: float, off: float):
    """The pieces of the segments that are 'on' in a dash pattern running along the whole polyline."""
    phase = 0.0
    period = on + off
    for a, b in segments:
        length = float(np.hypot(*(b - a)))
        start = 0.0
        while start < length:
            position = (phase + start) % period
            if position < on:
                stop = min(length, start + on - position)
                yield a + (b - a) * (start / length), a + (b - a) * (stop / length)
            else:
                stop = min(length, start + period - position)
            start = stop
        phase = (phase + length) % period
