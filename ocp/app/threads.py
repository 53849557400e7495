"""How many threads the numerical libraries start (no numpy or CasADi import here: the
command sets this before they are loaded, when they read it).

One thread for BLAS and OpenMP is cycleopt's default: the matrices of a solve are small, one
study worker runs per core, and OpenBLAS's idle threads spin on the cores the plot workers
and the other study workers use (issue 13: results/bench/process.md, results/bench/study.md).
"""

from __future__ import annotations

import os

#: what OpenBLAS, OpenMP, MKL, Accelerate and numexpr read for their thread counts
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def single_threaded(environ=None) -> bool:
    """Set every ``THREAD_ENV`` variable to 1, unless the user set any of them: then theirs
    holds for all (OpenBLAS reads ``OPENBLAS_NUM_THREADS`` before ``OMP_NUM_THREADS``, so
    setting only the unset ones would override a user's ``OMP_NUM_THREADS=2``). Returns
    whether it set them."""
    env = os.environ if environ is None else environ
    if any(name in env for name in THREAD_ENV):
        return False
    for name in THREAD_ENV:
        env[name] = "1"
    return True
