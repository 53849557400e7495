"""Machine and version information for benchmark tables (STYLE.md: state machine and versions).

``machine_info()`` returns a dict; ``markdown_header(title)`` a Markdown title plus that dict as a
list, to put at the top of a ``results/bench/*.md`` table.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata as _md
import os
import platform
import shutil
import subprocess
import sys


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _physical_cores() -> int | None:
    """Distinct (physical id, core id) pairs in /proc/cpuinfo, or None if not listed."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            text = fh.read()
    except OSError:
        return None
    cores = set()
    for block in text.strip().split("\n\n"):
        fields = {
            k.strip(): v.strip() for k, _, v in (ln.partition(":") for ln in block.splitlines())
        }
        if "core id" in fields:
            cores.add((fields.get("physical id", "0"), fields["core id"]))
    return len(cores) or None


def _version(dist: str) -> str:
    try:
        return _md.version(dist)
    except _md.PackageNotFoundError:
        return "not installed"


def _compiler() -> str:
    cc = os.environ.get("CC", "").split()[:1] or [shutil.which("cc") or "cc"]
    try:
        out = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=10,
                             check=False)
    except (OSError, subprocess.TimeoutExpired):
        return "none"
    return out.stdout.splitlines()[0].strip() if out.returncode == 0 and out.stdout else "none"


def machine_info() -> dict:
    """CPU, cores, load, OS, C compiler, versions of python, casadi, numpy, pinocchio, date."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    try:
        load = " / ".join(f"{x:.2f}" for x in os.getloadavg()) + " (1, 5, 15 min)"
    except OSError:
        load = "unknown"
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": _cpu_model(),
        "logical_cpus": os.cpu_count(),
        "physical_cores": _physical_cores(),
        "usable_cpus": affinity,
        "load_average_at_start": load,  # other work on the machine skews timings
        "os": f"{platform.system()} {platform.release()} ({platform.machine()})",
        "python": sys.version.split()[0],
        "casadi": _version("casadi"),
        "numpy": _version("numpy"),
        "pinocchio": _version("pin"),
        "c_compiler": _compiler(),
    }


def markdown_header(title: str, info: dict | None = None) -> str:
    """``# title`` and a bullet list of ``machine_info()`` (or ``info``), ending in a blank line."""
    info = machine_info() if info is None else info
    lines = [f"# {title}", ""]
    lines += [f"- {key.replace('_', ' ')}: {value}" for key, value in info.items()]
    lines.append("")
    return "\n".join(lines) + "\n"
