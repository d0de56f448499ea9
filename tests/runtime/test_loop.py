import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.clock import MonotonicClock, SimClock
from evoctl.control.pid import DecoupledGains, DecoupledPID, PIDGains
from evoctl.errors import ConfigError
from evoctl.record.rundir import COLUMN_INDEX
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.mailbox import GainSet, LatestValueMailbox
from tests.runtime.fakes import FakeIO, ScriptedController

TS = 0.01
G0 = DecoupledGains(PIDGains(10.0, 0.5, 0.1), PIDGains(5.0, 0.2, 0.2))
G1 = DecoupledGains(PIDGains(16.0, 1.0, 0.25), PIDGains(3.0, 0.4, 0.1))


def _pid(ts: float = TS) -> DecoupledPID:
    return DecoupledPID(G0, ts)


class Rows:
    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []

    def __call__(self, row: np.ndarray) -> None:
        self.rows.append(row.copy())

    def col(self, name: str) -> np.ndarray:
        return np.array([r[COLUMN_INDEX[name]] for r in self.rows])


@pytest.mark.parametrize("factor", [0.5, 1.5, 3.2, 20.0])
def test_overruns_counted_exactly_without_catch_up_burst(factor):
    clock = SimClock()
    k_delay = 10
    delay = factor * TS
    io = FakeIO(clock, delays={k_delay: delay})
    rows = Rows()
    loop = ControlLoop(io, _pid(), clock, Ts=TS, hook=rows)
    stats = loop.run(40)
    # Step k_delay is released at k_delay*TS and ends `delay` later; the next deadline is one
    # period after its release, so ceil((delay - TS) / TS) cycles are missed (0 below one period).
    expected = max(0, math.ceil((delay - TS) / TS - 1e-9))
    assert stats.overruns == expected
    assert stats.steps == 40
    t = rows.col("t")
    gaps = np.diff(t)
    assert np.all(gaps >= 0.9 * TS)  # no burst anywhere
    # the step after the delayed one is released no earlier than the delayed step ended
    assert t[k_delay + 1] >= t[k_delay] + delay - 1e-12
    # the schedule is realigned to the grid of absolute deadlines t0 + k TS
    assert np.allclose(np.round(t / TS) * TS, t)
    assert rows.col("overrun")[k_delay + 1] == expected
    assert rows.col("overrun").sum() == expected
    # after the overrun the next releases are one period apart again
    assert np.allclose(gaps[k_delay + 1 : k_delay + 4], TS)


def test_simclock_statistics_and_run_until():
    clock = SimClock()
    loop = ControlLoop(FakeIO(clock), _pid(), clock, Ts=TS)
    stats = loop.run(until=1.0)
    assert stats.steps == 100
    assert stats.period_p50 == pytest.approx(TS)
    assert stats.jitter_max == 0.0 and stats.overruns == 0
    assert not stats.faulted and stats.fault_reason is None
    d = stats.as_dict()
    for key in ("period_p50", "jitter_p99", "jitter_max", "overruns", "steps"):
        assert key in d


def test_gain_swap_at_sample_boundary_is_bumpless():
    clock = SimClock()
    io = FakeIO(clock, a=0.2)
    box: LatestValueMailbox[GainSet] = LatestValueMailbox()
    rows = Rows()
    k_post = 150

    def hook(row: np.ndarray) -> None:
        rows(row)
        if len(rows.rows) == k_post:
            box.post(GainSet(7, G1))

    def ref(t: float) -> tuple[float, float]:
        return (0.2 if t >= 0.5 else 0.0, 0.3 if t >= 0.8 else 0.0)

    loop = ControlLoop(io, _pid(), clock, Ts=TS, mailbox=box, reference=ref, hook=hook)
    stats = loop.run(300)
    assert stats.gain_swaps == 1
    version = rows.col("gains_version")
    # posted during step k_post - 1 (0-based): the next sample is the first with the new gains
    assert np.all(version[:k_post] == 0) and np.all(version[k_post:] == 7)
    for col, span in (("v_pitch", 48.0), ("v_yaw", 30.0)):
        u = rows.col(col)
        du = np.abs(np.diff(u))
        swap_jump = du[k_post - 1]
        normal = np.delete(du, k_post - 1)
        assert swap_jump <= max(np.percentile(normal, 99), 0.02 * span)
    # the new gains really act afterwards: the controller's gains are G1
    assert loop.controller.gains == G1


def test_non_finite_gains_are_refused():
    clock = SimClock()
    box: LatestValueMailbox[GainSet] = LatestValueMailbox()
    loop = ControlLoop(FakeIO(clock), _pid(), clock, Ts=TS, mailbox=box, gains_version=3)
    loop.run(5)
    box.post(GainSet(4, DecoupledGains(PIDGains(math.nan, 1.0, 0.0), G0.yaw)))
    stats = loop.run(5)
    assert stats.rejected_gains == 1 and stats.gain_swaps == 0
    assert loop.gains_version == 3
    assert loop.controller.gains == G0


def test_bad_commands_never_reach_write():
    clock = SimClock()
    io = FakeIO(clock)
    outs = [(1.0, 2.0), (math.nan, 0.0), (3.0, math.inf), (100.0, 0.0), (-2.0, -40.0), (4.0, 5.0)]
    loop = ControlLoop(io, ScriptedController(outs), clock, Ts=TS)
    stats = loop.run(len(outs))
    w = np.array(io.writes)
    assert np.all(np.isfinite(w))
    assert np.all(np.abs(w[:, 0]) <= 24.0) and np.all(np.abs(w[:, 1]) <= 15.0)
    assert stats.command_faults == 4
    assert np.allclose(w[1:5], [1.0, 2.0])  # the last good command is held
    assert np.allclose(w[5], [4.0, 5.0])


def test_nan_measurement_never_reaches_write():
    clock = SimClock()
    io = FakeIO(clock, nan_at={5, 6, 20})
    loop = ControlLoop(io, _pid(), clock, Ts=TS)
    stats = loop.run(40)
    assert stats.sensor_faults == 3
    assert np.all(np.isfinite(np.array(io.writes)))


def test_read_failure_latches_fault_and_writes_zero():
    clock = SimClock()
    io = FakeIO(clock, fail_at=8)
    loop = ControlLoop(io, ScriptedController([(5.0, 3.0)]), clock, Ts=TS)
    stats = loop.run(50)
    assert stats.faulted and "read failed" in (stats.fault_reason or "")
    assert stats.steps == 8
    assert np.allclose(io.writes[-1], 0.0)
    n = len(io.writes)
    assert loop.step() is False  # latched: no further step, no further write
    assert len(io.writes) == n
    loop.stop()
    assert io.closed


def test_stale_data_for_three_periods_faults():
    clock = SimClock()
    io = FakeIO(clock, stale_from=10)
    loop = ControlLoop(io, ScriptedController([(5.0, 3.0)]), clock, Ts=TS)
    stats = loop.run(50)
    assert stats.faulted and "stale" in (stats.fault_reason or "")
    assert stats.steps == 12  # reads 10 and 11 are stale but tolerated, read 12 trips
    assert np.allclose(io.writes[-1], 0.0)


def test_excitation_is_added_and_clipped():
    clock = SimClock()
    io = FakeIO(clock)
    exc = np.array([[1.0, -1.0], [30.0, 0.0]])
    loop = ControlLoop(io, ScriptedController([(2.0, 2.0)]), clock, Ts=TS, excitation=exc)
    loop.run(4)
    w = np.array(io.writes)
    assert np.allclose(w, [[3.0, 1.0], [24.0, 2.0], [3.0, 1.0], [24.0, 2.0]])
    with pytest.raises(ConfigError, match="excitation"):
        ControlLoop(io, _pid(), clock, excitation=np.zeros((3, 3)))


def test_invalid_arguments():
    clock = SimClock()
    with pytest.raises(ConfigError, match="Ts"):
        ControlLoop(FakeIO(clock), _pid(), clock, Ts=0.0)
    with pytest.raises(ConfigError, match="n_steps or until"):
        ControlLoop(FakeIO(clock), _pid(), clock).run()


@pytest.mark.slow
def test_realtime_100hz_reports_sane_statistics():
    clock = MonotonicClock()
    io = FakeIO(SimClock())  # the fake's own clock only stamps samples
    loop = ControlLoop(io, _pid(), clock, Ts=TS)
    stats = loop.run(100)
    assert stats.steps == 100
    assert 0.0 < stats.period_p50 < 1.0
    for v in (stats.jitter_p50, stats.jitter_p99, stats.jitter_max):
        assert math.isfinite(v) and v >= 0.0
    assert stats.jitter_p99 <= stats.jitter_max
    assert stats.overruns >= 0 and math.isfinite(stats.compute_max)


def test_with_the_simulated_plant_io_on_a_simclock():
    simulated = pytest.importorskip("evoctl.io.simulated")
    from evoctl.control.tune import FALLBACK_GAINS
    from evoctl.plants.heli2dof import Heli2DOF

    clock = SimClock()
    io = simulated.SimulatedIO(Heli2DOF(), clock, ts=TS)
    rows = Rows()
    loop = ControlLoop(io, DecoupledPID(FALLBACK_GAINS, TS), clock, Ts=TS, hook=rows)
    stats = loop.run(until=10.0)
    loop.stop()
    assert stats.steps == 1000 and not stats.faulted and stats.stale_reads == 0
    # the take-off from the lower stop reaches hover
    assert abs(rows.col("pitch")[-1]) < np.radians(3.0)


_volts = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-30.0, 30.0),
)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(_volts, _volts), min_size=1, max_size=30))
def test_property_written_commands_are_always_finite_and_within_limits(outs):
    clock = SimClock()
    io = FakeIO(clock)
    loop = ControlLoop(io, ScriptedController(outs), clock, Ts=TS, stats_capacity=64)
    stats = loop.run(len(outs), disable_gc=False)
    w = np.array(io.writes)
    assert np.all(np.isfinite(w))
    assert np.all(np.abs(w[:, 0]) <= 24.0) and np.all(np.abs(w[:, 1]) <= 15.0)
    bad = sum(
        not (math.isfinite(a) and math.isfinite(b) and abs(a) <= 24.0 and abs(b) <= 15.0)
        for a, b in outs
    )
    assert stats.command_faults == bad


def test_overrun_policy_single_large_overrun_latches_fault():
    clock = SimClock()
    io = FakeIO(clock, delays={5: 0.05})
    loop = ControlLoop(io, ScriptedController([(5.0, 3.0)]), clock, Ts=TS, max_lateness=0.02)
    stats = loop.run(20)
    assert stats.faulted and "overrun policy" in (stats.fault_reason or "")
    assert loop.fault_kind == "overrun"
    assert stats.steps == 6 and np.allclose(io.writes[-1], 0.0)


def test_overrun_policy_consecutive_overruns():
    clock = SimClock()
    delays = {k: 1.5 * TS for k in range(5, 9)}
    io = FakeIO(clock, delays=delays)
    loop = ControlLoop(
        io, ScriptedController([(5.0, 3.0)]), clock, Ts=TS, max_consecutive_overruns=3
    )
    stats = loop.run(20)
    assert stats.faulted and "4 overrunning steps in a row" in (stats.fault_reason or "")
    assert loop.fault_kind == "overrun"
    # with a limit of 4 the same delays are tolerated and counted
    clock = SimClock()
    loop = ControlLoop(
        FakeIO(clock, delays=delays),
        ScriptedController([(5.0, 3.0)]),
        clock,
        Ts=TS,
        max_consecutive_overruns=4,
    )
    stats = loop.run(20)
    assert not stats.faulted and stats.overruns == 4
