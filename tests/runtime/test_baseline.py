"""Every run's LQR+I baseline: the run's sensors and seed, its numbers in summary.json."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.control.lqr import quanser_lqri
from evoctl.metrics import Segment, segment_metrics
from evoctl.plants.drive import run_closed_loop
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF
from evoctl.plants.sensors import SensorConfig
from evoctl.record import read_run
from evoctl.runtime.baseline import BASELINE_FIELDS, simulate_baseline
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import PlantEvent, load_scenario, parse_scenario
from evoctl.runtime.sensor_guard import default_slew

NOISY = SensorConfig(noise_std=(math.radians(0.02), math.radians(0.02)))
QUIET = SensorConfig()


class _PerSample:
    """The LQR+I without its compiled loop, so that the driver steps it in Python."""

    def __init__(self, ctrl):
        self.ctrl = ctrl

    def step(self, reference, measurement):
        return self.ctrl.step(reference, measurement)


def _by_hand(scenario, Ts, n, sensors, seed):
    """The baseline written out: the scenario's callables, the run plant's noise stream."""
    p0 = scenario.params()
    changes = [(e.t, scenario.params_at(e.t)) for e in scenario.events if isinstance(e, PlantEvent)]
    plant = Heli2DOF(p0, sensors=sensors, rng=np.random.default_rng(seed).spawn(3)[0])
    return run_closed_loop(
        plant, _PerSample(quanser_lqri(p0, Ts)), n, Ts, theta0=THETA_MIN,
        reference=scenario.reference_at, disturbance=scenario.disturbance_at,
        plant_changes=changes,
    )  # fmt: skip


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    scenario = parse_scenario(
        {
            "duration": 16.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 8.0, "set": {"pitch_ref_deg": 8.0, "yaw_ref_deg": 20.0}},
                {"t": 11.0, "disturbance": {"axis": "pitch", "torque": 0.3, "duration": 0.5}},
                {"t": 13.0, "plant": {"K_pp_scale": 0.8}},
            ],
        },
        "short",
    )
    out = tmp_path_factory.mktemp("runs") / "noisy"
    summary = run_experiment(RunOptions(scenario=scenario, out=out, seed=3, sensors=NOISY))
    return scenario, summary, read_run(out)


def test_summary_segments_carry_the_baseline_simulated_by_hand(noisy_run):
    scenario, summary, run = noisy_run
    segs = summary["segments"]
    assert len(segs) == 4
    ref = _by_hand(scenario, 0.01, 1600, NOISY, 3)
    parts = [Segment(s["name"], s["t0"], s["t1"]) for s in segs]
    want = segment_metrics(ref.t, ref.reference - ref.measured, parts, ref.voltages)
    for seg, w in zip(segs, want, strict=True):
        for mine, theirs in BASELINE_FIELDS.items():
            assert seg[theirs] == w[mine], theirs  # the same numbers, to the bit
            assert math.isfinite(seg[theirs]) and seg[theirs] >= 0.0
        assert seg["mean_abs_du_lqri_pitch"] > 0.0 and seg["itae_lqri_pitch"] > 0.0
    assert run.meta["config"]["plant"]["sensors"]["noise_std"] == list(NOISY.noise_std)


def test_the_baseline_reads_the_noise_rows_of_the_runs_plant_stream():
    # docs/baseline.md: the noise is the run's plant stream, default_rng(seed).spawn(3)[0]
    # (drawn by the simulator in blocks of 1024 rows); reading minus encoder = noise.
    scenario = load_scenario("takeoff")
    base = simulate_baseline(scenario, scenario.params(), 0.01, 300, sensors=NOISY, seed=3)
    res = 2.0 * math.pi / 4096
    encoder = THETA_MIN + res * np.floor((base.states[1:, 0] - THETA_MIN) / res)
    rows = np.random.default_rng(3).spawn(3)[0].standard_normal((1024, 2)) * NOISY.noise_std
    np.testing.assert_allclose(base.measured[1:, 0] - encoder, rows[:299, 0], atol=1e-15)


def test_noise_shows_in_the_baselines_voltage_activity(noisy_run):
    scenario, summary, _ = noisy_run
    quiet = simulate_baseline(scenario, scenario.params(), 0.01, 1600, seed=3)  # no noise
    noisy = simulate_baseline(scenario, scenario.params(), 0.01, 1600, sensors=NOISY, seed=3)
    hover = (quiet.t >= 4.0) & (quiet.t < 8.0)
    du_quiet = np.abs(np.diff(quiet.voltages, axis=0))[hover[1:]].mean(axis=0)
    du_noisy = np.abs(np.diff(noisy.voltages, axis=0))[hover[1:]].mean(axis=0)
    assert np.all(du_noisy > 1.3 * du_quiet)  # measured: 1.6 and 1.8 times
    assert summary["segments"][0]["mean_abs_du_lqri_pitch"] == pytest.approx(
        np.abs(np.diff(noisy.voltages[:800, 0])).mean()
    )


def test_the_slew_limit_would_never_act_on_the_baseline():
    # docs/baseline.md: the baseline has no slew limiter; on the paper scenario with noise its
    # largest step per sample outside set-point changes (exempt) stays below the run's limit.
    scenario = load_scenario("paper")
    base = simulate_baseline(scenario, scenario.params(), 0.01, 12000, sensors=NOISY, seed=0)
    du = np.abs(np.diff(base.voltages, axis=0))
    exempt = np.any(np.diff(base.reference, axis=0) != 0.0, axis=1)  # set-point changes
    assert exempt.sum() >= 4
    assert np.all(du[~exempt].max(axis=0) < np.array(default_slew(0.01)))


def test_the_baselines_cache_is_keyed_by_everything_its_numbers_depend_on(monkeypatch):
    from evoctl.runtime import baseline

    scenario = parse_scenario(
        {
            "duration": 4.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 2.0, "set": {"pitch_ref_deg": 5.0, "yaw_ref_deg": 10.0}},
            ],
        },
        "short",
    )
    rows = [{"name": "a", "t0": 0.0, "t1": 2.0}, {"name": "b", "t0": 2.0, "t1": 4.0}]
    simulated = []
    real = baseline.simulate_baseline

    def counted(*args, **kwargs):
        simulated.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(baseline, "simulate_baseline", counted)
    monkeypatch.setattr(baseline, "_CACHE", {})

    def numbers(sc=scenario, sensors=QUIET, seed=0, n=400, parts=rows):
        out = baseline.with_baseline(parts, sc, 0.01, n, sensors=sensors, seed=seed)
        return [{k: r[k] for k in BASELINE_FIELDS.values()} for r in out]

    first = numbers()
    assert numbers(seed=7) == first and len(simulated) == 1  # no noise: the seed draws nothing
    out = numbers()
    out[0]["itae_lqri_pitch"] = -1.0  # a caller's change never reaches the cache
    assert numbers() == first and len(simulated) == 1
    moved = parse_scenario(
        {"duration": 4.0, "events": [{"t": 0.0, "plant": {"K_pp_scale": 0.8}}]}, "short"
    )
    noisy = [numbers(sensors=NOISY, seed=1), numbers(sensors=NOISY, seed=2)]
    assert noisy[0] != noisy[1] and noisy[0] != first
    for other in (
        numbers(n=300),
        numbers(sc=moved),
        numbers(parts=rows[:1] + [dict(rows[1], t1=3.0)]),
    ):
        assert other != first
    assert len(simulated) == 6
    # a fresh simulation gives the cached numbers, to the bit
    monkeypatch.setattr(baseline, "_CACHE", {})
    assert numbers() == first and len(simulated) == 7
