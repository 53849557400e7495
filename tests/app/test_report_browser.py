"""The reports in a real browser: headless Chromium driven by Selenium (chromedriver).

Chromium runs with every host name unresolvable (``--host-resolver-rules``), so a page that
tried to fetch anything from the network would log an error. Checks, per report: it loads
from file:// with no console error; every plot's element exists and holds data (each trace
has points); a screenshot is not blank (many distinct colours, a good share of non-white
pixels); the job's animation moves the arm when played; in the study report, a click on a case
shows its figures, the status filter hides other rows and a column head sorts.

Skipped (one line saying why) only when no Chromium, chromedriver or selenium can be had;
``.ci/run`` installs Chromium (apt-get, as root) so CI runs it.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from ocp.app.report import write_report
from tests.app.test_report import cycle_folder, solved  # noqa: F401  (the fixture)

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or \
    shutil.which("google-chrome")
DRIVER = shutil.which("chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--window-size=1400,1000")
LOAD_TIMEOUT_S = 60
MIN_COLOURS = 50          # a rendered report has hundreds; a blank page one or two
MIN_INK = 0.02            # share of pixels that are not white


def _why_no_browser() -> str | None:
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]')"
    if not CHROMIUM or not DRIVER:
        return "no chromium/chromedriver on PATH (apt-get install chromium chromium-driver)"
    return None


@pytest.fixture(scope="module")
def browser():
    why = _why_no_browser()
    if why:
        pytest.skip(f"browser test skipped: {why}")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for flag in FLAGS:
        opts.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="cycleopt-chromium-")
    opts.add_argument(f"--user-data-dir={profile}")
    opts.binary_location = CHROMIUM
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    except Exception as exc:  # noqa: BLE001 - any start failure means: no browser here
        shutil.rmtree(profile, ignore_errors=True)
        pytest.skip(f"browser test skipped: chromium did not start ({type(exc).__name__})")
    drv.set_page_load_timeout(LOAD_TIMEOUT_S)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)


def open_report(drv, path: Path) -> list[dict]:
    """Load the page, wait until every plot is drawn; returns the console errors."""
    drv.get_log("browser")  # drop what an earlier page left
    drv.get(path.resolve().as_uri())
    deadline = time.time() + LOAD_TIMEOUT_S
    while time.time() < deadline:
        ready = drv.execute_script(
            "const g = document.querySelectorAll('.plotly-graph-div');"
            "return g.length > 0 && Array.from(g).every(e => e._fullLayout && e.data);")
        if ready:
            break
        time.sleep(0.2)
    time.sleep(0.5)
    return [e for e in drv.get_log("browser") if e["level"] == "SEVERE"]


def plot_points(drv) -> dict[str, list[int]]:
    """Per plot element id: the number of points of each of its traces."""
    return drv.execute_script("""
        const out = {};
        document.querySelectorAll('.plotly-graph-div').forEach(g => {
          out[g.id] = g._fullData.map(t => {  // decoded arrays (data holds base64 blocks)
            const v = t.x !== undefined ? t.x : t.y;
            return v && v.length !== undefined ? v.length : 0; });
        });
        return out;""")


def screenshot_ink(drv, path: Path) -> tuple[int, float]:
    """Save a full-page screenshot; (distinct colours, share of non-white pixels)."""
    from matplotlib.image import imread

    h = drv.execute_script("return document.body.scrollHeight")
    drv.set_window_size(1400, min(int(h), 8000))
    time.sleep(0.5)
    drv.save_screenshot(str(path))
    img = imread(io.BytesIO(path.read_bytes()), format="png")[:, :, :3]
    rgb = np.round(img * 255).astype(np.uint8).reshape(-1, 3)
    colours = np.unique(rgb[:: max(1, rgb.shape[0] // 200000)], axis=0).shape[0]
    ink = float(np.mean(np.any(rgb < 245, axis=1)))
    drv.set_window_size(1400, 1000)
    return colours, ink


def test_job_report_in_chromium(browser, solved, tmp_path):  # noqa: F811
    out = cycle_folder(solved, tmp_path)  # the solved job plus a synthetic moves list
    errors = open_report(browser, out / "report.html")
    assert errors == [], errors
    pts = plot_points(browser)
    assert set(pts) == {"plot-table", "plot-3d", "plot-moves"}
    for name, traces in pts.items():
        assert traces and all(n > 0 for n in traces), (name, traces)
    colours, ink = screenshot_ink(browser, tmp_path / "job.png")
    assert colours >= MIN_COLOURS and ink >= MIN_INK, (colours, ink)
    # the animation: the arm (last trace of the 3-D plot) moves when "play" is pressed
    arm = "const g = document.getElementById('plot-3d');" \
          "const t = g._fullData[g._fullData.length - 1];" \
          "return [Array.from(t.x), Array.from(t.y), Array.from(t.z)];"
    before = browser.execute_script(arm)
    browser.execute_script(
        "Array.from(document.querySelectorAll('#plot-3d .updatemenu-button'))"
        ".find(b => b.textContent.includes('play'))"
        ".dispatchEvent(new MouseEvent('click', {bubbles: true}));")
    time.sleep(2.0)
    after = browser.execute_script(arm)
    assert len(before[0]) == len(after[0]) == 3  # base, the slide's frame, the gripper
    assert not np.allclose(np.array(before), np.array(after)), "the arm did not move"
    step = browser.execute_script(
        "return document.getElementById('plot-3d')._fullLayout.sliders[0].active;")
    assert step > 0


def synthetic_study(directory: Path) -> Path:
    """A workspace-plane study folder written by hand (study.json, study.csv, one record):
    3 solved cases and 1 failed one, and a line sizing of two variants."""
    d = directory / "study"
    (d / "cases").mkdir(parents=True)
    cols = ["case", "digest", "target.position", "target_x", "target_y", "target_z", "target_u",
            "target_v", "status", "reason", "cycle_time_s", "ocp_cycle_time_s", "solve_time_s",
            "iterations", "max_torque_ratio"]
    grid = [(0.0, 0.0), (0.1, 0.0), (0.0, 0.1), (0.1, 0.1)]
    rows = []
    for i, (u, v) in enumerate(grid):
        ok = i != 3
        rows.append([i, f"d{i}", json.dumps([0.3 + u, -0.3 + v, 0.7]), 0.3 + u, -0.3 + v, 0.7,
                     u, v, "solved" if ok else "failed", "" if ok else "solver status X",
                     0.9 - 0.1 * i if ok else "", 0.8 if ok else "", 0.5 + 0.1 * i, 20,
                     0.99 if ok else ""])
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([cols, *rows])
    (d / "study.csv").write_text(buf.getvalue())
    (d / "study.json").write_text(json.dumps({
        "name": "synthetic", "mode": "grid", "cases": 4, "solved": 3, "failed": 1,
        "axes": [{"key": "target.position", "name": "target.position", "points": 4,
                  "workspace": "plane"}]}))
    (d / "line.csv").write_text(
        "variant,payload,pick_cycle_s,cycle_per_part_s,takt_time_s,robots,utilisation,status,"
        "reason\n0,2.0,0.8,0.8,0.5,2,0.8,ok,\n1,5.0,1.2,1.2,0.5,3,0.8,ok,\n")
    (d / "cases" / "d1.json").write_text(json.dumps({"status": "solved", "summary": {
        "postprocess": "TOPP-RA retimed", "limiting_share": {"q1": {"velocity": 0.6}}}}))
    write_report(d)
    return d


def test_study_report_in_chromium(browser, tmp_path):
    d = synthetic_study(tmp_path)
    errors = open_report(browser, d / "report.html")
    assert errors == [], errors
    pts = plot_points(browser)
    assert set(pts) == {"plot-axis-target_u", "plot-axis-target_v", "plot-heatmap",
                        "plot-solve-time", "plot-line"}
    robots = browser.execute_script(
        "return Array.from(document.getElementById('plot-line')._fullData[0].y);")
    assert robots == [2, 3]
    for name, traces in pts.items():
        assert traces and all(n > 0 for n in traces), (name, traces)
    colours, ink = screenshot_ink(browser, tmp_path / "study.png")
    assert colours >= MIN_COLOURS and ink >= MIN_INK, (colours, ink)
    # a click on case 1 in the heat map shows its record
    browser.execute_script("document.getElementById('plot-heatmap')"
                           ".emit('plotly_click', {points: [{customdata: 1}]});")
    details = browser.find_element("id", "case-details").text
    assert "case 1" in details and "limited by q1 velocity 60 %" in details
    # the status filter shows the failed case only
    browser.execute_script("const s = document.getElementById('status-filter');"
                           "s.value = 'failed'; s.dispatchEvent(new Event('change'));")
    shown = browser.execute_script(
        "return Array.from(document.querySelectorAll('#cases tbody tr'))"
        ".filter(r => r.style.display !== 'none').map(r => r.dataset.case);")
    assert shown == ["3"]
    # sorting by cycle time: ascending puts case 2 (0.7 s) first
    browser.execute_script(
        "Array.from(document.querySelectorAll('#cases thead th'))"
        ".find(t => t.textContent === 'cycle_time_s').click();")
    first = browser.execute_script(
        "return document.querySelector('#cases tbody tr').dataset.case;")
    assert first == "2"
