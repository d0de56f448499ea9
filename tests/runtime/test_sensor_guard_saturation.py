"""The ``saturated`` rule tells a failed motor from a marginal plant that still follows it.

A motor held within 1 V of its amplifier limit for 5 s latches a fault unless its axis
approached the set point by ``progress_min`` (1 deg) over those 5 s or ends them within 1 deg
of it (docs/safety.md). Checked on readings fed to the guard, on the simulated helicopter in
closed loop (marginal units that need 23.4 to 24.3 V to hover, a dead yaw motor behind
``FaultyIO``) and through the compiled chunks against the per-sample path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.clock import SimClock
from evoctl.control.pid import DecoupledGains, DecoupledPID, PIDGains
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.io.faulty import FaultyIO
from evoctl.io.simulated import SimulatedIO
from evoctl.plants.heli2dof import Heli2DOF, get_params, hover_voltages
from evoctl.plants.sensors import SensorConfig
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.scenario import FaultEvent
from evoctl.runtime.sensor_guard import CommandSlewLimiter, SensorGuard, motor_coupling

TS = 0.01
# pitch motor at its limit; the yaw voltage balances its torque on yaw (the yaw at rest)
SAT = np.array([24.0, -24.0 * motor_coupling(get_params())[1]])
REF = np.array([0.0, 0.0])
COUNT = 2 * math.pi / 4096  # one pitch encoder count (rad)
# A PID whose derivative does not knock a saturated output out of the 1 V band: the motor sits
# at its limit for as long as the plant needs it there.
GAINS = DecoupledGains(PIDGains(20.0, 0.4, 0.1), FALLBACK_GAINS.yaw)


def _feed(pitch, u=SAT, ref=REF):
    """Feed pitch readings (rad) with yaw at rest, the first one under 0 V (the armed plant),
    then under ``u``; return the reading after the first that latched (1-based), or None."""
    g = SensorGuard(TS)
    assert g.check([float(pitch[0]), 0.0, 0.0, 0.0], np.zeros(2), ref) is None
    for k, p in enumerate(pitch[1:]):
        if g.check([float(p), 0.0, 0.0, 0.0], u, ref) is not None:
            assert g.latched is not None and g.latched["rule"] == "saturated"
            return k + 1
    return None


def _jitter(n, seed=0):
    return COUNT * np.random.default_rng(seed).integers(-1, 2, size=n)


def test_an_axis_that_does_not_move_latches_after_5_s():
    pitch = math.radians(-5.0) + _jitter(3000)
    assert _feed(pitch) == 500


def test_an_axis_moving_away_from_its_set_point_latches_after_5_s():
    pitch = math.radians(-5.0) - math.radians(2.0) * TS * np.arange(3000) + _jitter(3000)
    assert _feed(pitch) == 500


@pytest.mark.parametrize("rate_deg_s", [0.3, 0.9, 5.0])
def test_an_axis_creeping_towards_its_set_point_does_not_latch(rate_deg_s):
    n = 2000
    pitch = np.minimum(math.radians(-8.0) + math.radians(rate_deg_s) * TS * np.arange(n), 0.0)
    assert _feed(pitch + _jitter(n)) is None


def test_an_axis_held_at_its_set_point_by_a_saturated_motor_does_not_latch():
    # a unit that needs 23.9 V to hover sits inside the 1 V band at its set point
    assert _feed(math.radians(0.5) + _jitter(3000)) is None


def test_an_approach_that_stalls_latches_one_window_later():
    ramp = math.radians(-8.0) + math.radians(1.0) * TS * np.arange(300)  # 3 deg in 3 s
    pitch = np.concatenate([ramp, np.full(2000, ramp[-1])]) + _jitter(2300)
    # the first window saw 3 deg of approach and its last sample opens the second, which sees none
    assert _feed(pitch) == 500 + 499


def test_an_approach_too_slow_to_matter_latches():
    pitch = math.radians(-8.0) + math.radians(0.15) * TS * np.arange(1000)  # 0.75 deg in 5 s
    assert _feed(pitch) == 500


def test_without_set_points_every_saturated_sample_counts():
    g = SensorGuard(TS)
    pitch = math.radians(-8.0) + math.radians(5.0) * TS * np.arange(600)
    reasons = [g.check([float(p), 0.0, 0.0, 0.0], SAT) for p in pitch]
    assert reasons[498] is None and reasons[499] is not None and "saturated" in reasons[499]


def _fly(k_pp_scale=1.0, n=3000, faults=(), seed=0):
    """Take off from the lower stop to pitch 0 on a unit with K_pp scaled; return rows, loop."""
    p = get_params()
    p = p._replace(K_pp=p.K_pp * k_pp_scale)
    plant = Heli2DOF(
        p,
        sensors=SensorConfig(noise_std=(math.radians(0.01),) * 2),
        rng=np.random.default_rng(seed),
    )
    clock = SimClock()
    io = SimulatedIO(plant, clock, ts=TS)
    if faults:
        io = FaultyIO(io, faults, clock, seed=seed)
    rows = []
    loop = ControlLoop(
        io,
        DecoupledPID(GAINS, TS),
        clock,
        Ts=TS,
        guard=SensorGuard(TS),
        slew=CommandSlewLimiter(),
        hook=lambda r: rows.append(r.copy()),
    )
    loop.start()
    loop.run(n)
    loop.stop()
    return np.array(rows), loop, hover_voltages(p).v_pitch


def _longest_saturated(v, limit):
    best = run = 0
    for x in np.abs(v) >= limit - 1.0:
        run = run + 1 if x else 0
        best = max(best, run)
    return best


@pytest.mark.parametrize("scale", [0.53, 0.54])
def test_a_marginal_unit_climbing_at_full_voltage_is_not_cut_off(scale):
    rows, loop, hover = _fly(scale)
    assert 23.0 < hover < 24.0  # inside the band even at its set point
    assert _longest_saturated(rows[:, 1], 24.0) > 1000  # a 5 s time rule would have cut it
    assert not loop.faulted, loop.fault_reason
    assert abs(np.degrees(rows[-100:, 3]).mean()) < 0.5  # it reached its set point


def test_a_unit_that_cannot_reach_its_set_point_latches():
    rows, loop, hover = _fly(0.52)
    assert hover > 24.0  # it settles about 10 deg below the set point at 24 V
    assert loop.faulted and "pitch_motor failed rule saturated" in loop.fault_reason


@pytest.mark.parametrize(
    "fault",
    [
        FaultEvent(2.0, "yaw_motor", "stuck", 20.0, 0.0),  # dead amplifier
        FaultEvent(2.0, "yaw_motor", "loss", 20.0, 0.0),  # disconnected motor
    ],
)
def test_a_dead_yaw_motor_still_latches_five_seconds_into_saturation(fault):
    rows, loop, _ = _fly(1.0, n=2000, faults=(fault,))
    assert loop.faulted and "yaw_motor failed rule saturated" in loop.fault_reason
    onset = int(np.argmax(np.abs(rows[:, 2]) >= 14.0))  # first saturated yaw command
    assert onset * TS > 2.0
    assert onset + 500 <= loop.steps <= onset + 510  # 5 s after the first saturated command


def test_a_pitch_motor_at_half_thrust_latches():
    fault = FaultEvent(2.0, "pitch_motor", "loss", 20.0, 0.5)  # 25 V needed to hover
    _, loop, _ = _fly(1.0, n=3000, faults=(fault,))
    assert loop.faulted and "pitch_motor failed rule" in loop.fault_reason


@pytest.mark.parametrize(("scale", "chunk"), [(0.53, 37), (0.52, 53)])
def test_chunks_apply_the_rule_as_the_steps_do(scale, chunk):
    from evoctl.runtime.fastpath import ChunkRunner

    n = 2500
    refs = np.zeros((n, 2))
    per_sample, loop_a, _ = _fly(scale, n=n)
    p = get_params()
    plant = Heli2DOF(
        p._replace(K_pp=p.K_pp * scale),
        sensors=SensorConfig(noise_std=(math.radians(0.01),) * 2),
        rng=np.random.default_rng(0),
    )
    clock = SimClock()
    io = SimulatedIO(plant, clock, ts=TS)
    pid = DecoupledPID(GAINS, TS)
    loop = ControlLoop(io, pid, clock, Ts=TS, guard=SensorGuard(TS), slew=CommandSlewLimiter())
    loop.start()
    runner = ChunkRunner(loop, io, pid, refs)
    got = []
    chunked = 0
    while loop.steps < n and not loop.faulted:
        rows = runner.compute(chunk) if runner.ready() else np.empty((0, 0))
        if rows.shape[0] == 0:
            if not loop.step():
                break
            got.append(loop.row.copy())
            continue
        got.extend(rows.copy())
        chunked += rows.shape[0]
        runner.commit()
    assert chunked > n / 2  # most samples went through the kernel
    assert np.array_equal(np.array(got), per_sample)
    assert loop.fault_reason == loop_a.fault_reason
    assert repr(loop.guard.stats()) == repr(loop_a.guard.stats())
    assert repr(loop.guard.state.tolist()) == repr(loop_a.guard.state.tolist())
