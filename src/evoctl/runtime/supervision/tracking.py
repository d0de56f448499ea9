"""Tracking and halting: when the genetic loops run (paper section 3.4).

The loops halt once the RMS tracking error over the last ``metric_window_s`` stays below
``satisfied_error_deg`` for ``hold_s`` with a confirmed model, no retune outstanding and at least
``min_evolve_s`` of evolution since the last resume. They resume (with a retune) when that RMS
exceeds ``max(retune_error_deg, retune_factor x`` the RMS at the halt ``)``, when the fallback
engages, or when the halted model's criterion on the moving window rises ``monitor_threshold``
above its level at the halt (:meth:`Tracking.on_monitor`). While evolving, the same degradation
test triggers a retune at most every ``retune_interval_s``. A set-point change restarts the RMS
window and suspends both tests for ``reference_grace_s``: a set-point step is not a degradation.

The per-sample tests are compiled (:mod:`evoctl.runtime.supervision.rules`, which keeps this
machine's state); :meth:`Tracking.decided` words what they decided. The halted model's watch
(once per rating, not per sample) and the operator's commands are here.
"""

from __future__ import annotations

import math
from typing import Any

from evoctl.errors import ConfigError
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision import rules as _r
from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision, Trigger
from evoctl.runtime.supervision.rules import Outcome, RowRules
from evoctl.runtime.supervision.schedule import TuningSchedule

__all__ = ["Tracking"]


class Tracking:
    """Evolving or halted; the RMS monitor, the set-point grace and the halted model's watch.

    Parameters
    ----------
    config : SupervisorConfig
    schedule : TuningSchedule
        Where the retunes that go with a resume or a degradation are asked for.
    rules : RowRules
        The per-sample rules and their state (shared with the fallback).
    """

    def __init__(self, config: SupervisorConfig, schedule: TuningSchedule, rules: RowRules) -> None:
        self._c = config
        self._schedule = schedule
        self._rules = rules

    @property
    def evolving(self) -> bool:
        """Whether the genetic loops run."""
        return self._rules.flag(_r.EVOLVING)

    def rms_deg(self) -> tuple[float, float]:
        """RMS tracking error (pitch, yaw) over the metric window (deg)."""
        return _r.rms_deg(self._rules.state)

    # -- the per-sample decisions, worded -------------------------------------------------------

    def decided(self, outcome: int) -> list[Decision]:
        """Word a degradation or a halt of the rules.

        Returns ``[resume, retune]``, ``[retune]`` or ``[halt]``.
        """
        v = self._rules.state
        rms = (float(v[_r.OUT_RMS0]), float(v[_r.OUT_RMS1]))
        c = self._c
        if outcome & Outcome.HALTED:
            sat = c.satisfied_error_deg
            return [
                Decision(
                    EventKind.HALT,
                    f"RMS error pitch {rms[0]:.3f} / yaw {rms[1]:.3f} deg below "
                    f"{sat[0]:g} / {sat[1]:g} deg for {c.hold_s:g} s with a confirmed model",
                    {"metric": _metric(rms), "threshold": list(sat)},
                )
            ]
        thr = (float(v[_r.OUT_THR0]), float(v[_r.OUT_THR1]))
        why = (
            f"RMS error over {c.metric_window_s:g} s pitch {rms[0]:.3f} / yaw "
            f"{rms[1]:.3f} deg beyond {thr[0]:.3f} / {thr[1]:.3f} deg"
        )
        out = []
        if outcome & Outcome.RESUMED:
            out.append(
                Decision(EventKind.RESUME, why, {"metric": _metric(rms), "threshold": list(thr)})
            )
        out.append(self._schedule.request(Trigger.TRACKING_DEGRADED, why))
        return out

    def fallback_engaged(self, outcome: int, details: dict[str, Any]) -> list[Decision]:
        """Word the resume (if the loops were halted) and the retune of a fallback engagement."""
        out = []
        if outcome & Outcome.RESUMED:
            out.append(
                Decision(
                    EventKind.RESUME,
                    "fallback engaged",
                    {"metric": details, "threshold": list(self._c.envelope_deg)},
                )
            )
        out.append(self._schedule.request(Trigger.TRACKING_DEGRADED, "fallback engaged"))
        return out

    # -- the halted model's watch ---------------------------------------------------------------

    def on_monitor(
        self, t: float, criterion: float, *, best: float | None, fallback: bool
    ) -> list[Decision]:
        """While halted, resume when the model in use no longer fits the data.

        Parameters
        ----------
        t : float
            Time (s).
        criterion : float
            Eq. 5 of the model in use on the latest window (nat).
        best : float or None
            The model's best criterion while it was evolving (nat).
        fallback : bool
            Whether the fallback drives the plant (then nothing is decided).

        Returns
        -------
        list of Decision
            ``[resume, retune]`` when the criterion rose ``monitor_threshold`` above its level
            at the halt (the first rating after it, or ``best`` if lower), else ``[]``.
        """
        c = float(criterion)
        st = self._rules.state
        evolving = self.evolving
        if evolving or fallback or not math.isfinite(c):
            if evolving:
                st[_r.MON_KNOWN] = 0.0
            return []
        if st[_r.MON_KNOWN] == 0.0:
            # A halt shortly after a change of the plant does not take the already worse fit
            # as its level.
            st[_r.MON_KNOWN] = 1.0
            st[_r.MON_LEVEL] = c if best is None else min(c, best)
            return []
        threshold = self._c.monitor_threshold
        limit = float(st[_r.MON_LEVEL]) + threshold
        if c <= limit:
            return []
        _r.resume(st, float(t))
        why = f"model criterion {c:.4g} > {limit:.4g} (level at the halt + {threshold:g})"
        metric = {"criterion": c, "threshold": limit}
        return [
            Decision(EventKind.RESUME, why, {"metric": metric, "threshold": limit}),
            self._schedule.request(Trigger.MODEL_DETERIORATED, why),
        ]

    # -- the operator -------------------------------------------------------------------------

    def halt_by_operator(self, *, fallback: bool) -> Decision:
        """Halt now; the RMS at this moment is the settled level."""
        if not self.evolving or fallback:
            raise ConfigError("halt needs evolving loops and the PID in control")
        _r.halt(self._rules.state)
        return Decision(EventKind.HALT, "operator: halt", {"source": "operator"})

    def resume_by_operator(self, t: float) -> Decision:
        """Resume now."""
        if self.evolving:
            raise ConfigError("the genetic loops are already evolving")
        _r.resume(self._rules.state, float(t))
        return Decision(EventKind.RESUME, "operator: resume", {"source": "operator"})


def _metric(rms: tuple[float, float]) -> dict[str, float]:
    return {"rms_pitch_deg": rms[0], "rms_yaw_deg": rms[1]}
