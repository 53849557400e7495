"""The job figures' text canvas (ocp.app.agg_text) against matplotlib's own Agg canvas: each
string, drawn alone at ten sub-pixel positions, must land where matplotlib draws it (ink
centroid at most 1.5 px off at any position and under 0.9 px on average, the average over all
strings under 0.3 px, ink box within 2 px, the same ink within 5 %: a 1 px shift or a missed
rotation fails); every text's box must be matplotlib's; what it leaves to matplotlib
(mathtext, scripts that need shaping) must be matplotlib's pixels. (Placing a whole string on
the pixel grid, as matplotlib up to 3.10 did, differs from 3.11's per-glyph placement by up
to ~1.3 px for a string at a given position, without a direction.)"""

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


def _ink(canvas_cls, text: str, size: float, rotation: float, dx: float = 0.0,
         dy: float = 0.0) -> np.ndarray:
    fig = Figure(figsize=(3, 2), dpi=110)  # 330 x 220 px
    canvas_cls(fig)
    fig.text(0.5 + dx, 0.5 + dy, text, fontsize=size, rotation=rotation, ha="center",
             va="center")
    with matplotlib.rc_context(DRAW_RC):
        fig.canvas.draw()
    return 255.0 - np.asarray(fig.canvas.buffer_rgba())[..., :3].mean(axis=2)


def _placement(ink: np.ndarray):
    rows, cols = np.nonzero(ink > 8)
    total = ink.sum()
    yy, xx = np.indices(ink.shape)
    return (total, (yy * ink).sum() / total, (xx * ink).sum() / total,
            np.array([rows.min(), rows.max(), cols.min(), cols.max()]))


#: sub-pixel positions each string is drawn at: k/10 px right and up (as figure fractions)
OFFSETS = [(k / 3300, k / 2200) for k in range(10)]


def _offsets(a, b):
    """(ink ratio, centroid offset (dy, dx) [px], box offset [px]) of placement b from a."""
    return b[0] / a[0], np.array([b[1] - a[1], b[2] - a[2]]), b[3] - a[3]


def _assert_same_place(pairs) -> np.ndarray:
    """``pairs``: (matplotlib's placement, ours) at each sub-pixel position; returns the mean
    centroid offset (dy, dx) [px]."""
    found = [_offsets(a, b) for a, b in pairs]
    for ratio, centroid, box in found:
        assert abs(ratio - 1.0) < 0.05, ratio
        assert np.all(np.abs(centroid) < 1.5), centroid
        assert np.all(np.abs(box) <= 2), box
    bias = np.mean([centroid for _, centroid, _ in found], axis=0)
    assert np.all(np.abs(bias) < 0.9), bias
    return bias


def _sweep(canvas_a, canvas_b, text, size, rotation, shift=0.0):
    return [(_placement(_ink(canvas_a, text, size, rotation, dx, dy)),
             _placement(_ink(canvas_b, text, size, rotation, dx + shift, dy)))
            for dx, dy in OFFSETS]


_BIASES: dict = {}


def _case_bias(text, size, rotation) -> np.ndarray:
    key = (text, size, rotation)
    if key not in _BIASES:
        _BIASES[key] = _assert_same_place(_sweep(FigureCanvasAgg, agg_text.text_canvas_class(),
                                                 text, size, rotation))
    return _BIASES[key]


CASES = [("0.25", 10, 0), ("0.25", 7, 90), ("0.25", 11, 0), ("−500", 10, 0),
         ("[rad/s²]", 10, 90), ("Wg", 7, 0), ("t [s]", 8.5, 0),
         ("q1 (revolute, limit ±3.2)", 8.5, 0), ("executable T = 1.084 s", 10, 0)]
CASES += [(text, 10, rot) for rot in (30, 45, 135, 180, 270, 300)
          for text in ("IIII", "x [m]")]


@pytest.mark.parametrize("text,size,rotation", CASES)
def test_a_string_lands_where_matplotlib_draws_it(text, size, rotation):
    _case_bias(text, size, rotation)


def test_no_direction_to_the_differences():
    """Over all the strings the offsets average out (a wrong margin, descent or rotation of
    the pen offset would move every string the same way)."""
    mean = np.mean([_case_bias(*case) for case in CASES], axis=0)
    assert np.all(np.abs(mean) < 0.3), mean


def test_the_comparison_sees_a_one_pixel_shift():
    with pytest.raises(AssertionError):
        _assert_same_place(_sweep(FigureCanvasAgg, FigureCanvasAgg, "0.25", 10, 0,
                                  shift=1.0 / 330))


@pytest.mark.parametrize("text", [r"$\alpha_1 + \dot q^2$", "مرحبا", "q̇ (a combining dot)"])
def test_what_needs_shaping_or_mathtext_is_matplotlibs_own(text):
    assert not agg_text.plain_text(text) or text.startswith("$")
    ours = _ink(agg_text.text_canvas_class(), text, 10, 0)
    theirs = _ink(FigureCanvasAgg, text, 10, 0)
    assert np.array_equal(ours, theirs)


class _NothingKept(dict):
    def __setitem__(self, key, value):
        pass


@string_path
def test_a_kept_bitmap_draws_the_same_pixels(monkeypatch):
    """A figure drawn from kept bitmaps is the figure drawn with every string made anew."""
    canvas = agg_text.text_canvas_class()
    agg_text._BITMAPS.clear()
    _ink(canvas, "0.25 s", 9, 0)
    assert agg_text._BITMAPS  # the string was kept
    kept = _ink(canvas, "0.25 s", 9, 0)
    with monkeypatch.context() as m:
        m.setattr(agg_text, "_BITMAPS", _NothingKept())
        fresh = _ink(canvas, "0.25 s", 9, 0)
    bigger = _ink(canvas, "0.25 s", 12, 0)  # its own bitmap
    assert np.array_equal(kept, fresh)
    assert _placement(bigger)[0] > 1.3 * _placement(kept)[0]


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

    monkeypatch.setattr(renderer, "_string", missing)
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


def test_a_string_kept_in_one_font_is_not_taken_for_another():
    """The same properties name another font under other settings (``font.sans-serif`` in an
    ``rc_context``, a style): the string is measured and drawn in that font, as matplotlib
    does."""
    agg_text._BITMAPS.clear()
    agg_text._HEIGHTS.clear()
    for setting in ({}, {"font.sans-serif": ["DejaVu Serif"]}, {}):
        boxes = []
        for canvas_cls in (agg_text.text_canvas_class(), FigureCanvasAgg):
            fig = Figure(figsize=(3, 2), dpi=110)
            canvas = canvas_cls(fig)
            t = fig.text(0.1, 0.4, "Hello 0.25 Wg", fontsize=9)
            with matplotlib.rc_context({**DRAW_RC, **setting}):
                boxes.append(t.get_window_extent(canvas.get_renderer()).extents)
        assert np.array_equal(boxes[0], boxes[1]), (setting, boxes)


@string_path
def test_a_failing_font_height_hook_leaves_the_layout_to_matplotlib(monkeypatch):
    """A matplotlib whose font tables or hook differ: the text canvas gives no font heights
    (matplotlib reads them itself) and the boxes are matplotlib's."""
    def changed(prop, dpi):
        raise TypeError("get_sfnt_table() takes no arguments")

    monkeypatch.setattr(agg_text, "_font_heights", changed)
    monkeypatch.setattr(agg_text, "_BROKEN", [])
    agg_text._HEIGHTS.clear()
    boxes = []
    for canvas_cls in (agg_text.text_canvas_class(), FigureCanvasAgg):
        fig = Figure(figsize=(3, 2), dpi=110)
        canvas = canvas_cls(fig)
        t = fig.text(0.1, 0.4, "two\nlines", fontsize=9)
        boxes.append(t.get_window_extent(canvas.get_renderer()).extents)
    assert agg_text._BROKEN
    assert np.array_equal(boxes[0], boxes[1]), boxes
