"""What the job report needs of plotly, without importing plotly (speed issue 13: importing
plotly, ``make_subplots``, the graph objects' validation and ``to_html`` were 0.3-0.6 s of
every solved job's report, all in Python; the page is the same without them).

- ``figure_dict(data, layout, frames)``: a figure as plotly.js takes it, with plotly's default
  template in its layout (what a ``go.Figure`` puts there: ``package_data/templates/plotly.json``);
- ``stacked_subplots(row_heights, titles, vertical_spacing)``: the layout ``make_subplots(rows,
  cols=1, shared_xaxes=True, ...)`` writes (axis domains, anchors, shared x, subplot titles);
- ``figure_html(fig_dict, div_id, config)``: the ``<div>`` and script ``plotly.io.to_html(fig,
  validate=False, full_html=False, include_plotlyjs=False, auto_play=False, ...)`` writes,
  JSON encoded as plotly's ``to_json_plotly`` does (numpy converted, NaN and inf as null);
- ``plotly_js()``: the bundled plotly.js (what ``plotly.offline.get_plotlyjs()`` returns).

The files are read from the installed plotly package, found with ``importlib.util.find_spec``
(which, for a top-level package, locates it without running its ``__init__``), so the template
and plotly.js are always those of the installed plotly. tests/app/test_report_dicts.py checks
each piece against plotly itself.
"""

from __future__ import annotations

import functools
import importlib.util
import json
from pathlib import Path

# plotly.io._html's templates (plotly 7.2), whitespace included, with no MathJax, no plotly.js
# (it is in the page head once), no auto-play and no post script: the page is what plotly writes
_DIV = """\
<div style="height:{height}; width:{width};">\
        \
        \
            <div id="{id}" class="plotly-graph-div" \
style="height:100%; width:100%;"></div>\
            <script>\
                window.PLOTLYENV=window.PLOTLYENV || {{}};\
                {script};\
            </script>\
        </div>"""
_SCRIPT = """\
                if (document.getElementById("{id}")) {{\
                    Plotly.newPlot(\
                        "{id}",\
                        {data},\
                        {layout},\
                        {config}\
                    ){then_addframes}\
                }}"""
_ADD_FRAMES = """.then(function(){{
                            Plotly.addFrames('{id}', {frames});
                        }})"""
# plotly.io._json._safe: a string holding "</script>" cannot end the script early
_SWAP = (("<", "\\u003c"), (">", "\\u003e"), ("/", "\\u002f"))


# ------------------------------------------------------------------------------------------------
# plotly's package data
# ------------------------------------------------------------------------------------------------
@functools.cache
def _plotly_dir() -> Path:
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("plotly is not installed (its plotly.js and template are needed)")
    return Path(next(iter(spec.submodule_search_locations)))


@functools.cache
def plotly_js() -> str:
    """The bundled plotly.min.js (read as bytes and decoded, as get_plotlyjs does: no newline
    translation)."""
    return (_plotly_dir() / "package_data" / "plotly.min.js").read_bytes().decode("utf-8")


@functools.cache
def _template_text() -> str:
    return (_plotly_dir() / "package_data" / "templates" / "plotly.json").read_text("utf-8")


def plotly_template() -> dict:
    """plotly's default template, a fresh dict per call (a caller may change its figure)."""
    return json.loads(_template_text())


def figure_dict(data: list, layout: dict, frames: list | None = None) -> dict:
    """A figure dict with the default template first in its layout, as ``go.Figure.to_dict``."""
    fig = {"data": data, "layout": {"template": plotly_template(), **layout}}
    if frames:
        fig["frames"] = frames
    return fig


# ------------------------------------------------------------------------------------------------
# make_subplots of one column
# ------------------------------------------------------------------------------------------------
def stacked_subplots(row_heights, titles, vertical_spacing: float) -> dict:
    """The layout of ``make_subplots(rows=len(row_heights), cols=1, shared_xaxes=True,
    vertical_spacing=..., subplot_titles=titles, row_heights=...)`` (rows from the top; the
    bottom x axis is the shared one, the others match it and hide their tick labels). The
    arithmetic is plotly's own, term by term, so the domains are the same floats."""
    rows = len(row_heights)
    if rows > 1 and not 0 <= vertical_spacing <= 1 / (rows - 1):
        raise ValueError(f"vertical_spacing {vertical_spacing} too large for {rows} rows")
    total = float(sum(row_heights))
    # plotly stacks from the bottom: heights reversed, row r (0 = top) starts at slot rows-1-r
    heights = [(1.0 - vertical_spacing * (rows - 1)) * (h / total) for h in row_heights][::-1]
    bottom = f"x{rows if rows > 1 else ''}"
    layout: dict = {}
    tops = []
    for r in range(rows):
        slot = rows - 1 - r
        start = sum(heights[:slot]) + slot * vertical_spacing
        domain = [_clamp(start), _clamp(start + heights[-1 - r])]
        k = "" if r == 0 else str(r + 1)
        x = {"anchor": f"y{k}", "domain": [0.0, 1.0]}
        if r < rows - 1:
            x.update(matches=bottom, showticklabels=False)
        layout[f"xaxis{k}"] = x
        layout[f"yaxis{k}"] = {"anchor": f"x{k}", "domain": domain}
        tops.append(domain[1])
    notes = [{"font": {"size": 16}, "showarrow": False, "text": text, "x": 0.5,
              "xanchor": "center", "xref": "paper", "y": top, "yanchor": "bottom",
              "yref": "paper"} for text, top in zip(titles, tops) if text]
    if notes:  # plotly leaves out an empty annotations list
        layout["annotations"] = notes
    return layout


def _clamp(v: float) -> float:
    """plotly's rounding of a domain end that float error put just outside [0, 1]."""
    return 0.0 if -0.01 < v < 0.0 else 1.0 if 1.0 < v < 1.01 else v


# ------------------------------------------------------------------------------------------------
# to_json_plotly and to_html
# ------------------------------------------------------------------------------------------------
def _plain(o):
    """numpy arrays and scalars as Python values (what PlotlyJSONEncoder does via tolist)."""
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serializable")


def to_json(obj) -> str:
    """``plotly.io.json.to_json_plotly(obj)`` with its json engine: compact, ASCII, NaN and
    +-inf as null (plotly.js and JSON have no NaN), and no "<", ">" or "/" left raw."""
    s = json.dumps(obj, separators=(",", ":"), default=_plain)
    if "NaN" in s or "Infinity" in s:  # maybe a constant (else only text): decode, re-encode
        s = json.dumps(json.loads(s, parse_constant=lambda _c: None), separators=(",", ":"))
    for raw, safe in _SWAP:
        s = s.replace(raw, safe)
    return s


def _css_size(v) -> str:
    try:
        float(v)
    except (ValueError, TypeError):
        return v
    return f"{v}px"


def figure_html(fig: dict, div_id: str, config: dict) -> str:
    """What ``plotly.io.to_html(fig, validate=False, full_html=False, include_plotlyjs=False,
    div_id=div_id, config=config, auto_play=False)`` returns for a figure dict."""
    config = dict(config)
    config.setdefault("responsive", True)
    if not config.get("showSendToCloud", False):
        config.pop("plotlyServerURL", None)
    layout = fig.get("layout", {})
    tlayout = layout.get("template", {}).get("layout", {})
    frames = ""
    if fig.get("frames"):
        frames = _ADD_FRAMES.format(id=div_id, frames=to_json(fig["frames"]))
    script = _SCRIPT.format(id=div_id, data=to_json(fig.get("data", [])), layout=to_json(layout),
                            config=json.dumps(config), then_addframes=frames)
    return _DIV.format(height=_css_size(layout.get("height", tlayout.get("height", "100%"))),
                       width=_css_size(layout.get("width", tlayout.get("width", "100%"))),
                       id=div_id, script=script).strip()
