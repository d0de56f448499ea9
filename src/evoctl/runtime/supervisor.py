"""The supervisor: what the runtime does with the learning layer's results and the tracking error.

Pure decision logic (no clock, no process, no I/O): the caller passes times and measurements,
the supervisor returns :class:`Decision` objects whose ``kind`` is an event kind of
docs/run-directory.md and whose ``reason`` states the numbers. ``evoctl run`` turns them into
events, posts applied gains to the loop's mailbox and switches the controller.

Rules (thresholds in :class:`SupervisorConfig`):

- **Model replacement** (paper section 3.2, "replaced whenever substantial difference ... is
  detected"): the evolved model replaces the current one when its eq. 5 criterion on the *same*
  window is lower by at least ``replace_improvement`` nat; a replacement triggers a retune.
- **Gains** (docs/safety.md, G9): a tuned gain set goes live only if its validation passed
  (finite, within bounds, closed-loop poles within the margin on the model, not diverged, 5 %
  better ITAE than the live gains on the same model), it was tuned on the supervisor's current
  model, it beats the live gains' ITAE by ``min_improvement`` (hysteresis, Morse-Mayne-Goodwin),
  and at least ``min_dwell_s`` passed since the last swap (dwell). Everything else is
  ``gains_rejected`` with every reason.
- **Halt / resume** (paper section 3.4): the genetic loops halt once the RMS tracking error over
  the last ``metric_window_s`` stays below ``satisfied_error_deg`` for ``hold_s`` with a
  confirmed model and no retune outstanding; they resume (with a retune) when that RMS exceeds
  ``max(retune_error_deg, retune_factor x`` the RMS at the halt ``)``. While evolving, the same
  test triggers a retune at most every ``retune_interval_s``.
- **Fallback** (Simplex, docs/safety.md, G10): once the errors have been inside the envelope
  (so that the take-off from the stop does not trip it), an error beyond ``envelope_deg`` or a
  pitch within ``stop_margin_deg`` of the stops engages the fallback controller at once; it is
  released when the errors stay within ``release_fraction`` of the envelope for ``release_s``,
  and the dwell restarts then (no swap right after the hand-back).

References
----------
Tan, Cheong and Peng, sections 3.1-3.4; docs/safety.md,
G9-G11; docs/run-directory.md (event kinds and details).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from evoctl.control.gainsfile import gains_to_dict
from evoctl.control.pid import DecoupledGains
from evoctl.control.tune import TuneResult
from evoctl.errors import ConfigError
from evoctl.ident.identify import IdentStep
from evoctl.models.linear import LinearModel, check_model
from evoctl.plants.heli2dof import PITCH_STOP_DEG

__all__ = [
    "DEFAULT_REPLACE_IMPROVEMENT",
    "MAX_MODEL_STEP",
    "Decision",
    "Supervisor",
    "SupervisorConfig",
    "should_replace",
    "tune_model_for",
]

DEFAULT_REPLACE_IMPROVEMENT = 0.5
"""Default model-replacement margin (nat of eq. 5): the new model's prediction-error covariance
has a determinant at least ``1 - exp(-0.5)`` = 39 % smaller on the same window. Smaller margins
swap on the GA's noise (two models within 0.1-0.3 nat of each other predict alike); with 0.5 the
loop still follows a 30 % drop of K_pp within tens of instances (tests/runtime)."""


MAX_MODEL_STEP = 2.0
"""Largest factor by which the model's gains and rates may move away from the anchor model.

The anchor is the model at the start and at each halt (:attr:`Supervisor.anchor`). A genetic
instance of the paper's size (10 x 5) on a window that straddles a change of the plant, or that
holds the response to an unmeasured disturbance torque, can find a model far off (k11 a quarter
of its value, say) that fits that window better than the running one, and a chain of such
replacements would drift without bound; counting the limit from the anchor keeps such outliers
out while a real change (30 % on K_pp) is followed."""

_STEP_LIMITED = ("k11", "k22", "a_p", "a_y")


def should_replace(
    step: IdentStep,
    improvement: float = DEFAULT_REPLACE_IMPROVEMENT,
    current: LinearModel | None = None,
) -> bool:
    """Tell whether the evolved model is substantially better than the current one.

    True when ``step.criterion < step.current_criterion - improvement`` (both on the same
    window), or when no current model was rated (``current_criterion`` NaN) and the criterion is
    finite; never for a non-finite criterion, nor for a model with warnings (``step.warnings``:
    a transient left out, a poor fit, a parameter on its bound), nor, when ``current`` is given,
    for a model whose k11, k22, a_p or a_y differ from it by more than :data:`MAX_MODEL_STEP`
    times (the last guard).
    """
    c = float(step.criterion)
    if not math.isfinite(c) or step.warnings:
        return False
    if current is not None:
        for name in _STEP_LIMITED:
            new, old = getattr(step.model, name), getattr(current, name)
            if old > 0 and not (old / MAX_MODEL_STEP <= new <= old * MAX_MODEL_STEP):
                return False
    cur = float(step.current_criterion)
    if math.isnan(cur):
        return True
    return c < cur - improvement


def tune_model_for(
    step: IdentStep,
    model: LinearModel,
    improvement: float = DEFAULT_REPLACE_IMPROVEMENT,
    anchor: LinearModel | None = None,
) -> LinearModel:
    """Return the model kept after ``step``: the evolved one if it replaces ``model``.

    ``anchor`` is the model the step limit counts from (:attr:`Supervisor.anchor`; ``model``
    when not given).
    """
    limit_from = model if anchor is None else anchor
    return step.model if should_replace(step, improvement, limit_from) else model


def _pair(value: Any, name: str, *, positive: bool = True) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"SupervisorConfig.{name} must be a pair of numbers, got {value!r}"
        ) from None
    for v in (a, b):
        if not math.isfinite(v) or (positive and v <= 0.0):
            raise ConfigError(
                f"SupervisorConfig.{name} must hold finite numbers > 0, got {value!r}"
            )
    return (a, b)


@dataclass(frozen=True)
class SupervisorConfig:
    """Thresholds of the supervisor (angles in degrees, times in seconds).

    Parameters
    ----------
    replace_improvement : float
        Model-replacement margin on eq. 5 (nat, >= 0); :data:`DEFAULT_REPLACE_IMPROVEMENT`.
    metric_window_s : float
        Length of the RMS tracking-error window (s).
    retune_error_deg : tuple of float
        Absolute RMS error (pitch, yaw) beyond which tracking counts as degraded (deg). Default
        (1, 2): a tuned loop at hover holds a few tenths of a degree RMS under the identification
        excitation; a disturbance push or a plant change that the gains no longer suit brings
        degrees.
    retune_factor : float
        Tracking also counts as degraded beyond this multiple of the RMS at the last halt (the
        settled level), whichever threshold is higher.
    satisfied_error_deg : tuple of float
        RMS error (pitch, yaw) below which tracking is satisfactory (deg); below
        ``retune_error_deg`` so that halt and resume do not chatter.
    hold_s : float
        Satisfactory tracking must last this long before the loops halt (s).
    envelope_deg : tuple of float
        Error envelope (pitch, yaw) beyond which the fallback takes over (deg). For
        ``reference_grace_s`` after a set-point change it widens by the size of the step, which
        is not itself a breach.
    stop_margin_deg : float
        The fallback also takes over when ``|pitch| > 40.5 - stop_margin_deg`` deg.
    release_fraction : float
        The fallback is released when both errors stay within this fraction of the envelope...
    release_s : float
        ...for this long (s).
    min_dwell_s : float
        At least this long between two gain swaps, and after a fallback release (s) (G9).
    min_improvement : float
        A new gain set must beat the live gains' ITAE on the same model by this fraction.
    retune_interval_s : float
        While evolving, at most one "tracking degraded" retune per this interval (s).
    reference_grace_s : float
        After a set-point change (when the references are given to :meth:`Supervisor.on_sample`)
        the RMS window restarts and the degradation and satisfaction tests wait this long (s):
        a set-point step is not a degradation.
    instance_interval_s : float
        Least time between the starts of two instances (s). The paper runs them back to back;
        at 0.1 s the window moves by 10 samples between instances, which tracks a plant change
        within seconds and keeps a 120 s fast-mode run well under 2 s of wall time.
    monitor_threshold : float
        While halted, the model in use is rated on the moving window (one evaluation of eq. 5,
        :meth:`Supervisor.on_monitor`): evolution resumes when its criterion rises this far
        (nat) above its level at the halt. A 30 % drop of K_pp raises it by 6-13 nat at hover; the
        window-to-window spread of a right model at hover is well under 1 nat.
    min_evolve_s : float
        After the start or a resume, evolution goes on at least this long (s) before it may halt:
        one window length (N Ts), so that the model is confirmed on data taken wholly after
        whatever made tracking or the model deteriorate.
    """

    replace_improvement: float = DEFAULT_REPLACE_IMPROVEMENT
    metric_window_s: float = 2.0
    retune_error_deg: tuple[float, float] = (1.0, 2.0)
    retune_factor: float = 3.0
    satisfied_error_deg: tuple[float, float] = (0.5, 1.0)
    hold_s: float = 5.0
    envelope_deg: tuple[float, float] = (15.0, 45.0)
    stop_margin_deg: float = 2.5
    release_fraction: float = 0.3
    release_s: float = 3.0
    min_dwell_s: float = 2.0
    min_improvement: float = 0.05
    retune_interval_s: float = 5.0
    reference_grace_s: float = 3.0
    instance_interval_s: float = 0.1
    monitor_threshold: float = 3.0
    min_evolve_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("retune_error_deg", "satisfied_error_deg", "envelope_deg"):
            object.__setattr__(self, name, _pair(getattr(self, name), name))
        for name, low, strict in (
            ("replace_improvement", 0.0, False),
            ("metric_window_s", 0.0, True),
            ("retune_factor", 0.0, False),
            ("hold_s", 0.0, False),
            ("stop_margin_deg", 0.0, False),
            ("release_s", 0.0, False),
            ("min_dwell_s", 0.0, False),
            ("min_improvement", 0.0, False),
            ("retune_interval_s", 0.0, False),
            ("reference_grace_s", 0.0, False),
            ("instance_interval_s", 0.0, False),
            ("monitor_threshold", 0.0, True),
            ("min_evolve_s", 0.0, False),
        ):
            v = getattr(self, name)
            ok = (
                not isinstance(v, bool)
                and isinstance(v, int | float)
                and math.isfinite(v)
                and (v > low if strict else v >= low)
            )
            if not ok:
                rel = ">" if strict else ">="
                raise ConfigError(
                    f"SupervisorConfig.{name} must be a number {rel} {low}, got {v!r}"
                )
            object.__setattr__(self, name, float(v))
        if not 0.0 < self.release_fraction <= 1.0:
            raise ConfigError(
                "SupervisorConfig.release_fraction must be in (0, 1], "
                f"got {self.release_fraction!r}"
            )
        if self.min_improvement >= 1.0:
            raise ConfigError(
                f"SupervisorConfig.min_improvement must be < 1, got {self.min_improvement!r}"
            )
        for axis in range(2):
            if not self.satisfied_error_deg[axis] < self.retune_error_deg[axis]:
                raise ConfigError(
                    "SupervisorConfig.satisfied_error_deg must be below retune_error_deg on both "
                    f"axes, got {self.satisfied_error_deg} and {self.retune_error_deg}"
                )
        if not self.stop_margin_deg < PITCH_STOP_DEG:
            raise ConfigError(
                f"SupervisorConfig.stop_margin_deg must be < {PITCH_STOP_DEG}, "
                f"got {self.stop_margin_deg!r}"
            )


@dataclass(frozen=True)
class Decision:
    """One decision of the supervisor, an event of docs/run-directory.md.

    Attributes
    ----------
    kind : str
        ``model_replaced``, ``retune``, ``gains_applied``, ``gains_rejected``, ``halt``,
        ``resume``, ``fallback_engaged`` or ``fallback_released``.
    reason : str
        For people, with the numbers.
    details : dict
        The event's details (JSON-ready).
    """

    kind: str
    reason: str
    details: dict[str, Any]


def _model_dict(model: LinearModel) -> dict[str, float]:
    return {k: float(v) for k, v in model._asdict().items()}


class _RMS:
    """RMS of two signals over a sliding time window, O(1) per sample."""

    def __init__(self, span: float) -> None:
        self.span = span
        self.buf: deque[tuple[float, float, float]] = deque()
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start: float | None = None

    def reset(self) -> None:
        self.buf.clear()
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start = None

    def push(self, t: float, a: float, b: float) -> None:
        if self.t_start is None:
            self.t_start = t
        a2 = a * a
        b2 = b * b
        self.buf.append((t, a2, b2))
        self.s0 += a2
        self.s1 += b2
        buf = self.buf
        while buf and buf[0][0] <= t - self.span:
            _, x, y = buf.popleft()
            self.s0 -= x
            self.s1 -= y
        if len(buf) == 1:  # drop the rounding residue of the running sums
            self.s0, self.s1 = a2, b2

    def full(self, t: float) -> bool:
        # The window covers the span once samples older than it have been seen.
        return self.t_start is not None and t - self.t_start >= self.span * (1.0 - 1e-9)

    def value(self) -> tuple[float, float]:
        n = len(self.buf)
        if n == 0:
            return (0.0, 0.0)
        return (math.sqrt(max(self.s0, 0.0) / n), math.sqrt(max(self.s1, 0.0) / n))


class Supervisor:
    """Decides on models, gains, halting and the fallback (module docstring).

    Parameters
    ----------
    config : SupervisorConfig
    model : LinearModel
        The model in use at the start.
    gains : DecoupledGains
        The gains running at the start (version 0).

    Notes
    -----
    The caller drives it: :meth:`on_sample` every sample (or every k-th), :meth:`wants_instance`
    when the learner is idle (a True answer means the caller starts that instance), then
    :meth:`on_identification` and, if tuning ran, :meth:`on_tuning` with the instance's results.
    The first :meth:`on_sample` returns the ``retune`` decision of trigger ``"start"``.
    """

    def __init__(
        self, config: SupervisorConfig, *, model: LinearModel, gains: DecoupledGains
    ) -> None:
        if not isinstance(config, SupervisorConfig):
            raise ConfigError(f"config must be a SupervisorConfig, got {config!r}")
        self._c = config
        self._model = check_model(model)
        self._anchor = self._model
        self._gains = DecoupledGains(*gains)
        self._version = 0
        self._evolving = True
        self._fallback = False
        self._fallback_held = False  # engaged by the operator: released only by the operator
        self._started = False
        self._retune_pending: str | None = "start"
        self._tune_in_flight: str | None = None
        self._instance_tune = False
        self._model_confirmed = False
        self._last_swap: float | None = None
        self._last_instance: float | None = None
        self._last_degraded_retune: float | None = None
        self._rms = _RMS(config.metric_window_s)
        self._satisfied_since: float | None = None
        self._baseline: tuple[float, float] | None = None
        self._monitor_level: float | None = None
        self._model_best: float | None = None
        self._resumed_at = 0.0
        self._armed = False
        self._inside_since: float | None = None
        self._grace_until = -math.inf
        self._step_allowance = (0.0, 0.0)
        self._refs: tuple[float, float] | None = None
        d2r = math.pi / 180.0
        self._env = (config.envelope_deg[0] * d2r, config.envelope_deg[1] * d2r)
        self._stop = (PITCH_STOP_DEG - config.stop_margin_deg) * d2r

    # -- state -------------------------------------------------------------------------------

    @property
    def config(self) -> SupervisorConfig:
        """The thresholds."""
        return self._c

    @property
    def model(self) -> LinearModel:
        """The model in use (what the tuning loop should tune on)."""
        return self._model

    @property
    def anchor(self) -> LinearModel:
        """The model at the start or the last halt: replacements stay within a factor of it."""
        return self._anchor

    @property
    def gains(self) -> DecoupledGains:
        """The live PID gains (the last applied set)."""
        return self._gains

    @property
    def gains_version(self) -> int:
        """Version of the live gains: 0 for the initial set, +1 per ``gains_applied``."""
        return self._version

    @property
    def evolving(self) -> bool:
        """Whether the genetic loops run (False after ``halt``)."""
        return self._evolving

    @property
    def fallback_active(self) -> bool:
        """Whether the fallback controller drives the plant."""
        return self._fallback

    @property
    def retune_pending(self) -> str | None:
        """Trigger of a retune not yet started (``"start"``, ``"model replaced"``, ...)."""
        return self._retune_pending

    @property
    def tracking_rms_deg(self) -> tuple[float, float]:
        """RMS tracking error (pitch, yaw) over the metric window (deg)."""
        a, b = self._rms.value()
        return (math.degrees(a), math.degrees(b))

    # -- per sample --------------------------------------------------------------------------

    def _thresholds(self) -> tuple[float, float]:
        c = self._c
        base = self._baseline or (0.0, 0.0)
        return (
            max(c.retune_error_deg[0], c.retune_factor * base[0]),
            max(c.retune_error_deg[1], c.retune_factor * base[1]),
        )

    def _retune(self, t: float, trigger: str, why: str) -> Decision:
        if self._tune_in_flight is None:
            self._retune_pending = trigger
        return Decision("retune", f"{trigger}: {why}", {"trigger": trigger})

    def on_sample(
        self,
        t: float,
        pitch_error: float,
        yaw_error: float,
        pitch: float,
        *,
        pitch_ref: float | None = None,
        yaw_ref: float | None = None,
    ) -> list[Decision]:
        """Update the tracking monitor with one sample and return what it decided.

        Parameters
        ----------
        t : float
            Sample time (s), non-decreasing.
        pitch_error, yaw_error : float
            Reference minus measurement (rad).
        pitch : float
            Measured pitch (rad), for the stops.
        pitch_ref, yaw_ref : float, optional
            The set points (rad); when given, a set-point change restarts the RMS window and
            suspends the degradation and satisfaction tests for ``reference_grace_s``.

        Returns
        -------
        list of Decision
            Possibly empty; at most ``retune`` (start), ``fallback_engaged`` /
            ``fallback_released``, ``resume`` + ``retune`` or ``retune`` or ``halt``.
        """
        c = self._c
        out: list[Decision] = []
        if not self._started:
            self._started = True
            out.append(Decision("retune", "start: first gains for the run", {"trigger": "start"}))
        ep = float(pitch_error)
        ey = float(yaw_error)
        if not (math.isfinite(ep) and math.isfinite(ey)):
            ep = ey = math.inf  # a non-finite error is a breach, never "satisfactory"
        if pitch_ref is not None and yaw_ref is not None:
            refs = (float(pitch_ref), float(yaw_ref))
            if self._refs is not None and (
                abs(refs[0] - self._refs[0]) > 1e-6 or abs(refs[1] - self._refs[1]) > 1e-6
            ):
                self._rms.reset()
                self._satisfied_since = None
                self._grace_until = t + c.reference_grace_s
                # The step itself is not a breach: the envelope widens by its size for the
                # grace time.
                self._step_allowance = (abs(refs[0] - self._refs[0]), abs(refs[1] - self._refs[1]))
            self._refs = refs
        abs_p = abs(ep)
        abs_y = abs(ey)
        if math.isfinite(ep):
            self._rms.push(t, ep, ey)
        # Envelope: watched once the errors have been inside it (the take-off starts outside).
        if not self._armed and abs_p <= self._env[0] and abs_y <= self._env[1]:
            self._armed = True
        details = {"error_pitch_deg": math.degrees(ep), "error_yaw_deg": math.degrees(ey)}
        if self._armed and not self._fallback:
            breach = []
            extra = self._step_allowance if t < self._grace_until else (0.0, 0.0)
            lim_p = self._env[0] + extra[0]
            lim_y = self._env[1] + extra[1]
            if abs_p > lim_p:
                breach.append(
                    f"|pitch error| {math.degrees(abs_p):.2f} > {math.degrees(lim_p):g} deg"
                )
            if abs_y > lim_y:
                breach.append(
                    f"|yaw error| {math.degrees(abs_y):.2f} > {math.degrees(lim_y):g} deg"
                )
            if abs(pitch) > self._stop:
                breach.append(
                    f"|pitch| {math.degrees(abs(pitch)):.2f} deg within {c.stop_margin_deg} deg "
                    f"of the stops"
                )
            if breach:
                self._fallback = True
                self._inside_since = None
                self._satisfied_since = None
                out.append(Decision("fallback_engaged", "; ".join(breach), details))
                if not self._evolving:
                    self._evolving = True
                    self._resumed_at = t
                    out.append(
                        Decision(
                            "resume",
                            "fallback engaged",
                            {"metric": details, "threshold": list(c.envelope_deg)},
                        )
                    )
                out.append(self._retune(t, "tracking degraded", "fallback engaged"))
                return out
        if self._fallback:
            f = c.release_fraction
            inside = (
                abs_p <= f * self._env[0] and abs_y <= f * self._env[1] and abs(pitch) <= self._stop
            )
            if not inside:
                self._inside_since = None
            elif self._inside_since is None:
                self._inside_since = t
            held = self._fallback_held
            if (
                not held
                and self._inside_since is not None
                and t - self._inside_since >= c.release_s
            ):
                self._fallback = False
                self._inside_since = None
                self._last_swap = t  # the hand-back counts as a swap for the dwell
                self._rms.reset()
                out.append(
                    Decision(
                        "fallback_released",
                        f"errors within {f:g} x the envelope for {c.release_s:g} s",
                        details,
                    )
                )
            return out
        if not self._rms.full(t) or t < self._grace_until:
            self._satisfied_since = None
            return out
        rp, ry = self._rms.value()
        rms_deg = (math.degrees(rp), math.degrees(ry))
        thr = self._thresholds()
        metric = {"rms_pitch_deg": rms_deg[0], "rms_yaw_deg": rms_deg[1]}
        if rms_deg[0] > thr[0] or rms_deg[1] > thr[1]:
            self._satisfied_since = None
            why = (
                f"RMS error over {c.metric_window_s:g} s pitch {rms_deg[0]:.3f} / yaw "
                f"{rms_deg[1]:.3f} deg beyond {thr[0]:.3f} / {thr[1]:.3f} deg"
            )
            if not self._evolving:
                self._evolving = True
                self._resumed_at = t
                self._last_degraded_retune = t
                out.append(Decision("resume", why, {"metric": metric, "threshold": list(thr)}))
                out.append(self._retune(t, "tracking degraded", why))
            elif (
                self._retune_pending is None
                and self._tune_in_flight is None
                and (
                    self._last_degraded_retune is None
                    or t - self._last_degraded_retune >= c.retune_interval_s
                )
            ):
                self._last_degraded_retune = t
                out.append(self._retune(t, "tracking degraded", why))
            return out
        sat = c.satisfied_error_deg
        good = (
            self._evolving
            and rms_deg[0] < sat[0]
            and rms_deg[1] < sat[1]
            and self._model_confirmed
            and self._retune_pending is None
            and self._tune_in_flight is None
            and t - self._resumed_at >= c.min_evolve_s
        )
        if not good:
            self._satisfied_since = None
            return out
        if self._satisfied_since is None:
            self._satisfied_since = t
        if t - self._satisfied_since >= c.hold_s:
            self._evolving = False
            self._satisfied_since = None
            self._baseline = (rms_deg[0], rms_deg[1])
            self._anchor = self._model
            out.append(
                Decision(
                    "halt",
                    f"RMS error pitch {rms_deg[0]:.3f} / yaw {rms_deg[1]:.3f} deg below "
                    f"{sat[0]:g} / {sat[1]:g} deg for {c.hold_s:g} s with a confirmed model",
                    {"metric": metric, "threshold": list(sat)},
                )
            )
        return out

    def operator_command(self, t: float, action: str) -> list[Decision]:
        """Apply an operator's ``halt``, ``resume``, ``retune``, ``fallback`` or ``pid``.

        The caller (:mod:`evoctl.runtime.operator`) has validated the command against the
        state; this re-checks the state and raises :class:`~evoctl.errors.ConfigError` with the
        reason when it does not allow the action. The automatic rules still apply afterwards
        (a halt is undone by degraded tracking), except that a fallback engaged by the operator
        is released only by the operator (``pid``).

        Returns
        -------
        list of Decision
            ``halt``, ``resume``, ``retune``, ``fallback_engaged`` or ``fallback_released``.
        """
        why = {"source": "operator"}
        if action == "halt":
            if not self._evolving or self._fallback:
                raise ConfigError("halt needs evolving loops and the PID in control")
            self._evolving = False
            self._satisfied_since = None
            self._monitor_level = None
            rp, ry = self._rms.value()
            self._baseline = (math.degrees(rp), math.degrees(ry))
            self._anchor = self._model
            return [Decision("halt", "operator: halt", why)]
        if action == "resume":
            if self._evolving:
                raise ConfigError("the genetic loops are already evolving")
            self._evolving = True
            self._resumed_at = t
            self._monitor_level = None
            return [Decision("resume", "operator: resume", why)]
        if action == "retune":
            if not self._evolving or self._retune_pending is not None:
                raise ConfigError("retune needs evolving loops and no retune pending")
            d = self._retune(t, "operator", "operator request")
            return [Decision(d.kind, d.reason, {**d.details, **why})]
        if action == "fallback":
            if self._fallback:
                raise ConfigError("the fallback already drives the plant")
            self._fallback = True
            self._fallback_held = True
            self._inside_since = None
            self._satisfied_since = None
            return [Decision("fallback_engaged", "operator: switch to the fallback", why)]
        if action == "pid":
            if not self._fallback:
                raise ConfigError("the PID already drives the plant")
            self._fallback = False
            self._fallback_held = False
            self._inside_since = None
            self._last_swap = t  # the hand-back counts as a swap for the dwell
            self._rms.reset()
            return [Decision("fallback_released", "operator: back to the PID", why)]
        raise ConfigError(f"not a supervisor action: {action!r}")

    def on_monitor(self, t: float, criterion: float) -> list[Decision]:
        """While halted, watch the model in use: resume when it no longer fits the data.

        Parameters
        ----------
        t : float
            Time (s).
        criterion : float
            Eq. 5 of the current model on the latest window (nat).

        Returns
        -------
        list of Decision
            ``[resume, retune]`` when the criterion rose ``monitor_threshold`` above its level
            at the halt (the first rating after it), else ``[]``. Ignored while evolving.
        """
        c = float(criterion)
        if self._evolving or self._fallback or not math.isfinite(c):
            if self._evolving:
                self._monitor_level = None
            return []
        if self._monitor_level is None:
            # The model's best fit while it was evolving, if lower: a halt shortly after a
            # change of the plant does not take the already worse fit as its level.
            best = self._model_best
            self._monitor_level = c if best is None else min(c, best)
            return []
        limit = self._monitor_level + self._c.monitor_threshold
        if c <= limit:
            return []
        self._evolving = True
        self._resumed_at = t
        self._monitor_level = None
        why = (
            f"model criterion {c:.4g} > {limit:.4g} "
            f"(level at the halt + {self._c.monitor_threshold:g})"
        )
        metric = {"criterion": c, "threshold": limit}
        return [
            Decision("resume", why, {"metric": metric, "threshold": limit}),
            self._retune(t, "model deteriorated", why),
        ]

    # -- instances ---------------------------------------------------------------------------

    def wants_instance(self, t: float, *, learner_idle: bool = True) -> tuple[bool, bool]:
        """Return ``(run an instance now?, with tuning?)``.

        An instance runs while evolving, when the learner is idle and ``instance_interval_s``
        has passed since the last start; it tunes when a retune is pending (start, model
        replaced, tracking degraded). A True answer means the caller starts that instance.
        """
        if not (self._evolving and learner_idle):
            return (False, False)
        last = self._last_instance
        if last is not None and t - last < self._c.instance_interval_s:
            return (False, False)
        self._last_instance = t
        dwelling = self._last_swap is not None and t - self._last_swap < self._c.min_dwell_s
        # A retune waits out the dwell time: gains tuned now could not go live anyway.
        tune = self._retune_pending is not None and self._tune_in_flight is None and not dwelling
        if tune:
            self._tune_in_flight = self._retune_pending
            self._retune_pending = None
        self._instance_tune = tune
        return (True, tune)

    def on_identification(self, t: float, step: IdentStep) -> list[Decision]:
        """Replace the model if the evolved one is substantially better on the same window.

        Returns ``[model_replaced, retune]`` or ``[]``. When the instance also tunes (as
        :meth:`wants_instance` said), the learner tunes on the model kept here
        (:func:`tune_model_for`), so the retune is that instance's tuning; otherwise the next
        instance tunes.
        """
        c = self._c
        prev = float(step.current_criterion)
        if not should_replace(step, c.replace_improvement, self._anchor):
            # Confirmed: it was rated and fits about as well as it ever did with this model
            # (a model that fits the newest windows markedly worse is not one to halt with).
            self._model_confirmed = math.isfinite(prev) and (
                self._model_best is None or prev <= self._model_best + c.monitor_threshold
            )
            if math.isfinite(prev):
                self._model_best = prev if self._model_best is None else min(self._model_best, prev)
            return []
        self._model = check_model(step.model)
        self._model_confirmed = False
        self._model_best = float(step.criterion) if math.isfinite(step.criterion) else None
        reason = (
            f"criterion {step.criterion:.4g} < {prev:.4g} - {c.replace_improvement:g}"
            if math.isfinite(prev)
            else f"criterion {step.criterion:.4g} (no rating of the previous model)"
        )
        out = [
            Decision(
                "model_replaced",
                reason,
                {
                    "model": _model_dict(self._model),
                    "criterion": float(step.criterion),
                    "previous_criterion": prev if math.isfinite(prev) else None,
                },
            )
        ]
        if self._instance_tune and self._tune_in_flight is not None:
            self._tune_in_flight = "model replaced"
            out.append(
                Decision(
                    "retune",
                    "model replaced: tuned on the new model in this instance",
                    {"trigger": "model replaced"},
                )
            )
        else:
            out.append(self._retune(t, "model replaced", "the next instance tunes"))
        return out

    def on_tuning(
        self, t: float, result: TuneResult, *, model: LinearModel | None = None
    ) -> list[Decision]:
        """Apply the tuned gains if they may go live, else reject them with every reason.

        Parameters
        ----------
        t : float
            Time of the decision (s).
        result : TuneResult
            The tuning loop's outcome (its validation, ITAE and the live gains' ITAE on the
            same model).
        model : LinearModel, optional
            The model the gains were tuned on (``InstanceResult.tuned_model``); a candidate
            tuned on another model than the current one is stale and rejected.

        Returns
        -------
        list of Decision
            ``[gains_applied]`` or ``[gains_rejected]``.
        """
        c = self._c
        trigger = self._tune_in_flight
        self._tune_in_flight = None
        self._instance_tune = False
        reasons: list[str] = []
        v = result.validation
        if not v.passed:
            reasons.extend(v.reasons or ("validation failed",))
        row = [float(x) for g in result.gains for x in g]
        itae = float(result.itae)
        if not all(math.isfinite(x) for x in row) and v.passed:
            reasons.append("gains are not all finite")
        if model is not None and tuple(check_model(model)) != tuple(self._model):
            reasons.append("tuned on a stale model (not the supervisor's current one)")
        live = result.live_itae
        if live is None:
            reasons.append("no ITAE of the live gains on the model to compare with")
        else:
            live = float(live)
            need = (1.0 - c.min_improvement) * live
            if not (math.isfinite(itae) and (itae <= need or not math.isfinite(live))):
                reasons.append(
                    f"hysteresis: ITAE {itae:.6g} is not below {need:.6g} "
                    f"({1.0 - c.min_improvement:g} x the live gains' {live:.6g})"
                )
        if tuple(result.gains) == tuple(self._gains):
            reasons.append("the same gains as the live set")
        dwell_only = False
        if self._last_swap is not None and t - self._last_swap < c.min_dwell_s:
            dwell_only = not reasons
            reasons.append(
                f"dwell: {t - self._last_swap:.3f} s since the last swap < {c.min_dwell_s:g} s"
            )
        if reasons:
            if dwell_only and trigger is not None and self._retune_pending is None:
                self._retune_pending = trigger  # a good candidate, too early: tune again later
            return [Decision("gains_rejected", "; ".join(reasons), {"reasons": reasons})]
        self._gains = DecoupledGains(*result.gains)
        self._version += 1
        self._last_swap = t
        assert live is not None  # a missing live ITAE is a rejection reason above
        return [
            Decision(
                "gains_applied",
                f"version {self._version}: ITAE {itae:.6g} against the live gains' {live:.6g}",
                {"version": self._version, "gains": gains_to_dict(self._gains), "itae": itae},
            )
        ]
