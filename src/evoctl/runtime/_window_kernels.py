"""Compiled helpers of the learner's sample window (njit only; validation lives in the callers).

The readiness test and the learner's check of a window run once per instance interval on
1000-row windows; as numpy expressions they cost several calls and temporary arrays each
(a strided column, its absolute values, a boolean array, a count), as loops one call.
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit


@njit
def finite_columns(w: np.ndarray, m: int) -> bool:
    """Whether the first ``m`` columns of ``w`` (n, k) hold finite numbers only.

    ``np.all(np.isfinite(w[:, :m]))`` without its temporary arrays.
    """
    for i in range(w.shape[0]):
        for j in range(m):
            if not math.isfinite(w[i, j]):
                return False
    return True


@njit
def flag_out_of_range(
    ring: np.ndarray, column: int, bound: float, flags: np.ndarray, lo: int, hi: int
) -> int:
    """Set ``flags[lo:hi]`` to ``|ring[lo:hi, column]| > bound``; return the change in its count.

    The change is the number of flags that became True minus those that became False, so that a
    running count of the True flags stays exact. NaN is within range (``abs(nan) > bound`` is
    False), as in numpy's test.
    """
    change = 0
    for k in range(lo, hi):
        out = abs(ring[k, column]) > bound
        if out != flags[k]:
            change += 1 if out else -1
            flags[k] = out
    return change


__all__ = ["finite_columns", "flag_out_of_range"]
