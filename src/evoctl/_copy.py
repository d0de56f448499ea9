"""Array copies for compiled kernels: :func:`copy1` and :func:`copy2` in place of ``a[:] = b``.

numba compiles a slice assignment of one array into another (``a[:] = b``, ``a[:, :] = b``,
``a[i, :] = b[j]``) through its general broadcasting set-item, and the first one a process
compiles costs about 2 s of CPU for one dimension and 1.2 s more for two, whatever the kernel
(measured with an empty cache: a one-line kernel ``a[:] = b`` compiles in 2.2 s, the same kernel
written as a loop in 0.4 s including numba's set-up). Every process that compiles kernels paid
it once: the first run, the learner, each test worker. These loops compile in a fraction of
that; they copy the same values (a copy rounds nothing), so results stay the same to the bit.

A scalar fill (``a[:, :] = 0.0``) does not take that path and costs no more than a loop.
"""

import numpy as np

from evoctl._jit import njit_inline

__all__ = ["copy1", "copy2"]


@njit_inline
def copy1(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:] = src`` for arrays of one dimension, shape (n,) each (``src`` may not overlap)."""
    n = dst.shape[0]
    if src.shape[0] != n:
        raise ValueError("copy1: the arrays differ in length")
    for i in range(n):
        dst[i] = src[i]


@njit_inline
def copy2(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:, :] = src`` for arrays of two dimensions, shape (n, m) each (no overlap)."""
    n, m = dst.shape
    if src.shape[0] != n or src.shape[1] != m:
        raise ValueError("copy2: the arrays differ in shape")
    for i in range(n):
        for j in range(m):
            dst[i, j] = src[i, j]
