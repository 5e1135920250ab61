"""cdmp's two caches, the only ones: values kept in memory by a process (:class:`RecentCache`,
the least recently used dropped first), and arrays kept on disk for every process
(:func:`cached`).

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
when the sum of its words saved with it checks.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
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


def _path(key, code):
    """The file of ``key`` made by the modules ``code``, or ``None`` without a cache."""
    base = folder()
    if base is None:
        return None
    return base / f"{hashlib.sha256(_version(tuple(code)) + key).hexdigest()[:40]}.npy"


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
    keeps an unlinked file's data while it is open); one that cannot be removed is passed by."""
    limit = MAX_BYTES if limit is None else limit
    files = []
    for entry in os.scandir(base):
        if entry.name.endswith(".npy") and entry.is_file():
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


def cached(key, compute, code=("dmp.py",)):
    """The array ``compute()``, read from the cache if a process saved it under ``key`` (bytes)
    before, else computed and saved; ``code`` are the modules (paths in the package) that
    compute it, whose every change makes a new entry. A cache that cannot be read or written is
    passed by."""
    path = _path(key, code)
    if path is None:
        return compute()
    try:
        value = np.load(path)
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
    """The sum of the 64-bit words of ``value`` (C-contiguous float64), modulo ``2^64``."""
    return np.add.reduce(value.view(np.uint64), axis=None)


def mapped(key, compute, shape, code=("dmp.py",)):
    """The float64 array ``compute()`` of ``shape`` (rows, columns), read-only and C-contiguous:
    mapped into memory from the cache if a process saved it under ``key`` (bytes) with the modules
    ``code`` and this NumPy, and the file holds that shape and the sum of its words, else computed
    and saved with that sum as a last row.

    For what a certificate reads: mapping a file costs a new process a few pages, not the
    computation and the first writes to new memory, and the sum makes a damaged file (or one
    written by another NumPy, whose ``exp`` may round otherwise) one that is computed again,
    never one that changes what is proved."""
    path = _path(key + np.__version__.encode(), code)
    if path is not None:
        try:
            stored = np.asarray(np.load(path, mmap_mode="r"))
            if stored.shape == (shape[0] + 1, shape[1]) and stored.dtype == float:
                value, check = stored[:-1], stored[-1].view(np.uint64)
                if check[0] == _checksum(value) and not check[1:].any():
                    _used(path)
                    return value
        except (OSError, ValueError, EOFError):
            pass
    value = np.ascontiguousarray(compute(), dtype=float)
    if path is not None:
        check = np.zeros((1, value.shape[1]), dtype=np.uint64)
        check[0, 0] = _checksum(value)
        _save(path, np.concatenate([value, check.view(float)]))
    value.flags.writeable = False
    return value
