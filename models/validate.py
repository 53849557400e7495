"""Collect-every-problem validation of YAML-like data (dicts, lists, numbers).

Each problem is one line ``<file>: <key path> = <value>, <what was expected>``; ``Checker.raise_if``
raises one ``ConfigError`` with all of them.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml

from .errors import ConfigError

_MISSING = object()


def short(value, limit: int = 60) -> str:
    text = repr(value)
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
               default=_MISSING):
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


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects a mapping with the same key twice (YAML says keys are unique;
    PyYAML would silently keep the last one)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            try:
                key = self.construct_object(key_node, deep=True)
                hash(key)
            except TypeError:
                continue  # an unhashable key: PyYAML reports it itself
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def read_yaml(path, what: str = "file") -> dict:
    """Read a YAML mapping; every failure is a one-line ConfigError naming the file."""
    p = Path(path)
    src = str(path)
    if not p.exists():
        raise ConfigError(f"{src}: {what} not found")
    if p.is_dir():
        raise ConfigError(f"{src}: is a directory, expected a YAML {what}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{src}: cannot read {what} ({exc.__class__.__name__}: {exc})") from exc
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{src}: not valid YAML{where}: {problem}") from exc
    if data is None:
        raise ConfigError(f"{src}: {what} is empty, expected a YAML mapping")
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: top level is a {type(data).__name__}, expected a YAML mapping")
    return data
