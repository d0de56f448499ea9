"""Unit tests of the sensor guard's rules, its bridging and latch, and the slew limiter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.clock import SimClock
from evoctl.control.pid import DecoupledPID
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.sensor_guard import (
    DEFAULT_SLEW,
    CommandSlewLimiter,
    GuardConfig,
    SensorGuard,
)
from tests.runtime.fakes import FakeIO

TS = 0.01
HOVER = np.array([12.5, -3.8])


def _feed(guard, readings, u=HOVER):
    """Feed (pitch, yaw) readings with zero rates; return the bridged readings and the reason."""
    out = []
    for p, y in readings:
        m = [p, y, 0.0, 0.0]
        reason = guard.check(m, u)
        if reason is not None:
            return out, reason
        out.append((m[0], m[1]))
    return out, None


def _smooth(n, start=0.0, step=1e-3):
    return [(start + k * step, -k * step) for k in range(n)]


def test_a_plausible_trajectory_passes_untouched():
    g = SensorGuard(TS)
    readings = _smooth(300)
    out, reason = _feed(g, readings)
    assert reason is None and out == readings and g.bridged == 0


@pytest.mark.parametrize(
    ("sensor", "value", "rule"),
    [
        ("pitch_sensor", math.nan, "finite"),
        ("pitch_sensor", math.inf, "finite"),
        ("pitch_sensor", math.radians(46.0), "range"),  # beyond the stop + 5 deg margin
        ("pitch_sensor", math.radians(-46.0), "range"),
        ("pitch_sensor", 0.3, "rate"),  # 0.3 rad in one sample: 30 rad/s
        ("yaw_sensor", 2 * math.pi, "rate"),  # one 2 pi jump of the yaw encoder
        ("yaw_sensor", 400.0, "range"),  # yaw beyond 50 turns
    ],
)
def test_one_bad_sample_is_bridged_with_the_last_good_value_and_counted(sensor, value, rule):
    g = SensorGuard(TS)
    before = _smooth(20)
    on_time = _smooth(23)[20:]
    i = 0 if sensor == "pitch_sensor" else 1
    bad = list(on_time[0])
    bad[i] = value
    out, reason = _feed(g, [*before, tuple(bad), *on_time[1:]])
    assert reason is None
    assert out[20][i] == before[-1][i]  # held over
    assert out[20][1 - i] == on_time[0][1 - i]  # the other channel is untouched
    assert out[21:] == on_time[1:]  # and back to the measurement
    assert g.stats()["counts"][sensor][rule] == 1 and g.bridged == 1


def test_the_rate_allowance_grows_with_the_samples_held():
    # after two held samples a reading 0.5 rad away is still too far (3 * 0.2 + 0.01 = 0.61
    # would pass); 0.65 rad is not
    g = SensorGuard(TS)
    _feed(g, _smooth(5))
    _, reason = _feed(g, [(math.nan, 0.0), (math.nan, 0.0), (0.55, 0.0)])
    assert reason is None and g.bridged == 2
    g = SensorGuard(TS)
    _feed(g, _smooth(5))
    _feed(g, [(math.nan, 0.0), (math.nan, 0.0), (0.65, 0.0)])
    assert g.bridged == 3


def test_a_persistent_fault_latches_after_the_documented_number_of_samples():
    g = SensorGuard(TS)
    assert g.persist == 5  # 0.05 s at 100 Hz
    _feed(g, _smooth(10))
    out, reason = _feed(g, [(math.nan, 0.0)] * 10)
    assert len(out) == 4 and reason is not None
    assert "pitch_sensor" in reason and "finite" in reason
    assert g.latched["sensor"] == "pitch_sensor" and g.latched["rule"] == "finite"
    # latched for good: even good data keep the reason
    assert g.check([0.0, 0.0, 0.0, 0.0], HOVER) == reason


def test_the_persistence_is_a_time_so_1_khz_waits_as_long():
    assert SensorGuard(0.001).persist == 50 and SensorGuard(0.1).persist == 2


def test_intermittent_faults_latch_by_error_density():
    g = SensorGuard(TS)
    _feed(g, _smooth(5))
    seq = [(math.nan, 0.0) if k % 2 == 0 else (0.004, 0.0) for k in range(40)]
    out, reason = _feed(g, seq)
    assert reason is not None and "density" in reason
    assert len(out) == 20  # +10 per bad, -1 per good: 100 at the 11th bad sample


def test_rare_glitches_never_latch():
    g = SensorGuard(TS)
    seq = []
    for k in range(2000):
        seq.append((math.nan, 0.0) if k % 12 == 5 else (1e-4 * k % 0.1, 0.0))
    _, reason = _feed(g, seq)
    assert reason is None and g.bridged == sum(1 for k in range(2000) if k % 12 == 5)


def test_a_bad_first_sample_latches_at_once():
    g = SensorGuard(TS)
    _, reason = _feed(g, [(math.nan, 0.0)])
    assert reason is not None and "before any good sample" in reason


def test_stuck_needs_an_unchanged_reading_under_a_moving_voltage():
    g = SensorGuard(TS)
    _feed(g, _smooth(3))
    still = [(0.5, 0.1)] * 200
    assert _feed(g, still, u=HOVER)[1] is None  # constant voltage: a still plant, no fault
    g = SensorGuard(TS)
    _feed(g, _smooth(3))
    reason = None
    for k in range(200):
        m = [0.5, 0.1 + 1e-3 * k, 0.0, 0.0]
        reason = g.check(m, np.array([12.5 + (k >= 1), -3.8]))  # a 1 V step at k = 1
        if reason:
            break
    assert reason is not None and "pitch_sensor" in reason and "stuck" in reason
    # 0.5 s after the drive had moved by 0.5 V unanswered: the identical run starts at k = 1,
    # where the low-passed drive (20 ms) holds 0.39 V of the step; it is 0.53 V above that at
    # k = 5, and 50 samples later the rule latches
    assert k == g.stuck_n + 4 == 54


def test_a_voltage_flicker_too_fast_to_move_the_axis_is_not_stuck():
    """+-0.5 V alternating every sample moves the pitch by about 3e-5 rad, 2 % of a count."""
    g = SensorGuard(TS)
    _feed(g, _smooth(3))
    reasons = [g.check([0.5, 0.1 + 1e-3 * k, 0.0, 0.0], np.array([12.5 + (k % 2), -3.8]))
               for k in range(300)]  # fmt: skip
    assert not any(reasons)


def test_the_other_motors_coupling_is_not_a_drive():
    """Yaw voltage that cancels the pitch motor's torque on yaw does not accelerate the yaw."""
    g = SensorGuard(TS)
    _feed(g, _smooth(3))
    k_yp = g.config.stuck_coupling[1]
    reasons = []
    for k in range(300):
        vp = 12.5 + 3.0 * math.sin(2 * math.pi * k / 100)  # the pitch motor swings +-3 V
        u = np.array([vp, -3.8 - k_yp * (vp - 12.5)])  # the yaw motor cancels its torque
        reasons.append(g.check([0.1 + 1e-3 * k, 0.5, 0.0, 0.0], u))
    assert not any(reasons)
    g = SensorGuard(TS, GuardConfig(stuck_coupling=(0.0, 0.0)))  # the voltage alone latches
    _feed(g, _smooth(3))
    for k in range(300):
        vp = 12.5 + 3.0 * math.sin(2 * math.pi * k / 100)
        reason = g.check([0.1 + 1e-3 * k, 0.5, 0.0, 0.0], np.array([vp, -3.8 - k_yp * (vp - 12.5)]))
        if reason:
            break
    assert reason is not None and "yaw_sensor" in reason and "stuck" in reason


def test_a_reading_still_at_rest_is_not_stuck_when_the_motor_starts():
    """After an emergency stop the helicopter rests; the first samples after the re-arm move it."""
    g = SensorGuard(TS)
    _feed(g, _smooth(3), u=(0.0, 0.0))
    assert _feed(g, [(0.5, 0.1)] * 300, u=(0.0, 0.0))[1] is None  # 3 s at rest, 0 V
    reason = None
    for _ in range(g.stuck_n - 1):  # the voltage jumps; the reading may lag a few samples
        reason = g.check([0.5, 0.1, 0.0, 0.0], np.array([12.0, -3.8]))
    assert reason is None


def test_a_pitch_resting_on_the_lower_stop_is_not_stuck():
    g = SensorGuard(TS)
    rest = math.radians(-40.5)
    reason = None
    for k in range(200):
        reason = g.check([rest, 1e-3 * k, 0.0, 0.0], np.array([5.0 * (k % 2), 0.0]))
    assert reason is None


def test_actuator_rules_name_the_motor():
    g = SensorGuard(TS)
    up = math.radians(40.2)
    reasons = [g.check([up, 0.0, 0.0, 0.0], HOVER) for _ in range(60)]
    assert "pitch_motor" in reasons[-1] and "upper_stop" in reasons[-1]
    g = SensorGuard(TS)
    low = math.radians(-40.4)
    reasons = [g.check([low, 0.0, 0.0, 0.0], np.array([24.0, 0.0])) for _ in range(60)]
    assert "pitch_motor" in reasons[-1] and "lower_stop" in reasons[-1]
    g = SensorGuard(TS)
    reasons = [g.check([0.0, 1e-3 * k, 0.0, 0.0], np.array([12.0, -15.0])) for k in range(600)]
    assert reasons[498] is None and "yaw_motor" in reasons[499] and "saturated" in reasons[499]


def test_bad_thresholds_are_refused():
    with pytest.raises(ConfigError, match="max_rate"):
        GuardConfig(max_rate=0.0)
    with pytest.raises(ConfigError, match="density_limit"):
        GuardConfig(density_limit=0)
    with pytest.raises(ConfigError, match="Ts"):
        SensorGuard(math.nan)
    with pytest.raises(ConfigError, match="pitch"):
        CommandSlewLimiter((0.0, 1.0))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=1, max_size=50), st.booleans())
def test_the_slew_limit_bounds_every_step(commands, exempt_first):
    lim = CommandSlewLimiter((2.0, 1.0))
    last = np.zeros(2)
    for k, c in enumerate(commands):
        u = np.array([c, -c])
        exempt = exempt_first and k == 0
        lim.apply(u, exempt)
        if not exempt:
            for i, m in ((0, 2.0), (1, 1.0)):  # at most m per sample beyond the way to 0 V
                lo, hi = min(last[i] - m, 0.0), max(last[i] + m, 0.0)
                assert lo - 1e-12 <= u[i] <= hi + 1e-12
                if lo < [c, -c][i] < hi:
                    assert u[i] == [c, -c][i]  # within reach: unchanged
        else:
            assert u[0] == c
        last = u.copy()


def test_the_default_slew_limit_is_half_the_amplifier_range_per_sample():
    assert DEFAULT_SLEW == (12.0, 7.5)
    lim = CommandSlewLimiter()
    u = np.array([-24.0, 0.0])
    lim.apply(np.array([12.0, 7.5]))
    lim.apply(u)
    assert u[0] == pytest.approx(0.0) and lim.limited == 1  # down to 0 V at once, no further
    u = np.array([-24.0, 0.0])
    lim.apply(u)
    assert u[0] == pytest.approx(-12.0) and lim.limited == 2
    u = np.array([0.0, 0.0])
    lim.apply(u)  # cutting the power is never limited
    assert u[0] == 0.0 and lim.limited == 2


def test_in_the_loop_a_2pi_glitch_gives_no_voltage_kick_and_nan_latches():
    """The issue's two cases through the real loop and PID: no -24/+24 V, a latched NaN."""

    def fly(nan_at=None, glitch_at=None, guard=True):
        clock = SimClock()
        io = FakeIO(clock, nan_at=nan_at)
        io.y[:] = 0.0
        if glitch_at is not None:  # one 2 pi jump on the pitch encoder
            read = io.read

            def glitchy():
                s = read()
                return s._replace(pitch=s.pitch + 2 * math.pi) if io.reads == glitch_at else s

            io.read = glitchy
        loop = ControlLoop(
            io,
            DecoupledPID(FALLBACK_GAINS, TS),
            clock,
            Ts=TS,
            guard=SensorGuard(TS) if guard else None,
            slew=CommandSlewLimiter() if guard else None,
        )
        loop.run(60)
        return np.array(io.writes), loop

    plain, _ = fly(glitch_at=30, guard=False)
    assert np.min(plain[:, 0]) <= -23.9  # the unguarded loop kicks full scale
    guarded, loop = fly(glitch_at=30)
    clean, _ = fly()
    assert not loop.faulted
    assert np.max(np.abs(guarded - clean)) < 0.5  # the glitch did not reach the motors
    writes, loop = fly(nan_at=set(range(20, 60)))
    assert loop.faulted and "pitch_sensor" in loop.fault_reason
    assert np.all(writes[-1] == 0.0) and len(writes) < 30  # 0 V, stopped


def test_faster_loops_get_a_slew_limit_that_never_binds():
    from evoctl.runtime.sensor_guard import default_slew

    assert default_slew(0.01) == DEFAULT_SLEW and default_slew(0.02) == DEFAULT_SLEW
    assert default_slew(0.001) == (48.0, 30.0)
