"""The numpy canvas and charts the figures are drawn with (core/outputs/canvas.py, charts.py, plots.py).

Geometry that can be checked exactly: anti-aliasing keeps a line's and a rectangle's ink (their area), a
curve lands where its axes say, text sits where it is anchored and scales with its size, the scale bar
is as long as its label says.
"""
from __future__ import annotations

import numpy as np
import pytest
from support.png import read_png

from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.outputs.canvas import Canvas, text_width_px
from rv_parcellation.core.outputs.charts import Axes, colour_map, nice_ticks
from rv_parcellation.core.outputs.figure import REGION_RGB, VALVE_RGB, _region_views, regions_figure
from rv_parcellation.core.outputs.plots import REFERENCE_RGB, TOTAL_RGB, plot_volume_curves
from rv_parcellation.core.parcellation.geodesics import landmark_distances


def _ink(canvas: Canvas) -> np.ndarray:
    """How much of each pixel is covered by black on white (0..1)."""
    return 1.0 - canvas.pixels()[..., 0].astype(np.float64) / 255.0


@pytest.mark.parametrize("width_px", [1.0, 2.0, 3.5])
@pytest.mark.parametrize("y", [10.0, 10.5, 10.33])
def test_a_line_keeps_its_area_wherever_it_falls_between_pixels(width_px, y):
    canvas = Canvas(60, 30)
    canvas.polyline([10, 50], [y, y], (0, 0, 0), width_px)
    column = _ink(canvas)[:, 30]
    assert column.sum() == pytest.approx(width_px, abs=0.02 + 0.005 * 255 / 255)
    assert np.sum(column * np.arange(30)) / column.sum() + 0.5 == pytest.approx(y, abs=0.05)  # its centre


def test_a_rectangle_keeps_its_area_and_a_dash_pattern_its_duty_cycle():
    canvas = Canvas(40, 40)
    canvas.fill_rect(5.25, 6.5, 25.75, 16.0, (0, 0, 0))
    assert _ink(canvas).sum() == pytest.approx(20.5 * 9.5, rel=2e-3)
    dashed = Canvas(220, 20)
    dashed.polyline([10, 210], [10, 10], (0, 0, 0), 1.0, dash_px=(4, 3))
    n_dashes = 29  # 200 px = 28 periods of 7 and a last dash of 4; each dash 4 px long with round ends
    assert _ink(dashed).sum() == pytest.approx(n_dashes * (4 * 1.0 + np.pi / 4 * 1.0**2), rel=0.01)


def test_text_sits_where_it_is_anchored_and_scales_with_its_size():
    assert text_width_px("WWW", 11) > 2 * text_width_px("iii", 11)
    assert text_width_px("Inlet 65.9 ml", 22) == pytest.approx(2 * text_width_px("Inlet 65.9 ml", 11))
    for align, expected in (("left", 40 + 0.5 * text_width_px("Hello", 16)), ("center", 100.0),
                            ("right", 160 - 0.5 * text_width_px("Hello", 16))):
        canvas = Canvas(200, 60)
        x = {"left": 40.0, "center": 100.0, "right": 160.0}[align]
        width = canvas.text(x, 40, "Hello", 16, (0, 0, 0), align)
        ink = _ink(canvas)
        columns = np.flatnonzero(ink.sum(axis=0) > 0.05)
        rows = np.flatnonzero(ink.sum(axis=1) > 0.05)
        assert width == pytest.approx(text_width_px("Hello", 16))
        assert 0.5 * (columns[0] + columns[-1] + 1) == pytest.approx(expected, abs=2.5), align
        assert rows[-1] < 41 and rows[0] > 40 - 16  # above the baseline, within the em
    turned = Canvas(60, 200)
    turned.text(30, 100, "Hello", 16, (0, 0, 0), "center", "middle", vertical=True)
    ink = _ink(turned)
    rows, columns = np.flatnonzero(ink.sum(axis=1) > 0.05), np.flatnonzero(ink.sum(axis=0) > 0.05)
    assert rows[-1] - rows[0] + 1 == pytest.approx(text_width_px("Hello", 16), abs=3)  # read bottom to top
    assert columns[-1] - columns[0] < 16


def test_names_with_accented_latin_letters_are_drawn_with_their_own_glyphs():
    """'Patiënt Ünï' came out as 'Pati?nt ?n?' in every figure title: the glyphs held ASCII and a few signs."""
    def drawn(text):
        canvas = Canvas(300, 40)
        canvas.text(10, 30, text, 16, (0, 0, 0))
        return _ink(canvas)

    for name, plain in (("Patiënt Ünï é — Łódź", "Patient Uni e - Lodz"), ("Şule Ørsted Çağ", "Sule Orsted Cag")):
        accented, question = drawn(name), drawn("".join("?" if c not in plain else c for c in name))
        assert not np.allclose(accented, question), name  # no letter fell back to '?'
        assert text_width_px(name, 16) == pytest.approx(text_width_px(plain, 16), rel=0.15)
    assert np.allclose(drawn("测"), drawn("?"))  # what the glyphs lack is still drawn as '?'


def test_round_ticks_cover_the_range_and_colour_maps_end_on_their_tables():
    for low, high in ((0, 124.3), (-41.2, 3.0), (0.0, 0.013), (350, 1010)):
        ticks = nice_ticks(low, high)
        step = ticks[1] - ticks[0]
        mantissa = step / 10 ** np.floor(np.log10(step))
        assert any(np.isclose(mantissa, m) for m in (1, 2, 2.5, 5)), (low, high, step)
        assert ticks[0] >= low - 1e-12 and ticks[0] - low < step and high - ticks[-1] < step
        assert 3 <= len(ticks) <= 7
    np.testing.assert_allclose(colour_map(np.array([0.0, 0.5, 1.0]), "diverging"),
                               [[5, 48, 97], [247, 246, 246], [103, 0, 31]])
    np.testing.assert_allclose(colour_map(np.array([-1.0, 2.0])), [[68, 1, 84], [253, 231, 37]])


def test_a_curve_is_drawn_where_its_axes_put_its_values(tmp_path):
    volumes = np.array([[60.0, 30.0, 20.0], [50.0, 25.0, 15.0], [40.0, 20.0, 10.0], [55.0, 28.0, 18.0]])
    image = read_png(plot_volume_curves(tmp_path / "v.png", volumes, 0, 2))
    total_like = np.abs(image.astype(int) - TOTAL_RGB).max(axis=-1) < 25
    # The axes of plot_volume_curves: box (78, 44, 812, 420), x from -0.06 to 3.06, y from 0 to 1.12 x 110.
    axes = Axes(None, (78, 44, 812, 420), (-0.06, 3.06), (0.0, 1.12 * 110.0))
    for frame, total in enumerate(volumes.sum(axis=1)):
        px, py = int(axes.x(frame)), float(axes.y(total))
        rows = 44 + np.flatnonzero(total_like[44:420, px])  # inside the axes (the tick labels are dark too)
        assert rows.size and abs(np.median(rows) - py) < 3, frame


def test_tomtecs_curve_is_drawn_dashed_over_its_times_where_its_values_are(tmp_path):
    volumes = np.array([[60.0, 30.0, 20.0], [50.0, 25.0, 15.0], [40.0, 20.0, 10.0], [55.0, 28.0, 18.0]])
    times = np.array([0.0, 100.0, 200.0, 300.0])
    curve_ms = np.linspace(-50.0, 350.0, 81)  # runs past our frames on both sides: drawn over ours only
    curve_ml = np.interp(curve_ms, times, volumes.sum(axis=1)) + 8.0
    image = read_png(plot_volume_curves(tmp_path / "v.png", volumes, 0, 2, times, reference=(curve_ms, curve_ml, "X")))
    theirs = np.abs(image.astype(int) - REFERENCE_RGB).max(axis=-1) < 30
    axes = Axes(None, (78, 44, 812, 420), (-6.0, 306.0), (0.0, 1.12 * 118.0))  # the box, x with 2% room
    for t in (40.0, 150.0, 260.0):
        rows = 44 + np.flatnonzero(theirs[44:420, int(axes.x(t)) - 3:int(axes.x(t)) + 4].any(axis=1))
        assert rows.size and abs(np.median(rows) - axes.y(np.interp(t, curve_ms, curve_ml))) < 4, t
    assert not theirs[44:420, :int(axes.x(0.0)) - 2].any()  # nothing before our first frame
    plain = read_png(plot_volume_curves(tmp_path / "p.png", volumes, 0, 2, times))
    assert not (np.abs(plain.astype(int) - REFERENCE_RGB).max(axis=-1) < 30).any()
    untimed = read_png(plot_volume_curves(tmp_path / "u.png", volumes, 0, 2, None, reference=(curve_ms, curve_ml, "X")))
    assert not (np.abs(untimed.astype(int) - REFERENCE_RGB).max(axis=-1) < 30).any()  # frames on x: no ms


def test_the_ed_label_of_a_beat_ending_on_ed_stays_inside_the_figure(tmp_path):
    """'ED (98.' was cut at the right edge when ED was the last frame (a real TomTec export)."""
    volumes = np.array([[40.0, 20.0, 10.0], [50.0, 25.0, 15.0], [55.0, 28.0, 18.0], [60.0, 30.0, 20.0]])
    image = read_png(plot_volume_curves(tmp_path / "v.png", volumes, 3, 0))
    dark = np.abs(image.astype(int)).max(axis=-1) < 90  # the label's glyphs (the total curve is lighter)
    py = int(Axes(None, (78, 44, 812, 420), (-0.06, 3.06), (0.0, 1.12 * 110.0)).y(110.0))
    label_rows = dark[py - 14: py - 2]
    assert not label_rows[:, 812:].any()  # nothing right of the axes at the label's height
    assert label_rows[:, 600:812].sum() > 30  # the label, left of the point


def test_the_regions_figure_has_a_true_scale_bar_and_lists_valves_only_when_seen(tmp_path):
    phantom = make_phantom(resolution=20)
    d = landmark_distances(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks).as_columns()
    volumes = {"inlet": 60.0, "outflow": 30.0, "apical": 20.0}
    views = _region_views(phantom.ed_vertices_mm, phantom.faces, d, phantom.valve_faces, 420)
    assert views.valves_seen
    span_mm = np.ptp(phantom.ed_vertices_mm, axis=0).max()
    assert views.px_per_mm == pytest.approx((420 - 1) / (1.1 * span_mm), rel=0.3)
    image = read_png(regions_figure(tmp_path / "r.png", phantom.ed_vertices_mm, phantom.faces, d,
                                    phantom.valve_faces, volumes, title="phantom"))
    h, w = views.image.shape[:2]
    # the bar: the longest run of the text's grey just below the views (on them, it hid a surface that
    # reached their bottom right corner: HC 42's ES frame), and nothing of it on the views
    band = np.abs(image[34 + h:34 + h + 12].astype(int) - 40).max(axis=-1) <= 3
    on_views = np.abs(image[34:34 + h].astype(int) - 40).max(axis=-1) <= 3
    assert on_views.sum(axis=1).max() < 0.5 * min(mm * views.px_per_mm for mm in (100, 50, 20, 10, 5))
    def longest_run(row):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(int), [0]])))
        return int((edges[1::2] - edges[::2]).max(initial=0))

    length_px = max(longest_run(row) for row in band)  # the bar, not its label beside it
    assert any(abs(length_px - mm * views.px_per_mm) <= 2 for mm in (100, 50, 20, 10, 5))
    for rgb in (*REGION_RGB.values(), VALVE_RGB):  # the legend's swatches (12 x 10 px) below the views
        assert _solid_pixels(image[34 + h:], rgb) >= 60, rgb
    without = read_png(regions_figure(tmp_path / "n.png", phantom.ed_vertices_mm, phantom.faces, d, None, volumes))
    assert _solid_pixels(without[34 + h:], VALVE_RGB) == 0  # no valve swatch


def _solid_pixels(image: np.ndarray, rgb) -> int:
    """Pixels of colour ``rgb`` whose eight neighbours have it too (a swatch, not the edge of a letter)."""
    from scipy.ndimage import binary_erosion

    return int(binary_erosion(np.abs(image.astype(int) - rgb).max(axis=-1) < 3, np.ones((3, 3))).sum())
