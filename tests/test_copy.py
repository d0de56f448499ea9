"""The compiled copies of evoctl._copy against numpy's slice assignment, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl._copy import copy1, copy2

# Values that a copy by arithmetic would change: signed zeros, NaN payloads, infinities, subnormals.
_ODD = np.array([0.0, -0.0, np.nan, -np.inf, np.inf, 5e-324, -1.5, 1e308])


def _values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    x = rng.normal(size=shape)
    flat = x.reshape(-1)
    flat[: min(flat.size, _ODD.size)] = _ODD[: flat.size]
    rng.shuffle(flat)
    return x


@settings(max_examples=40)
@given(n=st.integers(0, 9), step=st.integers(1, 3), seed=st.integers(0, 2**32 - 1))
def test_copy1_is_the_slice_assignment(n: int, step: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    src = _values(rng, (n * step,))[::step]  # strided for step > 1 (an 'A' layout)
    dst = np.full((n * step,), 7.0)[::step]
    want = dst.copy()
    want[:] = src
    copy1(dst, src)
    assert dst.tobytes() == want.tobytes()


@settings(max_examples=40)
@given(
    n=st.integers(0, 5),
    m=st.integers(0, 5),
    transpose=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_copy2_is_the_slice_assignment(n: int, m: int, transpose: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    src = _values(rng, (m, n)).T if transpose else _values(rng, (n, m))  # F or C order
    big = np.full((n + 2, m + 1), 7.0)
    dst = big[1 : n + 1, :m]  # a block of a larger array
    want = big.copy()
    want[1 : n + 1, :m] = src
    copy2(dst, src)
    assert big.tobytes() == want.tobytes()  # and nothing outside the block was written


def test_copies_refuse_arrays_of_another_shape() -> None:
    with pytest.raises(ValueError, match="length"):
        copy1(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="shape"):
        copy2(np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape"):
        copy2(np.zeros((2, 3)), np.zeros((3, 3)))
