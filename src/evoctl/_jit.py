"""The one place where numba options are set.

Every kernel in evoctl is compiled with :func:`njit`. Caching keeps the start-up of the CLI and of
the learner process short after the first run; ``fastmath`` stays off so that kernels agree with
their plain-Python oracles to the last bit where tests ask for it; ``nogil`` lets a kernel run
beside the control loop's thread without holding the interpreter lock.
"""

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

_F = TypeVar("_F", bound=Callable[..., Any])

_compile = numba.njit(cache=True, fastmath=False, nogil=True)


def njit(fn: _F) -> _F:
    """Compile ``fn`` with evoctl's numba options, keeping its signature for the type checker."""
    return cast(_F, _compile(fn))


def kernels_cached() -> bool:
    """Whether compiled kernels from an earlier run are on disk (so start-up will be quick).

    Looks for numba's cache index files (``*.nbi``) beside evoctl's modules, or in
    ``NUMBA_CACHE_DIR`` when that is set. A cheap look (no import of the kernel modules), for
    telling the user before the first run's compilation that it takes a while.
    """
    where = os.environ.get("NUMBA_CACHE_DIR")
    root = Path(where) if where else Path(__file__).parent
    return next(root.rglob("*.nbi"), None) is not None


__all__ = ["kernels_cached", "njit"]
