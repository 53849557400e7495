"""A job's output folder, written as one set: staged beside it, swapped in at the end, locked.

``staged_outputs(out)`` is a context manager: it takes ``out``'s lock (``.<name>.lock`` in the
parent: pid and start time of this process; a second run refuses with one line naming it, a
lock whose process is dead is stale at once), cleans up what a killed run left (staging folders
of dead processes), and yields an empty staging folder ``.<name>.staging-<pid>-<rand>`` in the
same parent. Everything of the new result is written there (summary.json, tables, retimed.npz,
plots/, report.html: any file, in any order). On a normal exit the staging folder is swapped
with ``out`` in one step (``renameat2(RENAME_EXCHANGE)``), so a reader, or a ``kill -9`` at
any moment, sees either the previous complete set or the new complete set. Entries of the old
folder that are not outputs (a user's own files) are moved into the new one; the old set is
then removed. On an exception (also Ctrl-C) the staging folder is removed and ``out`` is left
as it was.

Where the exchange is not available (not Linux, a file system without it) the swap is two
renames (``out`` -> ``.<name>.old-...``, staging -> ``out``) with a ``.complete`` marker: in the
instant between them ``out`` is absent (never mixed), and the next run rolls a killed swap
forward (a complete staging folder) or back (the old folder).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import logging
import os
import secrets
import shutil
from pathlib import Path

from models.codegen import create_lock, lock_holder, lock_text, remove_stale_lock
from models.errors import ConfigError

log = logging.getLogger(__name__)

#: Names in an output folder that belong to a result (replaced by each run); anything else in
#: the folder is the user's and moves into the new set.
OUTPUT_NAMES = ("summary.json", "retimed.npz", "plots", "report.html", "ocp.npz", "cycle.npz")
OUTPUT_PREFIXES = ("setpoints",)
_COMPLETE = ".complete"
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


class OutputFolderBusy(ConfigError):
    """Another live run holds the output folder's lock (CLI exit 2)."""


def _is_output(name: str) -> bool:
    return name in OUTPUT_NAMES or name.startswith(OUTPUT_PREFIXES) or name == _COMPLETE


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False if this system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _pid_of(path: Path) -> int | None:
    """The pid in a staging/old folder's name (``.<name>.staging-<pid>-<rand>``)."""
    try:
        return int(path.name.rsplit("-", 2)[-2])
    except (IndexError, ValueError):
        return None


def _alive(pid: int | None) -> bool:
    from models.codegen import process_start

    return pid is not None and process_start(pid) is not None


def _salvage(old: Path, out: Path) -> None:
    """Move the user's own entries of ``old`` into ``out``, then remove ``old``."""
    if out.is_dir() and old.is_dir():
        for entry in old.iterdir():
            if not _is_output(entry.name) and not os.path.lexists(out / entry.name):
                try:
                    os.replace(entry, out / entry.name)
                except OSError as err:
                    log.warning("cannot move %s into %s: %s", entry, out, err)
    shutil.rmtree(old, ignore_errors=True)


def recover(out: Path) -> None:
    """Clean up after runs into ``out`` that were killed: roll an interrupted two-rename swap
    forward or back, remove staging folders and old sets of dead processes."""
    parent, name = out.parent, out.name
    leftovers = sorted(parent.glob(f".{glob_escape(name)}.staging-*")) + \
        sorted(parent.glob(f".{glob_escape(name)}.old-*"))
    for p in leftovers:
        if _alive(_pid_of(p)) and _pid_of(p) != os.getpid():
            continue  # another live run's (it holds the lock, so this is rare)
        if not os.path.lexists(out):
            if ".staging-" in p.name and (p / _COMPLETE).exists():
                os.replace(p, out)  # killed between the two renames: roll forward
                (out / _COMPLETE).unlink(missing_ok=True)
                log.warning("%s: completed the swap a killed run left half done", out)
                continue
            if ".old-" in p.name:
                os.replace(p, out)  # roll back
                log.warning("%s: restored the previous result a killed run had moved", out)
                continue
        if ".old-" in p.name:
            _salvage(p, out)
        else:
            shutil.rmtree(p, ignore_errors=True)
            log.info("removed %s (left by a killed run)", p)


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def _take(lock: Path) -> None:
    """Take the output folder's lock, or ConfigError naming the run that holds it."""
    for _ in range(3):
        try:
            if create_lock(lock, lock_text()):
                return
        except OSError as err:  # a read-only or otherwise unwritable parent folder
            raise ConfigError(
                f"{lock.parent / lock.name[1:-5]}: cannot write this output folder's lock "
                f"{lock} ({err.strerror or err}): is the folder read-only? Choose another "
                "--out") from err
        pid = lock_holder(lock)
        if pid is not None:
            raise OutputFolderBusy(
                f"{lock.parent / lock.name[1:-5]}: another run (pid {pid}) is writing this "
                f"output folder; wait for it or choose another --out (lock {lock})")
        try:  # stale: its process is dead (removed unless another run took it meanwhile)
            remove_stale_lock(lock)
        except OSError:  # not a file (a folder): cannot be a lock, nor be removed
            break
    raise ConfigError(f"{lock}: cannot take the output folder's lock")


def _make_parent(out: Path) -> None:
    """Create ``out``'s parent folder; ConfigError (one line) if that is not possible."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{out}: cannot create its parent folder {out.parent} "
                          f"({err.strerror or err}); choose another --out") from err


def _release(lock: Path) -> None:
    try:
        if lock.read_text().split()[:1] == [str(os.getpid())]:
            lock.unlink()
    except OSError:
        pass


def _carry_user_files(out: Path, stage: Path) -> None:
    """Hard-link (copy where links are not possible) the user's own entries of ``out`` into
    ``stage`` before the swap, so that they are in the new set from the instant it appears: a
    kill between the swap and the removal of the old set then loses nothing."""
    for entry in out.iterdir():
        target = stage / entry.name
        if _is_output(entry.name) or os.path.lexists(target):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.copytree(entry, target, symlinks=True, copy_function=_link_or_copy)
            else:
                _link_or_copy(entry, target)
        except OSError as err:
            log.warning("cannot carry %s into the new result: %s", entry, err)


def _link_or_copy(src, dst) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


def commit(stage: Path, out: Path) -> None:
    """Swap ``stage`` in as ``out`` (see the module docstring)."""
    if not os.path.lexists(out):
        os.replace(stage, out)
        return
    if out.is_dir():
        _carry_user_files(out, stage)
    if _exchange(stage, out):
        _salvage(stage, out)  # stage now holds the previous set
        return
    (stage / _COMPLETE).write_text("")
    old = out.parent / f".{out.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
    os.replace(out, old)
    os.replace(stage, out)
    (out / _COMPLETE).unlink(missing_ok=True)
    _salvage(old, out)


@contextlib.contextmanager
def staged_outputs(out, *, lock: bool = True):
    """Lock ``out``, yield an empty staging folder beside it, swap it in on a normal exit."""
    out = Path(out)
    if out.is_symlink():  # swap the folder it points to, keep the link
        out = out.resolve()
    _make_parent(out)
    lk = lock_path(out)
    if lock:
        _take(lk)
    try:
        recover(out)
        stage = out.parent / f".{out.name}.staging-{os.getpid()}-{secrets.token_hex(4)}"
        stage.mkdir()
        try:
            yield stage
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        commit(stage, out)
    finally:
        if lock:
            _release(lk)


def clear_outputs_atomically(out) -> None:
    """Replace ``out``'s result by nothing (the user's own files stay), as one swap; nothing
    happens if ``out`` is not a folder or another live run holds its lock."""
    out = Path(out)
    if not out.is_dir():
        return
    try:
        with staged_outputs(out):
            pass
    except OutputFolderBusy as err:  # another run's folder: not ours to clear
        log.warning("%s", err)



@contextlib.contextmanager
def staged_outputs_lock(out):
    """Only the lock of ``out`` (``OutputFolderBusy`` if a live run holds it), for writers that
    manage their own files (a study's case records and tables)."""
    out = Path(out)
    _make_parent(out)
    lk = lock_path(out.resolve() if out.is_symlink() else out)
    _take(lk)
    try:
        yield out
    finally:
        _release(lk)
