"""The kernels of excluded segments against the formulation they replace, bit for bit.

The segment basis (:func:`_kernels._segment_basis`) and the projections take their inner
products from the first sample a row can be non-zero (:func:`_kernels._dots_rows`) and update
several rows a pass over the vector (:func:`_kernels._subtract_rows`): each element and each
partial sum sees the same operations in the same order, so every number must be the same to
the last bit as the one-row-at-a-time formulation of ``tests/oracles.py`` gives.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.ident import _kernels, robust
from evoctl.ident.criterion import nuisance_basis
from evoctl.ident.preprocess import BandPass
from tests.oracles import (
    ident_dot_oracle,
    ident_find_transients_oracle,
    ident_orthogonalise_twice_oracle,
    ident_project_out_oracle,
    ident_segment_basis_oracle,
    ident_segment_rows_oracle,
)

TS = 0.01
SOS = np.array(BandPass(Ts=TS).sos)
TRUE_MODEL = (2.3613, 0.07871, 0.24015, 0.78955, 9.2602, 3.4872)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


@settings(max_examples=60, deadline=None)
@given(
    p=st.integers(0, 8),
    n=st.integers(1, 70),
    start=st.integers(0, 80),
    seed=st.integers(0, 2**32 - 1),
)
def test_dots_of_rows_from_a_start_are_the_full_dots(p, n, start, seed):
    # x is zero before start: the products skipped there are signed zeros (q has both signs)
    r = np.random.default_rng(seed)
    q = r.standard_normal((p, n))
    x = r.standard_normal(n)
    x[: min(start, n)] = 0.0
    d = np.empty(p)
    _kernels._dots_rows(q, p, x, d, start)
    ref = np.array([_kernels._dot(q[j], x) for j in range(p)])
    assert _bits(d) == _bits(ref)
    assert ref.tolist() == [ident_dot_oracle(q[j], x) for j in range(p)]
    if p >= 3:
        assert _kernels._dots3(q[0], q[1], q[2], x) == tuple(ref[:3])


@pytest.mark.parametrize("n", [1, 3, 4, 5, 1000, 1001])
def test_dots_of_an_all_zero_vector_stay_positive_zero(n):
    # every product is a signed zero: the sums stay +0.0, with or without the skipped part
    q = -np.ones((4, n))
    x = np.zeros(n)
    for start in (0, n // 2, n):
        d = np.full(4, np.nan)
        _kernels._dots_rows(q, 4, x, d, start)
        assert _bits(d) == _bits(np.zeros(4))


@settings(max_examples=60, deadline=None)
@given(p=st.integers(0, 11), n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
def test_subtract_rows_is_one_axpy_per_row_in_order(p, n, seed):
    r = np.random.default_rng(seed)
    q = r.standard_normal((p + 1, n)) * r.choice([1e-8, 1.0, 1e8], size=(p + 1, 1))
    d = r.standard_normal(p + 1)
    x = r.standard_normal(n)
    got = x.copy()
    _kernels._subtract_rows(q, p, d, got)
    one = x.copy()
    for j in range(p):
        _kernels._axpy(-d[j], q[j], one)
    assert _bits(got) == _bits(one)
    ref = x.copy()
    for j in range(p):
        ref = ref + (-d[j]) * q[j]
    assert _bits(got) == _bits(ref)


@settings(max_examples=40, deadline=None)
@given(
    p=st.integers(0, 13),
    n=st.integers(1, 300),
    start=st.integers(0, 320),
    seed=st.integers(0, 2**32 - 1),
)
def test_orthogonalise_twice_is_the_oracle(p, n, start, seed):
    r = np.random.default_rng(seed)
    q, _ = np.linalg.qr(r.standard_normal((n, max(p, 1))))  # orthonormal columns
    rows = np.ascontiguousarray(q.T[:p]) if p <= n else np.zeros((p, n))
    x = r.standard_normal(n)
    x[: min(start, n)] = 0.0
    got = x.copy()
    _kernels._orthogonalise_twice(rows, p, got, start)
    assert _bits(got) == _bits(ident_orthogonalise_twice_oracle(rows, p, x))


def test_the_filtered_rows_are_scipys_to_the_bit():
    # The oracle of the segment basis builds its rows with scipy: the same recursion as the
    # kernel's filter (placed at sample 0, then shifted), so the very same numbers.
    n = 300
    segs = [(10, 60), (200, 299)]
    basis = nuisance_basis(SOS, TS, n)
    q = _kernels._segment_basis(SOS, n, basis.q0, np.array(segs, dtype=np.int64))
    ref = ident_segment_basis_oracle(SOS, n, basis.q0, segs)
    assert q.shape == ref.shape == (2 + ident_segment_rows_oracle(SOS, n, segs).shape[0], n)
    assert _bits(q) == _bits(ref)


@st.composite
def _layouts(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]]]:
    """A window length and sorted, disjoint segments: single samples, segments of up to 24
    samples (one row per sample), long ones (piecewise-linear rows), ones ending at the end."""
    n = draw(st.sampled_from([120, 250, 401]))
    segs: list[tuple[int, int]] = []
    k = draw(st.integers(0, 40))
    for _ in range(draw(st.integers(1, 3))):
        if k >= n:
            break
        kind = draw(st.sampled_from(["one", "short", "long", "to_end"]))
        length = {
            "one": 1,
            "short": draw(st.integers(2, 24)),
            "long": draw(st.integers(25, 160)),
            "to_end": n - k,
        }[kind]
        k1 = min(k + length - 1, n - 1)
        segs.append((k, k1))
        k = k1 + 1 + draw(st.integers(0, 60))
    return n, segs


@settings(max_examples=25, deadline=None)
@given(layout=_layouts())
def test_segment_basis_is_the_one_row_at_a_time_formulation(layout):
    n, segs = layout
    basis = nuisance_basis(SOS, TS, n)
    q = _kernels._segment_basis(SOS, n, basis.q0, np.array(segs, dtype=np.int64))
    assert _bits(q) == _bits(ident_segment_basis_oracle(SOS, n, basis.q0, segs))


@settings(max_examples=30, deadline=None)
@given(
    layout=_layouts(),
    restarts=st.integers(1, 3),
    inside=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
    seed=st.integers(0, 2**32 - 1),
)
def test_projections_are_the_one_row_at_a_time_formulation(layout, restarts, inside, seed):
    # q0 of an excluded-segment basis (many rows) and one to three rate rows, as on line;
    # vectors mostly inside the span take the second pass, others not: any mixture
    n, segs = layout
    basis = nuisance_basis(SOS, TS, n)
    q0 = _kernels._segment_basis(SOS, n, basis.q0, np.array(segs, dtype=np.int64))
    starts = np.unique(np.array([0] + [b + 1 for _, b in segs if b + 1 < n], dtype=np.int64))
    starts = starts[:restarts]
    qp, _ = _kernels._rates(9.26, 3.49, TS, q0, basis.h, starts)
    rows = np.vstack([q0, qp])
    r = np.random.default_rng(seed)
    x = np.empty((3, n))
    for j in range(3):
        x[j] = inside[j] * (r.standard_normal(rows.shape[0]) @ rows)
        x[j] += (1 - inside[j]) * r.standard_normal(n)
    three = x.copy()
    _kernels._project_out3(q0, qp, three[0], three[1], three[2])
    for j in range(3):
        one = x[j].copy()
        _kernels._project_out(q0, qp, one)
        ref = ident_project_out_oracle(q0, qp, x[j])
        assert _bits(one) == _bits(ref)
        assert _bits(three[j]) == _bits(ref)


@pytest.mark.parametrize("m3", [1, 2])
def test_projections_of_the_window_without_segments_are_the_oracle(rng, m3):
    # two fixed rows and one rate row: the fused update of the common case
    n = 500
    basis = nuisance_basis(SOS, TS, n)
    starts = np.array([0, 250][:m3], dtype=np.int64)
    qp, _ = _kernels._rates(9.26, 3.49, TS, basis.q0, basis.h, starts)
    x = rng.standard_normal((3, n))
    three = x.copy()
    _kernels._project_out3(basis.q0, qp, three[0], three[1], three[2])
    for j in range(3):
        assert _bits(three[j]) == _bits(ident_project_out_oracle(basis.q0, qp, x[j]))


_RATIOS = st.one_of(
    st.sampled_from([0.0, 1.0, 2.9, 3.0, 3.1, 5.9, 6.0, 29.9, 30.0, 30.1, 300.0, 3e5]),
    st.floats(0.0, 1e6),
    st.sampled_from([math.inf, math.nan]),
)


@settings(max_examples=300, deadline=None)
@given(
    ratios=st.lists(_RATIOS, min_size=5, max_size=40),
    extra=st.integers(0, 49),
    cuts=st.lists(st.integers(0, 2000), max_size=4, unique=True),
    worst_only=st.booleans(),
    ratio_limit=st.sampled_from([robust.TRANSIENT_RATIO, robust.POOR_FIT_RATIO]),
)
def test_find_transients_is_its_first_formulation(ratios, extra, cuts, worst_only, ratio_limit):
    # given ratios (ties, NaN, infinities, values at the thresholds), segments already left out
    # anywhere: the same segments, or none, as numpy's maximum and the listed chunk bounds gave
    window = SimpleNamespace(ts=TS)
    size = robust.chunk_size(TS)
    ratio = np.array(ratios)
    n = ratio.shape[0] * size + extra
    e = np.zeros((n, 2))
    cuts = sorted(c % n for c in cuts)
    excluded = [(a, b) for a, b in zip(cuts[::2], cuts[1::2], strict=False)]
    got = robust.find_transients(
        window, TRUE_MODEL, excluded=excluded, worst_only=worst_only,
        ratio_limit=ratio_limit, e=e, ratio=ratio,
    )  # fmt: skip
    ref = ident_find_transients_oracle(
        window, e, ratio, excluded=excluded, worst_only=worst_only, ratio_limit=ratio_limit
    )
    assert got == ref
    assert all(type(a) is int and type(b) is int for a, b in got)


@settings(max_examples=40, deadline=None)
@given(layout=_layouts(), seed=st.integers(0, 2**32 - 1))
def test_online_check_with_segments_is_the_calls_it_replaces(layout, seed):
    # residual from the projection, chunk ratios with the segments' chunks taking no part (as
    # find_transients builds them), fit on the samples outside the segments (fit_of)
    n, segs = layout
    r = np.random.default_rng(seed)
    w = r.standard_normal((6, n))
    yf = r.standard_normal((n, 2))
    params = np.array(TRUE_MODEL) * r.uniform(0.5, 1.5, 6)
    size = 25  # chunks of a quarter second at 100 Hz: five or more in every layout
    e, ratio, fit = _kernels._online_check(w, params, yf, size, np.array(segs, np.int64))
    ref_e = _kernels._residuals_of(w, params)
    free = np.ones(n // size, dtype=np.bool_)
    for k0, k1 in segs:
        free[k0 // size : min(k1 // size, n // size - 1) + 1] = False
    assert _bits(e) == _bits(ref_e)
    assert _bits(ratio) == _bits(_kernels._chunk_ratios(ref_e, size, free))
    keep = ~robust.excluded_mask(n, segs)
    assert _bits(fit) == _bits(_kernels._fit_kept(yf, ref_e, keep))
    window = SimpleNamespace(ts=TS, yf=yf)
    assert robust.fit_of(window, TRUE_MODEL, segs, e=ref_e).tobytes() == _bits(fit)
