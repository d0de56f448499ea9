"""The supervisor's per-sample rules: the compiled rules against their oracle, and
``Supervisor.on_rows`` and ``on_block`` deciding exactly as ``on_sample`` called row by row.

Random row streams (small and large errors, set-point steps, non-finite readings, pitches near
the stops), random block lengths, random thresholds short enough that every rule fires, and the
schedule and model confirmation changed between blocks as the learner would (the operator's
commands too, for the rules). The compiled rules must decide as the plain-Python oracle
(``tests/oracles.py``) with the same numbers; both supervisor calls must make the same decisions
at the same rows and leave every state machine in the same state.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.models import LinearModel
from evoctl.runtime.supervision import rules
from evoctl.runtime.supervisor import Supervisor, SupervisorConfig
from tests.oracles import SupervisorRulesOracle

_MODEL = LinearModel(1.0, 0.1, 0.2, 1.5, 1.0, 1.0)
_GAINS = DecoupledGains(PIDGains(10.0, 2.0, 3.0), PIDGains(8.0, 1.0, 4.0))


def _stream(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """Rows ``t, pitch, yaw, pitch_ref, yaw_ref``: errors of ``scale`` rad with bursts."""
    dt = rng.choice([0.0, 0.001, 0.01, 0.01, 0.01, 0.05], size=n)
    t = np.cumsum(dt)
    refs = np.zeros((n, 2))
    level = np.zeros(2)
    for i in range(n):
        if rng.random() < 0.01:
            level = rng.normal(0.0, 0.1, 2)
        refs[i] = level
    err = rng.normal(0.0, scale, (n, 2))
    burst = rng.random(n) < rng.choice([0.0, 0.001, 0.02])
    err[burst] *= rng.uniform(5, 200)
    meas = refs - err
    odd = rng.random(n)
    meas[odd < 0.003, 0] = np.nan
    meas[(odd > 0.003) & (odd < 0.005), 1] = np.inf
    stops = rng.random(n) < 0.005
    meas[stops, 0] = rng.choice([-1.0, 1.0], size=int(stops.sum())) * 0.69
    return np.column_stack([t, meas, refs])


def _config(data: st.DataObject) -> SupervisorConfig:
    f = data.draw(st.floats(0.05, 2.0))
    return SupervisorConfig(
        metric_window_s=data.draw(st.sampled_from([0.05, 0.2, 2.0])),
        hold_s=data.draw(st.sampled_from([0.0, 0.1, 1.0])) * f,
        release_s=data.draw(st.sampled_from([0.0, 0.05, 0.5])),
        min_evolve_s=data.draw(st.sampled_from([0.0, 0.3, 10.0])),
        retune_interval_s=data.draw(st.sampled_from([0.0, 0.2, 5.0])),
        reference_grace_s=data.draw(st.sampled_from([0.0, 0.1, 3.0])),
        min_dwell_s=0.0,
        release_fraction=data.draw(st.sampled_from([0.3, 1.0])),
    )


def _state(sup: Supervisor) -> str:
    r = sup._rules
    state = r.state.tolist()
    state[rules.HEAD] = None  # where the ring starts in its storage; the samples follow
    out = {
        "rules": state,
        "window": r.window(),
        "schedule": dict(vars(sup._schedule)),
        "confirmed": sup._models.confirmed,
    }
    return repr(out)


def _decisions(ds):
    return [d.as_dict() for d in ds]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.sampled_from([1e-4, 0.005, 0.02, 0.1, 0.5]),
    data=st.data(),
)
def test_rows_decide_as_samples_one_by_one(seed, scale, data):
    config = _config(data)
    rng = np.random.default_rng(seed)
    rows = _stream(rng, 1500, scale)
    one = Supervisor(config, model=_MODEL, gains=_GAINS)
    many = Supervisor(config, model=_MODEL, gains=_GAINS)
    pieces = Supervisor(config, model=_MODEL, gains=_GAINS)  # on_block, as the fast path
    by_row: list[tuple[int, list]] = []
    by_block: list[tuple[int, list]] = []
    by_piece: list[tuple[int, list]] = []
    i = 0
    while i < rows.shape[0]:
        block = rows[i : i + int(rng.integers(1, 200))]
        for j, (t, p, y, pr, yr) in enumerate(block.tolist()):
            d = one.on_sample(t, pr - p, yr - y, p, pitch_ref=pr, yaw_ref=yr)
            if d:
                by_row.append((i + j, _decisions(d)))
        j = 0
        while j < block.shape[0]:
            b = block[j:]
            n, d = many.on_rows(b[:, 0], b[:, 1], b[:, 2], b[:, 3], b[:, 4])
            assert 1 <= n <= b.shape[0]
            assert bool(d) == (n < b.shape[0] or bool(d))
            if d:
                by_block.append((i + j + n - 1, _decisions(d)))
            j += n
        # the block given once, taken in pieces ending at random rows (the learner's chances)
        times = np.ascontiguousarray(block[:, 0])
        cols = np.ascontiguousarray(block[:, 1:].T)
        j = 0
        while j < block.shape[0]:
            stop = min(block.shape[0], j + int(rng.integers(1, 40)))
            end, d = pieces.on_block(times, cols, j, stop)
            assert j < end <= stop and (end == stop or d)
            if d:
                by_piece.append((i + end - 1, _decisions(d)))
            j = end
        i += block.shape[0]
        assert _state(one) == _state(many) == _state(pieces)
        # the learner's side between blocks: instances start, models are rated
        t = float(block[-1, 0])
        if rng.random() < 0.3:
            want = one.wants_instance(t)
            assert want == many.wants_instance(t) == pieces.wants_instance(t)
        if rng.random() < 0.3:  # the instance's tuning was reviewed
            done = one._schedule.tuning_done()
            assert done == many._schedule.tuning_done() == pieces._schedule.tuning_done()
        if rng.random() < 0.2:
            confirmed = bool(rng.random() < 0.8)
            one._models.confirmed = many._models.confirmed = confirmed
            pieces._models.confirmed = confirmed
    assert by_row == by_block == by_piece
    assert _state(one) == _state(many) == _state(pieces)


def test_a_quiet_stream_runs_in_one_call_and_a_breach_stops_at_its_row():
    sup = Supervisor(SupervisorConfig(), model=_MODEL, gains=_GAINS)
    n = 500
    t = np.arange(n) * 0.01
    zero = np.zeros(n)
    pitch = np.full(n, 0.001)
    first, d = sup.on_rows(t[:1], pitch[:1], zero[:1], zero[:1], zero[:1])
    assert first == 1 and [x.kind.value for x in d] == ["retune"]
    pitch[300] = math.radians(20.0)  # beyond the 15 deg envelope
    taken, d = sup.on_rows(t[1:], pitch[1:], zero[1:], zero[1:], zero[1:])
    assert taken == 300 and d[0].kind.value == "fallback_engaged"
    assert sup.fallback_active


def _numbers(r: rules.RowRules, outcome: int, nums: dict) -> tuple[dict, dict]:
    """The numbers the outcome is worded with, from the compiled rules and from the oracle."""
    v = r.state.tolist()
    got = {"ep": v[rules.OUT_EP], "ey": v[rules.OUT_EY], "pitch": v[rules.OUT_PITCH]}
    want = {k: nums[k] for k in got}
    if outcome & rules.Outcome.ENGAGED:
        got.update(lim_p=v[rules.OUT_LIM_P], lim_y=v[rules.OUT_LIM_Y])
        want.update(lim_p=nums["lim_p"], lim_y=nums["lim_y"])
    if outcome & (rules.Outcome.HALTED | rules.Outcome.RETUNE) and not (
        outcome & rules.Outcome.ENGAGED
    ):
        got.update(rms=(v[rules.OUT_RMS0], v[rules.OUT_RMS1]))
        got.update(thr=(v[rules.OUT_THR0], v[rules.OUT_THR1]))
        want.update(rms=nums["rms"], thr=nums["thr"])
    return got, want


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.sampled_from([1e-4, 0.005, 0.02, 0.1, 0.5]),
    data=st.data(),
)
def test_compiled_rules_decide_as_the_oracle(seed, scale, data):
    config = _config(data)
    rng = np.random.default_rng(seed)
    rows = _stream(rng, 1500, scale).tolist()
    r = rules.RowRules(config, capacity=4)  # small: the ring grows on the way
    oracle = SupervisorRulesOracle(config)
    i = 0
    while i < len(rows):
        block = rows[i : i + int(rng.integers(1, 200))]
        with_refs = bool(rng.random() < 0.8)
        outstanding, confirmed = bool(rng.random() < 0.3), bool(rng.random() < 0.7)
        r.state[rules.OUTSTANDING] = float(outstanding)
        r.state[rules.CONFIRMED] = float(confirmed)
        oracle.outstanding, oracle.confirmed = outstanding, confirmed
        for t, p, y, pr, yr in block:
            refs = (pr, yr) if with_refs else None
            got = r.apply(t, pr - p, yr - y, p, refs)
            want, nums = oracle.apply(t, pr - p, yr - y, p, refs)
            assert got == want, (i, t)
            numbers = _numbers(r, got, nums)
            assert repr(numbers[0]) == repr(numbers[1])  # NaN pitches too
        assert rules.rms_deg(r.state) == oracle.rms_deg()
        assert r.window() == oracle.window
        i += len(block)
        # the operator, now and then
        u = rng.random()
        st_ = r.state
        if u < 0.05 and not oracle.active:
            rules.engage(st_, True)
            oracle.engage(True)
        elif u < 0.1 and oracle.active:
            rules.release(st_)
            oracle.release()
        elif u < 0.15 and oracle.evolving and not oracle.active:
            rules.halt(st_)
            oracle.halt()
        elif u < 0.2 and not oracle.evolving:
            rules.resume(st_, block[-1][0])
            oracle.resume(block[-1][0])
        assert (r.flag(rules.EVOLVING), r.flag(rules.ACTIVE)) == (oracle.evolving, oracle.active)
