"""The supervisor: what the runtime does with the learning layer's results and the tracking error.

Pure decision logic (no clock, no process, no I/O): the caller passes times and measurements,
the supervisor returns :class:`Decision` records whose ``kind`` is an event kind of
docs/run-directory.md (:class:`~evoctl.runtime.events.EventKind`) and whose ``reason`` states the
numbers. ``evoctl run`` turns them into events, posts applied gains to the loop's mailbox and
switches the controller.

:class:`Supervisor` is a facade over small state machines (:mod:`evoctl.runtime.supervision`),
each owning one kind of decision and its rules:

- **Model replacement** (:class:`~evoctl.runtime.supervision.models.ModelKeeper`; paper section
  3.2, "replaced whenever substantial difference ... is detected"): the evolved model replaces
  the current one when its eq. 5 criterion on the *same* window is lower by at least
  ``replace_improvement`` nat, it has no warnings and it stays within a factor
  :data:`MAX_MODEL_STEP` of the anchor; a replacement triggers a retune.
- **Gain gating** (:class:`~evoctl.runtime.supervision.gains.GainGate`; docs/safety.md, G9): a
  tuned gain set goes live only if its validation passed, it was tuned on the supervisor's
  current model, it beats the live gains' ITAE by ``min_improvement`` (hysteresis) and
  ``min_dwell_s`` passed since the last swap (dwell). Everything else is ``gains_rejected`` with
  every reason.
- **Tracking and halting** (:class:`~evoctl.runtime.supervision.tracking.Tracking`; paper section
  3.4): halt on satisfactory RMS tracking with a confirmed model, resume (with a retune) on
  degraded tracking or a model that no longer fits while halted.
- **Fallback** (:class:`~evoctl.runtime.supervision.fallback.Fallback`; Simplex, docs/safety.md,
  G10): engaged at once on an envelope breach or near the stops, released after ``release_s``
  inside a fraction of the envelope; the dwell restarts then (no swap right after the hand-back).
- **Instances** (:class:`~evoctl.runtime.supervision.schedule.TuningSchedule`): one at most every
  ``instance_interval_s``, tuning when a retune is pending.

The per-sample rules of the tracking monitor and the fallback (the errors, the set-point grace,
engage and release, degradation and halt) are written once, compiled
(:mod:`~evoctl.runtime.supervision.rules`): :meth:`Supervisor.on_sample` applies them to one row,
:meth:`Supervisor.on_rows` to a block of rows up to the first that decides, and both word the
decision the same way. This module carries each decision's effects on the other machines, in one
place (``Supervisor._decided`` and :meth:`Supervisor.operator_command`).

References
----------
Tan, Cheong and Peng, sections 3.1-3.4; docs/safety.md,
G9-G11; docs/run-directory.md (event kinds and details).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from evoctl.control.pid import DecoupledGains
from evoctl.control.tune import TuneResult
from evoctl.errors import ConfigError
from evoctl.ident.identify import IdentStep
from evoctl.models.linear import LinearModel
from evoctl.plants.heli2dof import PITCH_STOP_DEG
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision import rules as _r
from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision, Trigger
from evoctl.runtime.supervision.fallback import Fallback
from evoctl.runtime.supervision.gains import GainGate
from evoctl.runtime.supervision.models import (
    DEFAULT_REPLACE_IMPROVEMENT,
    MAX_MODEL_STEP,
    ModelChoice,
    ModelKeeper,
    should_replace,
)
from evoctl.runtime.supervision.rules import Outcome, RowRules
from evoctl.runtime.supervision.schedule import TuningSchedule
from evoctl.runtime.supervision.tracking import Tracking

__all__ = [
    "DEFAULT_REPLACE_IMPROVEMENT",
    "MAX_MODEL_STEP",
    "PITCH_STOP_DEG",
    "Decision",
    "EventKind",
    "ModelChoice",
    "Supervisor",
    "SupervisorConfig",
    "should_replace",
]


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
    The caller drives it: :meth:`on_sample` every sample (or every k-th; :meth:`on_rows` takes
    a block of samples as arrays, with the same decisions), :meth:`wants_instance`
    when the learner is idle (a True answer means the caller starts that instance), then
    :meth:`on_identification` and, if tuning ran, :meth:`on_tuning` with the instance's results
    and the model it tuned on. The first :meth:`on_sample` returns the ``retune`` decision of
    trigger ``"start"``.
    """

    def __init__(
        self, config: SupervisorConfig, *, model: LinearModel, gains: DecoupledGains
    ) -> None:
        if not isinstance(config, SupervisorConfig):
            raise ConfigError(f"config must be a SupervisorConfig, got {config!r}")
        self._c = config
        self._models = ModelKeeper(model, config.replace_improvement, config.monitor_threshold)
        self._gate = GainGate(gains, config.min_improvement, config.min_dwell_s)
        self._schedule = TuningSchedule(config.instance_interval_s)
        self._rules = RowRules(config)
        self._tracking = Tracking(config, self._schedule, self._rules)
        self._fallback = Fallback(config, self._rules)

    # -- state -------------------------------------------------------------------------------

    @property
    def config(self) -> SupervisorConfig:
        """The thresholds."""
        return self._c

    @property
    def model(self) -> LinearModel:
        """The model in use (what the tuning loop should tune on)."""
        return self._models.model

    @property
    def anchor(self) -> LinearModel:
        """The model at the start or the last halt: replacements stay within a factor of it."""
        return self._models.anchor

    @property
    def model_choice(self) -> ModelChoice:
        """The model-replacement rule as it stands: what an instance that tunes tunes on.

        The learner tunes on ``model_choice.kept(step)`` of its identification step; the same
        rule decides :meth:`on_identification`.
        """
        return self._models.choice()

    @property
    def model_confirmed(self) -> bool:
        """Whether the last identification rated the model in use about as well as ever."""
        return self._models.confirmed

    @property
    def gains(self) -> DecoupledGains:
        """The live PID gains (the last applied set)."""
        return self._gate.gains

    @property
    def gains_version(self) -> int:
        """Version of the live gains: 0 for the initial set, +1 per ``gains_applied``."""
        return self._gate.version

    @property
    def evolving(self) -> bool:
        """Whether the genetic loops run (False after ``halt``)."""
        return self._tracking.evolving

    @property
    def fallback_active(self) -> bool:
        """Whether the fallback controller drives the plant."""
        return self._fallback.active

    @property
    def retune_pending(self) -> str | None:
        """Trigger of a retune not yet started (``"start"``, ``"model replaced"``, ...)."""
        pending = self._schedule.pending
        return None if pending is None else pending.value

    @property
    def tracking_rms_deg(self) -> tuple[float, float]:
        """RMS tracking error (pitch, yaw) over the metric window (deg)."""
        return self._tracking.rms_deg()

    # -- per sample --------------------------------------------------------------------------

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
        out = self._schedule.announce_start()
        refs = None
        if pitch_ref is not None and yaw_ref is not None:
            refs = (float(pitch_ref), float(yaw_ref))
        self._inputs()
        t = float(t)
        outcome = self._rules.apply(t, float(pitch_error), float(yaw_error), float(pitch), refs)
        if outcome:
            out += self._decided(t, outcome)
        return out

    def on_rows(
        self,
        t: NDArray[np.float64],
        pitch: NDArray[np.float64],
        yaw: NDArray[np.float64],
        pitch_ref: NDArray[np.float64],
        yaw_ref: NDArray[np.float64],
    ) -> tuple[int, list[Decision]]:
        """:meth:`on_sample` for a block of rows, up to the first row that decides something.

        The same decisions at the same row, and the same state after, as calling
        :meth:`on_sample` on each row in turn (with ``pitch_ref - pitch`` and
        ``yaw_ref - yaw`` as the errors) until one returns decisions; the rows that decide
        nothing run in one compiled call (:func:`~evoctl.runtime.supervision.rules.scan_rows`;
        :meth:`on_block` takes the rows as one array).

        Parameters
        ----------
        t : numpy.ndarray, shape (m,)
            Sample times (s), non-decreasing.
        pitch, yaw, pitch_ref, yaw_ref : numpy.ndarray, shape (m,)
            Measurements and set points (rad).

        Returns
        -------
        n : int
            Rows taken: up to and including the first that decided, else ``m``.
        decisions : list of Decision
            What that row decided (empty if none did).
        """
        ts = np.ascontiguousarray(t, dtype=np.float64)
        rows = np.ascontiguousarray(np.stack([pitch, yaw, pitch_ref, yaw_ref]), dtype=np.float64)
        return self.on_block(ts, rows, 0, ts.shape[0])

    def on_block(
        self, t: NDArray[np.float64], rows: NDArray[np.float64], i0: int, i1: int
    ) -> tuple[int, list[Decision]]:
        """:meth:`on_rows` for the rows ``[i0, i1)`` of a block given once as arrays.

        Parameters
        ----------
        t : numpy.ndarray, shape (m,)
            Sample times (s), non-decreasing; C-contiguous float64.
        rows : numpy.ndarray, shape (4, m)
            Pitch, yaw, pitch set point and yaw set point (rad), one row each; C-contiguous
            float64 (the chunked fast path makes it once per chunk and hands the supervisor
            its pieces).
        i0, i1 : int
            The rows to take, ``i0 <= i1 <= m``.

        Returns
        -------
        end : int
            The row after the last taken: after the first that decided, else ``i1``.
        decisions : list of Decision
            What that row decided (empty if none did).
        """
        if i1 > i0 and not self._schedule.announced:  # the start's retune: on_sample words it
            p, pr = float(rows[0, i0]), float(rows[2, i0])
            y, yr = float(rows[1, i0]), float(rows[3, i0])
            decided = self.on_sample(float(t[i0]), pr - p, yr - y, p, pitch_ref=pr, yaw_ref=yr)
            return i0 + 1, decided
        self._inputs()
        j, outcome = self._rules.scan(i0, i1, t, rows)
        if j >= i1:
            return i1, []
        return j + 1, self._decided(float(t[j]), outcome)

    def _inputs(self) -> None:
        """Give the per-sample rules what the other machines know.

        A retune outstanding (the schedule), the model confirmed (the model keeper).
        """
        st = self._rules.state
        st[_r.OUTSTANDING] = 1.0 if self._schedule.outstanding else 0.0
        st[_r.CONFIRMED] = 1.0 if self._models.confirmed else 0.0

    def _decided(self, t: float, outcome: int) -> list[Decision]:
        """Word the rules' decision on the sample at ``t``; carry its effects on the others.

        The effects: the retune request, the dwell after a release, the anchor at a halt.
        """
        if outcome & (Outcome.ENGAGED | Outcome.RELEASED):
            v = self._rules.state
            details = {
                "error_pitch_deg": math.degrees(v[_r.OUT_EP]),
                "error_yaw_deg": math.degrees(v[_r.OUT_EY]),
            }
            out = [self._fallback.decided(outcome, details)]
            if outcome & Outcome.ENGAGED:
                out += self._tracking.fallback_engaged(outcome, details)
            else:
                self._gate.restart_dwell(t)
            return out
        if outcome & Outcome.HALTED:
            self._models.anchor_here()
        return self._tracking.decided(outcome)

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
            d = self._tracking.halt_by_operator(fallback=self._fallback.active)
            self._models.anchor_here()
        elif action == "resume":
            d = self._tracking.resume_by_operator(t)
        elif action == "retune":
            if not self._tracking.evolving or self._schedule.pending is not None:
                raise ConfigError("retune needs evolving loops and no retune pending")
            r = self._schedule.request(Trigger.OPERATOR, "operator request")
            d = Decision(r.kind, r.reason, {**r.details, **why})
        elif action == "fallback":
            d = self._fallback.engage_by_operator(why)
        elif action == "pid":
            d = self._fallback.release_by_operator(why)
            self._gate.restart_dwell(t)  # the hand-back counts as a swap
        else:
            raise ConfigError(f"not a supervisor action: {action!r}")
        return [d]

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
        return self._tracking.on_monitor(
            t, criterion, best=self._models.best, fallback=self._fallback.active
        )

    # -- instances ---------------------------------------------------------------------------

    def wants_instance(self, t: float, *, learner_idle: bool = True) -> tuple[bool, bool]:
        """Return ``(run an instance now?, with tuning?)``.

        An instance runs while evolving, when the learner is idle and ``instance_interval_s``
        has passed since the last start; it tunes when a retune is pending (start, model
        replaced, tracking degraded) and the dwell time is over. A True answer means the caller
        starts that instance.
        """
        if not (self._tracking.evolving and learner_idle):
            return (False, False)
        return self._schedule.start_instance(t, dwelling=self._gate.dwelling(t))

    def on_identification(self, t: float, step: IdentStep) -> list[Decision]:
        """Replace the model if the evolved one is substantially better on the same window.

        Returns ``[model_replaced, retune]`` or ``[]``. When the instance also tunes (as
        :meth:`wants_instance` said), the learner tunes on the model kept here
        (:attr:`model_choice`), so the retune is that instance's tuning; otherwise the next
        instance tunes.
        """
        d = self._models.on_identification(step)
        if d is None:
            return []
        return [d, self._schedule.after_replacement()]

    def on_tuning(
        self, t: float, result: TuneResult, *, model: LinearModel | None
    ) -> list[Decision]:
        """Apply the tuned gains if they may go live, else reject them with every reason.

        Parameters
        ----------
        t : float
            Time of the decision (s).
        result : TuneResult
            The tuning loop's outcome (its validation, ITAE and the live gains' ITAE on the
            same model).
        model : LinearModel or None
            The model the gains were tuned on (``InstanceResult.tuned_model``). Gains tuned on
            another model than the supervisor's current one are stale, and gains whose model is
            not known (None) are refused too.

        Returns
        -------
        list of Decision
            ``[gains_applied]`` or ``[gains_rejected]``.
        """
        trigger = self._schedule.tuning_done()
        d, too_early = self._gate.review(t, result, tuned_on=model, current=self._models.model)
        if too_early:  # a good candidate, too early: tune again later
            self._schedule.retry(trigger)
        return [d]
