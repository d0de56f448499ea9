"""The sample window's kernels against their oracles (tests/oracles.py)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.runtime._window_kernels import finite_columns, flag_out_of_range
from tests.oracles import window_finite_columns_oracle, window_flag_out_of_range_oracle

_SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 1.0])


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(0, 30),
    m=st.integers(0, 7),
    bad=st.lists(st.tuples(st.integers(0, 29), st.integers(0, 6), _SPECIAL), max_size=3),
    layout=st.sampled_from(["C", "F", "view"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_finite_columns_is_its_oracle(n, m, bad, layout, seed):
    w = np.random.default_rng(seed).normal(size=(n, 7))
    for i, j, v in bad:
        if i < n:
            w[i, j] = v
    if layout == "F":
        w = np.asfortranarray(w)
    elif layout == "view":  # every other row of a larger block
        big = np.zeros((2 * n, 7))
        big[::2] = w
        w = big[::2]
    assert finite_columns(w, m) == window_finite_columns_oracle(w.tolist(), m)
    assert finite_columns(w, m) == bool(np.all(np.isfinite(w[:, :m])))


@settings(max_examples=80, deadline=None)
@given(
    cap=st.integers(1, 40),
    column=st.integers(0, 6),
    bound=st.floats(0.0, 2.0),
    span=st.tuples(st.integers(0, 40), st.integers(0, 40)),
    seed=st.integers(0, 2**32 - 1),
)
def test_flag_out_of_range_is_its_oracle(cap, column, bound, span, seed):
    rng = np.random.default_rng(seed)
    ring = rng.normal(scale=bound + 0.5, size=(cap, 7))
    ring[rng.random(cap) < 0.1, column] = bound  # on the bound: within
    ring[rng.random(cap) < 0.1, column] = np.nan  # within, as numpy's test
    ring[rng.random(cap) < 0.05, column] = -np.inf
    flags = rng.random(cap) < 0.5
    lo, hi = min(span[0], cap), min(max(span), cap)
    want, change = window_flag_out_of_range_oracle(
        ring.tolist(), column, bound, flags.tolist(), lo, hi
    )
    got = flags.copy()
    assert flag_out_of_range(ring, column, bound, got, lo, hi) == change
    assert got.tolist() == want
