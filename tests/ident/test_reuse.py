"""Reuse between windows and the fused kernels: bit for bit what the plain computation gives."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.ident import IdentificationLoop, _kernels, _reuse, closed_loop_data, robust
from evoctl.ident._reuse import MAX_EXCLUSIONS, BasisReuse
from evoctl.ident.criterion import exclude_segments, prepare_window
from evoctl.ident.datagen import Push

TS = 0.01
N = 1000
TRUE = np.array([2.3613, 0.07871, 0.24015, 0.78955, 9.2602, 3.4872])


@pytest.fixture(scope="module")
def record():
    # Two pushes, so that windows sliding over the record see transients at several places.
    pushes = (Push(9.0, 0.4, 0.0, 0.5), Push(17.0, 0.0, -0.3, 0.5))
    return closed_loop_data(
        rng=np.random.default_rng(3), duration=26.0, noise_std=(1e-3, 1e-3), pushes=pushes
    )


@pytest.fixture(scope="module")
def window(record):
    return prepare_window(record.u[700 : 700 + N], record.y[700 : 700 + N], TS)


def _project_oracle(rows: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x`` minus its least-squares fit on ``rows`` (numpy's lstsq, any rank)."""
    coef, *_ = np.linalg.lstsq(rows.T, x, rcond=None)
    return x - rows.T @ coef


@pytest.mark.parametrize("n", [1, 3, 4, 7, 1000, 1001])
def test_dots3_with_the_shared_vector_last_are_the_plain_dots(rng, n):
    # the window factor's use: one basis row a against three residual columns
    a, x, y, z = rng.standard_normal((4, n))
    assert _kernels._dots3(x, y, z, a) == (
        _kernels._dot(a, x),
        _kernels._dot(a, y),
        _kernels._dot(a, z),
    )


@pytest.mark.parametrize("segments", [[], [(420, 649)], [(0, 23), (300, 340)], [(950, 999)]])
@settings(max_examples=25, deadline=None)
@given(
    scale=st.lists(st.floats(1e-6, 1e6), min_size=3, max_size=3),
    inside=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
    seed=st.integers(0, 2**32 - 1),
)
def test_project_out3_is_project_out_one_by_one(window, segments, scale, inside, seed):
    # Vectors mostly inside the span need the second pass, others not: any mixture.
    fw = exclude_segments(window, segments) if segments else window
    b = fw.basis
    qp, _ = _kernels._rates(TRUE[4], TRUE[5], TS, b.q0, b.h, b.starts)
    rows = np.vstack([b.q0, qp])
    r = np.random.default_rng(seed)
    x = np.empty((3, N))
    for j in range(3):
        coef = r.standard_normal(rows.shape[0])
        x[j] = scale[j] * (inside[j] * (coef @ rows) + (1 - inside[j]) * r.standard_normal(N))
    one = x.copy()
    for j in range(3):
        _kernels._project_out(b.q0, qp, one[j])
    three = x.copy()
    _kernels._project_out3(b.q0, qp, three[0], three[1], three[2])
    assert three.tobytes() == one.tobytes()
    for j in range(3):
        ref = _project_oracle(rows, x[j])
        np.testing.assert_allclose(three[j], ref, rtol=0, atol=1e-9 * (1 + np.abs(x[j]).max()))


@pytest.mark.parametrize("segments", [[], [(420, 649)], [(0, 23), (300, 340)]])
def test_kernels_from_kept_rates_are_the_kernels(window, segments):
    fw = exclude_segments(window, segments) if segments else window
    b = fw.basis
    qp, qy = _kernels._rates(TRUE[4], TRUE[5], TS, b.q0, b.h, b.starts)
    c = _kernels._columns(fw.uf, fw.yf)
    got = _kernels._factor_given(c, TS, b.q0, qp, qy, TRUE[4], TRUE[5])
    ref = _kernels._window_factor(fw.uf, fw.yf, TS, b.q0, b.h, b.starts, TRUE[4], TRUE[5])
    assert got.tobytes() == ref.tobytes()
    got_e = _kernels._residuals_given(c, TS, b.q0, qp, qy, TRUE)
    ref_e = _kernels._residuals_one(fw.uf, fw.yf, TS, b.q0, b.h, b.starts, TRUE)
    assert got_e.tobytes() == ref_e.tobytes()
    # The residual of a model from the projected regressors (linear in the gains): the
    # simulated and projected residual up to rounding, for models near and far from the fit.
    w = _kernels._projected_given(c, TS, b.q0, qp, qy, TRUE[4], TRUE[5])
    assert _kernels._factor_of(w).tobytes() == ref.tobytes()
    for scale in (1.0, 0.7, 1.3):
        model = np.array(TRUE, dtype=np.float64)
        model[:4] *= scale
        sim = _kernels._residuals_given(c, TS, b.q0, qp, qy, model)
        lin = _kernels._residuals_of(w, model)
        np.testing.assert_allclose(lin, sim, rtol=0, atol=1e-12 * np.abs(fw.yf).max())
    # And the rows are what _rate_basis writes.
    ep, ey = np.empty_like(qp), np.empty_like(qy)
    _kernels._rate_basis(TRUE[4], TRUE[5], TS, b.q0, b.h, b.starts, ep, ey)
    assert qp.tobytes() == ep.tobytes() and qy.tobytes() == ey.tobytes()


def test_basis_reuse_hands_out_what_exclusion_computes(window, record):
    reuse = BasisReuse(window.basis)
    segs = [(420, 649), (800, 849)]
    first = reuse.exclude(window, segs)
    ref = exclude_segments(window, segs)
    for a, b in zip(first.basis, ref.basis, strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # Another window of the same length: the same basis object, its own data.
    other = prepare_window(record.u[:N], record.y[:N], TS, basis=window.basis)
    again = reuse.exclude(other, segs)
    assert again.basis is first.basis
    assert again.uf is other.uf
    assert reuse.exclude(other, []) is other
    qp, qy = reuse.rates(first, segs, TRUE[4], TRUE[5])
    assert reuse.rates(again, segs, TRUE[4], TRUE[5])[0] is qp
    ref_q = _kernels._rates(TRUE[4], TRUE[5], TS, *ref.basis)
    assert qp.tobytes() == ref_q[0].tobytes() and qy.tobytes() == ref_q[1].tobytes()


def test_basis_reuse_is_bounded(window):
    reuse = BasisReuse(window.basis)
    for k in range(MAX_EXCLUSIONS + 5):
        reuse.exclude(window, [(10 * k, 10 * k + 5)])
    assert len(reuse._excluded) == MAX_EXCLUSIONS
    assert ((0, 5),) not in reuse._excluded  # the oldest went first


def _steps(record, keep: bool, hop: int = 30, count: int = 40):
    loop = IdentificationLoop(TS, rng=np.random.default_rng(11))
    current = None
    out = []
    for i in range(count):
        k = i * hop
        if not keep:
            _reuse._SHARED.clear()  # nothing kept from the windows before, by any loop
            loop._reuse = None
        s = loop.step(record.u[k : k + N], record.y[k : k + N], current, t0=k * TS)
        current = s.model
        out.append(s._replace(T_M=0.0))
    return out


def test_loop_with_reuse_gives_the_same_steps_as_without(record):
    kept = _steps(record, keep=True)
    fresh = _steps(record, keep=False)
    assert sum(bool(s.excluded) for s in kept) >= 5  # the pushes were seen and left out
    for a, b in zip(kept, fresh, strict=True):
        assert a.model == b.model
        assert a.criterion == b.criterion
        assert a.current_criterion == b.current_criterion or (
            np.isnan(a.current_criterion) and np.isnan(b.current_criterion)
        )
        assert a.warnings == b.warnings and a.excluded == b.excluded
        assert a.history.best.tobytes() == b.history.best.tobytes()


def test_loops_of_one_configuration_share_the_store_and_keep_their_results(record):
    # A loop that runs after another one filled the process's store (the next run of a
    # campaign) gives the steps of a loop that starts from an empty store.
    _reuse._SHARED.clear()
    _steps(record, keep=True, hop=45, count=20)  # an earlier run: other windows, same places
    store = _reuse.shared(IdentificationLoop(TS, rng=np.random.default_rng(0))._sos, TS, N)
    filled = len(store._excluded)
    assert filled >= 3
    later = _steps(record, keep=True)
    assert len(store._excluded) > filled or filled == MAX_EXCLUSIONS  # some sets were new
    fresh = _steps(record, keep=False)
    for a, b in zip(later, fresh, strict=True):
        assert a._replace(history=None) == b._replace(history=None)
        assert a.history.best.tobytes() == b.history.best.tobytes()


def test_the_store_is_shared_by_threads_without_changing_results(record):
    import threading

    _reuse._SHARED.clear()
    alone = _steps(record, keep=True, count=20)
    _reuse._SHARED.clear()
    out: list[list] = [[], []]

    def run(i: int) -> None:
        out[i] = _steps(record, keep=True, count=20)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for steps in out:
        assert [s.excluded for s in steps] == [s.excluded for s in alone]
        assert [s.model for s in steps] == [s.model for s in alone]
        assert [s.warnings for s in steps] == [s.warnings for s in alone]


def test_shared_store_is_the_basis_prepare_window_computes(record):
    loop = IdentificationLoop(TS, rng=np.random.default_rng(0))
    store = _reuse.shared(loop._sos, TS, N)
    assert _reuse.shared(loop._sos.copy(), TS, N) is store  # keyed by the values
    w = prepare_window(record.u[:N], record.y[:N], TS)
    for a, b in zip(store.basis, w.basis, strict=True):
        assert a.tobytes() == b.tobytes()
    assert _reuse.shared(loop._sos, TS, N - 1) is not store
    for n in range(N - 5, N):  # other lengths: the least recently used configurations go
        _reuse.shared(loop._sos, TS, n)
    assert len(_reuse._SHARED) == _reuse.MAX_CONFIGURATIONS
    assert _reuse.shared(loop._sos, TS, N) is not store  # made again


def test_loop_steps_match_the_public_functions(record):
    # One instance written with the public, checked functions (no reuse, no fused kernels).
    loop = IdentificationLoop(TS, rng=np.random.default_rng(5))
    k = 620
    u, y = record.u[k : k + N], record.y[k : k + N]
    s = loop.step(u, y, None)
    w = prepare_window(u, y, TS)
    segs = robust.find_transients(w, s.model)
    s2 = loop.step(u, y, s.model)
    fw = exclude_segments(w, segs) if segs else w
    e = robust.residual(fw, s2.model)
    found = robust.find_transients(fw, s2.model, excluded=segs, e=e)
    segs_all = robust.merge_segments(segs + found) if found else segs
    assert s2.excluded == tuple((a * TS, b * TS) for a, b in segs_all)
    fit = robust.fit_of(fw, s2.model, segs_all, e=e)
    for name, f in zip(("pitch", "yaw"), fit.tolist(), strict=True):
        assert (f"poor fit on {name}" in " ".join(s2.warnings)) == (f < robust.POOR_FIT_PERCENT)


def test_online_window_is_the_filter_the_columns_and_the_sums(record, window):
    u = np.ascontiguousarray(record.u[700 : 700 + N])
    y = np.ascontiguousarray(record.y[700 : 700 + N])
    finite, c, uf, yf, sums = _kernels._online_window(u, y, window.sos)
    assert finite
    assert uf.tobytes() == window.uf.tobytes() and yf.tobytes() == window.yf.tobytes()
    assert c.tobytes() == _kernels._columns(window.uf, window.yf).tobytes()
    assert sums.tobytes() == _kernels._excitation_sums(window.uf, window.yf).tobytes()
    for bad in (np.nan, np.inf):
        v = y.copy()
        v[N // 2, 1] = bad
        assert not _kernels._online_window(u, v, window.sos)[0]


@pytest.mark.parametrize("segments", [[], [(420, 649)]])
@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_online_projection_and_check_are_the_kernels_one_by_one(window, segments, scale):
    fw = exclude_segments(window, segments) if segments else window
    b = fw.basis
    qp, qy = _kernels._rates(TRUE[4], TRUE[5], TS, b.q0, b.h, b.starts)
    c = _kernels._columns(fw.uf, fw.yf)
    model = TRUE.copy()
    model[:4] *= scale  # far from the fit: large chunk ratios nowhere, or everywhere
    size = robust.chunk_size(TS)
    w, r, e, ratio = _kernels._online_projection(
        c, TS, b.q0, qp, qy, TRUE[4], TRUE[5], model, size, np.inf
    )
    ref_w = _kernels._projected_given(c, TS, b.q0, qp, qy, TRUE[4], TRUE[5])
    ref_e = _kernels._residuals_of(ref_w, model)
    free = np.ones(N // size, dtype=np.bool_)
    assert w.tobytes() == ref_w.tobytes()
    assert r.tobytes() == _kernels._factor_of(ref_w).tobytes()
    assert e.tobytes() == ref_e.tobytes()
    assert ratio.tobytes() == _kernels._chunk_ratios(ref_e, size, free).tobytes()
    # The factor is left out exactly when a ratio reaches the limit.
    for limit in (0.0, ratio.max(), np.nextafter(ratio.max(), np.inf)):
        got = _kernels._online_projection(c, TS, b.q0, qp, qy, TRUE[4], TRUE[5], model, size, limit)
        assert got[1].shape == ((0, 6) if ratio.max() >= limit else (6, 6))
    e2, ratio2, fit = _kernels._online_check(w, model, fw.yf, size, np.empty((0, 2), np.int64))
    assert e2.tobytes() == ref_e.tobytes() and ratio2.tobytes() == ratio.tobytes()
    assert fit.tobytes() == robust.fit_of(fw, tuple(model), [], e=ref_e).tobytes()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 4), spread=st.floats(1e-3, 10.0))
def test_immigrants_are_the_clipped_numpy_steps(seed, k, spread):
    r = np.random.default_rng(seed)
    low = r.uniform(-5, 0, 4)
    high = low + r.uniform(0.1, 5, 4)
    best = low + r.random(4) * (high - low)
    step = spread * (high - low)
    z = r.standard_normal((k, 4))
    ref = np.minimum(np.maximum(best + step * z, low), high)
    assert _kernels._immigrants(best, step, z, low, high).tobytes() == ref.tobytes()


def test_loop_takes_any_layout_and_dtype_of_the_data_alike(record):
    # Float64 windows of any layout take the loop's compiled preparation; other dtypes and
    # lists go through prepare_window: the same instances.
    loops = [IdentificationLoop(TS, rng=np.random.default_rng(2)) for _ in range(3)]
    current = [None] * 3
    for i in range(6):
        k = 150 * i
        u, y = record.u[k : k + N], record.y[k : k + N]
        rows = np.concatenate([u, y], axis=1)  # the learner's: column views of window rows
        forms = [(u, y), (rows[:, :2], rows[:, 2:]), (u.tolist(), y.tolist())]
        steps = [
            loop.step(a, b, current[j], t0=k * TS)._replace(T_M=0.0, history=None)
            for j, (loop, (a, b)) in enumerate(zip(loops, forms, strict=True))
        ]
        assert steps[0] == steps[1] == steps[2]
        current = [s.model for s in steps]
    with pytest.raises(ConfigError, match="finite numbers only"):
        loops[0].step(np.full((N, 2), np.nan), record.y[:N])


def test_loop_rating_is_criterion_batch_on_the_prepared_window(record):
    from evoctl.ident.criterion import criterion_batch

    loop = IdentificationLoop(TS, rng=np.random.default_rng(4))
    state = loop.get_state()["ga"]
    model = tuple(TRUE * [1.1, 0.9, 1.0, 1.2, 1.0, 0.8])
    for k in (0, 420, 900):
        u, y = record.u[k : k + N], record.y[k : k + N]
        want = float(criterion_batch(prepare_window(u, y, TS), np.array([model]))[0])
        rows = np.concatenate([u, y], axis=1)
        for a, b in ((u, y), (rows[:, :2], rows[:, 2:]), (u.tolist(), y.tolist())):
            assert loop.rate(a, b, model) == want
    assert pickle.dumps(loop.get_state()["ga"]) == pickle.dumps(state)  # nothing evolved
    with pytest.raises(ConfigError, match="finite numbers only"):
        loop.rate(np.full((N, 2), np.nan), record.y[:N], model)
