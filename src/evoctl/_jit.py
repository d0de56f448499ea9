"""The one place where numba options are set.

Every kernel in evoctl is compiled with :func:`njit`. Caching keeps the start-up of the CLI and of
the learner process short after the first run; ``fastmath`` stays off so that kernels agree with
their plain-Python oracles to the last bit where tests ask for it; ``nogil`` lets a kernel run
beside the control loop's thread without holding the interpreter lock.
"""

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

_F = TypeVar("_F", bound=Callable[..., Any])

_compile = numba.njit(cache=True, fastmath=False, nogil=True)


def njit(fn: _F) -> _F:
    """Compile ``fn`` with evoctl's numba options, keeping its signature for the type checker."""
    return cast(_F, _compile(fn))


__all__ = ["njit"]
