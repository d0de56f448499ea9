"""The compiled rules of one sample against plain-Python oracles (tests/oracles.py).

The sensor guard, the slew limit and the loop's command guard are written once, as kernels
(:mod:`evoctl.runtime._sample_kernels`) that the objects and the fast mode's chunks call; these
tests hold them to the rules as the module docs state them, on sequences chosen to reach every
rule: glitches, non-finite readings, frozen readings under a moving voltage, saturated motors,
the stops.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.runtime._sample_kernels import command
from evoctl.runtime.sensor_guard import CommandSlewLimiter, GuardConfig, SensorGuard
from tests.oracles import SensorGuardOracle, command_oracle, slew_apply_oracle

# Short windows, so that every rule can latch within a few dozen samples.
CONFIG = GuardConfig(
    persist_time=0.04, stuck_time=0.05, saturation_time=0.12, stop_time=0.05, density_limit=50
)
_KINDS = ("move",) * 6 + ("same",) * 3 + ("top", "bottom", "jump", "nan", "far", "fast") * 2
_KINDS += ("flicker",) * 2  # a glitch every other sample: the error density
_VOLTS = (0.0, 3.0, 12.0, 23.2, 24.0, -24.0, -14.5, 15.0)


@st.composite
def _samples(draw):
    """Stretches of 1-20 samples, each with one kind of reading on one or both axes, one pair
    of held voltages and one set point (or none)."""
    out = []
    for _ in range(draw(st.integers(1, 12))):
        kind = draw(st.sampled_from(_KINDS))
        axes = draw(st.sampled_from(((0,), (1,), (0, 1))))
        kinds = tuple(kind if a in axes else "move" for a in (0, 1))
        u = (draw(st.sampled_from(_VOLTS)), draw(st.sampled_from(_VOLTS)))
        if kind == "bottom" and draw(st.booleans()):
            u = (24.0, u[1])  # full thrust on the lower stop
        wobble = draw(st.booleans())  # the voltage moves under the stretch (the stuck rule)
        ref = draw(st.sampled_from((None, (0.0, 0.0), (0.3, -0.5))))
        step = draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.05, 0.05))
        for k in range(draw(st.integers(1, 20))):
            v = (u[0] - (k % 2) if wobble else u[0], u[1])
            now = tuple(("jump" if k % 2 else "move") if c == "flicker" else c for c in kinds)
            out.append((now, step, v, ref))
    return out


def _reading(kind, last, step, axis):
    angle, rate = last
    if kind == "move":
        return angle + step, step / 0.01
    if kind == "same":
        return angle, rate
    if kind == "jump":
        return angle + 2 * math.pi, rate
    if kind == "nan":
        return math.nan, rate
    if kind == "far":
        return 1e6, 0.0
    if kind == "fast":
        return angle, 50.0
    # towards a stop (+-0.70 rad) at 0.2 rad a sample, within the rate rule, then resting
    stop = 0.70 if kind == "top" else -0.70
    if axis == 1:
        return angle, 0.0
    return angle + max(-0.2, min(0.2, stop - angle)), 0.0


@settings(max_examples=300, deadline=None)
@given(_samples(), st.booleans())
def test_the_guard_kernel_follows_the_rules(samples, as_list):
    guard = SensorGuard(0.01, CONFIG)
    oracle = SensorGuardOracle(0.01, CONFIG)
    last = [(0.0, 0.0), (0.0, 0.0)]
    for kinds, step, u, ref in samples:
        raw = [_reading(kinds[a], last[a], step[a], a) for a in (0, 1)]
        meas = [raw[0][0], raw[1][0], raw[0][1], raw[1][1]]
        expected_meas = list(meas)
        expected = oracle.check(expected_meas, u, ref)
        given_meas = list(meas) if as_list else np.array(meas)
        got = guard.check(given_meas, np.array(u), None if ref is None else np.array(ref))
        assert got == expected
        assert repr(guard.state.tolist()) == repr(oracle.state())
        if got is not None:
            assert guard.latched is not None and guard.latched["detail"] in got
            assert guard.check(list(meas), np.array(u)) == got  # latched for good
            return
        assert repr([float(v) for v in given_meas]) == repr(expected_meas)  # bridged alike
        last = [(expected_meas[a], expected_meas[a + 2]) for a in (0, 1)]
    assert guard.samples == oracle.samples


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.booleans()), min_size=1, max_size=40
    ),
    st.floats(0.1, 30.0),
    st.floats(0.1, 30.0),
)
def test_the_slew_kernel_follows_the_rule(commands, m0, m1):
    lim = CommandSlewLimiter((m0, m1))
    last = [0.0, 0.0]
    largest = [0.0, 0.0]
    limited = 0
    for c0, c1, exempt in commands:
        u = np.array([c0, c1])
        lim.apply(u, exempt)
        want, hit, steps = slew_apply_oracle(last, (m0, m1), [c0, c1], exempt)
        assert u.tolist() == want
        limited += hit
        for i, a in enumerate(steps):
            largest[i] = max(largest[i], a)
        last = want
    assert lim.limited == limited
    assert lim.largest_step == largest
    assert lim.stats()["largest_step_v"] == largest


_OUT = st.one_of(st.floats(-30, 30), st.sampled_from((math.nan, math.inf, -math.inf, 24.0, -15.0)))


@settings(max_examples=300, deadline=None)
@given(_OUT, _OUT, st.booleans(), st.integers(0, 1000), st.floats(0.0, 3.0))
def test_the_command_kernel_follows_the_loop_rule(o0, o1, excite, k, scale):
    lim = np.array([24.0, 15.0])
    exc = np.random.default_rng(k).normal(0.0, 2.0, size=(7, 2)) if excite else np.zeros((0, 2))
    last_good = np.array([1.5, -2.5])
    u = np.zeros(2)
    row = exc[k % 7].tolist() if excite else None
    want, accepted = command_oracle((o0, o1), lim.tolist(), last_good.tolist(), row, scale)
    assert command(u, o0, o1, lim, last_good, exc, k, scale) == accepted
    assert u.tolist() == want
    assert last_good.tolist() == (want if accepted else [1.5, -2.5])
