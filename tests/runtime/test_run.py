"""The whole experiment in fast mode (and briefly in real time): outcomes, not just plumbing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.models import from_params
from evoctl.record import read_run
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario, parse_scenario

REQUIRED_SUMMARY = {
    "instances",
    "loop",
    "model_replacements",
    "retunes",
    "adaptation_latency_s",
    "segments",
    "wall_time_s",
}


def _events(run, kind):
    return [e for e in run.events if e["kind"] == kind]


@pytest.fixture(scope="module")
def plant_change(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "plant-change"
    # seed 15: one of the seeds whose retune beats the start gains by the 5 % hysteresis, so
    # that a swap happens (at the default instance interval of 0.2 s and excitation of 0.25 V:
    # seeds 0, 4, 10, 15, 16, 18, 19, 21, 22 and 27 of 0-29).
    summary = run_experiment(RunOptions(scenario=load_scenario("plant-change"), out=out, seed=15))
    return summary, read_run(out)


def test_takeoff_reaches_hover_and_leaves_a_complete_run_directory(tmp_path):
    out = tmp_path / "takeoff"
    summary = run_experiment(
        RunOptions(scenario=load_scenario("takeoff"), out=out, seed=1, duration=15.0)
    )
    run = read_run(out)
    assert run.complete and REQUIRED_SUMMARY <= set(summary)
    t, pitch = run.samples["t"], run.samples["pitch"]
    assert math.degrees(pitch[0]) == pytest.approx(-40.5)  # starts on the lower stop
    late = t > 10.0
    assert np.max(np.abs(np.degrees(pitch[late]))) < 2.0  # hovering near 0 deg
    assert summary["loop"]["steps"] == 1500 and summary["loop"]["overruns"] == 0
    for inst in summary["instances"]:  # T = N Ts + T_M + T_C
        assert inst["T"] == pytest.approx(1000 * 0.01 + inst["T_M"] + inst["T_C"])
    assert _events(run, "start") and _events(run, "end")


def test_fast_mode_is_deterministic_for_a_seed(tmp_path):
    def samples(name):
        out = tmp_path / name
        run_experiment(
            RunOptions(scenario=load_scenario("takeoff"), out=out, seed=7, duration=12.0)
        )
        return read_run(out).samples

    a, b = samples("a"), samples("b")
    for column in ("v_pitch", "v_yaw", "pitch", "yaw", "gains_version"):
        np.testing.assert_array_equal(a[column], b[column])


def test_plant_change_is_reidentified_and_retuned(plant_change):
    """After K_pp drops 30 % at 30 s, k11 comes within 10 % and the gains are retuned."""
    summary, run = plant_change
    scenario = load_scenario("plant-change")
    true_k11 = from_params(scenario.params_at(31.0)).k11
    after = [e for e in _events(run, "model_replaced") if 30.0 < e["t"] < 45.0]
    assert after, "no model replaced after the plant change"
    assert abs(after[-1]["details"]["model"]["k11"] - true_k11) / true_k11 < 0.10
    # ...and the gains are tuned again on the new model (they go live only if they beat the
    # running ones by the hysteresis margin).
    t_new = after[0]["t"]
    tuned = [e for e in _events(run, "instance") if t_new <= e["t"] and e["details"]["T_C"] > 0]
    assert tuned and tuned[0]["t"] < 45.0
    # The tracking error is back in its pre-change band within 15 s (0.7-0.8 s on seeds 0-9),
    # and the loop holds the helicopter through the change meanwhile.
    (latency,) = summary["adaptation_latency_s"]
    assert 0.0 <= latency < 15.0
    plant_segment = next(s for s in summary["segments"] if s["name"].startswith("plant"))
    # The noise-aware gains trade some stiffness for 3-6 times less voltage chatter than eq. 9's
    # (docs/tuning.md): the peak after the 30 % thrust loss is about 3.8 deg, against 11.9 deg
    # for Quanser's LQR+I on the same scenario.
    assert plant_segment["max_abs_error_pitch_deg"] < 6.0


def test_plant_change_adapts_within_15_s_with_the_start_gains(tmp_path):
    """Seed 1 keeps its start gains (every retune fails the hysteresis) and still adapts.

    Its error is back at the pre-change level within a second of the change (the latency's
    band on the pre-change peak, and the independent reading below); a band on 1.5 times the
    pre-change *mean* was crossed by noise alone and reported 18 s here.
    """
    out = tmp_path / "pc1"
    summary = run_experiment(RunOptions(scenario=load_scenario("plant-change"), out=out, seed=1))
    (latency,) = summary["adaptation_latency_s"]
    assert 0.0 < latency < 15.0
    run = read_run(out)
    assert not _events(run, "gains_applied")
    # the independent reading: the mean |error| over each second after 31 s stays within
    # 1.5 times its mean over the 5 s before the change
    t = run.samples["t"]
    err = np.abs(run.samples["pitch_ref"] - run.samples["pitch"]) + np.abs(
        run.samples["yaw_ref"] - run.samples["yaw"]
    )
    level = err[(t >= 25.0) & (t < 30.0)].mean()
    for a in np.arange(31.0, 48.0):
        assert err[(t >= a) & (t < a + 1.0)].mean() < 1.5 * level
    assert latency < 2.0


def test_only_validated_gains_go_live_and_swaps_are_bumpless(plant_change):
    _, run = plant_change
    validated = {
        e["t"] for e in _events(run, "instance") if (e["details"]["validation"] or {}).get("passed")
    }
    for applied in _events(run, "gains_applied"):
        assert applied["t"] in validated
    s = run.samples
    u = np.column_stack([s["v_pitch"], s["v_yaw"]])
    du = np.abs(np.diff(u, axis=0))
    swap = np.flatnonzero(np.diff(s["gains_version"]) != 0)
    assert swap.size >= 1
    normal = np.delete(du, swap, axis=0)
    assert np.all(du[swap] <= normal.max(axis=0) + 1e-9)


def test_summary_segments_follow_the_scenario(plant_change):
    summary, _ = plant_change
    names = [s["name"] for s in summary["segments"]]
    assert names[0] == "takeoff" and any(n.startswith("plant") for n in names)
    for seg in summary["segments"]:
        assert seg["t0"] < seg["t1"] and seg["itae_pitch"] >= 0.0
        # the LQR+I baseline beside the run (docs/run-directory.md)
        for key in (
            "itae_lqri_pitch",
            "itae_lqri_yaw",
            "max_abs_error_lqri_pitch_deg",
            "max_abs_error_lqri_yaw_deg",
            "mean_abs_du_lqri_pitch",
            "mean_abs_du_lqri_yaw",
        ):
            assert math.isfinite(seg[key]) and seg[key] >= 0.0, key
        assert seg["mean_abs_du_lqri_pitch"] > 0.0


def test_an_existing_run_directory_is_refused(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "meta.json").write_text("{}")
    from evoctl.errors import ConfigError

    with pytest.raises(ConfigError, match="not empty"):
        run_experiment(RunOptions(scenario=load_scenario("takeoff"), out=tmp_path / "x"))


@pytest.mark.slow
def test_realtime_run_reports_deadline_statistics(tmp_path):
    out = tmp_path / "rt"
    summary = run_experiment(
        RunOptions(
            scenario=load_scenario("takeoff"), out=out, mode="realtime", seed=0, duration=3.0
        )
    )
    loop = summary["loop"]
    assert loop["clock"] == "wall" and loop["steps"] >= 250  # missed cycles are skipped
    assert loop["steps"] + loop["overruns"] >= 295
    assert 0.005 < loop["period_p50"] < 0.02
    assert 0.0 <= loop["jitter_p99"] <= loop["jitter_max"]


def test_a_push_beyond_the_envelope_hands_over_to_the_fallback_and_back(tmp_path):
    scenario = parse_scenario(
        {
            "duration": 30.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 14.0, "disturbance": {"axis": "yaw", "torque": 3.0, "duration": 1.0}},
            ],
        },
        "push",
    )
    out = tmp_path / "push"
    run_experiment(RunOptions(scenario=scenario, out=out, seed=0))
    run = read_run(out)
    (engaged,) = _events(run, "fallback_engaged")
    assert 14.0 < engaged["t"] < 16.0
    released = _events(run, "fallback_released")
    assert released and released[0]["t"] > engaged["t"]
    controller = run.samples["controller"]
    assert "fallback" in set(controller) and controller[-1] == "pid"
    pitch = np.degrees(run.samples["pitch"][run.samples["t"] > 10.0])
    assert np.max(np.abs(pitch)) < 38.0  # never driven onto a stop


@pytest.mark.slow
def test_a_learner_killed_mid_run_is_restarted_and_the_loop_goes_on(tmp_path):
    import multiprocessing

    killed: list[int] = []

    def kill_the_learner_once(status):
        if not killed and status.t > 1.0:
            for child in multiprocessing.active_children():
                if child.name == "evoctl-learner":  # not the recorder process
                    child.kill()
                    killed.append(child.pid)

    out = tmp_path / "kill"
    summary = run_experiment(
        RunOptions(scenario=load_scenario("takeoff"), out=out, mode="realtime", duration=6.0),
        on_status=kill_the_learner_once,
    )
    run = read_run(out)
    assert killed, "no learner process to kill"
    assert _events(run, "learner_restarted")
    assert not summary["loop"]["details"]["faulted"]
    assert summary["loop"]["steps"] + summary["loop"]["overruns"] >= 590
    # The restart does not hold the loop up while the new worker starts (about 2 s here).
    assert summary["loop"]["overruns"] < 100


@pytest.mark.slow
def test_a_1khz_loop_feeds_the_learner_at_its_own_rate(tmp_path):
    out = tmp_path / "khz"
    summary = run_experiment(
        RunOptions(scenario=load_scenario("takeoff"), out=out, Ts=0.001, duration=16.0)
    )
    run = read_run(out)
    assert summary["loop"]["steps"] == 16_000
    assert summary["instances"], "the learner never ran"
    for inst in summary["instances"]:  # N = 1000 learner samples at 10 ms
        assert inst["T"] == pytest.approx(10.0 + inst["T_M"] + inst["T_C"])
    assert np.max(np.abs(np.degrees(run.samples["pitch"][run.samples["t"] > 10.0]))) < 2.0


def _steady(summary):
    """The summary without what the wall clock measures."""
    out = {k: v for k, v in summary.items() if k not in ("wall_time_s", "instances", "loop")}
    out["instances"] = [{k: v for k, v in i.items() if k not in ("T_M", "T_C", "T")}
                        for i in summary["instances"]]  # fmt: skip
    out["loop"] = {k: v for k, v in summary["loop"].items() if k != "details"}
    return out


def test_a_fast_run_without_a_directory_returns_the_same_summary(plant_change, tmp_path):
    summary, _ = plant_change
    bare = run_experiment(RunOptions(scenario=load_scenario("plant-change"), out=None, seed=15))
    assert _steady(bare) == _steady(summary)
    assert bare["model_replacements"] >= 1  # (the run did something to compare)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ConfigError, match="run directory"):
        run_experiment(
            RunOptions(scenario=load_scenario("takeoff"), out=None, mode="realtime", duration=0.1)
        )


def test_the_start_gains_are_tuned_once_per_model_seed_and_fallback(monkeypatch):
    # a process remembers them (a campaign's cells of one seed share the nominal model): the
    # run that finds them remembered flies what it would have tuned
    from dataclasses import replace

    import evoctl.runtime.run as run_module
    from evoctl.control.tune import start_gains
    from evoctl.runtime.streams import run_streams

    tuned = []

    def counted(*args, **kwargs):
        tuned.append(start_gains(*args, **kwargs)[0])
        return tuned[-1], None

    monkeypatch.setattr(run_module, "start_gains", counted)
    monkeypatch.setattr(run_module, "_START_GAINS", {})
    options = RunOptions(scenario=load_scenario("takeoff"), out=None, seed=7, duration=1.0)
    first = run_experiment(options)
    second = run_experiment(options)
    assert len(tuned) == 1
    assert first["final_gains"] == second["final_gains"]
    assert first["final_model"] == second["final_model"]
    nominal = from_params(options.scenario.params())
    fresh, _ = start_gains(nominal, rng=run_streams(7).start_tuning, fallback=options.initial_gains)
    assert run_module._start_gains(nominal, 7, options.initial_gains) == fresh == tuned[0]
    run_experiment(replace(options, seed=8))  # another seed: another stream
    run_module._start_gains(nominal._replace(a_p=-0.0), 7, options.initial_gains)  # another model
    run_module._start_gains(nominal._replace(a_p=0.0), 7, options.initial_gains)  # and another
    assert len(tuned) == 4 and len(run_module._START_GAINS) == 4
    run_experiment(replace(options, seed=None))  # fresh entropy: always tuned, never kept
    run_experiment(replace(options, seed=None))
    assert len(tuned) == 6 and len(run_module._START_GAINS) == 4
