"""Disturbance-aware identification and its warnings, on simulator data with pushes.

The slow campaigns draw units with every plant constant moved by up to +-30 %, fly them under
Quanser's LQR+I with PRBS dither and square-wave set points (quantised, 0.02 deg noise), and
compare :func:`evoctl.ident.identify` with an independent output-error least-squares fit
(tests/ident/_oracle.py) against the unit's true linearisation (models.from_params).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from evoctl.errors import ConfigError
from evoctl.ident import (
    IdentificationLoop,
    closed_loop_data,
    criterion_batch,
    identify,
    prepare_window,
)
from evoctl.ident.criterion import exclude_segments
from evoctl.ident.datagen import Push
from evoctl.ident.robust import find_transients
from evoctl.models import from_params
from evoctl.plants.heli2dof import get_params
from evoctl.runtime.supervisor import should_replace
from tests.ident._oracle import output_error_fit

NOISE = (math.radians(0.02), math.radians(0.02))
BASE = get_params()
PUSHES = (Push(3.0, 0.4, 0.0, 0.5), Push(12.0, 0.0, -0.3, 0.5), Push(21.0, -0.4, 0.0, 0.5))


def _unit(rng):
    return BASE._replace(**{f: getattr(BASE, f) * rng.uniform(0.7, 1.3) for f in BASE._fields[:-1]})


def _lqri_record(seed, pushes=()):
    rng = np.random.default_rng(1000 + seed)
    p = _unit(rng)
    d = closed_loop_data(
        p,
        rng=rng,
        duration=30.0,
        amplitude=(1.0, 2.0),
        controller="lqri",
        noise_std=NOISE,
        setpoint_square=(math.radians(2.0), math.radians(5.0), 10.0),
        pushes=pushes,
    )
    return d, from_params(p)


def _errors(model, true):
    return {k: getattr(model, k) / getattr(true, k) - 1.0 for k in true._fields}


# -- the nuisance rows against an explicit least-squares projection -----------------------------


def test_excluded_segment_criterion_matches_explicit_least_squares():
    d = closed_loop_data(rng=np.random.default_rng(4), noise_std=(1e-3, 1e-3), duration=6.0)
    w = prepare_window(d.u, d.y, d.ts)
    seg = (200, 219)  # 20 samples: one free value per sample
    wx = exclude_segments(w, [seg])
    model = from_params(BASE)._replace(k11=2.0, a_p=8.0)
    got = criterion_batch(wx, np.array([model]))[0]

    n = w.uf.shape[0]
    sos = scipy.signal.butter(4, [0.3, 5.0], btype="bandpass", output="sos", fs=1.0 / d.ts)
    t = np.arange(n) * d.ts
    e = []
    for i, (k1, k2, a) in enumerate(
        ((model.k11, model.k12, model.a_p), (model.k21, model.k22, model.a_y))
    ):
        sysd = scipy.signal.cont2discrete(([1.0], [1.0, a, 0.0]), d.ts, method="zoh")
        sim = scipy.signal.lfilter(np.ravel(sysd[0]), sysd[1], k1 * w.uf[:, 0] + k2 * w.uf[:, 1])
        cols = [np.ones(n), t, np.exp(-a * t)]
        for k in range(seg[0], seg[1] + 1):
            cols.append((np.arange(n) == k).astype(float))
        after = np.arange(n) > seg[1]
        cols.append(after.astype(float))
        cols.append(np.where(after, np.exp(-a * (t - t[seg[1] + 1])), 0.0))
        basis = scipy.signal.sosfilt(sos, np.array(cols), axis=1).T
        r = w.yf[:, i] - sim
        coef = np.linalg.lstsq(basis, r, rcond=None)[0]
        e.append(r - basis @ coef)
    e = np.array(e)
    want = math.log(np.linalg.det(e @ e.T / n))
    assert got == pytest.approx(want, abs=1e-6)


# -- detection ------------------------------------------------------------------------------------


def test_transients_are_found_at_pushes_and_not_in_clean_data():
    for seed in range(5):
        clean = closed_loop_data(rng=np.random.default_rng(seed), noise_std=(1e-3, 1e-3))
        w = prepare_window(clean.u, clean.y, clean.ts)
        assert find_transients(w, clean.true_model) == []
        pushed = closed_loop_data(
            rng=np.random.default_rng(seed),
            noise_std=(1e-3, 1e-3),
            pushes=[Push(4.0, 0.0, 0.3, 0.5)],
        )
        w = prepare_window(pushed.u, pushed.y, pushed.ts)
        segs = find_transients(w, pushed.true_model)
        assert segs and segs[0][0] <= 400 <= segs[0][1]


def test_paper_structure_is_not_fooled_by_a_push():
    d = closed_loop_data(
        rng=np.random.default_rng(7), noise_std=(1e-3, 1e-3), pushes=[Push(5.0, -0.4, 0.0, 0.5)]
    )
    naive = identify(d.u, d.y, d.ts, rng=np.random.default_rng(0), exclude_transients=False)
    r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(0), t_start=100.0)
    assert abs(naive.model.k11 / d.true_model.k11 - 1) > 0.2  # the push fools eq. 5 alone
    assert abs(r.model.k11 / d.true_model.k11 - 1) < 0.05
    assert abs(r.model.k22 / d.true_model.k22 - 1) < 0.05
    assert any(a <= 105.0 <= b for a, b in r.excluded)
    assert any(w.startswith("transient not explained") for w in r.warnings)


def test_online_step_leaves_the_push_out_and_is_never_a_replacement():
    d = closed_loop_data(
        rng=np.random.default_rng(8), noise_std=(1e-3, 1e-3), pushes=[Push(5.0, 0.4, 0.0, 0.5)]
    )
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(0))
    step = loop.step(d.u, d.y, current=d.true_model, t0=20.0)
    assert any(a <= 25.0 <= b for a, b in step.excluded)
    assert step.warnings and not should_replace(step)
    clean = closed_loop_data(rng=np.random.default_rng(8), noise_std=(1e-3, 1e-3))
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(0))
    step = loop.step(clean.u, clean.y, current=d.true_model._replace(k11=1.5))
    assert step.warnings == () and step.excluded == ()


# -- warnings -------------------------------------------------------------------------------------


def test_a_parameter_on_its_bound_is_reported():
    d = closed_loop_data(rng=np.random.default_rng(1), noise_std=(1e-3, 1e-3))
    r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(0), bounds={"k11": (0.1, 1.0)})
    assert any(w.startswith("parameter k11") and "upper" in w for w in r.warnings)


def test_constant_data_are_an_error():
    n = 1000
    with pytest.raises(ConfigError, match="too little excitation"):
        identify(np.zeros((n, 2)), np.zeros((n, 2)), 0.01, rng=np.random.default_rng(0))
    u = np.column_stack([np.ones(n), np.random.default_rng(0).standard_normal(n)])
    with pytest.raises(ConfigError, match="V_p is constant"):
        identify(u, np.zeros((n, 2)) + 0.1, 0.01, rng=np.random.default_rng(0))


def test_collinear_inputs_are_reported():
    d = closed_loop_data(rng=np.random.default_rng(2), noise_std=(1e-3, 1e-3))
    u = np.column_stack([d.u[:, 0], 0.5 * d.u[:, 0] + 6.0])
    r = identify(u, d.y, d.ts, rng=np.random.default_rng(0), generations=20)
    assert any("correlated" in w for w in r.warnings)


# -- campaigns on random units (slow) -----------------------------------------------------------


@pytest.mark.slow
def test_random_units_without_pushes_every_seed_within_tolerance():
    rows = []
    for seed in range(20):
        d, true = _lqri_record(seed)
        r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(seed), structure="extended")
        oracle = output_error_fit(d.u, d.y, d.ts, from_params(BASE))
        rows.append((seed, _errors(r.model, true), _errors(oracle, true), r.warnings))
    for seed, err, _, warnings in rows:
        for k in ("k11", "k22", "a_p", "a_y"):
            assert abs(err[k]) < 0.06, (seed, k, err)
        for k in ("k12", "k21"):
            assert abs(err[k]) < 0.15, (seed, k, err)
        assert warnings == (), (seed, warnings)
    # The oracle, on the same data, is as close: the data, not the method, limit the accuracy.
    worst = {k: max(abs(o[k]) for _, _, o, _ in rows) for k in ("k11", "k22", "a_p", "a_y")}
    assert max(worst.values()) < 0.06, worst


@pytest.mark.slow
def test_random_units_with_pushes_are_close_or_warned():
    for seed in range(10):
        d, true = _lqri_record(seed, pushes=PUSHES)
        r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(seed), structure="extended")
        err = _errors(r.model, true)
        close = all(abs(err[k]) < 0.10 for k in ("k11", "k22", "a_p", "a_y"))
        assert close or r.warnings, (seed, err)
        assert r.warnings, seed  # the pushes are always reported as left out, or as a misfit
