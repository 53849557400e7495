"""Model benchmark: build time, expression size and inverse-dynamics speed against Pinocchio.

For every robot file in ``configs/robots/``:

* build time of ``models.dynamics.build_functions`` (median of fresh builds);
* instructions (``Function.n_instructions()``) and operations (``n_nodes()``) of the inverse
  dynamics, RNEA (``inverse_dynamics``) and the paper's matrix Lagrange form
  (``inverse_dynamics_lagrange``), with the robot's numbers embedded and with ``theta`` as an
  input, before and after ``casadi.cse``;
* time per inverse-dynamics evaluation over one batch of random states inside the position limits
  (|qd| <= velocity limit, |qdd| <= acceleration limit): CasADi interpreted (``f.map(N)`` called
  once; single calls in a Python loop), CasADi compiled with ``models.codegen`` (mapped; single
  calls), ``pinocchio.rnea`` in a Python loop, and ``pinocchio::rnea`` in a C++ loop (no Python
  overhead; built against the headers the ``pin`` wheel ships, skipped if that fails).

The Pinocchio model is built from the same robot file (``pinocchio_model``) and must agree with
``robot.inverse_dynamics`` before anything is timed. Timings are medians of ``REPEATS`` runs.

Run: ``python benchmarks/model.py [--quick]``; writes ``results/bench/model.md`` and prints it.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from models import codegen, load_robot
from models.dynamics import build_functions
from models.transition import transition_matrix_np

if __package__:
    from ._machine import machine_info, markdown_header
else:  # run as a script: benchmarks/ is on sys.path
    from _machine import machine_info, markdown_header

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = sorted((ROOT / "configs" / "robots").glob("*.yaml"))
OUT = ROOT / "results" / "bench" / "model.md"

N_BATCH = 10_000      # states per batch (mapped calls, Pinocchio loops)
N_LOOP = 1_000        # states for the CasADi single-call loops
REPEATS = 11          # timing runs per figure; the median is reported
MIN_RUN_S = 0.02      # a timing run repeats the call until it lasts this long
BUILD_REPEATS = 5     # fresh model builds
SEED = 20240613
PIN_REL_TOL = 1e-9    # Pinocchio vs robot.inverse_dynamics, relative to max |tau|
TARGET_RATIO = 2.0    # issue target: compiled CasADi within 2x of Pinocchio per state
DEFAULT_ACCEL = 10.0  # |qdd| bound where a joint has no acceleration limit


# ----- Pinocchio model from the robot file -----------------------------------------------------
def _se3(h: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(h[0:3, 0:3]), np.array(h[0:3, 3]))


def _split_transition(jtype: str, alpha: float, beta: float, a: float, b: float):
    """(pre, joint model, post) with A(q) = pre . joint(q) . post, 4x4 numpy for pre and post.

    A = Tz(a) Rz(alpha) Tx(b) Rx(beta). Tz and Rz commute, so a z-joint sits at the parent frame
    (pre = I) and the whole fixed A follows; an x-joint sits after Tz Rz Tx (and Rx(beta0) for
    revolute_x, whose beta = beta0 + q).
    """
    eye = np.eye(4)
    if jtype == "revolute_z":
        return eye, pin.JointModelRZ(), transition_matrix_np(alpha, beta, a, b)
    if jtype == "prismatic_z":
        return eye, pin.JointModelPZ(), transition_matrix_np(alpha, beta, a, b)
    if jtype == "revolute_x":
        return transition_matrix_np(alpha, beta, a, b), pin.JointModelRX(), eye
    if jtype == "prismatic_x":
        return (
            transition_matrix_np(alpha, 0.0, a, b),
            pin.JointModelPX(),
            transition_matrix_np(0.0, beta, 0.0, 0.0),
        )
    raise ValueError(f"unknown joint type {jtype!r}")


def pinocchio_model(robot) -> pin.Model:
    """A ``pinocchio.Model`` of ``robot``: the same chain, inertias, armature and gravity.

    Joint i's frame J_i relates to the paper's link frame L_i by L_i = J_i . post_i, so joint i is
    placed at post_{i-1} . pre_i in J_{i-1}, and link i's inertia (about its COM, in L_i) is
    moved into J_i by post_i.
    """
    model = pin.Model()
    model.name = robot.name
    parent, prev_post = 0, np.eye(4)
    for i, jtype in enumerate(robot.joint_types):
        pre, joint, post = _split_transition(
            jtype, robot.alpha[i], robot.beta[i], robot.a[i], robot.b[i]
        )
        parent = model.addJoint(parent, joint, _se3(prev_post @ pre), robot.joint_names[i])
        link = robot.links[i]
        ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in link.inertia)
        i_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        inertia_link = pin.Inertia(float(link.mass), np.array(link.com, float), i_com)
        model.appendBodyToJoint(parent, _se3(post).act(inertia_link), pin.SE3.Identity())
        prev_post = post
    model.armature = np.array(robot.armature, dtype=float)
    model.gravity = pin.Motion(np.array(robot.gravity, float), np.zeros(3))
    return model


def check_pinocchio(robot, model: pin.Model, q, qd, qdd) -> float:
    """Largest |tau_pin - tau_ours| / max(1, max |tau_ours|) over the rows; raises if > tol."""
    data = model.createData()
    ours = robot.inverse_dynamics(q, qd, qdd)
    worst = 0.0
    for k in range(q.shape[0]):
        theirs = pin.rnea(model, data, q[k], qd[k], qdd[k])
        err = np.max(np.abs(theirs - ours[k])) / max(1.0, float(np.max(np.abs(ours[k]))))
        worst = max(worst, float(err))
    if not worst <= PIN_REL_TOL:
        raise RuntimeError(
            f"{robot.name}: Pinocchio model disagrees with robot.inverse_dynamics "
            f"(relative error {worst:.2e} > {PIN_REL_TOL:.0e}); refusing to time a wrong model"
        )
    return worst


# ----- Pinocchio without Python: a C++ loop over the same states --------------------------------
_CPP = r"""
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

// argv: spec.txt states.bin out.bin repeats inner (each timed pass runs the batch inner times)
// spec: n, gravity(3), then per joint: type R? / P? letter+axis, R (9, row-major), p (3),
//       mass, lever (3), inertia about COM (9, row-major), armature
int main(int argc, char** argv) {
  if (argc != 6) { std::fprintf(stderr, "usage: spec states out repeats inner\n"); return 2; }
  std::ifstream spec(argv[1]);
  int n; spec >> n;
  Eigen::Vector3d g; spec >> g[0] >> g[1] >> g[2];
  pinocchio::Model model;
  Eigen::VectorXd armature(n);
  pinocchio::JointIndex parent = 0;
  for (int i = 0; i < n; ++i) {
    std::string type; spec >> type;
    Eigen::Matrix3d R; Eigen::Vector3d p, c; Eigen::Matrix3d I; double m;
    for (int r = 0; r < 3; ++r) for (int k = 0; k < 3; ++k) spec >> R(r, k);
    spec >> p[0] >> p[1] >> p[2] >> m >> c[0] >> c[1] >> c[2];
    for (int r = 0; r < 3; ++r) for (int k = 0; k < 3; ++k) spec >> I(r, k);
    spec >> armature[i];
    pinocchio::SE3 place(R, p);
    std::string name = "j" + std::to_string(i);
    if (type == "RX") parent = model.addJoint(parent, pinocchio::JointModelRX(), place, name);
    else if (type == "RZ") parent = model.addJoint(parent, pinocchio::JointModelRZ(), place, name);
    else if (type == "PX") parent = model.addJoint(parent, pinocchio::JointModelPX(), place, name);
    else if (type == "PZ") parent = model.addJoint(parent, pinocchio::JointModelPZ(), place, name);
    else { std::fprintf(stderr, "bad joint type %s\n", type.c_str()); return 2; }
    model.appendBodyToJoint(parent, pinocchio::Inertia(m, c, I), pinocchio::SE3::Identity());
  }
  model.armature = armature;
  model.gravity.linear(g);
  model.gravity.angular().setZero();
  pinocchio::Data data(model);

  std::ifstream st(argv[2], std::ios::binary);
  long long count; st.read(reinterpret_cast<char*>(&count), sizeof(count));
  std::vector<double> buf(3 * count * n);
  st.read(reinterpret_cast<char*>(buf.data()), sizeof(double) * buf.size());
  std::vector<Eigen::VectorXd> q(count), v(count), a(count);
  for (long long k = 0; k < count; ++k) {
    q[k] = Eigen::Map<Eigen::VectorXd>(&buf[(3 * k + 0) * n], n);
    v[k] = Eigen::Map<Eigen::VectorXd>(&buf[(3 * k + 1) * n], n);
    a[k] = Eigen::Map<Eigen::VectorXd>(&buf[(3 * k + 2) * n], n);
  }
  std::vector<double> out(count * n);
  for (long long k = 0; k < count; ++k) {
    const Eigen::VectorXd& tau = pinocchio::rnea(model, data, q[k], v[k], a[k]);
    for (int j = 0; j < n; ++j) out[k * n + j] = tau[j];
  }
  std::ofstream of(argv[3], std::ios::binary);
  of.write(reinterpret_cast<const char*>(out.data()), sizeof(double) * out.size());
  int repeats = std::stoi(argv[4]), inner = std::stoi(argv[5]);
  double sink = 0.0;
  for (int r = 0; r < repeats + 1; ++r) {  // the first pass is a warm-up
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < inner; ++i)
      for (long long k = 0; k < count; ++k)
        sink += pinocchio::rnea(model, data, q[k], v[k], a[k])[0];
    auto t1 = std::chrono::steady_clock::now();
    double ns = std::chrono::duration<double, std::nano>(t1 - t0).count() / inner;
    if (r > 0) std::printf("%.1f\n", ns);
  }
  std::fprintf(stderr, "checksum %g\n", sink);
  return 0;
}
"""


def _pin_prefix() -> Path:
    return Path(pin.__file__).resolve().parents[4]  # site-packages/cmeel.prefix


def _eigen_include() -> Path | None:
    prefix = _pin_prefix()
    for cand in (prefix / "include" / "eigen3", Path("/usr/include/eigen3"),
                 Path(ca.__file__).parent / "include" / "eigen3"):
        if (cand / "Eigen" / "Core").is_file():
            return cand
    return None


CPP_FLAGS = (
    "-O2", "-std=c++17", "-DNDEBUG",
    # what Pinocchio's CMake config exports to its users
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
    "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
)


def build_pinocchio_cpp() -> tuple[Path | None, str]:
    """(binary, note): the C++ RNEA loop, compiled once into the codegen cache; None if it fails."""
    cxx = shutil.which(os.environ.get("CXX", "c++")) or shutil.which("g++")
    eigen = _eigen_include()
    prefix = _pin_prefix()
    if cxx is None:
        return None, "no C++ compiler"
    if eigen is None or not (prefix / "include" / "pinocchio" / "algorithm" / "rnea.hpp").is_file():
        return None, "Pinocchio or Eigen headers not found"
    key = hashlib.sha256("\0".join([_CPP, pin.__version__, str(eigen), *CPP_FLAGS]).encode())
    cache = codegen.default_cache_dir()
    exe = cache / f"pinbench_{key.hexdigest()[:24]}"
    note = (f"`{Path(cxx).name} {' '.join(CPP_FLAGS[:2])}` against the Pinocchio "
            f"{pin.__version__} headers and `libpinocchio_default` of the `pin` wheel")
    if exe.is_file():
        return exe, note
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        src = Path(tmp) / "pinbench.cpp"
        src.write_text(_CPP)
        tmp_exe = Path(tmp) / "pinbench"
        cmd = [cxx, *CPP_FLAGS, f"-I{prefix / 'include'}", f"-I{eigen}", str(src), "-o",
               str(tmp_exe), f"-L{prefix / 'lib'}", "-lpinocchio_default",
               f"-Wl,-rpath,{prefix / 'lib'}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            return None, "C++ build failed: " + proc.stderr.strip().splitlines()[-1][:200]
        os.replace(tmp_exe, exe)
    return exe, note


def time_pinocchio_cpp(exe: Path, model: pin.Model, q, qd, qdd, expected) -> float:
    """Median seconds per state of pinocchio::rnea in C++; checks its torques against ``expected``."""
    n = model.nv
    inner = max(1, int(np.ceil(MIN_RUN_S / (q.shape[0] * 1e-6))))  # Pinocchio: ~1 us a state
    with tempfile.TemporaryDirectory() as tmp:
        spec = [str(n), *(repr(float(x)) for x in model.gravity.linear)]
        for j in range(1, model.njoints):
            place, inertia = model.jointPlacements[j], model.inertias[j]
            spec.append(model.joints[j].shortname().replace("JointModel", ""))
            spec += [repr(float(x)) for x in place.rotation.ravel()]
            spec += [repr(float(x)) for x in place.translation]
            spec.append(repr(float(inertia.mass)))
            spec += [repr(float(x)) for x in inertia.lever]
            spec += [repr(float(x)) for x in np.asarray(inertia.inertia).ravel()]
            spec.append(repr(float(model.armature[j - 1])))
        (Path(tmp) / "spec.txt").write_text(" ".join(spec) + "\n")
        states = np.stack([q, qd, qdd], axis=1)  # (count, 3, n): rows q_k, v_k, a_k
        with open(Path(tmp) / "states.bin", "wb") as fh:
            fh.write(np.int64(q.shape[0]).tobytes())
            fh.write(np.ascontiguousarray(states, dtype=np.float64).tobytes())
        proc = subprocess.run(
            [str(exe), str(Path(tmp) / "spec.txt"), str(Path(tmp) / "states.bin"),
             str(Path(tmp) / "out.bin"), str(REPEATS), str(inner)],
            capture_output=True, text=True, check=True,
        )
        tau = np.fromfile(Path(tmp) / "out.bin", dtype=np.float64).reshape(q.shape)
    err = np.max(np.abs(tau - expected) / np.maximum(1.0, np.abs(expected).max(axis=1))[:, None])
    if not err <= PIN_REL_TOL:
        raise RuntimeError(f"C++ Pinocchio torques differ from ours (relative {err:.2e})")
    runs = [float(x) * 1e-9 for x in proc.stdout.split()]
    return statistics.median(runs) / q.shape[0]


# ----- timing helpers --------------------------------------------------------------------------
def median_time(fn, repeats: int = REPEATS) -> float:
    """Median wall time [s] of one ``fn()`` over ``repeats`` runs, gc off.

    After a warm-up call, each run times ``number`` calls back to back (``number`` chosen, as
    timeit's autorange does, so that a run lasts at least ``MIN_RUN_S``) and counts their mean.
    """
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-9)
    number = max(1, int(np.ceil(MIN_RUN_S / once)))
    was = gc.isenabled()
    gc.disable()
    try:
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            runs.append((time.perf_counter() - t0) / number)
    finally:
        if was:
            gc.enable()
    return statistics.median(runs)


def random_states(robot, count: int, rng: np.random.Generator):
    """(q, qd, qdd), each (count, n_dof): q inside the position limits, |qd|, |qdd| within limits."""
    q = robot.random_configurations(count, rng)
    vmax = robot.limits.velocity
    amax = np.where(np.isfinite(robot.limits.acceleration), robot.limits.acceleration,
                    DEFAULT_ACCEL)
    qd = vmax * rng.uniform(-1.0, 1.0, (count, robot.n_dof))
    qdd = amax * rng.uniform(-1.0, 1.0, (count, robot.n_dof))
    return q, qd, qdd


def build_time(robot) -> float:
    geom = robot.geometry
    runs = []
    for _ in range(BUILD_REPEATS):
        t0 = time.perf_counter()
        table = build_functions(geom)
        for key in table:  # every Function, also those made on first use
            table[key]
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def op_counts(f: ca.Function) -> dict:
    """Instructions and operations of an SX Function, also after ``casadi.cse``."""
    ins = f.sx_in()
    g = ca.Function(f.name() + "_cse", ins, ca.cse(f.call(ins)))
    return {
        "instructions": f.n_instructions(),
        "nodes": f.n_nodes(),
        "cse_instructions": g.n_instructions(),
        "cse_nodes": g.n_nodes(),
    }


# ----- per robot -------------------------------------------------------------------------------
def bench_robot(path: Path, cg_cache: Path, cpp_exe: Path | None) -> dict:
    robot = load_robot(path)
    rng = np.random.default_rng(SEED)
    q, qd, qdd = random_states(robot, N_BATCH, rng)
    res = {"robot": robot.name, "file": path.name, "n_dof": robot.n_dof}
    res["build_s"] = build_time(robot)

    counts = {}
    for key in ("inverse_dynamics", "inverse_dynamics_lagrange"):
        counts[(key, "embedded")] = op_counts(robot.functions[key])
        counts[(key, "theta input")] = op_counts(robot.parametric_functions[key])
    res["counts"] = counts

    model = pinocchio_model(robot)
    res["pin_check_err"] = check_pinocchio(robot, model, q[:20], qd[:20], qdd[:20])

    args_dm = [ca.DM(x.T) for x in (q, qd, qdd)]  # (n, N) each, converted once
    rows = [(q[k].copy(), qd[k].copy(), qdd[k].copy()) for k in range(N_BATCH)]
    cols = [x.T for x in (q, qd, qdd)]  # (n, N) numpy views, as the mapped inputs
    tau_ref = robot.inverse_dynamics(q, qd, qdd)
    times, compile_s = {}, {}
    for key in ("inverse_dynamics", "inverse_dynamics_lagrange"):
        f = robot.functions[key]
        fm = f.map(N_BATCH)
        times[(key, "CasADi interpreted, map(N) called once")] = median_time(
            lambda fm=fm: fm(*args_dm)) / N_BATCH
        times[(key, "CasADi interpreted, single calls in a Python loop")] = median_time(
            lambda f=f: [f(*r) for r in rows[:N_LOOP]]) / N_LOOP
        t0 = time.perf_counter()
        fc = codegen.compile_function(fm, cache_dir=cg_cache)
        compile_s[key] = time.perf_counter() - t0
        out = np.array(fc(*args_dm)).T
        err = np.max(np.abs(out - tau_ref) / np.maximum(1.0, np.abs(tau_ref).max(axis=1))[:, None])
        if not err <= PIN_REL_TOL:
            raise RuntimeError(f"{robot.name} {key}: compiled result differs ({err:.2e})")
        times[(key, "CasADi compiled (codegen), map(N) called once")] = median_time(
            lambda fc=fc: fc(*args_dm)) / N_BATCH
        bfm = codegen.BufferedFunction(fc)
        times[(key, "CasADi compiled, map(N) via BufferedFunction (numpy in/out)")] = median_time(
            lambda bfm=bfm: bfm(*cols)) / N_BATCH
        f1 = codegen.compile_function(f, cache_dir=cg_cache)
        times[(key, "CasADi compiled (codegen), single calls in a Python loop")] = median_time(
            lambda f1=f1: [f1(*r) for r in rows[:N_LOOP]]) / N_LOOP
        bf1 = codegen.BufferedFunction(f1)
        times[(key, "CasADi compiled, single calls via BufferedFunction, Python loop")] = (
            median_time(lambda bf1=bf1: [bf1(*r) for r in rows]) / N_BATCH)
    res["compile_s"] = compile_s

    # numpy in/out instead of DM for the compiled mapped RNEA: the conversion cost
    fc = codegen.compile_function(robot.functions["inverse_dynamics"].map(N_BATCH),
                                  cache_dir=cg_cache)
    np_args = [np.asfortranarray(x.T) for x in (q, qd, qdd)]
    res["compiled_numpy_io"] = median_time(lambda: np.asarray(fc(*np_args))) / N_BATCH

    data = model.createData()
    rnea = pin.rnea
    times[("inverse_dynamics", "Pinocchio rnea, Python loop")] = median_time(
        lambda: [rnea(model, data, *r) for r in rows]) / N_BATCH
    res["py_loop_empty"] = median_time(lambda: [r for r in rows]) / N_BATCH
    if cpp_exe is not None:
        times[("inverse_dynamics", "Pinocchio rnea, C++ loop (no Python)")] = time_pinocchio_cpp(
            cpp_exe, model, q, qd, qdd, tau_ref)
    res["times"] = times
    return res


# ----- report ----------------------------------------------------------------------------------
def _us(t: float) -> str:
    return f"{t * 1e6:.3g}" if t < 1e-3 else f"{t * 1e6:.0f}"


def _para(*parts: str) -> str:
    return "".join(parts)


def render(results: list[dict], info: dict, cpp_note: str, start_load: float = 0.0) -> str:
    intro = _para(
        f"Command: `python benchmarks/model.py`. Batch: {N_BATCH} random states per robot ",
        f"(seed {SEED}; q uniform inside the position limits, |qd| and |qdd| uniform within the ",
        f"velocity and acceleration limits). Every time is the median of {REPEATS} runs after a ",
        f"warm-up (a run repeats the call to last >= {MIN_RUN_S * 1e3:.0f} ms); build times the ",
        f"median of {BUILD_REPEATS} fresh `build_functions` calls. ",
        "Compiled = `models.codegen.compile_function` (C from casadi's CodeGenerator, ",
        "`cc -O2 -shared -fPIC`).",
    )
    size_intro = _para(
        "`embedded`: the robot's numbers folded in (`robot.functions`, what is timed below); ",
        "`theta input`: `robot.parametric_functions` (theta the last input). ",
        "Instructions = `Function.n_instructions()`, operations = `n_nodes()`; ",
        "`cse` = after `casadi.cse` on the SX output expressions.",
    )
    time_intro = _para(
        f"`map(N) called once`: {N_BATCH} states in one call with casadi DM matrices (n x N, ",
        "converted before timing). `via BufferedFunction`: `models.codegen.BufferedFunction` ",
        "(casadi's `Function.buffer()`): numpy arrays copied into bound buffers, no DM ",
        "conversion, copying included. Plain single-call loops (`f(q, qd, qdd)` with ",
        f"numpy vectors) run over the first {N_LOOP} states, the other loops over all ",
        f"{N_BATCH}. The Pinocchio Python loop calls `pinocchio.rnea(model, data, q, v, a)` once ",
        "per state. The C++ loop calls `pinocchio::rnea` on the same states in a compiled ",
        f"loop ({cpp_note}); its torques are checked against ours. The Pinocchio model is ",
        f"checked against `robot.inverse_dynamics` (relative {PIN_REL_TOL:.0e}) before timing.",
    )
    lines = [markdown_header("Model benchmark: build, size, inverse-dynamics speed", info)]
    lines += [
        intro, "", "## Model build and expression size", "", size_intro, "",
        "| robot | build (ms) | function | form | instructions | operations "
        + "| instructions (cse) | operations (cse) |",
        "|---|---:|---|---|---:|---:|---:|---:|",
    ]
    for r in results:
        first = True
        for (key, form), c in r["counts"].items():
            build = f"{r['build_s'] * 1e3:.1f}" if first else ""
            label = "RNEA" if key == "inverse_dynamics" else "Lagrange (reference)"
            lines.append(
                f"| {r['robot'] if first else ''} | {build} | {label} `{key}` | {form} | "
                f"{c['instructions']} | {c['nodes']} | {c['cse_instructions']} | "
                f"{c['cse_nodes']} |"
            )
            first = False
    lines += [
        "", "## Inverse dynamics, time per state", "", time_intro, "",
        "| robot | function | method | µs / state | vs Pinocchio C++ |",
        "|---|---|---|---:|---:|",
    ]
    for r in results:
        ref = r["times"].get(("inverse_dynamics", "Pinocchio rnea, C++ loop (no Python)"))
        first = True
        for (key, method), t in r["times"].items():
            label = "RNEA" if key == "inverse_dynamics" else "Lagrange"
            ratio = f"{t / ref:.2f}x" if ref else "n/a"
            lines.append(
                f"| {r['robot'] if first else ''} | {label} | {method} | {_us(t)} | {ratio} |"
            )
            first = False
    lines += [
        "", "## Target: compiled CasADi within 2x of Pinocchio per state", "",
        "| robot | compiled CasADi RNEA, map (µs) | Pinocchio C++ (µs) | ratio | met "
        + "| Pinocchio Python loop (µs) | ratio | met |",
        "|---|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in results:
        t = r["times"]
        cas = t[("inverse_dynamics", "CasADi compiled (codegen), map(N) called once")]
        py = t[("inverse_dynamics", "Pinocchio rnea, Python loop")]
        cpp = t.get(("inverse_dynamics", "Pinocchio rnea, C++ loop (no Python)"))
        cpp_cells = (
            f"{_us(cpp)} | {cas / cpp:.2f} | {'yes' if cas <= TARGET_RATIO * cpp else 'no'}"
            if cpp else "n/a | n/a | n/a"
        )
        lines.append(
            f"| {r['robot']} | {_us(cas)} | {cpp_cells} | {_us(py)} | {cas / py:.2f} | "
            f"{'yes' if cas <= TARGET_RATIO * py else 'no'} |"
        )
    lines += ["", "## Notes", ""]
    if start_load > 0.5 * (os.cpu_count() or 1):
        lines.append(_para(
            "- Other work was running on this machine (load average in the header): single ",
            "figures can vary by up to ~2x between runs; rerun on an idle machine for stable ",
            "absolute numbers. Ratios are more stable than absolute times.",
        ))
    for r in results:
        cs = r["compile_s"]
        lines.append(_para(
            f"- {r['robot']}: cold compile of the mapped functions (one run, empty cache): RNEA ",
            f"{cs['inverse_dynamics']:.2f} s, Lagrange {cs['inverse_dynamics_lagrange']:.2f} s. ",
            "Compiled mapped RNEA called with numpy arrays in and out (casadi converts them): ",
            f"{_us(r['compiled_numpy_io'])} µs/state. Python loop over the rows without any ",
            f"call: {_us(r['py_loop_empty'])} µs/state. Pinocchio check: max relative error ",
            f"{r['pin_check_err']:.1e} on 20 states.",
        ))
    lines += [
        _para(
            "- numpy <-> DM conversion in a plain casadi call costs more than the compiled ",
            "evaluation itself; `BufferedFunction` avoids it, for batches and single calls.",
        ),
        _para(
            "- The Lagrange form is the paper's documented reference and is expected to be much ",
            "slower (several times more operations); RNEA is the form used in optimisation.",
        ),
        _para(
            "- The Pinocchio Python-loop figure includes the Python and binding call overhead of ",
            "one `pinocchio.rnea` call per state; the C++ figure has none, so it is the fair ",
            "reference for the 2x target.",
        ),
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    global N_BATCH, N_LOOP, REPEATS, BUILD_REPEATS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small batch, 3 repeats (smoke run)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    if args.quick:
        N_BATCH, N_LOOP, REPEATS, BUILD_REPEATS = 500, 100, 3, 3
    info = machine_info()
    try:
        start_load = os.getloadavg()[0]
    except OSError:
        start_load = 0.0
    cpp_exe, cpp_note = build_pinocchio_cpp()
    results = []
    with tempfile.TemporaryDirectory(prefix="cycleopt-bench-") as tmp:
        for path in ROBOTS:
            print(f"benchmarking {path.name} ...", file=sys.stderr, flush=True)
            results.append(bench_robot(path, Path(tmp), cpp_exe))
    text = render(results, info, cpp_note, start_load)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_suffix(args.out.suffix + ".tmp")
    tmp_out.write_text(text, encoding="utf-8")
    os.replace(tmp_out, args.out)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
