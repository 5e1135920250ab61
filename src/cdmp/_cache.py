"""cdmp's two caches, the only ones: values kept in memory by a process (:class:`RecentCache`,
the least recently used dropped first), and files kept on disk for every process: arrays
(:func:`cached`) and compiled CasADi functions (:func:`compiled`).

The one on disk is for what depends only on a problem's structure. ``cdmp solve`` runs in a new
process each time, and the sensitivities of a DMP (its responses to each weight on the dense grid)
were computed afresh in each: about a quarter of a simple solve. They depend only on the gains,
``tau``, the basis and the grid, so they are kept in the user's cache folder, one ``.npy`` file per
structure, named by a hash of that structure and of the code that computes them (``dmp.py``): a
new version of cdmp never reads an old version's files. The exact method's CasADi functions of one
constraint point and their derivatives, which depend only on the safe set's shapes and the bounds
asked, are kept the same way (:func:`cached_functions`), serialized. A wrong or stale file could
only mislead a solver, never a certificate, which integrates the motion and evaluates ``h`` itself:
the one array it reads from here, RK4's responses on its two grids (:func:`mapped`), is used only
when the sums of its words saved with it check (a damaged, swapped or moved word fails them).

The sphere cover generated for a robot given by its own file (minutes of work) is kept the same
way, and a certificate rests on it: it is taken only after the cover's criterion has been checked
again on the file's meshes (:func:`cdmp.robots.robot._generated_covers`).

The exact method's point functions of a robot arm are evaluated by CasADi's virtual machine about
ten times slower than as compiled C: a plan that uses the same functions a second time (a
re-plan, a new planner of a known arm structure, or a later process that plans with them, as each
``cdmp solve`` is: :func:`planned_before`) has them compiled by the system's C compiler in the
background (:func:`compile_later`) into a shared library in the same folder, which this and every
later process then loads (:func:`compiled`). The library computes exactly what the functions
compute; only solvers call it.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np

FORMAT = b"cdmp-cache-1"

MAX_BYTES = 512 * 2**20
"""Size the folder on disk is kept under: after each new file, the files used longest ago (by
their modification time, renewed on every read) are removed until the rest fit."""


class RecentCache:
    """Keeps the values of the ``size`` most recently used keys.

    Parameters
    ----------
    size : int
    """

    def __init__(self, size):
        self.size = size
        self._values = OrderedDict()

    def get(self, key, make):
        """The value of ``key``, made by ``make()`` (and kept) if it is not kept."""
        if key in self._values:
            self._values.move_to_end(key)
        else:
            if len(self._values) >= self.size:
                self._values.popitem(last=False)
            self._values[key] = make()
        return self._values[key]

    def __contains__(self, key):
        return key in self._values

    def __len__(self):
        return len(self._values)


# ---------------------------------------------------------------------------------- on disk
def folder():
    """``$CDMP_CACHE`` if set (an empty value turns the cache off: ``None``), else ``cdmp`` in
    ``$XDG_CACHE_HOME`` (default ``~/.cache``)."""
    if not enabled():
        return None
    if os.environ.get("CDMP_CACHE"):
        return Path(os.environ["CDMP_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cdmp"


def enabled():
    """Whether there is a cache on disk: :func:`folder` is not ``None`` (a hot path's question,
    answered without making the path)."""
    return os.environ.get("CDMP_CACHE") != ""


@functools.lru_cache(maxsize=8)
def _version(code):
    """A digest of the modules ``code`` (paths in the package), read once per process."""
    version = hashlib.sha256(FORMAT)
    for name in code:
        version.update((Path(__file__).parent / name).read_bytes())
    return version.digest()


def _path(key, code, suffix=".npy"):
    """The file of ``key`` made by the modules ``code``, or ``None`` without a cache."""
    base = folder()
    if base is None:
        return None
    return base / f"{hashlib.sha256(_version(tuple(code)) + key).hexdigest()[:40]}{suffix}"


def _save(path, value):
    """Write the array (to a temporary file, then renamed: a reader never sees a partial file);
    a cache that cannot be written is passed by."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.save(f, value)
        os.replace(tmp, path)
        tmp = None
        _bound(path.parent)
    except OSError:
        pass
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def _bound(base, limit=None):
    """Remove the least recently used files of the folder ``base`` until it holds ``limit`` bytes
    (default :data:`MAX_BYTES`) or less. A file another process is reading stays readable (POSIX
    keeps an unlinked file's data while it is open); one that cannot be removed is passed by.
    The compiler's lock is never removed here: a compiler at work holds it."""
    limit = MAX_BYTES if limit is None else limit
    files = []
    for entry in os.scandir(base):
        if entry.name.endswith((".npy", ".so", ".c", ".tmp", ".seen", ".failed")) and entry.is_file():
            info = entry.stat()
            files.append((info.st_mtime_ns, info.st_size, entry.path))
    total = sum(size for _, size, _ in files)
    for _, size, name in sorted(files):
        if total <= limit:
            break
        try:
            os.unlink(name)
            total -= size
        except OSError:
            pass


def _used(path):
    """Renew the modification time of a file just read, which :func:`_bound` takes as its last use."""
    try:
        os.utime(path)
    except OSError:
        pass


def cached(key, compute, code=("dmp.py",), valid=None):
    """The array ``compute()``, read from the cache if a process saved it under ``key`` (bytes)
    before, else computed and saved; ``code`` are the modules (paths in the package) that
    compute it, whose every change makes a new entry. A value read is taken only if
    ``valid(value)`` (if given) says so, else computed and saved again. A cache that cannot be
    read or written is passed by."""
    path = _path(key, code)
    if path is None:
        return compute()
    try:
        value = np.load(path)
        if valid is None or valid(value):
            _used(path)
            return value
    except (OSError, ValueError, EOFError):
        pass
    value = compute()
    _save(path, value)
    return value


def cached_functions(key, make, code):
    """The CasADi functions ``make()`` (a list), read back from their serialized form if a
    process saved them under ``key`` (bytes) with the same modules ``code`` and CasADi version,
    else made and saved; like :func:`cached`."""
    import casadi as ca

    path = _path(key + ca.__version__.encode(), code)
    if path is not None:
        try:
            text = np.load(path).tobytes().decode()
            functions = [ca.Function.deserialize(s) for s in text.split("\0")]
            _used(path)
            return functions
        except (OSError, ValueError, EOFError, RuntimeError, UnicodeDecodeError):
            pass
    functions = make()
    if path is not None:
        _save(path, np.frombuffer("\0".join(f.serialize() for f in functions).encode(), dtype=np.uint8))
    return functions


def _checksum(value):
    """Sums of the 64-bit words of ``value`` (rows, columns; C-contiguous float64) modulo
    ``2^64``: of all of them, of each row's times its index + 1 and of each column's times its
    index + 1, shape (3,). The weighted sums make a file whose words were swapped or moved fail
    too, which the plain sum would not notice (two passes over the words, 0.1 ms on 3 MB)."""
    words = value.view(np.uint64)
    rows, columns = np.add.reduce(words, axis=1), np.add.reduce(words, axis=0)
    return np.array(
        [
            np.add.reduce(rows),
            np.add.reduce(rows * np.arange(1, len(rows) + 1, dtype=np.uint64)),
            np.add.reduce(columns * np.arange(1, len(columns) + 1, dtype=np.uint64)),
        ],
        dtype=np.uint64,
    )


def mapped(key, compute, shape, code=("dmp.py",)):
    """The float64 array ``compute()`` of ``shape`` (rows, columns), read-only and C-contiguous:
    mapped into memory from the cache if a process saved it under ``key`` (bytes) with the modules
    ``code`` and this NumPy, and the file holds that shape and the sums of its words
    (:func:`_checksum`), else computed and saved with those sums as a last row.

    For what a certificate reads: mapping a file costs a new process a few pages, not the
    computation and the first writes to new memory, and the sums make a damaged file (or one
    written by another NumPy, whose ``exp`` may round otherwise) one that is computed again,
    never one that changes what is proved."""
    path = _path(key + np.__version__.encode(), code)
    if path is not None:
        try:
            stored = np.asarray(np.load(path, mmap_mode="r"))
            if stored.shape == (shape[0] + 1, shape[1]) and stored.dtype == float:
                value, check = stored[:-1], stored[-1].view(np.uint64)
                k = min(3, len(check))  # the sums that fit in the last row
                if np.array_equal(check[:k], _checksum(value)[:k]) and not check[k:].any():
                    _used(path)
                    return value
        except (OSError, ValueError, EOFError):
            pass
    value = np.ascontiguousarray(compute(), dtype=float)
    if path is not None:
        check = np.zeros((1, value.shape[1]), dtype=np.uint64)
        check[0, :3] = _checksum(value)[: value.shape[1]]
        _save(path, np.concatenate([value, check.view(float)]))
    value.flags.writeable = False
    return value


# ---------------------------------------------------------------------------------- compiled
COMPILER_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")
"""How :func:`compile_later` compiles: on a Gen3's point functions, ``-O1`` made them 9-15 times
faster than CasADi's virtual machine (``-O0``: 2.5-4.6 times) and took 11 s of one core (``-O0``
4 s)."""
_LOADED = {}
"""The compiled functions a process loaded, by their library's path."""
_COMPILING = {}
"""The compilers a process started, by the path of the library each one makes."""
COMPILER_LOCK = "compiler.lock"
"""The file of the cache folder that a compiler holds while it works (:func:`_lock`)."""
STALE_LOCK = 600.0
"""Seconds after which the compiler's lock (:func:`_lock`) is taken for one whose compiler died
(a machine restarted mid-compile): a Gen3 term set compiles in about 11 s of one core, and a busy
machine's in a few times that."""


def _compiler():
    """The C compiler: ``$CC``, else ``cc`` on the ``PATH``; ``None`` where there is none, on a
    system that is not POSIX, or with ``CDMP_COMPILE=0``. Looked up once per setting."""
    env = os.environ
    return _find_compiler(env.get("CDMP_COMPILE"), env.get("CC") or "cc", env.get("PATH"))


@functools.lru_cache(maxsize=8)
def _find_compiler(setting, cc, search):
    if setting == "0" or os.name != "posix":
        return None
    return shutil.which(cc, path=search)


def _library(key, code):
    """The path of the library of the functions under ``key`` (bytes) made by the modules
    ``code``, for this CasADi, compiler and flags; ``None`` without a cache or a compiler."""
    cc = _compiler()
    if cc is None or not enabled():
        return None
    return _library_at(key, tuple(code), cc, folder())


@functools.lru_cache(maxsize=64)
def _library_at(key, code, cc, base):
    """:func:`_library` in the folder ``base`` (hashing an arm's key, its function serialized,
    took 0.3 ms a plan)."""
    import casadi as ca

    return _path(
        b"\0".join([key, ca.__version__.encode(), cc.encode(), *map(str.encode, COMPILER_FLAGS)]), code, ".so"
    )


def compiled(key, names, code):
    """The CasADi functions ``names`` compiled by :func:`compile_later` under ``key`` (bytes)
    with the modules ``code``, loaded from the cache folder; ``None`` if no process has
    compiled them yet, or without a cache or a compiler. Loaded once per process."""
    import casadi as ca

    path = _library(key, code)
    if path is None:
        return None
    if path not in _LOADED:
        if not path.exists():
            return None
        try:
            _LOADED[path] = tuple(ca.external(name, str(path)) for name in names)
        except RuntimeError:  # not a library of these functions: made again
            path.unlink(missing_ok=True)
            return None
        _used(path)
    return _LOADED[path]


def planned_before(key, code):
    """Whether a plan, in this process or an earlier one, used the functions that
    :func:`compiled` knows under ``key`` (bytes) with the modules ``code``: a mark beside their
    library, left by the first plan that asks. ``False`` without a cache or a compiler. Each
    ``cdmp solve`` is a new process with one plan, so without it a user who solves a scene again
    would never have its functions compiled."""
    path = _library(key, code)
    if path is None:
        return False
    mark = path.with_suffix(".seen")
    if mark.exists():
        _used(mark)
        return True
    try:  # an empty file: it adds nothing to the folder's size, and goes with its oldest files
        path.parent.mkdir(parents=True, exist_ok=True)
        mark.touch()
    except OSError:
        pass
    return False


def _lock(base):
    """Take the compiler's lock of the cache folder ``base`` (one compiler at a time, whichever
    process starts it), unless another process's compiler holds it: the lock names its
    compiler's process id (:func:`_hold`), and a lock whose process is gone, or one taken more
    than :data:`STALE_LOCK` seconds ago, is taken over (a compiler killed with its terminal or
    its job leaves its lock behind). Whether it was taken."""
    lock = base / COMPILER_LOCK
    try:
        os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        try:
            if time.time() - lock.stat().st_mtime < STALE_LOCK and _alive(lock.read_text()):
                return False
            lock.write_text("")  # a dead compiler's: taken over
            return True
        except OSError:
            return False
    except OSError:
        return False


def _alive(holder):
    """Whether the process named by a lock's text ``holder`` (its id; empty while the process
    that took the lock starts its compiler) is running on this machine."""
    if not holder.strip().isdigit():
        return True
    try:
        os.kill(int(holder), 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process, or no permission to ask: taken as running
        return True
    return True


def _hold(base, pid):
    """Name the compiler ``pid`` in the lock of the cache folder ``base``."""
    try:
        (base / COMPILER_LOCK).write_text(str(pid))
    except OSError:
        pass


def compile_later(key, serialized, derive, code):
    """Begin compiling the CasADi functions ``derive(f)`` of the function ``f`` serialized as
    ``serialized`` (text) into the library that :func:`compiled` loads under ``key`` (bytes)
    with the modules ``code``, unless it exists or a compiler this process started is still at
    work (one at a time: the machine's other cores are the solver's). ``derive`` names a
    function as ``"module:name"``, which must make the same functions as the process that
    evaluates them. Only writing ``serialized`` is done here: a process of its own
    (:func:`_build`) derives the functions, generates their C code (serializing a Gen3's derived
    functions took 0.1 s, generating their code 0.4 s) and compiles it, finishes even after this
    one exits, and renames the library into place when it is whole, so a reader never loads a
    partial one. A failure leaves no library but a mark that no process tries again (the
    mark goes with the cache's oldest files, and a new cdmp, CasADi or compiler has another
    key), and the functions are then evaluated as before.
    A lock in the cache folder (:func:`_lock`) makes that one at a time whichever process starts
    it: a user's ``cdmp solve`` runs one after the other would otherwise each start one (11 s of a
    core each), and on the Panda after a new term set of each run, two at once slowed the third
    run's plan by a fifth."""
    path = _library(key, code)
    if path is None or path in _LOADED or path.exists() or path.with_suffix(".failed").exists():
        return
    if path in _COMPILING or any(p.poll() is None for p in _COMPILING.values()):
        return
    stem = path.parent / f"cdmp_{path.stem}_{os.getpid()}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not _lock(path.parent):
            return
        _bound(path.parent)
        stem.with_suffix(".casadi.tmp").write_text(serialized)
        _COMPILING[path] = subprocess.Popen(
            [sys.executable, "-m", "cdmp._cache", _compiler(), str(stem), str(path), derive, *COMPILER_FLAGS],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # not stopped by a Ctrl-C meant for the planning process
        )
        _hold(path.parent, _COMPILING[path].pid)
    except OSError:
        stem.with_suffix(".casadi.tmp").unlink(missing_ok=True)
        (path.parent / COMPILER_LOCK).unlink(missing_ok=True)


def _build(cc, stem, library, derive, *flags):
    """Make the library ``library`` of the functions ``derive`` (``"module:name"``) makes of the
    serialized CasADi function in ``stem.casadi.tmp``: their C code generated to ``stem.c``,
    compiled by ``cc`` with ``flags`` to a temporary file, renamed into place; every other file
    removed, the compiler's lock too; a failure marked (``.failed``). Exit status 0 if the
    library was made."""
    import importlib

    import casadi as ca

    stem = Path(stem)
    serialized, source, partial = (stem.with_suffix(s) for s in (".casadi.tmp", ".c", ".so.tmp"))
    made = 1
    try:
        module, name = derive.split(":")
        functions = getattr(importlib.import_module(module), name)(
            ca.Function.deserialize(serialized.read_text())
        )
        generator = ca.CodeGenerator(source.name, {"with_header": False})
        for f in functions:
            generator.add(f)
        generator.generate(f"{source.parent}{os.sep}")
        made = subprocess.run([cc, *flags, str(source), "-o", str(partial)], check=False).returncode
        if made == 0:
            os.replace(partial, library)
    except (OSError, RuntimeError, ValueError, ImportError, AttributeError):
        made = 1
    finally:
        if made != 0:
            try:
                Path(library).with_suffix(".failed").touch()
            except OSError:
                pass
        for leftover in (serialized, source, partial, Path(library).parent / COMPILER_LOCK):
            leftover.unlink(missing_ok=True)
    return made


def finish_compiling(timeout=None):
    """Wait up to ``timeout`` seconds (default: no limit) for each compiler this process started
    (:func:`compile_later`) to finish, for a benchmark of the compiled functions; whether every
    one finished and made its library."""
    return all(c.wait(timeout=timeout) == 0 for c in _COMPILING.values())


if __name__ == "__main__":  # a compiler's process (compile_later)
    sys.exit(_build(*sys.argv[1:]))
