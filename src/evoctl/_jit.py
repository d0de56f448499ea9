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
"""

import hashlib
import os
import shutil
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TypeVar, cast

_F = TypeVar("_F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).parent
_KEEP = 3
"""Cache folders of earlier source states kept beside the current one."""


def source_digest(root: Path = _PACKAGE) -> str:
    """Hash of numba's version and every Python module below ``root``, 16 hex digits."""
    h = hashlib.sha256(_numba_version().encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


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
    return base / "evoctl" / "numba" / source_digest()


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


_compile: Callable[[Any], Any] | None = None


def njit(fn: _F) -> _F:
    """Compile ``fn`` with evoctl's numba options, keeping its signature for the type checker."""
    global _compile
    if _compile is None:
        import numba

        _use_cache_dir(numba)
        _compile = numba.njit(cache=True, fastmath=False, nogil=True)
    return cast(_F, _compile(fn))


def kernels_cached() -> bool:
    """Whether compiled kernels from an earlier run are on disk (so start-up will be quick).

    Looks for numba's cache index files (``*.nbi``) in :func:`cache_dir`. A cheap look (no
    import of the kernel modules), for telling the user before the first run's compilation that
    it takes a while.
    """
    root = cache_dir()
    return root.is_dir() and next(root.rglob("*.nbi"), None) is not None


__all__ = ["cache_dir", "kernels_cached", "njit", "source_digest"]
