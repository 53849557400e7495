"""An Agg canvas whose text is drawn one string at a time, and each string's bitmap once.

matplotlib 3.11 draws a text glyph by glyph: a shaping call (``FT2Font._layout``) and then, in
Python, one transform, one FreeType render and one blit per glyph. For the job figures' ~50
short texts each (tick labels, panel titles, legends) that was a third of their drawing time.
``TextCanvas`` draws a string as matplotlib before 3.11 did, and as its own text metrics
(``get_text_width_height_descent``) still measure it: one FreeType call lays out and renders the
whole string into one bitmap, blitted once (rotated by Agg when the text is). The measurement
and the bitmap come from that one call and are kept (``_BITMAPS``): a string measured for the
layout is not laid out again to be drawn, and one drawn again in the same font, size and
resolution (the time axis' tick labels in every panel and figure) is only blitted. A font's
ascent, descent and line gap, which ``matplotlib.text`` reads from its tables for every text at
every layout unless the renderer gives them, are read once (``_get_font_height_metrics``).
The seven figures of the paper job, in one process, each drawn for the first time: 0.98 ->
0.60-0.64 s of CPU (results/bench/process.md, session 16). Every text's box is matplotlib's to
the last bit; the pixels differ from matplotlib's own by rounding (a whole string placed on
the pixel grid instead of each glyph): a string's ink lands up to ~1.3 px from where
matplotlib puts it, under 0.35 px on average (tests/app/test_agg_text.py bounds both).

matplotlib before 3.11 draws text this way already: there ``text_canvas_class`` is its own
``FigureCanvasAgg``. Only what the string path draws the same takes it: no mathtext, no font
features or language (raqm's shaping), characters of scripts drawn left to right without
shaping (Latin, Greek, Cyrillic, punctuation, symbols). Anything else, or a matplotlib without
the calls this needs, goes to matplotlib's own ``draw_text``.
"""

from __future__ import annotations

import logging
import math
import threading

import numpy as np

#: the string bitmaps kept by this process, at most ``MAX_BITMAPS`` (then started afresh)
_BITMAPS: dict = {}
MAX_BITMAPS = 4096
_LOCK = threading.Lock()
#: (ascent, descent, line gap) per font, size and resolution (``_font_heights``)
_HEIGHTS: dict = {}
#: set when the string path failed once (a matplotlib whose internals differ): then off for good
_BROKEN: list = []
log = logging.getLogger(__name__)


def _give_up(exc: Exception) -> None:
    if not _BROKEN:
        log.info("text drawn by matplotlib's own path from now on: %s: %s",
                 type(exc).__name__, exc)
    _BROKEN.append(True)


def plain_text(s: str) -> bool:
    """True if ``s`` needs no shaping: every character is of a script drawn glyph after glyph
    left to right (below U+0590: Latin, Greek, Cyrillic, combining marks excluded), or general
    punctuation, super- and subscripts, letterlike symbols, arrows, mathematical operators and
    technical symbols (U+2000-U+2BFF)."""
    for ch in s:
        o = ord(ch)
        if 0x0300 <= o < 0x0370 or 0x0483 <= o < 0x048A:  # combining marks: shaped
            return False
        if not (o < 0x0590 or 0x2000 <= o < 0x2C00):
            return False
    return True


def _classes():
    """(TextRenderer, TextCanvas), made on first use (matplotlib is imported lazily)."""
    from matplotlib.backends import backend_agg

    class TextRenderer(backend_agg.RendererAgg):
        """RendererAgg drawing plain text a string at a time (module docstring)."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.fonts = {}  # properties -> _font_key, until the canvas is asked again

        def font_key(self, prop) -> tuple:
            """``_font_key(prop)``, resolved once per font properties between two requests
            for this renderer (``TextCanvas.get_renderer``; a draw is one, under one set of
            rcParams): resolving the files takes ~20 us, and a figure asks ~170 times."""
            asked = _properties(prop)
            hit = self.fonts.get(asked)
            if hit is None:
                hit = self.fonts[asked] = _font_key(prop)
            return hit

        def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
            if ismath or _BROKEN or not plain_text(s) or _shaped(mtext):
                return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            try:
                bitmap, xo, yo, (_, _, descent) = self._string(s, prop,
                                                               bool(gc.get_antialiased()))
                # the bitmap's offset from the pen (along the text, and down with the
                # descent) turns with the text; Agg turns the bitmap about its lower left
                sin, cos = math.sin(math.radians(angle)), math.cos(math.radians(angle))
                down = yo + descent + 1.0  # (+1: the bitmap's margin row)
                self._renderer.draw_text_image(bitmap, round(x + xo * cos + down * sin),
                                               round(y - xo * sin + down * cos), angle, gc)
            except (AttributeError, TypeError, ValueError, RuntimeError) as exc:
                _give_up(exc)  # this matplotlib differs: its own path from now on
                return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            return None

        def get_text_width_height_descent(self, s, prop, ismath):
            if ismath or _BROKEN or not plain_text(s):
                return super().get_text_width_height_descent(s, prop, ismath)
            try:  # measured as matplotlib measures it; the bitmap made with it, for the draw
                return self._string(s, prop, _antialiased_default())[3]
            except (AttributeError, TypeError, ValueError, RuntimeError) as exc:
                _give_up(exc)
                return super().get_text_width_height_descent(s, prop, ismath)

        def _get_font_height_metrics(self, prop):
            # matplotlib.text asks a renderer with this method for a font's ascent, descent
            # and line gap (else reads them from the font's tables for every text, every
            # layout): the same numbers, read once per font, size and resolution; (None,
            # None, None) lets matplotlib read them itself
            if _BROKEN:
                return None, None, None
            try:
                key = (self.font_key(prop), self.dpi)
                hit = _HEIGHTS.get(key)
                if hit is None:
                    hit = _HEIGHTS[key] = _font_heights(prop, self.dpi)
            except (AttributeError, TypeError, ValueError, RuntimeError, KeyError) as exc:
                _give_up(exc)
                return None, None, None
            return hit

        def _string(self, s, prop, antialiased):
            """(bitmap, x offset, y offset, (width, height, descent)) of ``s`` [px]."""
            flags = backend_agg.get_hinting_flag()
            key = (s, self.font_key(prop), self.dpi, antialiased, flags)
            with _LOCK:
                hit = _BITMAPS.get(key)
            if hit is not None:
                return hit
            font = self._prepare_font(prop)
            font.set_text(s, 0, flags=flags)
            w, h = font.get_width_height()
            d = font.get_descent()
            font.draw_glyphs_to_bitmap(antialiased=antialiased)
            xo, yo = font.get_bitmap_offset()
            hit = (np.array(font.get_image(), np.uint8), xo / 64.0, yo / 64.0,
                   (w / 64.0, h / 64.0, d / 64.0))
            with _LOCK:
                if len(_BITMAPS) >= MAX_BITMAPS:
                    _BITMAPS.clear()
                _BITMAPS[key] = hit
            return hit

    class TextCanvas(backend_agg.FigureCanvasAgg):
        """FigureCanvasAgg drawing with ``TextRenderer``."""

        def get_renderer(self, *args, **kwargs):
            w, h = self.get_width_height(physical=True)
            key = w, h, self.figure.dpi
            if getattr(self, "_lastKey", None) != key or not isinstance(
                    getattr(self, "renderer", None), TextRenderer):
                self.renderer = TextRenderer(w, h, self.figure.dpi)
                self._lastKey = key
            self.renderer.fonts.clear()  # (the settings may have changed since)
            return self.renderer

    return TextRenderer, TextCanvas


def _antialiased_default() -> bool:
    import matplotlib

    return bool(matplotlib.rcParams["text.antialiased"])


def _font_heights(prop, dpi: float) -> tuple:
    """(ascent, descent, line gap) [px] of ``prop``'s font at ``dpi``, read from its OS/2 or
    hhea table as ``matplotlib.text.Text._get_layout`` reads them; (None, None, None) if it has
    neither (matplotlib measures then)."""
    from matplotlib.font_manager import fontManager, get_font

    font = get_font(fontManager._find_fonts_by_props(prop))
    for table_name, gap_key, ascent_key, descent_key in (
            ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
            ("hhea", "lineGap", "ascent", "descent")):
        table = font.get_sfnt_table(table_name)
        if table is None:
            continue
        scale = prop.get_size_in_points() * dpi / 72 / font.get_sfnt_table("head")["unitsPerEm"]
        return table[ascent_key] * scale, -table[descent_key] * scale, table[gap_key] * scale
    return None, None, None


def _properties(prop) -> tuple:
    """What a FontProperties asks for (a mutated one asks for something else)."""
    return (tuple(prop.get_family()), prop.get_style(), prop.get_variant(), prop.get_weight(),
            prop.get_stretch(), prop.get_size_in_points(), prop.get_file(),
            prop.get_math_fontfamily())


def _font_key(prop) -> tuple:
    """The font files ``prop`` resolves to now (the family it names resolves through the
    rcParams of the moment: ``font.sans-serif``, a style, an ``rc_context``), its size, and
    the kerning setting the font is made with."""
    import matplotlib
    from matplotlib.font_manager import fontManager

    files = tuple(str(f) for f in fontManager._find_fonts_by_props(prop))
    return (files, prop.get_size_in_points(), matplotlib.rcParams["text.kerning_factor"])


def _shaped(mtext) -> bool:
    """True if the Text asks for raqm's shaping (font features, a language)."""
    if mtext is None:
        return False
    features = getattr(mtext, "get_fontfeatures", lambda: None)()
    language = getattr(mtext, "get_language", lambda: None)()
    return bool(features) or bool(language)


_MADE: list = []


def text_canvas_class():
    """The ``TextCanvas`` class (a FigureCanvasAgg): ``TextCanvas(figure)`` attaches it. Before
    matplotlib 3.11 (no glyph-by-glyph drawing) matplotlib's own FigureCanvasAgg, which draws
    text a string at a time already."""
    from matplotlib.backends import backend_agg

    if not hasattr(backend_agg.RendererAgg, "_draw_text_glyphs_and_boxes"):
        return backend_agg.FigureCanvasAgg
    if not _MADE:
        _MADE.append(_classes())
    return _MADE[0][1]
