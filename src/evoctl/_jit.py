"""The one place where numba options are set.

Every kernel in evoctl is compiled with :func:`njit`. Caching keeps the start-up of the CLI and of
the learner process short after the first run; ``fastmath`` stays off so that kernels agree with
their plain-Python oracles to the last bit where tests ask for it; ``nogil`` lets a kernel run
beside the control loop's thread without holding the interpreter lock.

Where the compiled kernels are cached. numba keys a cached kernel on its own source file only: a
kernel that calls a kernel of another module keeps the old machine code of the callee after the
callee's module changed (an upgrade of evoctl, or an edit in a checkout), and silently computes
the old thing. So the cache lives in a folder of its own per state of evoctl's sources,
``$XDG_CACHE_HOME/evoctl/numba/<digest>`` (``~/.cache`` by default), where the digest hashes every
module of the package: any change starts a fresh cache, and the folders of older states are
removed but for the last few. A ``NUMBA_CACHE_DIR`` set by the user is left alone (the user
then owns the cache and its invalidation).

numba itself (about half a second to import) is imported by the first :func:`njit`, not by this
module: the command line asks :func:`kernels_cached` before anything else, to say at once that a
first run compiles.

How the cache is read and written (:func:`_quick_load_cache`): a cached kernel loads without
numba's set-up of its compiler (about half a second a process, paid now only when something
compiles), and every save and load holds a file lock, so that processes compiling at the same
time (a run and its learner process, a campaign's workers, the first run's helper) never mix
up the signatures of one kernel.
"""

import contextlib
import functools
import hashlib
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TypeVar, cast

_F = TypeVar("_F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).parent
_KEEP = 3
"""Cache folders of earlier source states kept beside the current one."""
_LOCK_FILE = "evoctl-cache.lock"
"""In each folder of cached kernels: held while a kernel's cache is read or written."""


def source_digest(root: Path = _PACKAGE) -> str:
    """Hash of numba's version and every Python module below ``root``, 16 hex digits."""
    h = hashlib.sha256(_numba_version().encode())
    for path, text in _sources(root):
        h.update(str(path.relative_to(root)).encode())
        h.update(text)
    return h.hexdigest()[:16]


def _sources(root: Path) -> Iterator[tuple[Path, bytes]]:
    """Every Python module below ``root`` with its text, in the order of their paths."""
    for path in sorted(root.rglob("*.py")):
        yield path, path.read_bytes()


def _numba_version() -> str:
    try:  # from the installed metadata: no import of numba
        return version("numba")
    except PackageNotFoundError:  # a numba without metadata (a source tree on the path)
        import numba

        return str(numba.__version__)


def cache_dir() -> Path:
    """Return the folder the compiled kernels are cached in (module docstring)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "evoctl" / "numba" / _installed_digest()


@functools.cache
def _installed_digest() -> str:
    """:func:`source_digest` of this installation, computed once a process (the CLI asks early)."""
    return source_digest()


def _use_cache_dir(numba: Any) -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    where = cache_dir()
    try:
        where.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # not writable: numba's own choice (beside the sources, or no cache)
    numba.config.CACHE_DIR = str(where)
    old = sorted(
        (p for p in where.parent.iterdir() if p.is_dir() and p != where),
        key=lambda p: p.stat().st_mtime,
    )
    # A day's grace: another evoctl (an older install, a second checkout) may be using one.
    day_ago = time.time() - 86400.0
    for stale in old[: max(0, len(old) - _KEEP)]:
        if stale.stat().st_mtime < day_ago:
            shutil.rmtree(stale, ignore_errors=True)


_compile: Callable[..., Any] | None = None
_cache_class: Any = None


def _quick_load_cache() -> Any:
    """Return numba's cache class, loading without the compiler's set-up, saving under a lock.

    Before every load of a cached kernel, numba refreshes its whole compilation target: it
    imports and registers the implementations of every Python and NumPy construct it can
    compile, and the typing templates of all of them. That costs about half a second per
    process (more than importing numba), and a load uses none of it: the cached machine code is
    complete, and all a load links it against is numba's runtime (the allocator and reference
    counting), which is initialised here. A compilation still refreshes the target itself
    (``numba.core.compiler.CompilerBase`` does on every compile), so a kernel that is not in the
    cache compiles as before.

    The lock: numba's cache of a kernel is an index (signature -> data file) beside numbered
    data files, each written atomically, but a save reads the index, picks the first free
    number and writes the index back. Two processes that save two signatures of one kernel at
    once (the first run's compiling helper beside the run, a learner process beside the loop,
    the workers of a campaign) may both pick number 1: the index then names the data of the
    other signature, and a later load would call machine code compiled for other types. An
    exclusive ``flock`` on a file in the cache folder around every save and load makes each
    one whole. (Where ``fcntl`` does not exist, numba's own behaviour stays.)
    """
    from numba.core.caching import FunctionCache
    from numba.core.runtime import rtsys

    # These are numba's private pieces (stable from 0.59 to 0.68 at least); another numba
    # keeps its own cache class, whole, rather than a half-fitting subclass.
    private = ("_load_overload", "_save_overload", "_guard_against_spurious_io_errors")
    if not all(hasattr(FunctionCache, name) for name in private):
        return FunctionCache

    fcntl: Any
    try:
        import fcntl
    except ImportError:  # not POSIX
        fcntl = None

    @contextlib.contextmanager
    def locked(folder: str) -> Iterator[None]:
        try:
            f = open(os.path.join(folder, _LOCK_FILE), "a+b")  # noqa: SIM115 (closed below)
        except OSError:  # a read-only cache (nobody can be writing it): no lock needed
            f = None
        try:
            if f is not None and fcntl is not None:
                fcntl.flock(f, fcntl.LOCK_EX)  # released with the file's closing
            yield
        finally:
            if f is not None:
                f.close()

    class QuickLoadCache(FunctionCache):
        def load_overload(self, sig: Any, target_context: Any) -> Any:
            if not os.path.isdir(self._cache_path):
                return None  # nothing saved yet
            rtsys.initialize(target_context)  # what a load needs of ``target_context.refresh()``
            with self._guard_against_spurious_io_errors(), locked(self._cache_path):
                return self._load_overload(sig, target_context)

        def save_overload(self, sig: Any, data: Any) -> None:
            self._impl.locator.ensure_cache_path()
            with self._guard_against_spurious_io_errors(), locked(self._cache_path):
                self._save_overload(sig, data)

    return QuickLoadCache


def njit(fn: _F) -> _F:
    """Compile ``fn`` with evoctl's numba options, keeping its signature for the type checker."""
    return _dispatcher(fn, inline="never")


def njit_inline(fn: _F) -> _F:
    """:func:`njit`, and inlined into every kernel that calls it (numba's ``inline="always"``).

    For the small kernels an inner loop calls per step (the plant's right-hand side, a sample
    of the sensors): a call between compiled functions passes each array argument by reference
    count (an atomic increment and decrement per array and call) and returns tuples through
    memory; inlined, the caller runs the same operations on the same values (the same numbers,
    fastmath being off) without either. Called from Python, ``fn`` is an ordinary kernel.
    """
    return _dispatcher(fn, inline="always")


def _dispatcher(fn: _F, inline: str) -> _F:
    global _compile, _cache_class
    if _compile is None:
        import numba

        _use_cache_dir(numba)
        _cache_class = _quick_load_cache()
        # cache=False here, the cache is set below: numba's own ``enable_caching`` is this
        # assignment, with numba's cache class.
        _compile = functools.partial(numba.njit, cache=False, fastmath=False, nogil=True)
    dispatcher: Any = _compile(inline=inline)(fn)
    dispatcher._cache = _cache_class(fn)
    return cast(_F, dispatcher)


_KERNEL_IMPORT = re.compile(
    rb"^from evoctl\._jit import njit(_inline|, njit_inline)?$", re.MULTILINE
)
"""The line by which a module of evoctl declares kernels (the modules numba caches)."""


def kernel_dirs(root: Path = _PACKAGE) -> list[Path]:
    """Return the folders below ``root`` that hold modules with kernels (absolute, sorted)."""
    found = {
        Path(os.path.abspath(path)).parent
        for path, text in _sources(root)
        if _KERNEL_IMPORT.search(text)
    }
    return sorted(found)


def numba_subpath(folder: Path) -> str:
    """Return the subfolder of the cache where numba keeps the kernels of ``folder``'s modules.

    numba keys it on the absolute path of the modules' folder (its
    ``_CacheLocator.get_suitable_cache_subpath``: the folder's name and the SHA-1 of its path),
    so two checkouts with the same sources share :func:`cache_dir` but not their kernels.
    Written out here so as not to import numba; tests compare it with numba's own.
    """
    path = os.path.abspath(folder)
    return f"{os.path.basename(path)}_{hashlib.sha1(path.encode()).hexdigest()}"


def kernels_cached(root: Path = _PACKAGE) -> bool:
    """Whether this installation's kernels were compiled by an earlier run (a quick start).

    True when, for every folder of this installation that holds kernel modules
    (:func:`kernel_dirs`), numba's part of :func:`cache_dir` for that folder
    (:func:`numba_subpath`) holds a cache index (``*.nbi``). A cheap look (no import of numba
    or of the kernel modules), for telling the user before the first run's compilation that it
    takes a while. Another checkout or install of the same sources (same :func:`cache_dir`)
    does not count: numba compiles anew for each absolute path of the sources.
    """
    cache = cache_dir()
    if not cache.is_dir():
        return False
    return all(
        next((cache / numba_subpath(folder)).glob("*.nbi"), None) is not None
        for folder in kernel_dirs(root)
    )


__all__ = [
    "cache_dir",
    "kernel_dirs",
    "kernels_cached",
    "njit",
    "njit_inline",
    "numba_subpath",
    "source_digest",
]
