"""Issue 13 (speed): what the whole command may skip and import, without timing anything.

- ``import ocp.app.cli`` (and the stages a job runs) imports neither toppra nor matplotlib;
  toppra's own import leaves matplotlib out (its pyplot import is deferred) and still works;
- the CVODES drift simulation is the opt-in job key ``verify.simulate`` (validated).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from models.errors import ConfigError
from ocp.app.job import job_from_dict, read_job_dict

ROOT = Path(__file__).resolve().parents[2]


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                          "print(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120, check=True)
    return set(out.stdout.split())


def test_cli_imports_neither_toppra_nor_matplotlib():
    mods = _modules_after("import ocp.app.cli, ocp.app.pipeline, ocp.app.export, "
                          "ocp.profile.smooth, ocp.problem.solve, ocp.problem.verify")
    assert "ocp.app.pipeline" in mods  # the check can see what was imported
    assert not {m for m in mods if m.split(".")[0] in ("toppra", "matplotlib", "scipy")}


def test_toppra_is_imported_without_matplotlib_and_retimes():
    """After the first retime, toppra is loaded, matplotlib is not; and a later real import of
    matplotlib.pyplot is the real module (also inside toppra)."""
    code = """
import numpy as np
from models import load_robot
from ocp.profile.retime import retime
from ocp.profile.trajectory import Trajectory
import sys
robot = load_robot('configs/robots/paper_6dof.yaml')
t = np.linspace(0, 1, 21)
s = 10 * t**3 - 15 * t**4 + 6 * t**5
q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
q = q0 + np.outer(s, [0.5, 0.1, -0.2, 0.0, 0.05, 0.0])
res = retime(robot, Trajectory(t, q, np.gradient(q, t, axis=0), np.zeros_like(q), None))
assert res.ok, res.message
assert 'toppra.algorithm' in sys.modules and 'matplotlib' not in sys.modules, 'matplotlib loaded'
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt
assert sys.modules['toppra.algorithm.algorithm'].plt.plot is plt.plot
print('retimed', res.duration)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "retimed" in out.stdout


def _job(**over) -> dict:
    data = read_job_dict(ROOT / "configs/paper_6dof.yaml")
    data["transcription"] = {"intervals": 12}
    data["plots"] = False
    data.update(over)
    return data


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_verify_simulate_is_validated(value):
    with pytest.raises(ConfigError, match=r"verify\.simulate"):
        job_from_dict(_job(verify={"simulate": value}), "job.yaml")
    with pytest.raises(ConfigError, match=r"verify\.bogus"):
        job_from_dict(_job(verify={"bogus": True}), "job.yaml")


def test_drift_simulation_only_when_asked(tmp_path):
    """Off by default (no check and no table uses it); ``verify.simulate: true`` reports the
    drift of the OCP's efforts applied to the forward dynamics (open loop, so at 12 intervals
    it is tens of cm: a figure, not a check)."""
    from ocp.app.pipeline import run_job

    off = run_job(job_from_dict(_job(), "job.yaml"), tmp_path / "off", write=False)
    on = run_job(job_from_dict(_job(verify={"simulate": True}), "job.yaml"), tmp_path / "on",
                 write=False)
    assert off["status"] == on["status"] == "solved"
    assert "simulation_drift" not in off["ocp_verification"]
    drift = on["ocp_verification"]["simulation_drift"]
    assert set(drift) == {"max_joint_drift", "final_joint_drift", "final_gripper_drift_m"}
    assert all(np.isfinite(v) and v > 0.0 for v in drift.values()), drift
    assert np.isclose(on["cycle_time_s"], off["cycle_time_s"], rtol=1e-9)


def test_cli_solve_interpreted_mx_form_reaches_the_same_optimum(tmp_path):
    """``cycleopt solve`` runs an interpreted NLP unexpanded (MX form, cheap set-up, the block
    Hessian); its optimum must be the expanded one's (``run_job``, the form the golden file
    pins), and its table verified. The tables themselves may differ: the paper arm is
    redundant for a gripper point, the OCP's joint path is unique only up to its tolerance
    (q5 on its limit, the rest shaped by a tiny regulariser), and which of the table
    candidates verifies depends on that path (0.828 s TOPP-RA against 1.072 s law-timed for
    the two forms on an AMD EPYC, the same 1.072 s on the Intel Xeons before the block
    Hessian)."""
    import json
    import os

    import yaml

    from ocp.app.pipeline import run_job

    data = _job()
    data["robot"] = str(ROOT / "configs" / "robots" / "paper_6dof.yaml")
    path = tmp_path / "job.yaml"
    path.write_text(yaml.safe_dump(data))
    env = dict(os.environ, CYCLEOPT_CODEGEN="off")
    out = subprocess.run([sys.executable, "-m", "ocp", "solve", str(path), "--out",
                          str(tmp_path / "cli")], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    cli = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert cli["compiled_nlp"] is False
    ref = run_job(job_from_dict(_job(), "job.yaml"), tmp_path / "ref", write=False)
    assert np.isclose(cli["ocp_cycle_time_s"], ref["ocp_cycle_time_s"], rtol=1e-6, atol=0)
    assert cli["status"] == ref["status"] == "solved"
    assert cli["verification"]["ok"] and ref["verification"]["ok"]
