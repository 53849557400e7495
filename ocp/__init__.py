"""cycleopt jobs and studies: configuration, the minimum-time OCP, post-processing, export, CLI.

The entry points other code relies on, imported on first use (``import ocp`` stays cheap):
``load_job``, ``read_job_dict``, ``job_from_dict``, ``run_job``.
"""

from importlib import import_module

_API = {"load_job": "ocp.app.job", "read_job_dict": "ocp.app.job", "job_from_dict": "ocp.app.job",
        "run_job": "ocp.app.pipeline"}


def __getattr__(name):
    if name in _API:
        return getattr(import_module(_API[name]), name)
    raise AttributeError(f"module 'ocp' has no attribute {name!r}")
