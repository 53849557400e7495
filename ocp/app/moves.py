"""The moves of a work cycle (job key ``moves``, DESIGN.md): validation and the ``Move`` type.

A job with ``target`` + ``law`` is a cycle of one stop move; a job with ``moves`` lists them in
order, each with its target (``{joints}``, ``{position}`` or the word ``start``), ``via``
(fly by without stopping; default false: stop at rest), ``tolerance`` (a via with a position
target: pass within this distance, m), ``law`` (default free), ``dwell`` (s at rest after
arriving, stops only), ``payload`` (what the tool holds during the move; default the job's)
and ``intervals`` (its mesh; default ``transcription.intervals``).

What a cycle cannot be (each one line naming the key path, exit 2): an empty list; ``moves``
with ``target`` or ``law``; a via last; ``dwell`` on a via; ``tolerance`` on a via with a joint
target or on a stop; ``accel_decel`` on a via (it ends at rest) or after a via (it starts at
rest); ``constant_acceleration`` in a cycle of more than one move; a straight-line law
(``path``) after a via passed within a tolerance (its line would start at an unknown point);
``orientation: keep`` in a cycle of more than one move; two moves with the same name.

Names identify the moves in ``summary.json`` -> ``moves``, the report and what limits the cycle,
so they are unique: a move without ``name`` is called ``move{i}`` (its 0-based index), and a
given name that is an earlier move's name, given or default, is an error at ``moves[i].name``
naming that move; so is a given name that is a later unnamed move's default (``name: move2``
on ``moves[0]`` while ``moves[2]`` has no name). Defaults are never renamed to avoid a
collision: a move's name stays its index or what the file says.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from models.validate import Checker

MOVE_KEYS = ("name", "target", "via", "tolerance", "law", "dwell", "payload", "intervals")
MOVE_LAWS = ("free", "path", "accel_decel", "constant_acceleration")
#: a via tolerance below this is solved as an exact via (tolerance 0): a ball of nearly no
#: radius is a degenerate constraint (its gradient vanishes at the via), on which IPOPT
#: wandered to the CPU budget (2e-14 m, found by fuzzing); a micrometre is below any arm's
#: repeatability
MIN_VIA_TOLERANCE = 1e-6


@dataclass
class Move:
    """One move of a cycle. ``target`` is an ``Endpoint`` (``job.Endpoint``), or None for the
    word ``start`` (back to the cycle's start)."""

    name: str
    target: object
    law: str = "free"
    via: bool = False
    tolerance: float = 0.0
    dwell: float = 0.0
    payload: dict | None = None
    intervals: int | None = None
    raw: dict = field(default_factory=dict, repr=False)

    @property
    def solved_tolerance(self) -> float:
        """The via's tolerance as the OCP has it: 0 (an exact via) below MIN_VIA_TOLERANCE."""
        return self.tolerance if self.tolerance >= MIN_VIA_TOLERANCE else 0.0

    @property
    def to_start(self) -> bool:
        return self.target is None


def parse_moves(chk: Checker, value, endpoint, payload_of, n: int | None, robot,
                max_intervals: int | None = None) -> list[Move]:
    """The validated ``moves`` list (problems collected in ``chk``). ``endpoint(chk, value,
    path, n, robot)`` validates a target, ``payload_of(chk, value, path)`` a payload;
    ``max_intervals`` caps a move's ``intervals`` (``job.MAX_INTERVALS``)."""
    if not isinstance(value, list) or not value:
        chk.fail("moves", value, "expected a non-empty list of moves")
        return []
    moves = []
    for i, md in enumerate(value):
        p = f"moves[{i}]"
        if chk.mapping(md, p, MOVE_KEYS, required=("target",)) is None:
            continue
        moves.append(_move(chk, md, p, i, endpoint, payload_of, n, robot, max_intervals))
    _check_names(chk, value)
    if len(moves) == len(value):
        _check_sequence(chk, moves)
    return moves


def _check_names(chk: Checker, value: list) -> None:
    """Each move's name once (module docstring): a given name that an earlier move has, or
    that is the default ``move{j}`` of another move without a name, fails at ``moves[i].name``."""
    given = {i: md["name"] for i, md in enumerate(value)
             if isinstance(md, dict) and isinstance(md.get("name"), str)
             and md["name"].strip()}
    defaults = {f"move{j}": j for j, md in enumerate(value)
                if isinstance(md, dict) and md.get("name") is None}
    first: dict[str, int] = {}
    for i, name in given.items():
        if name in first:
            chk.fail(f"moves[{i}].name", name, f"moves[{first[name]}] has this name too "
                     "(move names identify the moves in summary.json and the report: make "
                     "them unique)")
            continue
        first[name] = i
        j = defaults.get(name)
        if j is not None:
            chk.fail(f"moves[{i}].name", name, f"is the default name of moves[{j}], which has "
                     f"no name (give moves[{j}] a name or rename this one)")


def _move(chk, md: dict, p: str, i: int, endpoint, payload_of, n, robot,
          max_intervals: int | None) -> Move:
    name = chk.string(md.get("name"), f"{p}.name", default=f"move{i}") or f"move{i}"
    tv = md.get("target")
    target = None
    if tv != "start":
        if isinstance(tv, str):
            chk.fail(f"{p}.target", tv, "expected {joints: [...]}, {position: [x, y, z]} or "
                     "the word start")
        elif n is not None:
            target = endpoint(chk, tv, f"{p}.target", n, robot)
    via = md.get("via", False)
    if not isinstance(via, bool):
        chk.fail(f"{p}.via", via, "expected true or false")
        via = False
    law, law_d = "free", md.get("law")
    if law_d is not None:
        if chk.mapping(law_d, f"{p}.law", ("type",), required=("type",)) is not None:
            law = chk.string(law_d.get("type"), f"{p}.law.type", MOVE_LAWS) or "free"
    tol = chk.number(md.get("tolerance"), f"{p}.tolerance", nonneg=True, default=0.0) or 0.0
    dwell = chk.number(md.get("dwell"), f"{p}.dwell", nonneg=True, default=0.0) or 0.0
    intervals = chk.number(md.get("intervals"), f"{p}.intervals", positive=True, integer=True,
                           default=None, maximum=max_intervals,
                           why_max=" (the NLP grows with the mesh; README: Input limits)")
    payload = payload_of(chk, md["payload"], f"{p}.payload") if "payload" in md else None
    move = Move(name, target, law, via, float(tol), float(dwell), payload, intervals, md)
    _check_move(chk, move, p)
    return move


def _check_move(chk: Checker, m: Move, p: str) -> None:
    if m.via and m.dwell > 0:
        chk.fail(f"{p}.dwell", m.dwell, "a via move flies by without stopping: no dwell "
                 "(make it a stop, via: false)")
    if m.tolerance > 0:
        if not m.via:
            chk.fail(f"{p}.tolerance", m.tolerance, "only a via move passes within a "
                     "tolerance (a stop arrives at its target)")
        elif not _position_target(m):
            chk.fail(f"{p}.tolerance", m.tolerance, "a tolerance needs a position target "
                     "({position: [x, y, z]}); a joint target is passed exactly")
        elif m.law != "free":
            chk.fail(f"{p}.tolerance", m.tolerance, f"a {m.law} law ends on its target: a "
                     "tolerance needs law free")
    if m.via and m.law == "accel_decel":
        chk.fail(f"{p}.law.type", m.law, "accel_decel ends at rest: not on a via move "
                 "(use free or path, or make the move a stop)")


def _position_target(m: Move) -> bool:
    """Whether the file gives the move a ``{position: ...}`` target (read from the file: the
    parsed target is None for the word start, and also when the robot or the target itself is
    bad, reported on its own)."""
    tv = m.raw.get("target")
    return isinstance(tv, dict) and "position" in tv


def _check_sequence(chk: Checker, moves: list[Move]) -> None:
    last = len(moves) - 1
    if moves[last].via:
        chk.fail(f"moves[{last}].via", True, "the last move must stop (a cycle ends at rest)")
    for i, m in enumerate(moves):
        p = f"moves[{i}]"
        if m.law == "constant_acceleration" and len(moves) > 1:
            chk.fail(f"{p}.law.type", m.law, "constant_acceleration ends moving with a speed "
                     "the law fixes: only in a job of one move (use free or path in a cycle)")
        prev = moves[i - 1] if i > 0 else None
        if prev is not None and prev.via and m.law == "accel_decel":
            chk.fail(f"{p}.law.type", m.law, f"accel_decel starts at rest, but "
                     f"moves[{i - 1}] is a via: make it a stop or use free or path")
        if prev is not None and prev.via and prev.solved_tolerance > 0 and m.law == "path":
            chk.fail(f"{p}.law.type", m.law, f"a straight line cannot start at "
                     f"moves[{i - 1}]'s via, passed within a tolerance: set its tolerance 0 "
                     "or use law free")
