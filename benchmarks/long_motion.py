"""Long motions (issue 15 §7): the nearest-point search of the path-deviation check, and the
paper arm with velocity, acceleration and jerk limits x 0.001 (a ~570 s motion, ~140 000 rows).

Run: ``python benchmarks/long_motion.py [--quick]``; writes ``results/bench/long_motion.md``.
Medians of 3 runs (1 with --quick); the old search (every row against every segment, in chunks
of 64 rows) is timed on a tenth of the rows and scaled, it takes minutes on all of them.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
try:
    from ._machine import markdown_header
except ImportError:
    from _machine import markdown_header

from ocp.profile.smooth import _nearest_on_polyline  # noqa: E402


def _old(X, Y, chunk=64):
    """The search before issue 15: every row against every segment."""
    a, b = Y[:-1], Y[1:]
    ab = b - a
    ab2 = np.maximum(np.einsum("ld,ld->l", ab, ab), 1e-300)
    out = np.empty_like(X)
    for i in range(0, X.shape[0], chunk):
        x = X[i:i + chunk]
        tt = np.clip(np.einsum("kld,ld->kl", x[:, None, :] - a[None], ab) / ab2, 0.0, 1.0)
        p = a[None] + tt[..., None] * ab[None]
        d2 = np.einsum("kld,kld->kl", x[:, None, :] - p, x[:, None, :] - p)
        out[i:i + chunk] = p[np.arange(x.shape[0]), np.argmin(d2, axis=1)]
    return out


def _median(fn, runs):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    quick = "--quick" in (argv or sys.argv[1:])
    runs = 1 if quick else 3
    t = np.linspace(0.0, 1.0, 8000)
    Y = np.stack([np.sin(6 * t), np.cos(5 * t), t, t ** 2, np.sin(t), 0 * t], 1)
    rng = np.random.default_rng(0)
    X = np.repeat(Y, 18, axis=0)[:140_000] + 1e-4 * rng.normal(size=(140_000, 6))
    new = _median(lambda: _nearest_on_polyline(X, Y), runs)
    tenth = X[: X.shape[0] // 10]
    old = _median(lambda: _old(tenth, Y), 1) * 10
    rows = [f"| nearest point, 140 000 rows x 8000 points (6-D) | {old:.1f} (scaled from 1/10) "
            f"| {new:.2f} |"]
    # the whole job, in a fresh process (the CLI)
    robot = (ROOT / "configs/robots/paper_6dof.yaml").read_text()
    robot = re.sub(r"\b(velocity|acceleration|jerk): ([0-9.]+)",
                   lambda m: f"{m.group(1)}: {float(m.group(2)) * 0.001!r}", robot)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "slow.yaml").write_text(robot)
        job = (ROOT / "configs/paper_6dof.yaml").read_text().replace(
            "robots/paper_6dof.yaml", str(Path(tmp) / "slow.yaml")) + "plots: false\n"
        (Path(tmp) / "job.yaml").write_text(job)

        def solve():
            subprocess.run([sys.executable, "-m", "ocp", "solve", str(Path(tmp) / "job.yaml"),
                            "--out", str(Path(tmp) / "out")], cwd=ROOT, check=True,
                           capture_output=True, env={**os.environ, "CYCLEOPT_CODEGEN": "off"})
        whole = _median(solve, runs)
        summary = (Path(tmp) / "out" / "summary.json").read_text()
    cyc = re.search(r'"cycle_time_s": ([0-9.]+)', summary).group(1)
    rows.append(f"| `solve` paper arm, limits x 0.001 (cycle {float(cyc):.1f} s), wall | "
                "> 150 (killed) | " + f"{whole:.1f} |")
    text = (markdown_header("Long motions (issue 15 §7)") + "\n| what | before [s] | now [s] |\n"
            "|---|---|---|\n" + "\n".join(rows) + f"\n\nMedian of {runs} run(s). Before: "
            "measured once on this machine with the code before issue 15 (timeout 150 s).\n")
    out = ROOT / "results" / "bench" / "long_motion.md"
    out.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
