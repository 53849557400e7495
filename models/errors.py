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


_INTERRUPTED = [False]


def watch_interrupts(reset_only: bool = False) -> None:
    """Note every Ctrl-C of this process (then raise KeyboardInterrupt, as Python's own
    handler): inside a CasADi call SWIG can turn it into an unrelated error
    (NotImplementedError "Wrong number or type of arguments") without the KeyboardInterrupt
    attached, and ``is_interrupt`` must still see it. Call from the main thread (the CLI);
    ``reset_only``: forget earlier Ctrl-Cs, keep the handler."""
    _INTERRUPTED[0] = False
    if reset_only:
        return
    import signal

    def on_sigint(signum, frame):
        _INTERRUPTED[0] = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)


def raise_if_interrupted(solver=None) -> None:
    """KeyboardInterrupt if this process had a Ctrl-C that a CasADi call swallowed: CasADi
    catches the KeyboardInterrupt raised inside an IPOPT solve (it logs
    "KeyboardInterruptException") and IPOPT returns ``User_Requested_Stop`` (caught at its
    iteration check) or ``NonIpopt_Exception_Thrown`` (inside an evaluation), which a caller
    retrying failed solves would take for one more failure and go on (issue 13: a Ctrl-C 0.8 s
    into ``cycleopt solve`` ended in "solved", exit 0). Call after every ``nlpsol`` call."""
    if _INTERRUPTED[0]:  # (``watch_interrupts``: the command; an interrupt caught inside a
        raise KeyboardInterrupt  # function evaluation ends IPOPT in NonIpopt_Exception_Thrown)
    if solver is not None and solver.stats().get("return_status") == "User_Requested_Stop":
        raise KeyboardInterrupt  # (no iteration callback here asks IPOPT to stop)


def is_interrupt(exc: BaseException) -> bool:
    """True if ``exc`` is a KeyboardInterrupt, or one in disguise: Ctrl-C inside a C
    extension's call (CasADi's SWIG layer) can surface as a SystemError "returned a result
    with an exception set" caused by the KeyboardInterrupt, or (``watch_interrupts``) as any
    error once this process has had a Ctrl-C."""
    if _INTERRUPTED[0]:
        return True
    seen, e = set(), exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def reraise_interrupt(exc: BaseException) -> None:
    """Raise KeyboardInterrupt if ``exc`` is one in disguise (``is_interrupt``): a broad
    ``except Exception`` that keeps a job or a study going must not swallow the user's
    Ctrl-C."""
    if is_interrupt(exc):
        raise KeyboardInterrupt from exc
