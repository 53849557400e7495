"""The job report's figures are built without plotly (``ocp.app.report_plotly``, speed issue
13); plotly itself is the reference here:

- ``stacked_subplots`` (+ the template) is ``make_subplots(...).to_dict()["layout"]``, exactly
  (the same floats), for several row counts, heights and titles;
- ``plotly_template()`` is what a ``go.Figure`` puts in ``layout.template``;
- each of the report's four figure dicts is valid plotly (``go.Figure(fig)``, validation on)
  and is what plotly makes of it (``go.Figure(fig).to_dict()``, default template included);
- ``figure_div`` writes, for each of them and for a dict of numpy values, NaN and inf, the
  snippet ``plotly.io.to_html`` writes: the same characters, and its data / layout / config /
  frames parse as strict JSON (no NaN) to the same values;
- the page's plotly.js is ``plotly.offline.get_plotlyjs()``;
- writing a job report in a fresh interpreter imports no plotly module.

The job folder is test_report's solved slide (its ``solved`` fixture) with a synthetic moves
list and compare entries, so all four figures are drawn.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ocp.app.report_html import PLOT_CONFIG, figure_div, page
from ocp.app.report_job import (
    compare_figure,
    limiting_of,
    load_job_folder,
    moves_figure,
    path_figure,
    table_figure,
)
from ocp.app.report_plotly import plotly_js, plotly_template, stacked_subplots
from tests.app.test_report import MOVES, solved  # noqa: F401  (the fixture)

ROOT = Path(__file__).resolve().parents[2]
COMPARE = [{"strategy": "job", "law": "free", "status": "solved", "cycle_time_s": 1.105},
           {"strategy": "ptp", "status": "failed", "reason": "solver status Infeasible </b>"},
           {"strategy": "path", "status": "solved", "cycle_time_s": 1.25}]
PLOTLY_TOP = ("plotly", "_plotly_utils", "narwhals")   # plotly's packages and its dependency


def _strict(name):
    raise ValueError(f"{name} is not JSON")


DECODER = json.JSONDecoder(parse_constant=_strict)


def plotly_calls(snippet: str, div_id: str) -> dict:
    """The arguments of ``Plotly.newPlot(id, data, layout, config)`` and of
    ``Plotly.addFrames(id, frames)`` in a figure's script, parsed as strict JSON."""
    def values(pos, n):
        out = []
        for _ in range(n):
            while snippet[pos] in " ,\n":
                pos += 1
            v, pos = DECODER.raw_decode(snippet, pos)
            out.append(v)
        return out

    head = snippet.index(f'"{div_id}",', snippet.index("Plotly.newPlot(")) + len(div_id) + 3
    data, layout, config = values(head, 3)
    out = {"data": data, "layout": layout, "config": config}
    mark = f"Plotly.addFrames('{div_id}', "
    if mark in snippet:
        out["frames"] = values(snippet.index(mark) + len(mark), 1)[0]
    return out


def plotly_html(fig: dict, div_id: str) -> str:
    """plotly's own snippet for a figure dict, as report_html wrote it before issue 13."""
    import plotly.io as pio

    return pio.to_html(fig, validate=False, full_html=False, include_plotlyjs=False,
                       div_id=div_id, config=dict(PLOT_CONFIG), auto_play=False)


@pytest.fixture(scope="module")
def job_dir(solved, tmp_path_factory):  # noqa: F811
    """The solved slide folder with moves and compare entries in its summary."""
    out = tmp_path_factory.mktemp("dicts") / "job"
    shutil.copytree(solved[0], out)
    s = json.loads((out / "summary.json").read_text())
    s.update(moves=MOVES, compare=COMPARE)
    (out / "summary.json").write_text(json.dumps(s))
    return out


@pytest.fixture(scope="module")
def figures(job_dir) -> dict:
    f = load_job_folder(job_dir)
    return {"plot-table": table_figure(f, limiting_of(f)[0]), "plot-3d": path_figure(f),
            "plot-moves": moves_figure(f.summary["moves"]),
            "plot-summary-compare": compare_figure(f.summary["compare"])}


# ------------------------------------------------------------------------------------------------
# layout and template
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("heights, titles, spacing", [
    ([1], [], 0.03),
    ([1], ["one", "extra title beyond the rows"], 0.03),
    ([1, 1], ["a", "b"], 0.03),
    ([1, 1, 0.8], ["", "only the middle"], 0.03),
    ([1, 2, 3, 4], ["a", "b", "c", "d"], 0.1),
    ([1] * 5 + [0.8], [f"q{i} [m/s\u00b2]" for i in range(6)], 0.03),  # the table figure's
    ([1] * 7, ["t"] * 3, 0.05),
])
def test_stacked_subplots_is_make_subplots(heights, titles, spacing):
    from plotly.subplots import make_subplots

    ref = make_subplots(rows=len(heights), cols=1, shared_xaxes=True, vertical_spacing=spacing,
                        subplot_titles=titles or None, row_heights=heights).to_dict()["layout"]
    mine = {"template": plotly_template(), **stacked_subplots(heights, titles, spacing)}
    assert mine == ref  # nothing left out; the domains are the same floats


def test_template_is_plotlys_default():
    import plotly.graph_objects as go

    assert plotly_template() == go.Figure().to_dict()["layout"]["template"]
    assert plotly_template() is not plotly_template()  # a figure may change its own copy


# ------------------------------------------------------------------------------------------------
# the four figures
# ------------------------------------------------------------------------------------------------
IDS = ["plot-table", "plot-3d", "plot-moves", "plot-summary-compare"]


@pytest.mark.parametrize("div_id", IDS)
def test_figure_dict_is_valid_plotly(figures, div_id):
    import plotly.graph_objects as go
    from plotly.io.json import to_json_plotly

    mine = figures[div_id]
    fig = go.Figure(mine)  # validation on: raises on any key plotly does not know
    assert len(fig.data) == len(mine["data"]) > 0
    assert len(fig.frames) == len(mine.get("frames", []))
    # and plotly changes nothing: the dict is what go.Figure makes of it, default template
    # included (go.Figure would add it if it were missing)
    assert json.loads(to_json_plotly(fig.to_dict())) == json.loads(to_json_plotly(mine))


@pytest.mark.parametrize("div_id", IDS)
def test_figure_div_writes_what_plotly_writes(figures, div_id):
    fig = figures[div_id]
    mine, ref = figure_div(fig, div_id), plotly_html(fig, div_id)
    assert plotly_calls(mine, div_id) == plotly_calls(ref, div_id)
    assert mine == ref  # the same characters (plotly 7.2's template and JSON encoding)
    assert ("frames" in plotly_calls(mine, div_id)) == (div_id == "plot-3d")


def test_numpy_nan_and_inf_are_encoded_as_plotly_does():
    """numpy arrays and scalars as values, NaN and +-inf (numpy and Python) as null, text that
    looks like a constant or a closing tag, non-ASCII text, a width, frames."""
    nan, inf = float("nan"), float("inf")
    fig = {"data": [{"type": "scatter", "x": np.array([0.0, 1.0, 2.0, 3.0]),
                     "y": np.array([1.0, np.nan, np.inf, -np.inf], dtype=np.float32),
                     "customdata": [[nan, inf], [-inf, np.float32(0.1)]],
                     "text": ["NaN", "Infinity", "</script><script>", "\u25b6 s\u00b2"],
                     "marker": {"size": np.int64(3)}, "visible": np.bool_(True)}],
           "layout": {"width": 640, "height": 480.5, "title": {"text": "a/b <i>NaN</i>"},
                      "xaxis": {"range": [np.float64(-1.5), nan]}},
           "frames": [{"name": "0", "data": [{"type": "scatter", "y": [nan, 1.0]}]}]}
    mine, ref = figure_div(fig, "plot-x"), plotly_html(fig, "plot-x")
    calls = plotly_calls(mine, "plot-x")  # strict: a NaN or Infinity token raises
    assert calls == plotly_calls(ref, "plot-x") and mine == ref
    assert calls["data"][0]["y"] == [1.0, None, None, None]
    assert calls["data"][0]["customdata"] == [[None, None], [None, pytest.approx(0.1)]]
    assert calls["layout"]["xaxis"]["range"] == [-1.5, None]
    assert calls["frames"][0]["data"][0]["y"] == [None, 1.0]
    assert "</script><script>" not in mine and 'style="height:480.5px; width:640px;"' in mine


# ------------------------------------------------------------------------------------------------
# the page
# ------------------------------------------------------------------------------------------------
def test_page_embeds_plotlys_own_plotly_js():
    from plotly.offline import get_plotlyjs

    js = get_plotlyjs()
    assert plotly_js() == js
    html = page("t", "<p>x</p>")
    assert html.count(js) == 1 and f'<script type="text/javascript">{js}</script>' in html


def test_job_report_imports_no_plotly(job_dir, tmp_path):
    """A fresh interpreter writes the report of the folder (all four figures) with no plotly
    module loaded, and writes the page the tests' own process writes."""
    out = tmp_path / "job"
    shutil.copytree(job_dir, out)
    (out / "report.html").unlink(missing_ok=True)
    code = ("import json, sys\nfrom ocp.app.report import write_job_report\n"
            f"assert write_job_report({str(out)!r}) is None\n"
            "print(json.dumps(sorted(sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    mods = json.loads(proc.stdout.splitlines()[-1])
    assert "ocp.app.report_job" in mods  # the check sees what the report imported
    assert [m for m in mods if m.split(".")[0] in PLOTLY_TOP] == []
    html = (out / "report.html").read_text(encoding="utf-8")
    for div in IDS:
        assert f'id="{div}"' in html
    from ocp.app.report_job import job_report_html

    assert html == job_report_html(out)
