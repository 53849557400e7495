"""The NLP of a problem structure, built once per process and reused (``transcribe``).

A structure is what the symbolic NLP depends on (robot geometry, law, scheme, mesh, solver
options); the numbers of a job (payload, limits, start, target) are its parameters and bounds,
so every job of one structure reuses one ``TranscribedProblem`` (or its stage-wise form for
fatrop). With ``solver.codegen: auto`` a cached interpreted NLP is swapped for its compiled
library once a background compilation has written it.
"""

from __future__ import annotations

import logging

from ocp.problem.min_time import MinTimeProblem
from ocp.problem.stagewise import StagewiseProblem
from ocp.problem.transcription import Collocation, TranscribedProblem

log = logging.getLogger(__name__)

_CACHE: dict = {}


def transcribe(problem: MinTimeProblem, method: Collocation, solver: dict) -> TranscribedProblem:
    """The NLP for ``problem``'s structure, built once per process and reused."""
    key = (problem.structure_key(), method.key(), tuple(sorted(solver.items())))
    tp = _CACHE.get(key)
    if tp is not None and isinstance(tp, TranscribedProblem) and tp.library_ready():
        log.info("the compiled NLP is ready: switching to it")
        tp = None
    if tp is None:
        if solver.get("name") == "fatrop" or solver.get("stagewise"):
            tp = StagewiseProblem(problem, method, solver)
        else:
            tp = TranscribedProblem(problem, method, solver)
        tp.cache_key = key  # what warm starts are stored under (ocp.problem.solve.WarmStart)
        _CACHE[key] = tp
    else:
        log.debug("reusing NLP for structure %s", key[1:])
    return tp
