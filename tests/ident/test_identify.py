"""Genetic identification from closed-loop data of the simulated helicopter.

What limits the accuracy here:

- excitation: +-1 V PRBS on each motor over 10 s; the cross gain k12 (about 3 % of k11) moves
  the pitch by a fraction of a degree, comparable with the quantisation of the pitch encoder
  (0.088 deg per count), and the pitch loop counteracts it: k12 is poorly determined (tens of %),
  the other gains to a few tenths of a percent;
- noise: quantisation plus 1 mrad of Gaussian noise; in closed loop the controller feeds the
  noise back into the inputs, which biases an output-error fit slightly;
- nonlinearity: the excitation swings the pitch by a few degrees around 0, where gravity adds a
  stiffness ``m g l sin(theta) / J_Tp`` and the yaw inertia shrinks with ``cos^2(theta)``;
  the truth is the linearisation at theta = 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.errors import ConfigError, DataFileError
from evoctl.ga import GeneticAlgorithm
from evoctl.ident import (
    DEFAULT_BOUNDS,
    IdentificationLoop,
    _kernels,
    closed_loop_data,
    criterion_batch,
    identify,
    prepare_window,
    uniform_sample_time,
)
from evoctl.models import LinearModel, from_params
from evoctl.plants.heli2dof import get_params

SEEDS = range(10)
NOISE = (1e-3, 1e-3)


@pytest.fixture(scope="module")
def records():
    return [closed_loop_data(rng=np.random.default_rng(s), noise_std=NOISE) for s in SEEDS]


@pytest.fixture(scope="module")
def off_nominal():
    # Another unit: weaker motors, different damping (docs/plant.md: real units differ a lot).
    p = get_params(K_pp=0.204 * 0.6, K_yy=0.072 * 0.5, B_p=0.8 * 0.7, B_y=0.318 * 1.5)
    return [
        closed_loop_data(p, rng=np.random.default_rng(100 + s), noise_std=NOISE) for s in range(3)
    ]


def _rel_errors(results, records):
    est = np.array([r.model for r in results])
    true = np.array([d.true_model for d in records])
    return np.abs(est - true) / np.abs(true)


def test_paper_structure_recovers_gains(records):
    results = [
        identify(d.u, d.y, d.ts, rng=np.random.default_rng(s))
        for s, d in zip(SEEDS, records, strict=True)
    ]
    med = np.median(_rel_errors(results, records), axis=0)
    assert med[0] < 0.05 and med[2] < 0.05 and med[3] < 0.05, med  # k11, k21, k22
    assert med[1] < 0.50, med  # k12: the weakest coupling
    for r in results:
        assert r.structure == "paper"
        assert r.model.a_p == from_params(get_params()).a_p  # fixed at the nominal value
        assert r.fit_percent.pitch > 90 and r.fit_percent.yaw > 90
        assert math.isfinite(r.criterion) and r.T_M > 0
        assert r.nfev > 0 and r.nit == 150
        assert np.all(np.diff(r.history.best) <= 0)  # elitism


def test_extended_structure_recovers_damping_of_another_unit(off_nominal):
    results = [
        identify(d.u, d.y, d.ts, rng=np.random.default_rng(s), structure="extended")
        for s, d in enumerate(off_nominal)
    ]
    err = _rel_errors(results, off_nominal)
    med = np.median(err, axis=0)
    assert med[4] < 0.10 and med[5] < 0.10, med  # a_p, a_y
    assert med[0] < 0.10 and med[3] < 0.10, med


def test_paper_structure_with_given_damping(off_nominal):
    d = off_nominal[0]
    r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(0), fixed=d.true_model)
    err = np.abs(np.array(r.model) - np.array(d.true_model)) / np.abs(np.array(d.true_model))
    assert err[0] < 0.05 and err[3] < 0.05, err
    assert r.model.a_y == d.true_model.a_y


def test_same_seed_same_result(records):
    d = records[0]
    a = identify(d.u, d.y, d.ts, rng=np.random.default_rng(5), population_size=10, generations=5)
    b = identify(d.u, d.y, d.ts, rng=np.random.default_rng(5), population_size=10, generations=5)
    assert a.model == b.model and a.criterion == b.criterion


def test_polish_never_worsens(records):
    d = records[1]
    kw = {"rng": np.random.default_rng(2), "population_size": 10, "generations": 5}
    plain = identify(d.u, d.y, d.ts, **kw)
    kw["rng"] = np.random.default_rng(2)
    polished = identify(d.u, d.y, d.ts, polish=True, **kw)
    assert polished.polished and polished.criterion <= plain.criterion


def test_bounds_are_respected(records):
    d = records[2]
    r = identify(
        d.u, d.y, d.ts, rng=np.random.default_rng(0), generations=10, bounds={"k11": (3.0, 4.0)}
    )
    assert 3.0 <= r.model.k11 <= 4.0  # the truth (2.36) lies outside: the bound wins


def test_default_bounds_cover_weak_units():
    nominal = from_params(get_params())
    for name, (lo, hi) in DEFAULT_BOUNDS.items():
        v = getattr(nominal, name)
        if v > 0:
            assert lo <= v / 5 and v * 5 <= hi, name


def test_loop_keeps_state_and_never_loses_the_injected_model(records):
    d = records[3]
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(1))
    current = from_params(get_params())
    step = loop.step(d.u[:500], d.y[:500], current=current)
    assert step.nfev == 10 + 5 * 10 + 1  # initial population, 5 generations, the current model
    assert step.criterion <= step.current_criterion
    twin = IdentificationLoop.from_state(loop.get_state())
    a = loop.step(d.u[200:700], d.y[200:700], current=step.model)
    b = twin.step(d.u[200:700], d.y[200:700], current=step.model)
    assert a.model == b.model and a.criterion == b.criterion
    assert a.nfev == 5 * 10 + 1
    assert a.criterion <= a.current_criterion


def test_a_step_beats_per_generation_and_reports_its_own_history(records):
    d = records[4]
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(2))
    beat = np.zeros(1, dtype=np.int64)
    first = loop.step(d.u[:500], d.y[:500], heartbeat=beat)
    assert beat[0] == 6 and first.history is not None  # the initial population and 5 bred
    assert first.history.best.shape == (6,) and first.history.best[-1] == first.criterion
    second = loop.step(d.u[100:600], d.y[100:600], heartbeat=beat)
    assert beat[0] == 11 and second.history is not None
    assert second.history.best.shape == (5,) and second.history.best[-1] == second.criterion
    assert loop.ga.history.best.shape == (6,)  # the engine keeps one instance's generations


def _ask_tell_generations(ga, loop, args, generations, *, width, heartbeat=None):
    # The reference of GeneticAlgorithm.run_compiled: the engine's ask/tell cycle with the
    # criterion of the loop's kernels called from Python.
    columns, log, fixed, factor = args
    for _ in range(generations):
        x = np.array(ga.ask())
        ga.tell(_kernels._criterion_batch_factor(factor, _kernels._decode(x, columns, log, fixed)))
        if heartbeat is not None:
            heartbeat[0] += 1
    return ga.history


def test_the_compiled_instance_is_the_ask_tell_instance(monkeypatch):
    # Instances on sliding windows with the running model injected (and, in a window with a
    # push, segments left out): one compiled call per instance gives what the engine's
    # ask/tell cycle gives, models, criteria, engine state and heartbeat alike.
    d = closed_loop_data(rng=np.random.default_rng(6), noise_std=NOISE, duration=20.0)
    u = d.u.copy()
    u[1200:1250, 0] += 3.0  # a burst the running model does not explain
    beat = np.zeros(2, dtype=np.int64)
    loops = [IdentificationLoop(d.ts, rng=np.random.default_rng(5)) for _ in range(2)]
    current = [from_params(get_params())] * 2
    excluded = 0
    for k in range(8):
        w = slice(100 * k, 100 * k + 1000)
        steps = []
        for i, loop in enumerate(loops):
            if i == 1:
                monkeypatch.setattr(GeneticAlgorithm, "run_compiled", _ask_tell_generations)
            steps.append(loop.step(u[w], d.y[w], current=current[i], heartbeat=beat[i : i + 1]))
            monkeypatch.undo()
            current[i] = steps[-1].model
        assert steps[0]._replace(T_M=0.0, history=None) == steps[1]._replace(T_M=0.0, history=None)
        excluded += bool(steps[0].excluded)
        np.testing.assert_array_equal(steps[0].history.best, steps[1].history.best)
        sa, sb = (loop.ga.get_state() for loop in loops)
        for key in ("population", "fitness", "history_best", "history_mean"):
            np.testing.assert_array_equal(sa[key], sb[key])
        assert sa["rng"] == sb["rng"] and sa["nfev"] == sb["nfev"] and sa["nit"] == sb["nit"]
    assert beat[0] == beat[1] == 6 + 7 * 5
    assert excluded > 0  # the path with segments left out was taken


def test_identify_reports_every_generation_of_its_first_round(records):
    d = records[5]
    seen = []
    kw = {"population_size": 12, "generations": 8, "polish": False}
    r = identify(
        d.u,
        d.y,
        d.ts,
        rng=np.random.default_rng(0),
        callback=lambda g, f: seen.append((g, f)),
        **kw,
    )
    assert [g for g, _ in seen] == list(range(9))
    assert [f for _, f in seen] == list(r.history.best) and r.nfev == 12 + 8 * 11


def test_loop_tracks_another_unit_over_windows():
    d = closed_loop_data(
        get_params(K_pp=0.204 * 0.6, K_yy=0.072 * 0.5, B_p=0.8 * 0.7, B_y=0.318 * 1.5),
        rng=np.random.default_rng(9),
        noise_std=NOISE,
        duration=30.0,
    )
    nominal = from_params(get_params())
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(4), structure="extended")
    current = nominal
    for k in range(0, 2000, 50):
        s = loop.step(d.u[k : k + 1000], d.y[k : k + 1000], current=current)
        assert s.criterion <= s.current_criterion  # the running model is never lost
        current = s.model
    last = prepare_window(d.u[1950:2950], d.y[1950:2950], d.ts)
    v_nominal, v_loop, v_true = criterion_batch(last, np.array([nominal, current, d.true_model]))
    # 40 instances of 10 x 5 close much of the gap between the nominal model and the truth; the
    # parameters themselves wander along the ridge k11 / a_p = const of a short window (measured
    # in docs/identification.md), so the test judges the criterion.
    assert v_loop < v_nominal - 0.6 * (v_nominal - v_true), (v_nominal, v_loop, v_true)


def test_bad_arguments_are_config_errors(records):
    d = records[0]
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="structure"):
        identify(d.u, d.y, d.ts, rng=rng, structure="nonsense")
    with pytest.raises(ConfigError, match="bounds"):
        identify(d.u, d.y, d.ts, rng=rng, bounds={"k99": (0, 1)})
    with pytest.raises(ConfigError, match="low < high"):
        identify(d.u, d.y, d.ts, rng=rng, bounds={"k11": (2, 1)})
    with pytest.raises(ConfigError, match="population_size"):
        identify(d.u, d.y, d.ts, rng=rng, population_size=1)
    with pytest.raises(ConfigError, match="shape"):
        identify(d.u[:, :1], d.y, d.ts, rng=rng)
    with pytest.raises(ConfigError, match="immigrants"):
        IdentificationLoop(d.ts, rng=rng, immigrants=9)
    with pytest.raises(ConfigError):
        identify(d.u, d.y, d.ts, rng=rng, fixed=LinearModel(1, 0, 0, 1, -1.0, 1.0))


def test_uniform_sample_time():
    assert math.isclose(uniform_sample_time(np.arange(100) * 0.01), 0.01, rel_tol=1e-9)
    t = np.arange(100) * 0.01
    t[50:] += 0.005
    with pytest.raises(DataFileError, match="uniformly sampled"):
        uniform_sample_time(t)
