"""Tests of the supervisor's decisions (pure logic, simulated times)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.control.tune import DEFAULT_BOUNDS, FALLBACK_GAINS, TuneResult
from evoctl.control.validate import Validation, validate_candidate
from evoctl.errors import ConfigError
from evoctl.ga.result import History
from evoctl.ident.identify import IdentStep
from evoctl.models.linear import LinearModel, from_params
from evoctl.plants.heli2dof import get_params
from evoctl.runtime.events import DECISION_KINDS, EventKind
from evoctl.runtime.supervisor import (
    Decision,
    ModelChoice,
    Supervisor,
    SupervisorConfig,
    should_replace,
)

MODEL = from_params(get_params())
OTHER = MODEL._replace(k11=0.7 * MODEL.k11)
GOOD = DecoupledGains(PIDGains(200.0, 2.0, 0.05), PIDGains(150.0, 1.0, 0.1))
DEG = math.pi / 180.0


def _step(criterion: float, current: float, model: LinearModel = OTHER) -> IdentStep:
    return IdentStep(model=model, criterion=criterion, current_criterion=current, T_M=1e-4, nfev=60)


def _validation(passed: bool, itae: float, live: float | None) -> Validation:
    return Validation(
        passed=passed,
        reasons=() if passed else ("closed-loop pole modulus 1.2 exceeds the margin 0.995",),
        max_pole_modulus=0.9 if passed else 1.2,
        itae=itae,
        live_itae=live,
        improvement=None if live is None else 1.0 - itae / live,
    )


def _result(
    gains: DecoupledGains = GOOD,
    *,
    itae: float = 0.08,
    live_itae: float | None = 0.2,
    validation: Validation | None = None,
) -> TuneResult:
    v = validation if validation is not None else _validation(True, itae, live_itae)
    return TuneResult(
        gains=gains,
        itae=itae,
        T_C=1e-3,
        validation=v,
        run=None,  # type: ignore[arg-type]  # the supervisor never reads the trajectory
        history=History(np.zeros(2), np.zeros(2)),
        nfev=30,
        nit=1,
        population=np.zeros((2, 6)),
        population_fitness=np.zeros(2),
        initial_fitness=np.zeros(2),
        n_injected=2,
        live_itae=live_itae,
        fallback_itae=0.3,
        notes=(),
    )


def _kinds(ds: list[Decision]) -> list[str]:
    return [d.kind for d in ds]


def _sup(**kw: object) -> Supervisor:
    # Unit tests of one rule at a time: no minimum evolution time, instances back to back,
    # unless a test sets them.
    kw.setdefault("min_evolve_s", 0.0)
    kw.setdefault("instance_interval_s", 0.0)
    return Supervisor(SupervisorConfig(**kw), model=MODEL, gains=FALLBACK_GAINS)  # type: ignore[arg-type]


def _settled(sup: Supervisor, t: float = 0.0) -> float:
    """Run the start retune and one confirming identification; return the time reached."""
    assert _kinds(sup.on_sample(t, 0.0, 0.0, 0.0)) == ["retune"]
    assert sup.wants_instance(t) == (True, True)
    assert sup.on_identification(t, _step(-30.0, -30.0, MODEL)) == []
    assert _kinds(sup.on_tuning(t, _result(), model=MODEL)) == ["gains_applied"]
    return t


def _feed(sup: Supervisor, t0: float, t1: float, ep: float, ey: float, ts: float = 0.01) -> list:
    out = []
    for k in range(round((t1 - t0) / ts)):
        t = t0 + k * ts
        out += [(t, d) for d in sup.on_sample(t, ep, ey, 0.0)]
    return out


# -- model replacement ----------------------------------------------------------------------


def test_substantially_better_model_replaces_and_retunes() -> None:
    sup = _sup()
    ds = sup.on_identification(5.0, _step(-31.2, -29.8))
    assert _kinds(ds) == ["model_replaced", "retune"]
    assert sup.model == OTHER
    assert ds[0].details["criterion"] == -31.2 and ds[0].details["previous_criterion"] == -29.8
    assert "-31.2 < -29.8 - 0.5" in ds[0].reason
    assert ds[1].details == {"trigger": "model replaced"}
    # The retune is pending for the next instance (the start retune was already taken).
    assert sup.retune_pending == "model replaced"


def test_marginal_model_does_not_replace() -> None:
    sup = _sup()
    assert sup.on_identification(5.0, _step(-30.2, -29.8)) == []
    assert sup.model == MODEL
    assert sup.on_identification(5.0, _step(float("nan"), -29.8)) == []
    assert sup.on_identification(5.0, _step(float("inf"), -29.8)) == []
    assert sup.model == MODEL


@given(
    crit=st.floats(-60, 0, allow_nan=False),
    cur=st.floats(-60, 0, allow_nan=False),
    margin=st.floats(0, 3),
)
def test_replacement_rule_is_the_margin(crit: float, cur: float, margin: float) -> None:
    step = _step(crit, cur)
    assert should_replace(step, margin) == (crit < cur - margin)
    kept = ModelChoice(MODEL, MODEL, margin).kept(step)
    assert kept == (OTHER if crit < cur - margin else MODEL)


def test_replacement_within_a_tuning_instance_is_that_instance_s_retune() -> None:
    sup = _sup()
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    assert sup.wants_instance(0.0) == (True, True)
    ds = sup.on_identification(0.0, _step(-35.0, -30.0))
    assert _kinds(ds) == ["model_replaced", "retune"]
    assert sup.retune_pending is None  # the learner tuned on the new model already
    assert _kinds(sup.on_tuning(0.0, _result(), model=OTHER)) == ["gains_applied"]


# -- gains ------------------------------------------------------------------------------------


def test_validated_gains_go_live_with_a_new_version() -> None:
    sup = _sup()
    ds = sup.on_tuning(1.0, _result(), model=MODEL)
    assert _kinds(ds) == ["gains_applied"]
    assert sup.gains == GOOD and sup.gains_version == 1
    assert ds[0].details["version"] == 1
    assert ds[0].details["gains"]["pitch"]["kp"] == 200.0


def test_failed_validation_is_rejected_with_its_reasons() -> None:
    sup = _sup()
    res = _result(validation=_validation(False, 0.05, 0.2))
    ds = sup.on_tuning(1.0, res, model=MODEL)
    assert _kinds(ds) == ["gains_rejected"]
    assert any("pole modulus" in r for r in ds[0].details["reasons"])
    assert sup.gains == FALLBACK_GAINS and sup.gains_version == 0


gain = st.one_of(
    st.floats(-1e6, 1e6),
    st.floats(0.0, 300.0),
    st.sampled_from([0.0, -1.0, 1e9, float("nan"), float("inf")]),
)


@settings(max_examples=200, deadline=None)
@given(
    row=st.lists(gain, min_size=6, max_size=6),
    itae=st.one_of(st.floats(0, 1e9), st.just(float("nan"))),
)
def test_a_candidate_that_fails_validation_is_never_applied(row: list[float], itae: float) -> None:
    # Real validation of random (mostly unstable, out-of-bounds or non-finite) gain sets.
    v = validate_candidate(row, itae, MODEL, ts=0.01, bounds=DEFAULT_BOUNDS, live_itae=0.2)
    gains = DecoupledGains(PIDGains(*row[:3]), PIDGains(*row[3:]))
    sup = _sup()
    ds = sup.on_tuning(10.0, _result(gains, itae=itae, live_itae=0.2, validation=v), model=MODEL)
    if not v.passed:
        assert _kinds(ds) == ["gains_rejected"]
        assert sup.gains == FALLBACK_GAINS and sup.gains_version == 0
        assert set(v.reasons) <= set(ds[0].details["reasons"])


def test_unstable_candidate_from_validation_is_rejected() -> None:
    unstable = [300.0, 0.0, 1.0, 300.0, 0.0, 1.0]  # kd/T = 100 per step: far outside |z| < 1
    v = validate_candidate(unstable, 0.01, MODEL, ts=0.01, bounds=DEFAULT_BOUNDS, live_itae=0.2)
    assert not v.passed and v.max_pole_modulus > 1.0
    sup = _sup()
    gains = DecoupledGains(PIDGains(*unstable[:3]), PIDGains(*unstable[3:]))
    assert _kinds(sup.on_tuning(1.0, _result(gains, itae=0.01, validation=v), model=MODEL)) == [
        "gains_rejected"
    ]
    assert sup.gains_version == 0


def test_hysteresis_needs_a_real_improvement() -> None:
    sup = _sup(min_improvement=0.05)
    ds = sup.on_tuning(1.0, _result(itae=0.197, live_itae=0.2), model=MODEL)  # 1.5 % better
    assert _kinds(ds) == ["gains_rejected"]
    assert "hysteresis" in ds[0].reason
    assert _kinds(sup.on_tuning(1.0, _result(itae=0.18, live_itae=0.2), model=MODEL)) == [
        "gains_applied"
    ]
    # The same gains again are no swap.
    ds = sup.on_tuning(10.0, _result(itae=0.1, live_itae=0.2), model=MODEL)
    assert _kinds(ds) == ["gains_rejected"] and "same gains" in ds[0].reason


def test_without_the_live_itae_nothing_goes_live() -> None:
    sup = _sup()
    ds = sup.on_tuning(1.0, _result(live_itae=None), model=MODEL)
    assert _kinds(ds) == ["gains_rejected"]


def test_stale_model_is_rejected() -> None:
    sup = _sup()
    ds = sup.on_tuning(1.0, _result(), model=OTHER)
    assert _kinds(ds) == ["gains_rejected"] and "stale" in ds[0].reason


@pytest.mark.parametrize("axis", [0, 1])
def test_a_candidate_without_integral_action_is_rejected(axis: int) -> None:
    # Valid and 60 % better on the model, but ki = 0 on one axis: the integral voltage that
    # holds the hover could not be handed over (PID.set_gains), so the axis would keep an offset.
    pid = [GOOD.pitch, GOOD.yaw]
    pid[axis] = PIDGains(pid[axis].kp, 0.0, pid[axis].kd)
    sup = _sup()
    ds = sup.on_tuning(1.0, _result(DecoupledGains(*pid)), model=MODEL)
    assert _kinds(ds) == ["gains_rejected"]
    assert ds[0].details["reasons"] == [
        f"no integral action on {('pitch', 'yaw')[axis]} (kp ki = 0): the integral voltage "
        "that holds the hover cannot be handed over"
    ]
    assert sup.gains == FALLBACK_GAINS and sup.gains_version == 0
    assert _kinds(sup.on_tuning(1.0, _result(), model=MODEL)) == ["gains_applied"]


def test_dwell_between_swaps_and_retry() -> None:
    sup = _sup(min_dwell_s=2.0)
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    assert sup.wants_instance(10.0) == (True, True)
    assert _kinds(sup.on_tuning(10.0, _result(), model=MODEL)) == ["gains_applied"]
    other = DecoupledGains(PIDGains(250.0, 2.0, 0.05), PIDGains(150.0, 1.0, 0.1))
    sup.on_identification(11.0, _step(-36.0, -30.0))  # new model: retune pending
    # Within the dwell time the retune waits: gains tuned now could not go live.
    assert sup.wants_instance(11.0) == (True, False)
    assert sup.retune_pending == "model replaced"
    # A result that arrives within the dwell anyway is held back and asks for a later tuning.
    ds = sup.on_tuning(11.0, _result(other), model=OTHER)
    assert _kinds(ds) == ["gains_rejected"] and "dwell" in ds[0].reason
    assert sup.gains == GOOD
    assert sup.retune_pending == "model replaced"
    assert sup.wants_instance(12.5) == (True, True)
    assert _kinds(sup.on_tuning(12.5, _result(other), model=OTHER)) == ["gains_applied"]
    assert sup.gains == other and sup.gains_version == 2


# -- halt and resume --------------------------------------------------------------------------


def test_halt_after_satisfactory_tracking_then_resume_on_deterioration() -> None:
    sup = _sup(hold_s=5.0, metric_window_s=2.0)
    _settled(sup)
    events = _feed(sup, 0.01, 10.0, 0.1 * DEG, 0.2 * DEG)
    halts = [(t, d) for t, d in events if d.kind == "halt"]
    assert len(halts) == 1
    t_halt = halts[0][0]
    assert t_halt == pytest.approx(2.0 + 5.0, abs=0.02)  # window filled, then hold_s
    assert not sup.evolving
    assert sup.wants_instance(t_halt + 1.0) == (False, False)
    # Deterioration: 3 deg RMS on pitch is beyond max(1 deg, 3 x 0.1 deg).
    events = _feed(sup, 10.0, 13.0, 3.0 * DEG, 0.2 * DEG)
    kinds = [d.kind for _, d in events]
    assert kinds[:2] == ["resume", "retune"]
    assert events[1][1].details == {"trigger": "tracking degraded"}
    assert sup.evolving
    assert sup.wants_instance(13.0) == (True, True)


def test_no_halt_without_a_confirmed_model_or_with_bad_tracking() -> None:
    sup = _sup(hold_s=1.0)
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    # The start retune is still pending: never halt.
    assert not [d for _, d in _feed(sup, 0.01, 8.0, 0.0, 0.0) if d.kind == "halt"]
    sup2 = _sup(hold_s=1.0)
    _settled(sup2)
    errs = _feed(sup2, 0.01, 8.0, 0.7 * DEG, 0.0)  # between satisfied (0.5) and retune (1.0)
    assert not [d for _, d in errs if d.kind in ("halt", "resume", "retune")]


def test_degraded_tracking_while_evolving_retunes_at_a_bounded_rate() -> None:
    sup = _sup(retune_interval_s=5.0)
    _settled(sup)
    events = _feed(sup, 0.01, 14.0, 2.0 * DEG, 0.0)
    retunes = [t for t, d in events if d.kind == "retune"]
    assert retunes and retunes[0] == pytest.approx(2.0, abs=0.02)
    # Later ones only after the pending retune was taken and the interval passed.
    assert len(retunes) == 1
    assert sup.wants_instance(14.0) == (True, True)
    sup.on_tuning(14.0, _result(itae=0.19, live_itae=0.2), model=MODEL)  # rejected: hysteresis
    more = [t for t, d in _feed(sup, 14.0, 20.0, 2.0 * DEG, 0.0) if d.kind == "retune"]
    assert more == [pytest.approx(14.0, abs=0.02)]


def test_a_setpoint_change_is_not_a_deterioration() -> None:
    sup = _sup(hold_s=2.0, reference_grace_s=3.0)
    _settled(sup)
    ts = 0.01
    t = 0.0
    for k in range(1, 600):  # hold still at 0 until halted
        t = k * ts
        sup.on_sample(t, 0.0, 0.0, 0.0, pitch_ref=0.0, yaw_ref=0.0)
    assert not sup.evolving
    kinds = []
    for k in range(1, 300):  # a 10 deg step, error decaying over 1 s
        tk = t + k * ts
        e = 10.0 * DEG * math.exp(-k * ts / 0.3)
        kinds += _kinds(sup.on_sample(tk, e, 0.0, 0.0, pitch_ref=10.0 * DEG, yaw_ref=0.0))
    assert "resume" not in kinds and "fallback_engaged" not in kinds


# -- fallback ---------------------------------------------------------------------------------


def test_takeoff_from_the_stop_does_not_engage_the_fallback() -> None:
    sup = _sup()
    kinds = []
    for k in range(300):  # pitch rises from the stop, error from 40.5 deg to 0
        frac = k / 300.0
        pitch = -40.5 * DEG * (1.0 - frac)
        kinds += _kinds(sup.on_sample(k * 0.01, -pitch, 0.0, pitch))
    assert "fallback_engaged" not in kinds


def test_fallback_engages_on_a_breach_and_releases_after_release_s() -> None:
    sup = _sup(envelope_deg=(15.0, 45.0), release_fraction=0.3, release_s=3.0, hold_s=1.0)
    _settled(sup)
    _feed(sup, 0.01, 5.0, 0.0, 0.0)
    assert not sup.evolving  # halted
    ds = sup.on_sample(5.0, 16.0 * DEG, 0.0, 0.0)
    assert _kinds(ds) == ["fallback_engaged", "resume", "retune"]
    assert sup.fallback_active and sup.evolving
    assert ds[0].details["error_pitch_deg"] == pytest.approx(16.0)
    # Inside the envelope but not the release envelope (4.5 deg): stays engaged.
    assert not _feed(sup, 5.01, 10.0, 6.0 * DEG, 0.0)
    assert sup.fallback_active
    events = _feed(sup, 10.0, 14.0, 1.0 * DEG, 1.0 * DEG)
    rel = [(t, d) for t, d in events if d.kind == "fallback_released"]
    assert len(rel) == 1 and rel[0][0] == pytest.approx(13.0, abs=0.02)
    assert not sup.fallback_active
    # The dwell counts from the hand-back.
    assert _kinds(sup.on_tuning(rel[0][0] + 1.0, _result(GOOD._replace()), model=MODEL)) == [
        "gains_rejected"
    ]


def test_fallback_engages_near_the_stops_and_on_non_finite_errors() -> None:
    sup = _sup()
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    assert _kinds(sup.on_sample(0.01, 0.0, 0.0, 39.0 * DEG))[0] == "fallback_engaged"
    sup2 = _sup()
    sup2.on_sample(0.0, 0.0, 0.0, 0.0)
    assert _kinds(sup2.on_sample(0.01, float("nan"), 0.0, 0.0))[0] == "fallback_engaged"


def test_yaw_breach_engages() -> None:
    sup = _sup()
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    ds = sup.on_sample(0.01, 0.0, -50.0 * DEG, 0.0)
    assert ds[0].kind == "fallback_engaged" and "yaw" in ds[0].reason


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="satisfied_error_deg"):
        SupervisorConfig(satisfied_error_deg=(2.0, 1.0), retune_error_deg=(1.0, 2.0))
    with pytest.raises(ConfigError, match="min_dwell_s"):
        SupervisorConfig(min_dwell_s=-1.0)
    with pytest.raises(ConfigError, match="envelope_deg"):
        SupervisorConfig(envelope_deg=(15.0, float("nan")))


def test_no_halt_before_min_evolve_s_after_a_resume() -> None:
    sup = _sup(hold_s=1.0, metric_window_s=1.0, min_evolve_s=10.0)
    _settled(sup)
    events = _feed(sup, 0.01, 9.0, 0.0, 0.0)
    assert not [d for _, d in events if d.kind == "halt"]  # satisfied, but too soon
    events = _feed(sup, 9.0, 12.0, 0.0, 0.0)
    (t_halt,) = [t for t, d in events if d.kind == "halt"]
    assert t_halt >= 10.0


def test_the_monitor_resumes_when_the_halted_model_stops_fitting() -> None:
    sup = _sup(hold_s=1.0, metric_window_s=1.0, monitor_threshold=3.0)
    _settled(sup)
    events = _feed(sup, 0.01, 5.0, 0.0, 0.0)
    assert [d.kind for _, d in events].count("halt") == 1 and not sup.evolving
    assert sup.on_monitor(5.0, -36.0) == []  # the level at the halt
    assert sup.on_monitor(5.5, -34.0) == []  # within the threshold
    ds = sup.on_monitor(6.0, -32.5)  # 3.5 nat worse: the plant changed
    assert _kinds(ds) == ["resume", "retune"] and sup.evolving
    assert sup.on_monitor(6.5, -20.0) == []  # ignored while evolving
    assert sup.on_monitor(7.0, float("nan")) == []


def test_a_setpoint_step_beyond_the_envelope_is_not_a_breach() -> None:
    sup = _sup(envelope_deg=(15.0, 45.0), reference_grace_s=3.0)
    d2r = math.pi / 180.0
    sup.on_sample(0.0, 0.0, 0.0, 0.0, pitch_ref=0.0, yaw_ref=0.0)
    # a 50 deg yaw step: the error jumps to 50 deg at once
    ds = sup.on_sample(0.01, 0.0, 50 * d2r, 0.0, pitch_ref=0.0, yaw_ref=50 * d2r)
    assert "fallback_engaged" not in _kinds(ds) and not sup.fallback_active
    # ...but a push of the same size later, with no set-point change, is one
    ds = sup.on_sample(5.0, 0.0, 50 * d2r, 0.0, pitch_ref=0.0, yaw_ref=50 * d2r)
    assert "fallback_engaged" in _kinds(ds)


def test_a_model_that_fits_much_worse_than_before_is_not_confirmed() -> None:
    sup = _sup(monitor_threshold=3.0)
    sup.on_identification(0.0, _step(-36.0, -36.0, MODEL))  # kept, rated -36
    assert sup.model_confirmed
    sup.on_identification(1.0, _step(-30.2, -30.0, MODEL))  # kept, but 6 nat worse
    assert not sup.model_confirmed


def test_replacements_stay_within_a_factor_of_the_anchor_model() -> None:
    sup = _sup()
    assert sup.anchor == MODEL
    step = MODEL._replace(k11=MODEL.k11 * 0.6)
    assert _kinds(sup.on_identification(0.0, _step(-36.0, -30.0, step))) == [
        "model_replaced",
        "retune",
    ]
    # a second step down would put k11 at 0.36 x the anchor's: refused, however good its fit
    further = MODEL._replace(k11=MODEL.k11 * 0.36)
    assert sup.on_identification(1.0, _step(-40.0, -36.0, further)) == []
    assert sup.model.k11 == pytest.approx(MODEL.k11 * 0.6)


def test_each_halt_takes_its_own_monitor_level() -> None:
    # A resume by degraded tracking forgets the level of the halt before: the next halt is
    # levelled by the first rating after it (with the model's best fit, -30 here).
    sup = _sup(hold_s=1.0, metric_window_s=1.0, monitor_threshold=3.0)
    _settled(sup)
    assert [d.kind for _, d in _feed(sup, 0.01, 5.0, 0.0, 0.0)].count("halt") == 1
    assert sup.on_monitor(5.0, -40.0) == []  # a level well below the model's best
    assert sup.on_monitor(5.5, -38.0) == []
    events = _feed(sup, 5.5, 8.0, 2.0 * DEG, 0.0)  # tracking degrades: resume
    assert [d.kind for _, d in events][:2] == ["resume", "retune"] and sup.evolving
    assert sup.wants_instance(8.0) == (True, True)
    assert sup.on_identification(8.0, _step(-30.0, -30.0, MODEL)) == []
    new = DecoupledGains(PIDGains(220.0, 2.0, 0.05), PIDGains(150.0, 1.0, 0.1))
    assert _kinds(sup.on_tuning(8.0, _result(new), model=MODEL)) == ["gains_applied"]
    assert [d.kind for _, d in _feed(sup, 8.0, 20.0, 0.0, 0.0)].count("halt") == 1
    # -30 would be 10 nat above the first halt's level; it is this halt's own level
    assert sup.on_monitor(20.0, -30.0) == []
    assert sup.on_monitor(20.5, -28.0) == [] and not sup.evolving
    assert _kinds(sup.on_monitor(21.0, -26.5)) == ["resume", "retune"]


def test_gains_whose_model_is_unknown_are_refused() -> None:
    sup = _sup()
    (d,) = sup.on_tuning(1.0, _result(), model=None)
    assert d.kind == "gains_rejected" and "unknown model" in d.reason
    assert sup.gains == FALLBACK_GAINS


def test_gains_tuned_on_a_model_replaced_since_are_stale() -> None:
    # The instance tuned on MODEL; the model was replaced (by another instance's
    # identification) before its result was reviewed.
    sup = _sup()
    sup.on_sample(0.0, 0.0, 0.0, 0.0)
    assert sup.wants_instance(0.0) == (True, True)
    assert _kinds(sup.on_identification(0.5, _step(-36.0, -30.0))) == ["model_replaced", "retune"]
    (d,) = sup.on_tuning(1.0, _result(), model=MODEL)
    assert d.kind == "gains_rejected" and d.details["reasons"] == [
        "tuned on a stale model (not the supervisor's current one)"
    ]
    (d,) = sup.on_tuning(1.0, _result(), model=OTHER)
    assert d.kind == "gains_applied" and sup.gains == GOOD


def test_decision_kinds_are_the_event_strings() -> None:
    assert {k.value for k in DECISION_KINDS} == {
        "model_replaced",
        "retune",
        "gains_applied",
        "gains_rejected",
        "halt",
        "resume",
        "fallback_engaged",
        "fallback_released",
    }
    d = Decision("halt", "why", {})
    assert d.kind is EventKind.HALT and d.kind == "halt" and json.dumps(d.kind) == '"halt"'
    for bad in ("start", "instance", "halted", ""):
        with pytest.raises(ConfigError, match="not a decision kind"):
            Decision(bad, "", {})


json_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**6), 10**6), st.floats(allow_nan=False), st.text()
)
json_value = st.recursive(
    json_scalar,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=200, deadline=None)
@given(
    kind=st.sampled_from(sorted(DECISION_KINDS)),
    reason=st.text(),
    details=st.dictionaries(st.text(max_size=8), json_value, max_size=4),
)
def test_a_decision_round_trips_through_its_dict_and_json(
    kind: str, reason: str, details: dict
) -> None:
    d = Decision(kind, reason, details)
    doc = d.as_dict()
    assert type(doc["kind"]) is str and doc == {"kind": kind, "reason": reason, "details": details}
    assert Decision.from_dict(doc) == d
    assert Decision.from_dict(json.loads(json.dumps({"t": 1.0, **doc}))) == d


def test_every_operator_decision_names_its_source() -> None:
    sup = _sup()
    _settled(sup)
    ds = []
    for t, action in enumerate(("retune", "halt", "resume", "fallback", "pid")):
        ds += sup.operator_command(float(t + 1), action)
    assert _kinds(ds) == ["retune", "halt", "resume", "fallback_engaged", "fallback_released"]
    assert all(d.details["source"] == "operator" for d in ds)
    assert all(d.reason.startswith("operator") for d in ds)
    with pytest.raises(ConfigError, match="not a supervisor action"):
        sup.operator_command(9.0, "land")
