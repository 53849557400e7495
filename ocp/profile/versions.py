"""Installed versions of the libraries that shape a result (summary.json's ``versions``, the
job digest), read without importing them and without ``importlib.metadata``: that lookup
scans the whole path, 20-40 ms of every command (issue 13).

``dist_version(name)``: the version in the name of the one ``<name>-<version>.dist-info``
folder beside the importable module ``name``; the package metadata if there is no such
folder (an egg, a source tree on the path); "?" if ``name`` is not installed.
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path


@functools.lru_cache(maxsize=None)
def dist_version(name: str) -> str:
    spec = importlib.util.find_spec(name)
    if spec is not None and spec.origin:
        origin = Path(spec.origin).parent  # a module's folder, a package's own folder
        site = origin.parent if spec.submodule_search_locations else origin
        found = list(site.glob(f"{name}-*.dist-info"))
        if len(found) == 1:
            return found[0].name[len(name) + 1:-len(".dist-info")]
    import importlib.metadata as md

    try:
        return md.version(name)
    except md.PackageNotFoundError:
        return "?"
