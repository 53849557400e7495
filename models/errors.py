"""The error tree shared by ``models`` and ``ocp``.

``CycleoptError`` is the root; ``ConfigError`` (bad input, CLI exit 2) is also a ``ValueError``;
``ModelError`` is a model that cannot be built or evaluated; ``SolveError`` carries the solver
status; ``VerificationError`` is a result that breaks a limit (CLI exit 1).
"""

from __future__ import annotations


class CycleoptError(Exception):
    """Root of every error cycleopt raises on purpose."""


class ConfigError(CycleoptError, ValueError):
    """Bad input: a file, key path, value and what was expected.

    ``problems`` lists every problem found (one line each); ``str(err)`` joins them with "; ".
    """

    def __init__(self, problems, source: str | None = None):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        self.source = source
        super().__init__("; ".join(self.problems))


class ModelError(CycleoptError):
    """A robot model that cannot be built or evaluated."""


class SolveError(CycleoptError):
    """The optimiser failed. ``status`` is the solver's return status, ``result`` the last iterate."""

    def __init__(self, message: str, status: str = "", result=None):
        super().__init__(message)
        self.status = status
        self.result = result


class VerificationError(CycleoptError):
    """A trajectory that breaks a limit or a law. ``report`` holds the figures."""

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report or {}
