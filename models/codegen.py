"""Compile CasADi Functions to C shared libraries, cached on disk.

``compile_function(f)`` generates C for ``f`` with ``casadi.CodeGenerator``, compiles it with the
system C compiler into a shared library and returns ``casadi.external(...)`` of that library: a
Function with the same name, inputs, outputs and values as ``f``, evaluated by machine code instead
of CasADi's virtual machine. Mapped functions (``f.map(N)``) compile to one loop in C.

The cache (default ``~/.cache/cycleopt/codegen``, or ``$CYCLEOPT_CACHE``, or ``cache_dir``) holds
``cg_<key>.so`` (and the ``cg_<key>.c`` it came from), where ``key`` hashes ``f.serialize()``, the
CasADi version, the compiler flags and the platform. A second call with an equal Function loads the
library without running the compiler. Files are written under a temporary name and moved into
place with ``os.replace``, so a process never loads a half-written library, even while another
process compiles the same Function.

``BufferedFunction(f)`` evaluates any dense Function (compiled or not) on numpy arrays through
casadi's ``Function.buffer()``: no numpy-to-DM conversion, which otherwise costs more than the
compiled evaluation itself (see ``results/bench/model.md``).

``STATS`` counts compiler runs and cache hits of this process (tests use it to prove a cache hit).
The compiler is ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on ``PATH``.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import ModelError

log = logging.getLogger(__name__)

#: Per-process counters: ``compilations`` (compiler runs), ``cache_hits`` (libraries reused).
STATS = {"compilations": 0, "cache_hits": 0}

_BASE_FLAGS = ("-shared", "-fPIC")
_COMPILERS = ("cc", "gcc", "clang")
_CACHE_ENV = "CYCLEOPT_CACHE"
_KEY_VERSION = "2"  # bump when the way a library is produced changes


def default_cache_dir() -> Path:
    """``$CYCLEOPT_CACHE`` if set, else ``~/.cache/cycleopt/codegen``."""
    env = os.environ.get(_CACHE_ENV)
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "cycleopt" / "codegen"


def find_compiler() -> list[str]:
    """The C compiler command (``$CC`` split like a shell would, else cc/gcc/clang on PATH).

    Raises ``ModelError`` if there is none.
    """
    env = os.environ.get("CC")
    if env:
        cmd = shlex.split(env)
        if cmd and shutil.which(cmd[0]):
            return [shutil.which(cmd[0]), *cmd[1:]]
        raise ModelError(
            f"codegen: the C compiler in $CC ({env!r}) was not found; install a C compiler "
            "(e.g. 'apt-get install gcc') or unset CC"
        )
    for name in _COMPILERS:
        path = shutil.which(name)
        if path:
            return [path]
    raise ModelError(
        "codegen: no C compiler found (looked for $CC, then "
        + ", ".join(_COMPILERS)
        + " on PATH); install one (e.g. 'apt-get install gcc') or use the interpreted Function"
    )


def cache_key(f: ca.Function, flags=("-O2",), variant: str = "") -> str:
    """Hex digest naming the library of ``f`` compiled with ``flags`` (``variant``: how the
    library is made from ``f`` beyond the flags, e.g. ``BLOCK_DERIVATIVES``)."""
    try:
        serial = f.serialize()
    except RuntimeError as err:  # casadi raises RuntimeError for non-serializable Functions
        raise ModelError(f"codegen: Function {f.name()!r} cannot be serialized: {err}") from err
    h = hashlib.sha256()
    for part in (
        _KEY_VERSION,
        ca.__version__,
        platform.system(),
        platform.machine(),
        "\0".join(flags),
        *((variant,) if variant else ()),
        f.name(),
        serial,
    ):
        h.update(part.encode())
        h.update(b"\0\1")
    return h.hexdigest()[:32]


# ------------------------------------------------------------------------------------------------
# integrity of cached files: a record beside each one, checked before it is loaded
# ------------------------------------------------------------------------------------------------
#: Where doubtful cache files are moved (inside the cache folder), with a ``.why`` note each.
QUARANTINE_DIR = "quarantine"
_WARNED: set[str] = set()


def record_path(path: Path) -> Path:
    """The integrity record of ``path``: ``<path>.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def file_digest(path: Path) -> str:
    """sha256 of the file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_record(path: Path, final: Path | None = None, **identity) -> dict:
    """Record ``path``'s size and sha256 (and ``identity``: e.g. the key and the hash of the
    Function it implements) atomically in ``record_path(final or path)``. Call it on the
    finished file *before* moving the file into place (``final``): a reader that sees the file
    then sees its record. Returns the record."""
    path = Path(path)
    final = Path(final) if final is not None else path
    rec = {"file": final.name, "size": path.stat().st_size, "sha256": file_digest(path),
           **identity}
    target = record_path(final)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
    tmp.write_text(json.dumps(rec, sort_keys=True))
    os.replace(tmp, target)
    return rec


def record_problem(path: Path, **identity) -> str | None:
    """Why ``path`` is not shown to be the file its record describes, or None when it is:
    a regular file, a readable record naming it, equal size, equal sha256, and every
    ``identity`` item equal to the record's. Reads bytes only (never loads the file)."""
    path = Path(path)
    try:
        if not path.is_file() or path.is_symlink():
            return "not a regular file"
        rec = json.loads(record_path(path).read_text())
        if not isinstance(rec, dict):
            return "its record is not a mapping"
        size = path.stat().st_size
        if rec.get("file") != path.name:
            return f"its record names {str(rec.get('file'))[:80]!r}"
        if rec.get("size") != size:
            return f"size {size} bytes, recorded {rec.get('size')}"
        for k, v in identity.items():
            if rec.get(k) != v:
                return f"recorded {k} differs (a library of another Function)"
        if rec.get("sha256") != file_digest(path):
            return "checksum differs from the one recorded at compile time"
    except FileNotFoundError:
        return "no integrity record (written by an older version, or copied in)"
    except (OSError, ValueError) as err:
        return f"unreadable record ({type(err).__name__})"
    return None


def verified_path(path: Path, **identity) -> Path | None:
    """``path`` if it exists and ``record_problem`` finds nothing; None if it does not exist;
    a doubtful file is quarantined (warned once) and None returned. Never raises."""
    path = Path(path)
    if not os.path.lexists(path):
        return None
    why = record_problem(path, **identity)
    if why is None:
        return path
    quarantine(path, why)
    return None


def quarantine(path: Path, why: str) -> None:
    """Move ``path`` (file or folder) and its record aside into the cache's quarantine folder
    with a note why, warn once per path; never raises. Where it cannot be moved (the
    quarantine name taken by a file, say) it is deleted, so that it is built again; where it
    cannot be deleted either (a read-only cache) it stays, and is doubted again next time."""
    path = Path(path)
    key = str(path)
    if key not in _WARNED:
        _WARNED.add(key)
        log.warning("codegen: not using %s: %s; it is moved to %s/ and the interpreted "
                    "Function is used", path, why, QUARANTINE_DIR)
    try:
        qdir = path.parent / QUARANTINE_DIR
        qdir.mkdir(exist_ok=True)
        stamp = f"{time.strftime('%Y%m%dT%H%M%S')}.{os.getpid()}"
        os.replace(path, qdir / f"{path.name}.{stamp}")
        (qdir / f"{path.name}.{stamp}.why").write_text(why + "\n")
        rec = record_path(path)
        if rec.exists():
            os.replace(rec, qdir / f"{rec.name}.{stamp}")
    except OSError as err:
        log.info("codegen: cannot quarantine %s (%s): deleting it", path, err)
        _delete(path)
        _delete(record_path(path))


def _delete(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif os.path.lexists(path):
            path.unlink()
    except OSError as err:
        log.info("codegen: cannot delete %s either: %s", path, err)


def _same_signature(loaded: ca.Function, ref: ca.Function) -> bool:
    """Same name, number of inputs/outputs and sparsity of each as ``ref``."""
    if loaded.name() != ref.name() or loaded.n_in() != ref.n_in() \
            or loaded.n_out() != ref.n_out():
        return False
    return (all(loaded.sparsity_in(i) == ref.sparsity_in(i) for i in range(ref.n_in()))
            and all(loaded.sparsity_out(i) == ref.sparsity_out(i) for i in range(ref.n_out())))


def compile_function(
    f: ca.Function, cache_dir: Path | None = None, flags=("-O2",)
) -> ca.Function:
    """``f`` compiled to C and loaded with ``casadi.external`` (same name, inputs and outputs).

    Parameters
    ----------
    f : casadi.Function
        Any code-generatable Function (SX or MX, several inputs/outputs, ``f.map(N)``).
    cache_dir : Path, optional
        Where the libraries live; default ``default_cache_dir()``.
    flags : sequence of str
        Extra compiler flags (``-shared -fPIC`` are always added). Part of the cache key.

    Raises
    ------
    ModelError
        No C compiler, the compiler failed, or ``f`` cannot be serialized/generated.
    """
    flags = tuple(str(x) for x in flags)
    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    key = cache_key(f, flags)
    lib = cache / f"cg_{key}.so"
    name = f.name()
    identity = {"key": key}  # the key hashes f.serialize(): a foreign library's record differs
    if verified_path(lib, **identity) is not None:
        try:
            loaded = _load(name, lib)
            if not _same_signature(loaded, f):
                raise ModelError(f"codegen: {lib} does not implement {name!r}")
        except ModelError as err:  # e.g. a library from an incompatible system: rebuild it
            quarantine(lib, str(err))
        else:
            STATS["cache_hits"] += 1
            log.debug("codegen: cache hit %s for %s", lib.name, name)
            return loaded
    _clear_the_way(lib)

    compiler = find_compiler()
    work = _work_dir(cache, f".{key}.")
    try:
        c_name = f"cg_{key}.c"  # the stem must be a C identifier
        try:
            gen = ca.CodeGenerator(c_name, {"with_header": False})
            gen.add(f)
            gen.generate(str(work) + os.sep)
        except RuntimeError as err:
            raise ModelError(f"codegen: cannot generate C for {name!r}: {err}") from err
        src = work / c_name
        tmp_lib = work / f"cg_{key}.so"
        log.info("codegen: compiling %s (%d instructions)", name, _n_instructions(f))
        _compile(compiler, flags, src, tmp_lib, repr(name))
        try:
            os.replace(src, cache / c_name)  # kept next to the library for inspection
            write_record(tmp_lib, lib, **identity)
            os.replace(tmp_lib, lib)  # atomic: readers see no library or a whole one
        except OSError as err:
            raise ModelError(f"codegen: cannot write {lib}: {err}") from err
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return _load(name, lib)


def _work_dir(cache: Path, prefix: str) -> Path:
    """A fresh temporary folder inside the cache (created if needed), named
    ``<prefix><pid>.<random>``: the compiler writes there, and the result is moved into place
    with ``os.replace``. Work folders of processes that died (killed while compiling) are
    removed first."""
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ModelError(f"codegen: cannot create the cache directory {cache}: {err}") from err
    _remove_dead_work_dirs(cache)
    try:
        return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}.", dir=cache))
    except OSError as err:  # a read-only cache
        raise ModelError(f"codegen: cannot write into the cache directory {cache}: "
                         f"{err.strerror or err}") from err


_WORK_DIR = re.compile(r"\.(?:nlp)?[0-9a-f]{32}\.(\d+)\..+")  # _work_dir's names


def _remove_dead_work_dirs(cache: Path) -> None:
    """Remove the work folders (``_work_dir``) of processes that are no longer alive."""
    try:
        entries = list(cache.iterdir())
    except OSError:
        return
    for d in entries:
        m = _WORK_DIR.fullmatch(d.name)
        if m and d.is_dir() and not d.is_symlink() and process_start(int(m.group(1))) is None:
            shutil.rmtree(d, ignore_errors=True)
            log.info("codegen: removed %s (left by a compiler that was killed)", d)


def _clear_the_way(lib: Path) -> None:
    """Before compiling into ``lib``: move aside whatever non-file sits there (a folder)."""
    if os.path.lexists(lib) and not lib.is_file():
        quarantine(lib, "not a regular file")


def _compile(compiler: list[str], flags, src: Path, lib: Path, what: str) -> None:
    """Compile ``src`` into the shared library ``lib``; ModelError with the compiler's
    message if that fails."""
    cmd = [*compiler, *flags, *_BASE_FLAGS, "-o", str(lib), str(src), "-lm"]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as err:
        raise ModelError(f"codegen: cannot run the C compiler {compiler[0]}: {err}") from err
    STATS["compilations"] += 1
    if proc.returncode != 0 or not lib.is_file():
        raise ModelError(
            f"codegen: compiling {what} failed (exit {proc.returncode}): "
            f"{shlex.join(cmd)}\n{proc.stderr.strip()[-2000:]}"
        )
    log.info("codegen: compiled %s in %.2f s", what, time.perf_counter() - t0)


def compile_or_none(
    f: ca.Function, cache_dir: Path | None = None, flags=("-O2",)
) -> ca.Function | None:
    """Like ``compile_function``, but logs a warning and returns None instead of raising."""
    try:
        return compile_function(f, cache_dir=cache_dir, flags=flags)
    except ModelError as err:
        log.warning("%s; using the interpreted Function", err)
        return None


def _load(name: str, lib: Path) -> ca.Function:
    try:
        return ca.external(name, str(lib))
    except RuntimeError as err:
        raise ModelError(f"codegen: cannot load {lib} for {name!r}: {err}") from err


def _n_instructions(f: ca.Function) -> int:
    try:
        return int(f.n_instructions())
    except RuntimeError:  # MX/map Functions without an instruction list
        return -1


class BufferedFunction:
    """Call a dense ``casadi.Function`` on numpy arrays with ``Function.buffer()`` (no DM copies).

    ``bf(*args)`` takes one array per input, shaped like the input (``(rows, cols)``; a column
    ``(rows,)`` is accepted), copies each into a bound buffer, evaluates, and returns copies of
    the outputs: ``(rows,)`` for a column output, else ``(rows, cols)``; one array for one output,
    a tuple for several. For ``f.map(N)`` of a column-input function, pass ``x.T`` of an
    ``(N, n)`` array (a contiguous copy). Not thread-safe: one instance per thread.

    Raises ``ModelError`` for a sparse input/output, a wrong input shape or a failed evaluation.
    """

    def __init__(self, f: ca.Function):
        self.function = f
        self._buffer, self._evaluate = f.buffer()
        ins = [self._bind(f, i, True) for i in range(f.n_in())]
        outs = [self._bind(f, i, False) for i in range(f.n_out())]
        # column vectors are written/read through the flat buffer (fast path), matrices as
        # Fortran-ordered (rows, cols) views of it
        self._in = [flat if shape[1] == 1 else view
                    for flat, view, shape in ins]
        self._in_shapes = [shape for _, _, shape in ins]
        self._out = [flat if shape[1] == 1 else view for flat, view, shape in outs]
        self._single = len(outs) == 1

    def _bind(self, f: ca.Function, i: int, is_input: bool):
        sp = f.sparsity_in(i) if is_input else f.sparsity_out(i)
        label = f"input {f.name_in(i)!r}" if is_input else f"output {f.name_out(i)!r}"
        if not sp.is_dense():
            raise ModelError(f"BufferedFunction: {label} of {f.name()!r} is sparse; need dense")
        shape = (sp.size1(), sp.size2())
        flat = np.zeros(sp.nnz())
        if flat.size:
            if is_input:
                self._buffer.set_arg(i, memoryview(flat))
            else:
                self._buffer.set_res(i, memoryview(flat))
        return flat, flat.reshape(shape, order="F"), shape  # the view shares the bound memory

    def __call__(self, *args):
        if len(args) != len(self._in):
            f = self.function
            raise ModelError(f"{f.name()}: expected {len(self._in)} inputs, got {len(args)}")
        for i, (dst, x) in enumerate(zip(self._in, args)):
            try:
                dst[...] = x
            except (ValueError, TypeError):
                self._set_slow(i, x)
        self._evaluate()
        if self._buffer.ret() != 0:
            f = self.function
            raise ModelError(f"{f.name()}: evaluation failed (return code {self._buffer.ret()})")
        if self._single:
            return self._out[0].copy()
        return tuple(o.copy() for o in self._out)

    def _set_slow(self, i: int, x) -> None:
        shape = self._in_shapes[i]
        arr = np.asarray(x, dtype=float)
        if arr.shape != shape and not (arr.size == shape[0] * shape[1] and arr.ndim <= 1):
            f = self.function
            raise ModelError(
                f"{f.name()}: input {f.name_in(i)!r} has shape {arr.shape}, expected {shape}"
                + (f" or ({shape[0]},)" if shape[1] == 1 else "")
            )
        self._in[i][...] = arr.reshape(self._in[i].shape, order="F")


NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad", "nlp_jac_g", "nlp_hess_l")

#: Compiler flags of NLP libraries. ``-O1`` (measured on the paper job, results/bench/ocp.md):
#: 15-18 s of compilation, and IPOPT's function evaluations about twice as fast as CasADi's
#: expanded SX virtual machine; ``-O0`` compiles in 7 s but evaluates no faster than the VM.
NLP_FLAGS = ("-O1",)
#: A lock older than this is from a compiler process that died: it is ignored.
LOCK_MAX_AGE_S = 1800.0
#: At most this many background compilations at once (per cache folder): a study over many
#: structures compiles them one after the other, on later runs, instead of all at once.
MAX_BACKGROUND_COMPILES = 1


def nlp_oracle(nlp: dict) -> ca.Function:
    """The NLP dict (``x``, ``p``, ``f``, ``g``) as the Function ``nlpsol`` builds its
    derivatives from. Its serialized form keys the library (``nlp_library``)."""
    return ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]],
                       ["x", "p"], ["f", "g"])


#: The variant of an NLP library whose ``nlp_jac_g`` and ``nlp_hess_l`` are the ones assembled
#: from the point functions (``ocp.problem.derivatives``), passed as nlpsol's ``jac_g`` and
#: ``hess_lag``: the Hessian alone is 1.8 MB of C instead of 7.6 MB, 4 s of compilation
#: instead of 21 s, 1.7 ms per evaluation instead of 5.3 ms on the paper job. Change the suffix
#: when their construction changes (it keys the library).
BLOCK_DERIVATIVES = "derivatives:blocks-2"
#: nlpsol's option for each derivative Function, by the Function's name
_DERIVATIVE_OPTIONS = {"nlp_jac_g": "jac_g", "nlp_hess_l": "hess_lag"}


def _nlp_paths(oracle: ca.Function, cache_dir, flags, variant="") -> tuple[str, Path, Path]:
    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    key = cache_key(oracle, flags, variant)
    return key, cache, cache / f"nlp_{key}.so"


_LOADABLE: dict[tuple, bool] = {}  # (path, inode, size, mtime) -> passed load_nlp_library


def nlp_library(oracle: ca.Function, cache_dir: Path | None = None,
                flags=NLP_FLAGS, variant: str = "") -> Path | None:
    """The cached library of ``oracle`` (``compile_nlp``) once it is shown to be the one
    compiled for it (``verified_path``: size, sha256 and key recorded at compile time; read,
    not loaded), or None: not compiled yet, or doubtful (then quarantined, warned once)."""
    key, _, lib = _nlp_paths(oracle, cache_dir, tuple(flags), variant)
    return verified_path(lib, key=key)


def load_nlp_library(oracle: ca.Function, cache_dir: Path | None = None,
                     flags=NLP_FLAGS, variant: str = "") -> Path | None:
    """``nlp_library``, then a trial load of its ``nlp`` Function compared with ``oracle``
    (name, inputs, outputs, sparsity): the path that ``nlpsol`` may load, or None (not
    compiled, or doubtful: quarantined, warned once). Never raises."""
    lib = nlp_library(oracle, cache_dir, flags, variant)
    if lib is None:
        return None
    try:
        st = lib.stat()
        memo = (str(lib), st.st_ino, st.st_size, st.st_mtime_ns)
        if _LOADABLE.get(memo):
            return lib
        loaded = ca.external("nlp", str(lib))
        if not _same_signature(loaded, oracle):
            quarantine(lib, "its nlp Function has another signature than this NLP")
            return None
    except (OSError, RuntimeError) as err:
        quarantine(lib, f"cannot be loaded ({type(err).__name__}: {str(err)[:200]})")
        return None
    _LOADABLE[memo] = True
    return lib


def compile_nlp(nlp, cache_dir: Path | None = None, flags=NLP_FLAGS,
                derivatives: dict | None = None, variant: str = "") -> Path:
    """Path of a shared library with an NLP's functions (f, g and their derivatives) in C.

    ``nlp`` is a ``casadi.nlpsol`` problem dict (``x``, ``p``, ``f``, ``g``) or its
    ``nlp_oracle``. The library is what ``casadi.nlpsol(name, "ipopt", str(path), opts)`` loads:
    CasADi's own derivative functions (``nlp_jac_g``, ``nlp_hess_l``, ...) generated by
    ``generate_dependencies``, so loading it skips the symbolic set-up entirely. Cached like
    ``compile_function``, keyed by the serialized oracle and ``variant`` (``nlp_<key>.so``).
    ``derivatives``: nlpsol options ``jac_g`` / ``hess_lag``, the derivative Functions to
    compile instead of CasADi's own (``variant`` must then say so, ``BLOCK_DERIVATIVES``).

    Raises ``ModelError`` (no compiler, compiler failure, code generation failure).
    """
    flags = tuple(str(x) for x in flags)
    oracle = nlp if isinstance(nlp, ca.Function) else nlp_oracle(nlp)
    key, cache, lib = _nlp_paths(oracle, cache_dir, flags, variant)
    if load_nlp_library(oracle, cache_dir, flags, variant) is not None:
        STATS["cache_hits"] += 1
        return lib
    _clear_the_way(lib)
    compiler = find_compiler()
    work = _work_dir(cache, f".nlp{key}.")
    try:
        c_name = f"nlp_{key}.c"
        t0 = time.perf_counter()
        try:
            opts = {"expand": False, "print_time": False, **(derivatives or {})}
            solver = ca.nlpsol("nlp_cg", "ipopt", oracle, opts)
            gen = ca.CodeGenerator(c_name, {"with_header": False})
            gen.add(solver.oracle())  # "nlp": what nlpsol(..., "lib.so") loads first
            for fname in NLP_FUNCTIONS:  # and what the IPOPT interface evaluates
                gen.add(solver.get_function(fname))
            gen.generate(str(work) + os.sep)
        except RuntimeError as err:
            raise ModelError(f"codegen: cannot generate C for the NLP: {err}") from err
        tmp_lib = work / f"nlp_{key}.so"
        _compile(compiler, flags, work / c_name, tmp_lib, "the NLP")
        log.info("codegen: NLP generated and compiled in %.1f s", time.perf_counter() - t0)
        try:
            write_record(tmp_lib, lib, key=key)  # the record first: see write_record
            os.replace(tmp_lib, lib)
        except OSError as err:
            raise ModelError(f"codegen: cannot write {lib}: {err}") from err
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if load_nlp_library(oracle, cache_dir, flags, variant) is None:
        raise ModelError(f"codegen: the NLP library just compiled ({lib.name}) does not load")
    return lib


def compile_nlp_in_background(oracle: ca.Function, cache_dir: Path | None = None,
                              flags=NLP_FLAGS, derivatives: dict | None = None,
                              variant: str = "") -> subprocess.Popen | None:
    """Start a detached, low-priority process that compiles ``oracle``'s library into the
    cache (``python -m models.codegen``), so that the next process of this structure loads it.

    Returns the process, or None when nothing was started: the library exists, another process
    holds its lock (``nlp_<key>.lock``: pid and start time of a live process), MAX_BACKGROUND_COMPILES
    compilations are already running in this cache, an earlier attempt
    failed (``nlp_<key>.failed`` holds the reason; delete it to retry), or there is no compiler
    or no writable cache (logged). The process outlives its parent; it writes its output to
    ``nlp_<key>.log`` and removes the lock when it ends. ``derivatives``, ``variant``: as for
    ``compile_nlp`` (the Functions saved with the oracle in one file).
    """
    flags = tuple(str(x) for x in flags)
    key, cache, lib = _nlp_paths(oracle, cache_dir, flags, variant)
    if lib.is_file() or (cache / f"nlp_{key}.failed").is_file():
        return None
    try:
        find_compiler()
        cache.mkdir(parents=True, exist_ok=True)
    except (ModelError, OSError) as err:
        log.info("codegen: not compiling the NLP in the background: %s", err)
        return None
    busy = _fresh_locks(cache)
    if len(busy) >= MAX_BACKGROUND_COMPILES:
        log.info("codegen: %d background compilation(s) running; not starting another",
                 len(busy))
        return None
    lock = cache / f"nlp_{key}.lock"
    token = _take_lock(lock)
    if token is None:
        return None
    src = cache / f"nlp_{key}.casadi"
    try:
        tmp = cache / f".nlp_{key}.{os.getpid()}.casadi"
        packer = ca.FileSerializer(str(tmp))
        packer.pack([oracle, *(derivatives or {}).values()])
        del packer  # (closes the file)
        os.replace(tmp, src)
        cmd = [sys.executable, "-m", "models.codegen", "nlp", str(src), "--key", key,
               "--cache", str(cache), "--lock", str(lock), "--token", token,
               f"--flags={' '.join(flags)}", f"--variant={variant}"]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])  # so that -m models.codegen resolves
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                    else "")
        with open(cache / f"nlp_{key}.log", "w") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=env, cwd=str(cache),
                                    start_new_session=True)
    except (OSError, RuntimeError) as err:
        log.info("codegen: cannot start the background compiler: %s", err)
        _release_lock(lock, token)
        return None
    _hand_over(lock, token, proc.pid)  # the compiler holds the lock now, its parent may end
    log.info("codegen: compiling the NLP in the background (pid %d) -> %s", proc.pid, lib.name)
    return proc


def background_priority() -> None:
    """The background compiler yields the processors to the user's work: nice 10 and, on
    Linux with autogrouping, its session's group at nice 19. ``compile_nlp_in_background``
    starts it in a session of its own (it outlives the job), and the kernel shares the
    processors between sessions' groups before it looks at a process's own nice value:
    without this, ``cc1`` took half of a 2-core machine from the job's plot workers whatever
    its nice (issue 13). Only a session's leader changes its group (run by hand from a shell,
    the group is the shell's)."""
    try:
        os.nice(10)
    except OSError:
        pass
    if not hasattr(os, "getsid") or os.getsid(0) != os.getpid():
        return
    for attempt in range(3):
        try:  # (by the process's owner: raising a group's nice needs no privilege)
            with open("/proc/self/autogroup", "w") as f:
                f.write("19")
            return
        except BlockingIOError:  # EAGAIN: the kernel takes one such write per 0.1 s,
            time.sleep(0.15)  # machine-wide, from processes without CAP_SYS_ADMIN
        except OSError:  # no autogrouping (kernel option), not Linux, or a read-only /proc
            return


def process_start(pid: int) -> str | None:
    """The start time of process ``pid`` (clock ticks since boot, ``/proc/<pid>/stat`` field
    22), or None if there is no such process (also one that has ended and that its parent has
    not yet waited for: a zombie). With the pid it names one process for good (pids are
    reused, start times are not)."""
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
    except (OSError, ValueError):
        return None
    fields = stat[stat.rfind(")") + 2:].split()  # the command name may contain spaces
    if fields[:1] in (["Z"], ["X"]):  # ended, not yet waited for by its parent: no process
        return None
    return fields[19] if len(fields) > 19 else None


def lock_text(pid: int | None = None, token: str = "") -> str:
    """A lock's content: ``pid start token`` of the process that holds it (default: this one)."""
    pid = os.getpid() if pid is None else pid
    return f"{pid} {process_start(pid) or '?'} {token}\n"


def lock_holder(lock: Path) -> int | None:
    """The pid of the live process that holds ``lock``, or None: no lock, or stale (its
    process is dead or its pid now names another process), or not a lock (empty or cut
    short: a damaged file; ``create_lock`` never shows a lock before its content). A lock in
    the old format (a token only) is live while younger than LOCK_MAX_AGE_S."""
    try:
        text = Path(lock).read_text()
        age = time.time() - Path(lock).stat().st_mtime
    except OSError:
        return None
    parts = text.split()
    if len(parts) >= 2 and parts[0].isdigit():
        pid = int(parts[0])
        start = process_start(pid)
        if start is not None and (parts[1] == "?" or parts[1] == start):
            return pid
        return None
    if len(parts) == 1 and _OLD_TOKEN.fullmatch(parts[0]):
        return -1 if age < LOCK_MAX_AGE_S else None
    return None


_OLD_TOKEN = re.compile(r"\d+-[0-9a-f]+")  # an older version's lock: "<pid>-<hex>"


def create_lock(lock: Path, text: str) -> bool:
    """Create ``lock`` holding ``text``, complete from the instant it exists: the text is
    written to a temporary file that is then hard-linked to the lock's name (which fails if
    the name exists), so that a kill while it is written leaves no lock, never an empty one.
    False if ``lock`` exists; OSError if it cannot be written. Where the file system has no
    hard links, an exclusive create then a write."""
    lock = Path(lock)
    tmp = lock.with_name(f".{lock.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
    try:
        with open(tmp, "x") as fh:
            fh.write(text)
        try:
            os.link(tmp, lock)
            return True
        except FileExistsError:
            return False
        except OSError as err:
            if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return True
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _fresh_locks(cache: Path) -> list[Path]:
    """The locks of compilations still running (their process is alive)."""
    return [f for f in cache.glob("nlp_*.lock") if lock_holder(f) is not None]


def _take_lock(lock: Path, pid: int | None = None) -> str | None:
    """Create ``lock`` exclusively (replacing a stale one: its process is dead) holding this
    process's pid and start time and a fresh token; the token, or None if a live process has
    the lock. Only the holder of the token removes the lock."""
    import secrets

    for _ in range(2):
        token = f"{os.getpid()}-{secrets.token_hex(8)}"
        try:
            if create_lock(lock, lock_text(pid, token)):
                return token
        except OSError:
            return None
        if lock_holder(lock) is not None:
            return None
        _remove_stale(lock)
    return None


def _remove_stale(lock: Path) -> None:
    """Remove a stale lock unless it changed meanwhile (another process took it over)."""
    try:
        remove_stale_lock(lock)
    except OSError:
        pass


@contextlib.contextmanager
def _folder_mutex(folder: Path):
    """An exclusive ``flock`` on ``folder`` itself, held for the block: processes that break
    stale locks in one folder take turns. The kernel drops it when its process dies, so it
    is never stale itself and leaves no file behind. Where ``flock`` is not available (not
    POSIX, a file system without it) the block runs unguarded."""
    try:
        import fcntl
        fd = os.open(folder, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        os.close(fd)  # (releases the flock)


def remove_stale_lock(lock: Path) -> bool:
    """Remove ``lock`` if it is stale (``lock_holder`` None); True if it was removed or is
    gone. The check and the removal happen under the folder's mutex: without it two
    processes finding the same stale lock could both pass the check, one remove it and
    create its own, and the other then remove that live lock (both would go on). A lock
    cannot be replaced in between by anyone else: ``create_lock`` fails while it exists and
    only a live holder rewrites its own. OSError if ``lock`` is not a file (a folder)."""
    lock = Path(lock)
    with _folder_mutex(lock.parent):
        try:
            lock.read_text()
        except FileNotFoundError:
            return True
        if lock_holder(lock) is not None:
            return False
        lock.unlink(missing_ok=True)
        return True


def _hand_over(lock: Path, token: str, pid: int) -> None:
    """Rewrite ``lock`` (held with ``token``) to name process ``pid``, atomically."""
    tmp = lock.with_name(f".{lock.name}.{os.getpid()}.tmp")
    try:
        if lock.read_text().split()[-1:] != [token]:
            return  # the compiler has already finished and released it
        tmp.write_text(lock_text(pid, token))
        os.replace(tmp, lock)
    except OSError as err:
        log.info("codegen: cannot hand %s over to pid %d: %s", lock, pid, err)


def _release_lock(lock: Path, token: str | None) -> None:
    """Remove ``lock`` if it still holds ``token`` (a stale-lock takeover keeps its own)."""
    try:
        text = lock.read_text().split()
        if token is None or (text and text[-1] == token):
            lock.unlink(missing_ok=True)
    except FileNotFoundError:
        pass


def _end_with_the_compiler() -> None:
    """On SIGTERM the background compiler takes its process group along (the C compiler and
    what it started: cc1, as, which lived on to the end of their compilation), then ends
    through its cleanup (lock, source file)."""
    import signal

    def end(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # (the group's signal reaches us too)
        if os.getpgrp() == os.getpid():  # its own group (compile_nlp_in_background: a session)
            os.killpg(os.getpid(), signal.SIGTERM)
        raise SystemExit(143)

    signal.signal(signal.SIGTERM, end)


def _background_main(argv=None) -> int:
    """``python -m models.codegen nlp FILE --key K --cache DIR --lock L --flags ...``: compile a
    saved NLP oracle (``compile_nlp_in_background``). Exit 0 on success, 1 on failure (the
    reason goes to ``nlp_<key>.failed``)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m models.codegen")
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("nlp", help="compile a saved NLP oracle into the cache")
    s.add_argument("source")
    s.add_argument("--key", required=True)
    s.add_argument("--cache", required=True)
    s.add_argument("--lock")
    s.add_argument("--token")
    s.add_argument("--flags", default=" ".join(NLP_FLAGS), help="e.g. --flags=-O1")
    s.add_argument("--variant", default="", help="e.g. --variant=" + BLOCK_DERIVATIVES)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    background_priority()
    _end_with_the_compiler()
    cache, src = Path(args.cache), Path(args.source)
    try:
        packed = ca.FileDeserializer(str(src)).unpack()  # [oracle, its derivatives...]
        oracle, *extra = packed if isinstance(packed, list) else [packed]
        derivatives = {_DERIVATIVE_OPTIONS[f.name()]: f for f in extra}
        flags = tuple(args.flags.split())
        if cache_key(oracle, flags, args.variant) != args.key:
            raise ModelError(f"codegen: {src} does not match key {args.key}")
        compile_nlp(oracle, cache_dir=cache, flags=flags, derivatives=derivatives,
                    variant=args.variant)
        return 0
    except Exception as err:  # noqa: BLE001 - any failure is recorded, never retried blindly
        if cache.is_dir():  # (a cache removed meanwhile is no compiler failure)
            (cache / f"nlp_{args.key}.failed").write_text(f"{type(err).__name__}: {err}\n")
        log.error("%s", err)
        return 1
    finally:
        src.unlink(missing_ok=True)
        if args.lock:
            _release_lock(Path(args.lock), args.token)


def cache_summary(cache_dir: Path | None = None) -> dict:
    """What the cache holds: folder, number of libraries, bytes, compilations in progress."""
    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    files = [f for f in cache.iterdir() if f.is_file()] if cache.is_dir() else []
    return {"path": str(cache),
            "libraries": sum(f.suffix == ".so" for f in files),
            "bytes": sum(f.stat().st_size for f in files),
            "compiling": len(_fresh_locks(cache)) if cache.is_dir() else 0,
            "failed": sum(f.suffix == ".failed" for f in files)}


def clear_cache(cache_dir: Path | None = None) -> int:
    """Delete the cache's libraries, sources, records, markers and quarantine; returns the
    number of files removed. A compilation in progress (a live lock) keeps its lock and source.
    ConfigError (one line) if the cache cannot be written (read-only)."""
    from .errors import ConfigError

    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    if not cache.is_dir():
        return 0
    busy = {f.stem for f in _fresh_locks(cache)}
    removed = 0
    try:
        for f in cache.iterdir():
            if f.is_file() and f.stem not in busy:
                f.unlink(missing_ok=True)
                removed += 1
            elif f.is_dir() and f.name == QUARANTINE_DIR:
                shutil.rmtree(f)
            elif f.is_dir() and f.name.startswith(".") and not any(
                    f.name.startswith(f".nlp{stem[4:]}.") for stem in busy):
                shutil.rmtree(f, ignore_errors=True)  # work folders, except a running compile's
    except OSError as err:
        raise ConfigError(f"{cache}: cannot clear the codegen cache ({err.strerror or err}; "
                          f"removed {removed} files): is it read-only? Set $CYCLEOPT_CACHE to "
                          "another folder") from err
    return removed


if __name__ == "__main__":
    sys.exit(_background_main())
