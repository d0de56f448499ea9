"""Operator commands: validation, and their effect on a fast-mode run (scripted, deterministic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.record import read_run
from evoctl.runtime.operator import Budget, ConsoleLink, OperatorLimits, _State, validate
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

LIMITS = OperatorLimits()


def _state(**kw):
    base = dict(
        t=10.0,
        pitch_ref=0.0,
        yaw_ref=0.0,
        evolving=True,
        fallback=False,
        estop=False,
        has_excitation=True,
        last_setpoint_t=None,
        retune_pending=False,
        budget=Budget(5, 20),
    )
    base.update(kw)
    return _State(**base)


@pytest.mark.parametrize(
    ("cmd", "state", "why"),
    [
        ({"action": "setpoint", "pitch_deg": 38.5}, {}, "of the stops"),
        ({"action": "setpoint", "pitch_deg": -39.0}, {"pitch_ref": math.radians(-30)}, "stops"),
        ({"action": "setpoint", "pitch_deg": 25.0}, {}, "pitch step"),
        ({"action": "setpoint", "yaw_deg": 181.0}, {"yaw_ref": math.pi}, "beyond"),
        ({"action": "setpoint", "yaw_deg": 100.0}, {}, "yaw step"),
        ({"action": "setpoint", "pitch_deg": 1.0}, {"last_setpoint_t": 9.8}, "rate"),
        ({"action": "setpoint"}, {}, "needs"),
        ({"action": "setpoint", "pitch_deg": float("nan")}, {}, "finite"),
        ({"action": "setpoint", "pitch_deg": True}, {}, "finite"),
        ({"action": "halt"}, {"estop": True}, "arm first"),
        ({"action": "arm"}, {}, "nothing to arm"),
        ({"action": "halt"}, {"evolving": False}, "already halted"),
        ({"action": "resume"}, {}, "already evolving"),
        ({"action": "retune"}, {"evolving": False}, "resume first"),
        ({"action": "retune"}, {"retune_pending": True}, "already pending"),
        ({"action": "fallback"}, {"fallback": True}, "already drives"),
        ({"action": "pid"}, {}, "already drives"),
        ({"action": "excitation", "scale": 4.0}, {}, "outside"),
        ({"action": "excitation", "on": False}, {"has_excitation": False}, "no excitation"),
        ({"action": "fly"}, {}, "unknown action"),
        ({"action": "budget"}, {}, "needs scale"),
        ({"action": "budget", "scale": 0.05}, {}, "outside"),
        ({"action": "budget", "scale": 11.0}, {}, "outside"),
        ({"action": "budget", "scale": float("inf")}, {}, "finite"),
        ({"action": "budget", "scale": 1.0}, {}, "already 5 identification and 20 tuning"),
        ({"action": "budget", "scale": 2.0, "ident_generations": 3}, {}, "not both"),
        ({"action": "budget", "ident_generations": 0}, {}, "outside"),
        ({"action": "budget", "ident_generations": 51}, {}, r"outside \[1, 50\]"),
        ({"action": "budget", "tune_generations": 2.5}, {}, "whole number"),
        ({"action": "budget", "tune_generations": True}, {}, "whole number"),
        ({"action": "budget", "scale": 2.0}, {"budget": None}, "no genetic budget"),
        ({"action": "budget", "scale": 2.0}, {"learner_gave_up": True}, "given up"),
        ({"action": "budget", "scale": 2.0}, {"estop": True}, "arm first"),
    ],
)
def test_refusals_say_why(cmd, state, why):
    with pytest.raises(ConfigError, match=why):
        validate(cmd, _state(**state), LIMITS)


@settings(max_examples=200, deadline=None)
@given(
    p=st.floats(-90, 90, allow_nan=False),
    ref=st.floats(-35, 35),
    y=st.floats(-400, 400, allow_nan=False),
)
def test_an_accepted_set_point_is_inside_the_limits(p, ref, y):
    s = _state(pitch_ref=math.radians(ref))
    try:
        out = validate({"action": "setpoint", "pitch_deg": p, "yaw_deg": y}, s, LIMITS)
    except ConfigError:
        ok = abs(p) < 38.0 and abs(p - ref) <= 20.0 and abs(y) <= 90.0
        assert not ok  # refused only when a limit is broken
        return
    assert abs(math.degrees(out["pitch"])) < 40.5 - LIMITS.stop_margin_deg
    assert abs(math.degrees(out["pitch"]) - ref) <= LIMITS.pitch_step_deg + 1e-9
    assert abs(math.degrees(out["yaw"])) <= LIMITS.yaw_step_deg + 1e-9


@settings(max_examples=200, deadline=None)
@given(
    base=st.tuples(st.integers(1, 60), st.integers(1, 60)),
    scale=st.one_of(st.none(), st.floats(0.0, 12.0)),
    counts=st.tuples(st.none() | st.integers(-2, 700), st.none() | st.integers(-2, 700)),
)
def test_an_accepted_budget_stays_within_the_limits(base, scale, counts):
    budget = Budget(*base)
    cmd = {"action": "budget", "scale": scale}
    cmd.update(ident_generations=counts[0], tune_generations=counts[1])
    try:
        out = validate(cmd, _state(budget=budget), LIMITS)
    except ConfigError:
        return
    assert (scale is None) != (counts == (None, None))  # one form, never both or neither
    for new, old, n in zip((out["ident"], out["tune"]), base, counts, strict=True):
        assert isinstance(new, int) and 1 <= new <= max(1, 10 * old)
        if scale is not None:
            assert new == max(1, round(old * scale))
        elif n is not None:
            assert new == n
        else:
            assert new == old
    assert (out["ident"], out["tune"]) != base


class ScriptedChannel:
    """Stands for the console's channel: commands at given samples, records what is published."""

    def __init__(self, script):
        self.script = dict(script)  # poll number -> command
        self.polls = 0
        self.samples = 0
        self.messages = []

    def publish_sample(self, row):
        self.samples += 1

    def publish(self, message):
        self.messages.append(message)
        return True

    def commands(self):
        self.polls += 1
        cmd = self.script.get(self.polls)
        return [] if cmd is None else [{"id": self.polls, **cmd}]


def _run(tmp_path, name, channel):
    out = tmp_path / name
    link = None if channel is None else ConsoleLink(channel)
    opts = RunOptions(scenario=load_scenario("takeoff"), out=out, seed=5, duration=16.0)
    run_experiment(opts, console=link)
    return read_run(out)


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    script = {
        600: {"action": "setpoint", "pitch_deg": 5.0, "yaw_deg": 10.0},
        620: {"action": "setpoint", "pitch_deg": 6.0},  # too soon: refused (rate)
        700: {"action": "setpoint", "pitch_deg": 39.0},  # in the stop margin: refused
        800: {"action": "halt"},
        900: {"action": "fallback"},
        1000: {"action": "estop"},
        1050: {"action": "resume"},  # refused: stopped
        1200: {"action": "arm"},
    }
    channel = ScriptedChannel(script)
    run = _run(tmp_path_factory.mktemp("op"), "scripted", channel)
    return run, channel


def test_a_set_point_acts_from_the_next_sample_and_is_an_operator_event(scripted):
    run, _ = scripted
    s = run.samples
    k = 600  # poll k follows sample k - 1; the command acts from sample k on
    assert math.degrees(s["pitch_ref"][k - 1]) == pytest.approx(0.0)
    assert math.degrees(s["pitch_ref"][k]) == pytest.approx(5.0)
    assert math.degrees(s["yaw_ref"][k]) == pytest.approx(10.0)
    ops = [e for e in run.events if e["kind"] == "operator"]
    assert all(e["details"]["source"] == "operator" for e in ops)
    first = ops[0]
    assert first["details"]["accepted"] and first["t"] == pytest.approx(s["t"][k - 1])


def test_refusals_are_recorded_and_answered_with_the_reason(scripted):
    run, channel = scripted
    refused = [e for e in run.events if e["kind"] == "operator" and not e["details"]["accepted"]]
    reasons = [e["details"]["reason"] for e in refused]
    assert any(r.startswith("rate") for r in reasons)
    assert any("stops" in r for r in reasons)
    assert any("arm first" in r for r in reasons)
    replies = {m["id"]: m for m in channel.messages if m["op"] == "reply"}
    assert not replies[620]["ok"] and replies[620]["reason"].startswith("rate")
    assert replies[600]["ok"] and replies[1200]["ok"]
    # the set point held by the refused commands
    assert math.degrees(run.samples["pitch_ref"][750]) == pytest.approx(5.0)


def test_halt_and_fallback_go_through_the_supervisor(scripted):
    run, _ = scripted
    halts = [e for e in run.events if e["kind"] == "halt" and e["details"].get("source")]
    assert halts and halts[0]["reason"] == "operator: halt"
    fb = [e for e in run.events if e["kind"] == "fallback_engaged"]
    assert fb and fb[0]["details"]["source"] == "operator"
    ctrl = run.samples["controller"]
    assert ctrl[899] == "pid" and ctrl[900] == "fallback"
    # held until the operator hands back: never released automatically
    assert not [e for e in run.events if e["kind"] == "fallback_released"]


def test_the_emergency_stop_writes_0_V_until_armed(scripted):
    run, _ = scripted
    s = run.samples
    v = np.column_stack([s["v_pitch"], s["v_yaw"]])
    assert np.all(v[1000:1200] == 0.0)  # latched, excitation off too
    assert np.any(v[999] != 0.0) and np.any(v[1201:1210] != 0.0)
    # the plant falls back towards the stop while stopped
    assert math.degrees(s["pitch"][1199]) < math.degrees(s["pitch"][1000]) - 5.0


def _deterministic_until(summary, Ts=0.01):
    """Fast mode is deterministic while every instance takes under one period (run.py)."""
    slow = [
        i["t"] - i["T_M"] - i["T_C"] - Ts for i in summary["instances"] if i["T_M"] + i["T_C"] >= Ts
    ]
    return min(slow, default=math.inf)


def test_a_console_without_commands_changes_nothing(tmp_path):
    plain = _run(tmp_path, "plain", None)
    channel = ScriptedChannel({})
    watched = _run(tmp_path, "watched", channel)
    t = plain.samples["t"]
    # (a loaded machine may make an instance slower than a period: compare up to there)
    upto = min(_deterministic_until(plain.summary), _deterministic_until(watched.summary))
    keep = t < upto
    assert keep.sum() > 100
    for c in ("pitch", "yaw", "v_pitch", "v_yaw", "pitch_ref"):
        np.testing.assert_array_equal(plain.samples[c][keep], watched.samples[c][keep])
    assert channel.samples == len(watched.samples["t"])
    kinds = {m["op"] for m in channel.messages}
    assert {"hello", "status", "event"} <= kinds


def test_the_supervisor_s_operator_entry_points():
    from evoctl.control.tune import FALLBACK_GAINS
    from evoctl.models import from_params
    from evoctl.plants.heli2dof import get_params
    from evoctl.runtime.supervisor import Supervisor, SupervisorConfig

    sup = Supervisor(SupervisorConfig(), model=from_params(get_params()), gains=FALLBACK_GAINS)
    sup.on_sample(0.0, 0.0, 0.0, 0.0)  # the start's retune is pending
    with pytest.raises(ConfigError, match="pending"):
        sup.operator_command(0.5, "retune")
    assert sup.wants_instance(0.6) == (True, True)  # the start's tuning goes in flight
    (d,) = sup.operator_command(1.0, "retune")
    assert d.kind == "retune" and d.details == {"trigger": "operator", "source": "operator"}
    (d,) = sup.operator_command(2.0, "halt")
    assert d.kind == "halt" and not sup.evolving
    with pytest.raises(ConfigError):
        sup.operator_command(2.1, "halt")
    (d,) = sup.operator_command(3.0, "resume")
    assert d.kind == "resume" and sup.evolving
    (d,) = sup.operator_command(4.0, "fallback")
    assert d.kind == "fallback_engaged" and sup.fallback_active
    # tracking perfect for far longer than release_s: held, because the operator engaged it
    for k in range(1000):
        assert sup.on_sample(4.0 + 0.01 * k, 0.0, 0.0, 0.0) == []
    assert sup.fallback_active
    (d,) = sup.operator_command(20.0, "pid")
    assert d.kind == "fallback_released" and not sup.fallback_active
    with pytest.raises(ConfigError, match="already drives"):
        sup.operator_command(20.1, "pid")


def test_the_excitation_scale_multiplies_what_the_loop_adds():
    from evoctl.clock import SimClock
    from evoctl.runtime.loop import ControlLoop
    from tests.runtime.fakes import FakeIO, ScriptedController

    rng = np.random.default_rng(8)
    exc = rng.uniform(-3, 3, size=(50, 2))
    clock = SimClock()
    io = FakeIO(clock)
    loop = ControlLoop(io, ScriptedController([(1.0, -2.0)]), clock, excitation=exc)
    written = []
    for k, g in enumerate([1.0] * 10 + [0.0] * 10 + [2.5] * 10):
        loop.excitation_scale = g
        assert loop.step()
        written.append(io.writes[-1])
        expect = np.clip(np.array([1.0, -2.0]) + g * exc[k], [-24, -15], [24, 15])
        np.testing.assert_allclose(written[-1], expect, rtol=0, atol=1e-12)
    assert np.all(np.array(written[10:20]) == [1.0, -2.0])  # off: the controller alone


def _budget_run(tmp_path, name):
    """A fast run whose operator cuts the genetic budget at t = 12 s, then asks for a retune.

    (Before the tracking is good enough for the supervisor to halt the genetic loops, at about
    15 s: a retune is refused while they are halted.)
    """
    channel = ScriptedChannel(
        {1200: {"action": "budget", "scale": 0.4}, 1300: {"action": "retune"}}
    )
    out = tmp_path / name
    opts = RunOptions(scenario=load_scenario("takeoff"), out=out, seed=3, duration=30.0)
    run_experiment(opts, console=ConsoleLink(channel))
    return read_run(out), channel


def test_a_budget_command_sets_the_generations_of_the_next_instances(tmp_path):
    run, channel = _budget_run(tmp_path, "a")
    cmd, retune = [e for e in run.events if e["kind"] == "operator"]
    assert retune["details"]["accepted"]
    assert cmd["details"]["source"] == "operator" and cmd["details"]["accepted"]
    assert cmd["details"]["applied"] == {"ident_generations": 2, "tune_generations": 8,
                                         "scale": 0.4}  # fmt: skip
    t_cmd = cmd["t"]
    inst = [e for e in run.events if e["kind"] == "instance"]
    # the outcome of a request made before the command arrives after it: sort by request time
    before = [e for e in inst if e["details"]["window"][1] < t_cmd - 0.02]
    after = [e for e in inst if e["details"]["window"][1] > t_cmd]
    assert before and after, [e["details"]["window"] for e in inst]
    for e, (ident, tune) in [(e, (5, 20)) for e in before] + [(e, (2, 8)) for e in after]:
        d = e["details"]
        assert d["generations"]["ident"] == ident
        # the history has one entry per generation (the first instance: plus its initial rating)
        extra = 1 if d["index"] == 0 else 0
        assert len(d["ident_history"]["best"]) == ident + extra
        if d["tune_history"] is not None:
            assert d["generations"]["tune"] == tune
            assert len(d["tune_history"]["best"]) == tune + 1
    assert any(e["details"]["tune_history"] is not None for e in after)  # the retune
    replies = [m for m in channel.messages if m["op"] == "reply"][:1]
    assert replies == [{"op": "reply", "id": 1200, "ok": True, "reason": "", "t": t_cmd,
                        "applied": cmd["details"]["applied"]}]  # fmt: skip
    budgets = [m["budget"] for m in channel.messages if m["op"] == "status"]
    assert budgets[0]["ident_generations"] == 5 and budgets[-1]["ident_generations"] == 2
    assert run.meta["config"]["budget"]["ident_generations"] == 5  # the run's own stays recorded


def test_a_run_with_a_budget_command_stays_deterministic(tmp_path):
    a, _ = _budget_run(tmp_path, "a")
    b, _ = _budget_run(tmp_path, "b")
    for column in a.samples:
        np.testing.assert_array_equal(a.samples[column], b.samples[column], err_msg=column)

    def events(run):  # T_M, T_C, T: measured on the host
        wall = {"T_M", "T_C", "T"}
        return [{**e, "details": {k: v for k, v in e["details"].items() if k not in wall}}
                for e in run.events]  # fmt: skip

    assert events(a) == events(b)
