"""SimulatedIO: zero-order hold, whole periods on the clock, scenario hooks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.clock import SimClock
from evoctl.errors import ConfigError
from evoctl.io.base import check_plant_io
from evoctl.io.simulated import SimulatedIO
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, get_params

TS = 0.01


def _io(t0: float = 5.0) -> tuple[SimulatedIO, SimClock]:
    clock = SimClock(t0)
    return SimulatedIO(Heli2DOF(), clock, ts=TS), clock


def test_contract() -> None:
    io, clock = _io()
    check_plant_io(io, advance=lambda: clock.sleep_until(clock.now() + TS))


def test_open_resets_and_first_reading_on_the_stop() -> None:
    io, _ = _io()
    s = io.open()
    assert s.seq == 0 and s.t == 0.0 and s.pitch == THETA_MIN
    assert io.plant.time == 0.0


def test_matches_direct_stepping_with_zero_order_hold() -> None:
    io, clock = _io()
    ref = Heli2DOF()
    ref.reset()
    io.open()
    rng = np.random.default_rng(3)
    u_seq = rng.uniform([8.0, -5.0], [20.0, 5.0], (50, 2))
    for k, u in enumerate(u_seq):
        s = io.read()
        assert s.seq == k
        m = ref.measure()
        assert (s.pitch, s.yaw, s.pitch_rate, s.yaw_rate) == tuple(m)
        io.write(u)
        ref.step(u, TS)
        clock.sleep_until(clock.now() + TS)
    assert io.read().seq == len(u_seq)
    assert np.array_equal(io.plant.state, ref.state)


def test_late_read_advances_whole_periods_and_holds_the_voltage() -> None:
    io, clock = _io()
    ref = Heli2DOF()
    ref.reset()
    io.open()
    io.write((15.0, 1.0))
    clock.sleep_until(clock.now() + 3.7 * TS)  # 3 whole periods and a bit
    s = io.read()
    for _ in range(3):
        ref.step((15.0, 1.0), TS)
    assert s.seq == 3 and math.isclose(s.t, 3 * TS)
    assert np.array_equal(io.plant.state, ref.state)
    assert io.read() == s  # nothing new until the next period


def test_write_first_advances_with_the_old_voltage() -> None:
    io, clock = _io()
    ref = Heli2DOF()
    ref.reset()
    io.open()
    io.write((20.0, 0.0))
    clock.sleep_until(clock.now() + 2 * TS)
    io.write((0.0, 0.0))  # late write: the two periods before it had 20 V
    for _ in range(2):
        ref.step((20.0, 0.0), TS)
    assert np.array_equal(io.plant.state, ref.state)


def test_scenario_hooks_pass_through() -> None:
    io, clock = _io()
    io.open()
    io.apply_disturbance(2.0, 0.0)
    p = get_params(K_pp=0.1)
    io.set_params(p)
    assert io.plant.disturbance == (2.0, 0.0) and io.plant.params == p
    clock.sleep_until(clock.now() + 20 * TS)
    assert io.read().pitch > THETA_MIN  # the push lifted the nose
    with pytest.raises(ConfigError):
        io.apply_disturbance(math.nan, 0.0)


def test_close_zeroes_the_hold() -> None:
    io, _ = _io()
    io.open()
    io.write((10.0, 3.0))
    io.close()
    assert io.held_voltage == (0.0, 0.0)


@pytest.mark.parametrize("ts", [0.0, -1.0, math.nan, 2.0])
def test_bad_period(ts: float) -> None:
    with pytest.raises(ConfigError, match="ts"):
        SimulatedIO(Heli2DOF(), SimClock(), ts=ts)
