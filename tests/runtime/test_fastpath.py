"""The fast mode's compiled chunks give the samples and events of the per-sample path, exactly.

Each experiment runs twice, ``RunOptions(chunked=False)`` (one ``ControlLoop.step`` per sample,
the reference) and ``chunked=True``; ``samples.arrows`` must be the same bytes and
``events.jsonl`` the same events (but for the measured compute times ``T_M``, ``T_C``, ``T``).
The scenarios cover set-point steps, pushes, a plant change, the take-off from the stop, a
push that hands over to the LQR+I fallback, noisy encoders whose readings the guard bridges,
a latched sensor fault and faults injected behind the seam (which run per sample).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from evoctl.plants.heli2dof import Heli2DOF
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig
from evoctl.record.rundir import SAMPLE_COLUMNS, RunWriter
from evoctl.runtime.fastpath import disturbance_table, reference_table
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.run import RunOptions, RunStatus, run_experiment
from evoctl.runtime.scenario import load_scenario, parse_scenario
from evoctl.runtime.window import SharedWindow
from evoctl.schema import WINDOW_FROM_SAMPLE

_MEASURED = ("T_M", "T_C", "T")


def _events(path):
    events = []
    for line in (path / "events.jsonl").read_text().splitlines():
        e = json.loads(line)
        for key in _MEASURED:
            e["details"].pop(key, None)
        events.append(e)
    return events


def _both_ways(tmp_path, monkeypatch, scenario, **options):
    """Run per sample, then in chunks; return both run directories, summaries, step counts."""
    steps = {"n": 0}
    step = ControlLoop.step

    def counted(self):
        steps["n"] += 1
        return step(self)

    monkeypatch.setattr(ControlLoop, "step", counted)
    out = {}
    shown = {}
    for chunked in (False, True):
        steps["n"] = 0
        d = tmp_path / ("chunked" if chunked else "per-sample")
        statuses: list[RunStatus] = []
        summary = run_experiment(
            RunOptions(scenario=scenario, out=d, chunked=chunked, **options),
            on_status=lambda s, into=statuses: into.append(dataclasses.replace(s, wall=0.0)),
        )
        out[chunked] = (d, summary, steps["n"])
        shown[chunked] = statuses
    assert shown[True] == shown[False]  # the progress reports, at the same samples
    assert len(shown[True]) >= 2
    return out[False], out[True]


def _assert_same(ref, fast):
    (d0, s0, _), (d1, s1, _) = ref, fast
    assert (d1 / "samples.arrows").read_bytes() == (d0 / "samples.arrows").read_bytes()
    assert _events(d1) == _events(d0)
    for key in ("sensor_guard", "slew_limit", "final_model", "final_gains", "end", "segments"):
        assert s1[key] == s0[key], key
    l0, l1 = s0["loop"]["details"], s1["loop"]["details"]
    for key in ("steps", "overruns", "command_faults", "sensor_faults", "gain_swaps", "faulted"):
        assert l1[key] == l0[key], key


@pytest.mark.parametrize(
    ("name", "duration"),
    [("paper", None), ("disturbances", None), ("takeoff", None), ("plant-change", 70.0)],
)
def test_built_in_scenarios_come_out_the_same_in_chunks(tmp_path, monkeypatch, name, duration):
    ref, fast = _both_ways(tmp_path, monkeypatch, load_scenario(name), seed=0, duration=duration)
    _assert_same(ref, fast)
    steps = ref[1]["loop"]["steps"]
    assert ref[2] == steps  # the reference really ran per sample
    assert fast[2] < steps / 10  # and the chunks did most of the work


def test_a_push_to_the_fallback_and_back_comes_out_the_same(tmp_path, monkeypatch):
    scenario = parse_scenario(
        {
            "duration": 25.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 14.0, "disturbance": {"axis": "yaw", "torque": 3.0, "duration": 1.0}},
            ],
        },
        "push",
    )
    ref, fast = _both_ways(tmp_path, monkeypatch, scenario, seed=1)
    _assert_same(ref, fast)
    kinds = {e["kind"] for e in _events(fast[0])}
    assert {"fallback_engaged", "fallback_released"} <= kinds
    assert fast[2] < ref[2] / 10  # the LQR+I stretch advances in chunks as well


def test_noisy_encoders_with_bridged_readings_come_out_the_same(tmp_path, monkeypatch):
    # Yaw noise of 0.06 rad: about one reading in 80 breaks the rate rule and is bridged; the
    # chunks stop there and leave it to the per-sample path.
    sensors = SensorConfig(noise_std=(0.002, 0.06))
    scenario = load_scenario("setpoints")
    ref, fast = _both_ways(tmp_path, monkeypatch, scenario, seed=3, duration=20.0, sensors=sensors)
    _assert_same(ref, fast)
    bridged = fast[1]["sensor_guard"]["bridged"]
    assert bridged > 10
    assert fast[2] >= bridged


def test_a_latched_sensor_fault_ends_both_runs_alike(tmp_path, monkeypatch):
    # A pitch push beyond the motor's authority (5 N m down with gravity's 2.5 N m, against at
    # most 4.9 N m up from the motor) holds the helicopter on its lower stop: the guard latches,
    # the run ends with 0 V (exit 3).
    scenario = parse_scenario(
        {
            "duration": 20.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 12.0, "disturbance": {"axis": "pitch", "torque": -5.0, "duration": 5.0}},
            ],
        },
        "latch",
    )
    ref, fast = _both_ways(tmp_path, monkeypatch, scenario, seed=0)
    _assert_same(ref, fast)
    assert fast[1]["end"]["exit_code"] == 3
    assert fast[1]["sensor_guard"]["latched"] is not None


def test_faults_behind_the_seam_run_per_sample_and_alike(tmp_path, monkeypatch):
    scenario = parse_scenario(
        {
            "duration": 12.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 6.0, "fault": {"target": "yaw_sensor", "kind": "jump", "duration": 0.005}},
                {"t": 8.0, "plant": {"K_pp_scale": 0.8}},
            ],
        },
        "glitch",
    )
    ref, fast = _both_ways(tmp_path, monkeypatch, scenario, seed=0)
    _assert_same(ref, fast)
    assert fast[2] == ref[2]  # FaultyIO is not the simulator's seam: no chunks


def test_noise_looked_at_ahead_is_the_noise_the_steps_use():
    sensors = SensorConfig(noise_std=(0.01, 0.02))
    a = Heli2DOF(sensors=sensors, rng=np.random.default_rng(5))
    b = Heli2DOF(sensors=sensors, rng=np.random.default_rng(5))
    per_step = np.array([a._draw_noise() for _ in range(4000)])
    got = []
    for n in (0, 1, 700, 1024, 5, 1270):  # across block boundaries, looking ahead then using
        ahead = b.noise_ahead(n + 40)
        b.skip_noise(n)
        got.append(ahead[:n])
        assert np.array_equal(b.noise_ahead(40), ahead[n:])
    got.append(np.array([b._draw_noise() for _ in range(1)]))
    assert np.array_equal(np.concatenate(got), per_step[: sum(g.shape[0] for g in got)])
    silent = Heli2DOF(sensors=ENCODER_SENSORS)
    assert np.array_equal(silent.noise_ahead(3), np.zeros((3, 2)))


@pytest.mark.parametrize("ordered", [False, True])  # a mask, or a slice of sorted times
@pytest.mark.parametrize("name", ["paper", "disturbances", "takeoff", "setpoints"])
def test_reference_and_disturbance_tables_equal_the_scenario(name, ordered):
    scenario = load_scenario(name)
    times = [0.0025 + k * 0.01 - 0.0025 for k in range(round(scenario.duration / 0.01))]
    for e in scenario.events:  # each event time and its neighbours
        times += [math.nextafter(e.t, -1.0), e.t, math.nextafter(e.t, 99.0)]
        if hasattr(e, "duration"):
            end = e.t + e.duration
            times += [math.nextafter(end, -1.0), end, math.nextafter(end, 99.0)]
    if ordered:
        times.sort()
    t = np.array(times)
    assert np.array_equal(reference_table(scenario, t), [scenario.reference_at(x) for x in times])
    assert np.array_equal(
        disturbance_table(scenario, t), [scenario.disturbance_at(x) for x in times]
    )


def test_rows_appended_in_blocks_write_the_same_file(tmp_path):
    rows = np.random.default_rng(0).normal(size=(537, len(SAMPLE_COLUMNS)))
    one = RunWriter(tmp_path / "one", config={}, Ts=0.01, flush_s=0.5)
    for r in rows:
        one.append(r)
    one.close()
    blocks = RunWriter(tmp_path / "blocks", config={}, Ts=0.01, flush_s=0.5)
    for lo, hi in ((0, 3), (3, 3), (3, 120), (120, 171), (171, 537)):
        blocks.append_rows(rows[lo:hi])
    blocks.close()
    assert (tmp_path / "blocks" / "samples.arrows").read_bytes() == (
        tmp_path / "one" / "samples.arrows"
    ).read_bytes()


def test_rows_pushed_in_blocks_fill_the_window_alike():
    rows = np.random.default_rng(1).normal(size=(70, len(SAMPLE_COLUMNS)))
    a = SharedWindow.create(16)
    b = SharedWindow.create(16)
    try:
        for r in rows:
            a.push_sample_row(r)
        for lo, hi in ((0, 5), (5, 5), (5, 20), (20, 53), (53, 70)):
            b.push_sample_rows(rows[lo:hi])
        sa, sb = a.snapshot(), b.snapshot()
        assert sa.first == sb.first
        assert np.array_equal(sa.data, sb.data)
        assert np.array_equal(sb.data, rows[-16:, WINDOW_FROM_SAMPLE])
    finally:
        for w in (a, b):
            w.close()
            w.unlink()


def _loop_pair(seed):
    """Two identical loops over noisy simulated helicopters, with excitation, guard and slew."""
    from evoctl.clock import SimClock
    from evoctl.control.pid import DecoupledGains, DecoupledPID, PIDGains
    from evoctl.io.simulated import SimulatedIO
    from evoctl.runtime.sensor_guard import CommandSlewLimiter, SensorGuard

    gains = DecoupledGains(PIDGains(20.0, 0.8, 0.3), PIDGains(6.0, 0.2, 0.5))
    exc = np.random.default_rng(seed).normal(0.0, 1.0, size=(400, 2))
    out = []
    for _ in range(2):
        clock = SimClock()
        plant = Heli2DOF(
            sensors=SensorConfig(noise_std=(0.003, 0.07)), rng=np.random.default_rng(seed)
        )
        io = SimulatedIO(plant, clock, ts=0.01)
        pid = DecoupledPID(gains, 0.01)
        loop = ControlLoop(
            io, pid, clock, excitation=exc, guard=SensorGuard(0.01), slew=CommandSlewLimiter()
        )
        loop.start()
        out.append((loop, io, pid))
    return out


def _state(loop, io, pid):
    g = loop.guard
    return {
        "loop": (loop._u.tolist(), loop._last_good.tolist(), loop._prev_ref.tolist(),
                 loop._ref.tolist(), list(loop._meas), loop._last_seq, vars(loop.schedule),
                 loop._steps,
                 loop.row.tolist(), loop.stats().as_dict(), loop.clock.now()),
        "io": (io._k, io._u, tuple(io._sample)),
        "plant": (io.plant._w.tolist(), io.plant._s.tolist(), io.plant._y.tolist(),
                  io.plant.time, io.plant.nonfinite_inputs, io.plant.noise_ahead(3).tolist()),
        "guard": (g.stats(), g.state.tolist()),
        "pid": (pid.pitch._state.tolist(), pid.yaw._state.tolist(), pid.pitch._started),
        "slew": loop.slew.stats(),
    }  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chunks_leave_every_object_as_the_steps_do(seed):
    from evoctl.runtime.fastpath import ChunkRunner

    (a, io_a, pid_a), (b, io_b, pid_b) = _loop_pair(seed)
    n = 900
    rng = np.random.default_rng(100 + seed)
    refs = np.zeros((n, 2))
    for k0 in sorted(rng.choice(n, size=6, replace=False)):  # set-point steps (slew exempt)
        refs[k0:] = rng.uniform(-0.15, 0.15, size=2)
    a.reference = b.reference = lambda t: tuple(refs[round(t / 0.01)])
    expected = []
    for _ in range(n):
        assert a.step()
        expected.append(a.row.copy())
    runner = ChunkRunner(b, io_b, pid_b, refs)
    got = []
    per_sample = 0
    while len(got) < n:
        assert runner.ready()
        rows = runner.compute(int(rng.integers(1, 60)))
        if rows.shape[0] == 0:
            runner.sync()
            assert b.step()
            got.append(b.row.copy())
            per_sample += 1
            continue
        if rows.shape[0] > 1 and rng.random() < 0.3:  # computed again shorter (a decision)
            j = int(rng.integers(1, rows.shape[0]))
            rows = runner.compute(j)
            assert rows.shape[0] == j
        elif rows.shape[0] > 1 and rng.random() < 0.3:  # cut after j samples by a sync
            j = int(rng.integers(1, rows.shape[0]))
            got.extend(rows[:j].copy())
            runner.mark(j)
            runner.sync()
            assert not runner.pending and b.steps == len(got)
            continue
        got.extend(rows.copy())
        runner.accept()
        if rng.random() < 0.3:  # the objects follow only when asked
            runner.sync()
            assert _state(b, io_b, pid_b)["loop"][7] == len(got)
    runner.sync()
    assert 0 < per_sample < n / 5  # bridged readings went per sample, the rest in chunks
    assert np.array_equal(np.array(got), np.array(expected))
    sa, sb = _state(a, io_a, pid_a), _state(b, io_b, pid_b)
    for key in sa:
        assert repr(sb[key]) == repr(sa[key]), key


def test_a_1_khz_loop_comes_out_the_same_in_chunks(tmp_path, monkeypatch):
    ref, fast = _both_ways(
        tmp_path, monkeypatch, load_scenario("setpoints"), seed=0, duration=6.0, Ts=0.001
    )
    _assert_same(ref, fast)
    assert fast[2] < ref[2] / 10


@pytest.mark.parametrize("seed", [0, 1])
def test_a_long_fallback_stretch_runs_in_chunks_as_the_steps_do(seed):
    # The PID flies 300 samples, the LQR+I fallback the next 2700 (set-point steps, bridged
    # readings, the fallback's integrators and saturation), then the PID again.
    from evoctl.control.lqr import quanser_lqri
    from evoctl.runtime.fastpath import ChunkRunner

    (a, io_a, pid_a), (b, io_b, pid_b) = _loop_pair(seed)
    fb_a, fb_b = quanser_lqri(Ts=0.01), quanser_lqri(Ts=0.01)
    n, k_on, k_off = 3300, 300, 3000
    rng = np.random.default_rng(200 + seed)
    refs = np.zeros((n, 2))
    for k0 in sorted(rng.choice(n, size=8, replace=False)):
        refs[k0:] = rng.uniform(-0.3, 0.3, size=2)
    a.reference = b.reference = lambda t: tuple(refs[round(t / 0.01)])

    def switch(loop, pid, fb, k):
        if k == k_on:
            fb.reset(fb.integrators_for(tuple(loop._u.tolist()), refs[k, 0]))
            loop.use_controller(fb, 1)
        elif k == k_off:
            loop.use_controller(pid, 0)

    expected = []
    for k in range(n):
        switch(a, pid_a, fb_a, k)
        assert a.step()
        expected.append(a.row.copy())
    runner = ChunkRunner(b, io_b, pid_b, refs, fallback=fb_b)
    got = []
    per_sample = chunked_fallback = 0
    while b.steps < n:
        k = b.steps
        switch(b, pid_b, fb_b, k)
        assert runner.ready()
        stop = k_on if k < k_on else (k_off if k < k_off else n)
        rows = runner.compute(min(int(rng.integers(1, 400)), stop - k))
        if rows.shape[0] == 0:
            runner.sync()
            assert b.step()
            got.append(b.row.copy())
            per_sample += 1
            continue
        got.extend(rows.copy())
        if k_on <= k < k_off:
            chunked_fallback += rows.shape[0]
        runner.commit()
    assert chunked_fallback > 0.9 * (k_off - k_on)  # the fallback flew in chunks
    assert np.array_equal(np.array(got), np.array(expected))
    assert fb_b.state() == fb_a.state()
    sa, sb = _state(a, io_a, pid_a), _state(b, io_b, pid_b)
    for key in sa:
        assert repr(sb[key]) == repr(sa[key]), key
