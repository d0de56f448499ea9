"""The one place where numba options are set.

Every kernel in evoctl is compiled with :data:`njit`. Caching keeps the start-up of the CLI and of
the learner process short after the first run; ``fastmath`` stays off so that kernels agree with
their plain-Python oracles to the last bit where tests ask for it.
"""

import functools

import numba

njit = functools.partial(numba.njit, cache=True, fastmath=False, nogil=True)

__all__ = ["njit"]
