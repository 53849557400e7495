"""The job figures' text canvas (ocp.app.agg_text) against matplotlib's own Agg canvas: each
string drawn alone must land where matplotlib draws it (ink centroid within 0.9 px, ink box
within 1 px, the same ink within 5 %, which a 1 px shift or a missed rotation fails); what it
leaves to matplotlib (mathtext, scripts that need shaping) must be matplotlib's pixels."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure

from ocp.app import agg_text
from ocp.app.plots import DRAW_RC

#: matplotlib 3.11 draws text glyph by glyph; before it, the text canvas is matplotlib's own
GLYPH_BY_GLYPH = hasattr(RendererAgg, "_draw_text_glyphs_and_boxes")
string_path = pytest.mark.skipif(not GLYPH_BY_GLYPH, reason="matplotlib < 3.11: its own canvas")


def _ink(canvas_cls, text: str, size: float, rotation: float, dx: float = 0.0) -> np.ndarray:
    fig = Figure(figsize=(3, 2), dpi=110)
    canvas_cls(fig)
    fig.text(0.5 + dx, 0.5, text, fontsize=size, rotation=rotation, ha="center", va="center")
    with matplotlib.rc_context(DRAW_RC):
        fig.canvas.draw()
    return 255.0 - np.asarray(fig.canvas.buffer_rgba())[..., :3].mean(axis=2)


def _placement(ink: np.ndarray):
    rows, cols = np.nonzero(ink > 8)
    total = ink.sum()
    yy, xx = np.indices(ink.shape)
    return (total, (yy * ink).sum() / total, (xx * ink).sum() / total,
            np.array([rows.min(), rows.max(), cols.min(), cols.max()]))


def _assert_same_place(a, b):
    assert abs(b[0] / a[0] - 1.0) < 0.05, (a[0], b[0])
    assert abs(b[1] - a[1]) < 0.9 and abs(b[2] - a[2]) < 0.9, (a[1:3], b[1:3])
    assert np.all(np.abs(b[3] - a[3]) <= 1), (a[3], b[3])


CASES = [("0.25", 10, 0), ("−500", 10, 0), ("[rad/s²]", 10, 90), ("Wg", 7, 0),
         ("q1 (revolute, limit ±3.2)", 8.5, 0), ("executable T = 1.084 s", 10, 0)]
CASES += [(text, 10, rot) for rot in (30, 45, 135, 180, 270, 300)
          for text in ("IIII", "x [m]")]


@pytest.mark.parametrize("text,size,rotation", CASES)
def test_a_string_lands_where_matplotlib_draws_it(text, size, rotation):
    ours = _placement(_ink(agg_text.text_canvas_class(), text, size, rotation))
    theirs = _placement(_ink(FigureCanvasAgg, text, size, rotation))
    _assert_same_place(theirs, ours)


def test_the_comparison_sees_a_one_pixel_shift():
    a = _placement(_ink(FigureCanvasAgg, "0.25", 10, 0))
    b = _placement(_ink(FigureCanvasAgg, "0.25", 10, 0, dx=1.0 / 330))  # 1 px of 330
    with pytest.raises(AssertionError):
        _assert_same_place(a, b)


@pytest.mark.parametrize("text", [r"$\alpha_1 + \dot q^2$", "مرحبا", "q̇ (a combining dot)"])
def test_what_needs_shaping_or_mathtext_is_matplotlibs_own(text):
    assert not agg_text.plain_text(text) or text.startswith("$")
    ours = _ink(agg_text.text_canvas_class(), text, 10, 0)
    theirs = _ink(FigureCanvasAgg, text, 10, 0)
    assert np.array_equal(ours, theirs)


@string_path
def test_a_kept_bitmap_draws_the_same_pixels():
    agg_text._BITMAPS.clear()
    first = _ink(agg_text.text_canvas_class(), "0.25 s", 9, 0)
    assert agg_text._BITMAPS  # the string was kept
    again = _ink(agg_text.text_canvas_class(), "0.25 s", 9, 0)
    bigger = _ink(agg_text.text_canvas_class(), "0.25 s", 12, 0)  # its own bitmap
    assert np.array_equal(first, again)
    assert _placement(bigger)[0] > 1.3 * _placement(first)[0]


def test_plain_text():
    assert agg_text.plain_text("joint_1 (revolute, limit ±3.2) [rad/s²] Δt → ≤ µ Ω Жж")
    assert not agg_text.plain_text("漢字")
    assert not agg_text.plain_text("שלום")
    assert not agg_text.plain_text("e\u0301")  # a combining acute accent


@string_path
def test_a_matplotlib_without_the_string_calls_draws_its_own(monkeypatch):
    agg_text.text_canvas_class()
    renderer = agg_text._MADE[0][0]

    def missing(self, *args):
        raise AttributeError("'FT2Font' object has no attribute 'draw_glyphs_to_bitmap'")

    monkeypatch.setattr(renderer, "_bitmap", missing)
    monkeypatch.setattr(agg_text, "_BROKEN", [])
    ours = _ink(agg_text.text_canvas_class(), "0.25 s", 9, 0)
    assert agg_text._BROKEN  # off from now on in this process
    assert np.array_equal(ours, _ink(FigureCanvasAgg, "0.25 s", 9, 0))


@pytest.mark.parametrize("text", ["0.25", "paper-move: joint efforts\nexecutable T = 1.084 s",
                                  "q1 (revolute, limit ±3.2)", r"$\alpha$ [rad]", "مرحبا"])
@pytest.mark.parametrize("size,rotation", [(7, 0), (10, 90), (12, 30)])
def test_texts_are_measured_as_matplotlib_measures_them(text, size, rotation):
    """The text canvas measures strings and fonts itself (once each): every text's box, which
    places tick labels, titles and legends, must be matplotlib's to the last bit."""
    boxes = []
    for canvas_cls in (agg_text.text_canvas_class(), FigureCanvasAgg):
        agg_text._BITMAPS.clear()
        agg_text._HEIGHTS.clear()
        fig = Figure(figsize=(3, 2), dpi=110)
        canvas = canvas_cls(fig)
        t = fig.text(0.3, 0.4, text, fontsize=size, rotation=rotation)
        with matplotlib.rc_context(DRAW_RC):
            boxes.append(t.get_window_extent(canvas.get_renderer()).extents)
    assert np.array_equal(boxes[0], boxes[1]), boxes
