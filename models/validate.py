"""Collect-every-problem validation of YAML-like data (dicts, lists, numbers).

Each problem is one line ``<file>: <key path> = <value>, <what was expected>``; ``Checker.raise_if``
raises one ``ConfigError`` with all of them.
"""

from __future__ import annotations

import math
import reprlib
from pathlib import Path

import yaml

from .errors import ConfigError

_MISSING = object()

# Caps on what a YAML input file may be (README "Input limits"): a robot, job or study file is a
# few kB; these stop hostile or broken files quickly, before they cost memory or minutes.
MAX_FILE_BYTES = 1 << 20  # 1 MiB
MAX_DEPTH = 64  # nested mappings/lists (the deepest legitimate file is ~6)
MAX_NODES = 200_000  # values after alias expansion (a "billion laughs" file is ~1e9)
# Every number in a robot, job or study file: finite and at most this in magnitude (SI units:
# far inside the double range, so products of a few such numbers stay finite; 1e12 is a common
# "no limit"); a number that must be > 0 (a limit, a mass, a scale) is at
# least MIN_POSITIVE, so that scaling by it or by its inverse stays finite (``tiny_ok``: a
# tolerance, which may be as small as the user likes).
MAX_MAGNITUDE = 1e15
MIN_POSITIVE = 1e-9

_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict = 3, 8, 8, 6
_SHORT.maxstring, _SHORT.maxother = 40, 40


def short(value, limit: int = 60) -> str:
    """A repr of ``value`` of at most ``limit`` characters, built in bounded time and memory
    (only the first items of the first levels are visited: a value may be huge, e.g. an alias
    bomb or an integer of a million digits)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 13000:
        # beyond Python's int-to-str limit (4300 digits), and costly to print: say its size
        return f"<an integer of about {int(value.bit_length() * 0.30103)} digits>"
    try:
        text = _SHORT.repr(value)
    except (ValueError, RecursionError):  # int too long to print, or a self-referencing list
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Checker:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []
        self._missing: set[str] = set()

    def fail(self, path: str, value, expected: str) -> None:
        if value is _MISSING:
            if path in self._missing:  # one missing key is one problem, however often checked
                return
            self._missing.add(path)
            self.problems.append(f"{self.source}: {path} is missing, {expected}")
        else:
            self.problems.append(f"{self.source}: {path} = {short(value)}, {expected}")

    def raise_if(self) -> None:
        if self.problems:
            raise ConfigError(self.problems, self.source)

    # ----- structure -------------------------------------------------------------------------
    def mapping(self, value, path: str, allowed, required=()) -> dict | None:
        if not isinstance(value, dict):
            self.fail(path or "<top level>", value, "expected a mapping")
            return None
        for key in value:
            if key not in allowed:
                self.fail(
                    f"{path}.{key}" if path else str(key),
                    value[key],
                    f"unknown key (allowed: {', '.join(allowed)})",
                )
        for key in required:
            if key not in value:
                self.fail(f"{path}.{key}" if path else key, _MISSING, "required")
        return value

    # ----- scalars ---------------------------------------------------------------------------
    def number(self, value, path: str, *, positive=False, nonneg=False, integer=False,
               default=_MISSING, maximum=None, why_max="", tiny_ok=False):
        if value is _MISSING or value is None:
            if default is not _MISSING:
                return default
            self.fail(path, _MISSING, "expected a number")
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, value, "expected an integer" if integer else "expected a number")
            return None
        try:
            as_float = float(value)
        except OverflowError:  # an integer beyond the double range
            self.fail(path, value, "expected a finite number")
            return None
        except ValueError:  # a float subclass or other oddity that will not convert
            self.fail(path, value, "expected a number")
            return None
        if integer and not as_float.is_integer():
            self.fail(path, value, "expected an integer")
            return None
        if not math.isfinite(as_float):
            self.fail(path, value, "expected a finite number")
            return None
        if positive and not value > 0:
            self.fail(path, value, "must be > 0")
            return None
        if nonneg and not value >= 0:
            self.fail(path, value, "must be >= 0")
            return None
        if maximum is not None and as_float > maximum:
            self.fail(path, value, f"must be at most {maximum:g}{why_max}")
            return None
        if abs(as_float) > MAX_MAGNITUDE:
            self.fail(path, value, f"expected a magnitude of at most {MAX_MAGNITUDE:g} (SI units)")
            return None
        if positive and not tiny_ok and as_float < MIN_POSITIVE:
            self.fail(path, value, f"expected at least {MIN_POSITIVE:g} (SI units)")
            return None
        return int(value) if integer else float(value)

    def string(self, value, path: str, choices=None, default=_MISSING):
        if value is _MISSING or value is None:
            if default is not _MISSING:
                return default
            self.fail(path, _MISSING, "expected a string")
            return None
        if not isinstance(value, str) or not value.strip():
            self.fail(path, value, "expected a non-empty string")
            return None
        if choices is not None and value not in choices:
            self.fail(path, value, f"expected one of {', '.join(choices)}")
            return None
        return value

    def vector(self, value, path: str, length: int | None = None, default=_MISSING, **kw):
        if value is _MISSING or value is None:
            if default is not _MISSING:
                return default
            self.fail(path, _MISSING, f"expected a list of {length or 'some'} numbers")
            return None
        if not isinstance(value, (list, tuple)):
            self.fail(path, value, f"expected a list of {length or 'some'} numbers")
            return None
        if length is not None and len(value) != length:
            self.fail(path, value, f"expected {length} numbers, got {len(value)}")
            return None
        out = [self.number(v, f"{path}[{i}]", **kw) for i, v in enumerate(value)]
        return None if any(v is None for v in out) else out


def inertia_problem(inertia, tol: float = 1e-9) -> str | None:
    """Why [ixx, iyy, izz, ixy, ixz, iyz] (tensor convention) is no rigid body's inertia, or
    None: it must be positive semi-definite and its principal moments must obey the triangle
    inequality (each <= the sum of the other two), up to ``tol`` x the largest moment."""
    import numpy as np

    ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in inertia)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    with np.errstate(all="ignore"):  # (huge entries: the message says so, no warning lines)
        eig = np.linalg.eigvalsh(tensor)
    scale = max(1.0, float(np.max(np.abs(eig))))
    if eig.min() < -tol * scale:
        return ("inertia tensor is not positive semi-definite "
                f"(principal moments {np.round(eig, 9).tolist()})")
    a, b, c = eig
    if a + b < c - tol * scale:
        return (f"principal moments {np.round(eig, 9).tolist()} break the triangle inequality "
                "(each must be <= the sum of the other two)")
    return None

class _InputTooLarge(yaml.YAMLError):
    """A YAML document beyond the caps (depth, alias expansion)."""

    def __init__(self, problem: str, mark=None):
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


_MERGE_TAG = "tag:yaml.org,2002:merge"


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects a mapping with the same key twice (YAML says keys are unique;
    PyYAML would silently keep the last one), accepts merge keys (``<<: *anchor``: the
    mapping's own keys override the merged ones), and refuses documents nested deeper than
    MAX_DEPTH while they are composed (PyYAML's composer recurses once per level)."""

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _InputTooLarge(f"nested more than {MAX_DEPTH} levels deep",
                                     self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue  # a merge key; flatten_mapping (in super) merges it
            try:
                key = self.construct_object(key_node, deep=True)
                hash(key)
            except TypeError:
                continue  # an unhashable key: PyYAML reports it itself
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {short(key)} (first at line {seen[key] + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def _expanded_size(root) -> int:
    """Number of values the composed document ``root`` becomes once every alias is expanded
    (a node reached twice counts twice), computed without expanding: linear in the nodes."""
    sizes: dict[int, int] = {}
    opened: set[int] = set()
    # iterative post-order walk; a node seen again reuses its size (aliases share nodes)
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if key in sizes and not done:
            continue
        if not done and key in opened:
            raise _InputTooLarge("an alias refers to a value that contains it (recursive "
                                 "anchor)", node.start_mark)
        opened.add(key)
        children = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        if done:
            sizes[key] = min(1 + sum(sizes.get(id(c), 1) for c in children), 10 * MAX_NODES)
            continue
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in sizes)
    return sizes[id(root)]


def _load(text: str):
    loader = _UniqueKeyLoader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        if _expanded_size(root) > MAX_NODES:
            raise _InputTooLarge(f"expands to more than {MAX_NODES} values (aliases: a "
                                 "\"billion laughs\" file?)", root.start_mark)
        return loader.construct_document(root)
    finally:
        loader.dispose()


def read_yaml(path, what: str = "file") -> dict:
    """Read a YAML mapping; every failure is a one-line ConfigError naming the file.

    Refuses (quickly, before parsing) a file over MAX_FILE_BYTES, and while parsing one nested
    deeper than MAX_DEPTH or expanding to more than MAX_NODES values.
    """
    p = Path(path)
    src = str(path)
    if not p.exists():
        raise ConfigError(f"{src}: {what} not found")
    if p.is_dir():
        raise ConfigError(f"{src}: is a directory, expected a YAML {what}")
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ConfigError(f"{src}: {what} is larger than {MAX_FILE_BYTES // 1024} kB, "
                              "expected a YAML file of a few kB")
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{src}: cannot read {what} ({exc.__class__.__name__}: "
                          f"{short(str(exc), 120)})") from exc
    try:
        data = _load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        what_went = "refused" if isinstance(exc, _InputTooLarge) else "not valid YAML"
        raise ConfigError(f"{src}: {what_went}{where}: {str(problem)[:200]}") from exc
    if data is None:
        raise ConfigError(f"{src}: {what} is empty, expected a YAML mapping")
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: top level is a {type(data).__name__}, expected a YAML mapping")
    return data
