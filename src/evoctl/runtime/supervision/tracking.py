"""Tracking and halting: when the genetic loops run (paper section 3.4).

The loops halt once the RMS tracking error over the last ``metric_window_s`` stays below
``satisfied_error_deg`` for ``hold_s`` with a confirmed model, no retune outstanding and at least
``min_evolve_s`` of evolution since the last resume. They resume (with a retune) when that RMS
exceeds ``max(retune_error_deg, retune_factor x`` the RMS at the halt ``)``, when the fallback
engages, or when the halted model's criterion on the moving window rises ``monitor_threshold``
above its level at the halt (:meth:`Tracking.on_monitor`). While evolving, the same degradation
test triggers a retune at most every ``retune_interval_s``. A set-point change restarts the RMS
window and suspends both tests for ``reference_grace_s``: a set-point step is not a degradation.
"""

from __future__ import annotations

import math
from typing import Any

from evoctl.errors import ConfigError
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision, Trigger
from evoctl.runtime.supervision.rms import WindowRMS
from evoctl.runtime.supervision.schedule import TuningSchedule

__all__ = ["Tracking"]


class Tracking:
    """Evolving or halted; the RMS monitor, the set-point grace and the halted model's watch.

    Parameters
    ----------
    config : SupervisorConfig
    schedule : TuningSchedule
        Where the retunes that go with a resume or a degradation are asked for.
    """

    def __init__(self, config: SupervisorConfig, schedule: TuningSchedule) -> None:
        self._c = config
        self._schedule = schedule
        self.evolving = True
        """Whether the genetic loops run."""
        self.rms = WindowRMS(config.metric_window_s)
        self._satisfied_since: float | None = None
        self._baseline: tuple[float, float] | None = None
        self._resumed_at = 0.0
        self._last_degraded_retune: float | None = None
        self._monitor_level: float | None = None
        self._grace_until = -math.inf
        self._step_allowance = (0.0, 0.0)
        self._refs: tuple[float, float] | None = None

    # -- inputs -------------------------------------------------------------------------------

    def observe(
        self, t: float, pitch_error: float, yaw_error: float, refs: tuple[float, float] | None
    ) -> None:
        """Take one sample's errors (rad; non-finite ones are left out) and set points (rad)."""
        if refs is not None:
            last = self._refs
            if last is not None and (
                abs(refs[0] - last[0]) > 1e-6 or abs(refs[1] - last[1]) > 1e-6
            ):
                self.rms.reset()
                self._satisfied_since = None
                self._grace_until = t + self._c.reference_grace_s
                # The step itself is not a breach: the envelope widens by its size for the
                # grace time.
                self._step_allowance = (abs(refs[0] - last[0]), abs(refs[1] - last[1]))
            self._refs = refs
        if math.isfinite(pitch_error):
            self.rms.push(t, pitch_error, yaw_error)

    def allowance(self, t: float) -> tuple[float, float]:
        """How far (rad) a recent set-point step widens the fallback's envelope at ``t``."""
        return self._step_allowance if t < self._grace_until else (0.0, 0.0)

    def rms_deg(self) -> tuple[float, float]:
        """RMS tracking error (pitch, yaw) over the metric window (deg)."""
        a, b = self.rms.value()
        return (math.degrees(a), math.degrees(b))

    # -- the per-sample rules -----------------------------------------------------------------

    def on_sample(self, t: float, *, model_confirmed: bool) -> list[Decision]:
        """Apply the degradation and halt tests at ``t`` (the PID drives the plant).

        Returns ``[resume, retune]``, ``[retune]``, ``[halt]`` or ``[]``.
        """
        if not self.rms.full(t) or t < self._grace_until:
            self._satisfied_since = None
            return []
        rms = self.rms_deg()
        thr = self._thresholds()
        if rms[0] > thr[0] or rms[1] > thr[1]:
            self._satisfied_since = None
            return self._degraded(t, rms, thr)
        if not self._may_halt(t, rms, model_confirmed):
            self._satisfied_since = None
            return []
        if self._satisfied_since is None:
            self._satisfied_since = t
        if t - self._satisfied_since < self._c.hold_s:
            return []
        sat = self._c.satisfied_error_deg
        self._halt(rms)
        return [
            Decision(
                EventKind.HALT,
                f"RMS error pitch {rms[0]:.3f} / yaw {rms[1]:.3f} deg below "
                f"{sat[0]:g} / {sat[1]:g} deg for {self._c.hold_s:g} s with a confirmed model",
                {"metric": _metric(rms), "threshold": list(sat)},
            )
        ]

    def _thresholds(self) -> tuple[float, float]:
        c = self._c
        base = self._baseline or (0.0, 0.0)
        return (
            max(c.retune_error_deg[0], c.retune_factor * base[0]),
            max(c.retune_error_deg[1], c.retune_factor * base[1]),
        )

    def _degraded(
        self, t: float, rms: tuple[float, float], thr: tuple[float, float]
    ) -> list[Decision]:
        c = self._c
        why = (
            f"RMS error over {c.metric_window_s:g} s pitch {rms[0]:.3f} / yaw "
            f"{rms[1]:.3f} deg beyond {thr[0]:.3f} / {thr[1]:.3f} deg"
        )
        if not self.evolving:
            self._resume(t)
            self._last_degraded_retune = t
            return [
                Decision(EventKind.RESUME, why, {"metric": _metric(rms), "threshold": list(thr)}),
                self._schedule.request(Trigger.TRACKING_DEGRADED, why),
            ]
        last = self._last_degraded_retune
        if self._schedule.outstanding or (last is not None and t - last < c.retune_interval_s):
            return []
        self._last_degraded_retune = t
        return [self._schedule.request(Trigger.TRACKING_DEGRADED, why)]

    def _may_halt(self, t: float, rms: tuple[float, float], model_confirmed: bool) -> bool:
        sat = self._c.satisfied_error_deg
        return (
            self.evolving
            and rms[0] < sat[0]
            and rms[1] < sat[1]
            and model_confirmed
            and not self._schedule.outstanding
            and t - self._resumed_at >= self._c.min_evolve_s
        )

    def _halt(self, rms: tuple[float, float]) -> None:
        self.evolving = False
        self._satisfied_since = None
        self._baseline = rms

    def _resume(self, t: float) -> None:
        self.evolving = True
        self._resumed_at = t
        self._monitor_level = None  # the next halt takes its own level

    # -- the fallback's effects ---------------------------------------------------------------

    def suspend(self) -> None:
        """Forget satisfactory tracking so far (the fallback took over)."""
        self._satisfied_since = None

    def restart_window(self) -> None:
        """Start the RMS window again (the PID is back)."""
        self.rms.reset()

    def fallback_engaged(self, t: float, details: dict[str, Any]) -> list[Decision]:
        """Resume (if halted) and retune after an automatic fallback engagement."""
        self.suspend()
        out = []
        if not self.evolving:
            self._resume(t)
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
        if self.evolving or fallback or not math.isfinite(c):
            if self.evolving:
                self._monitor_level = None
            return []
        if self._monitor_level is None:
            # A halt shortly after a change of the plant does not take the already worse fit
            # as its level.
            self._monitor_level = c if best is None else min(c, best)
            return []
        threshold = self._c.monitor_threshold
        limit = self._monitor_level + threshold
        if c <= limit:
            return []
        self._resume(t)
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
        self._halt(self.rms_deg())
        return Decision(EventKind.HALT, "operator: halt", {"source": "operator"})

    def resume_by_operator(self, t: float) -> Decision:
        """Resume now."""
        if self.evolving:
            raise ConfigError("the genetic loops are already evolving")
        self._resume(t)
        return Decision(EventKind.RESUME, "operator: resume", {"source": "operator"})


def _metric(rms: tuple[float, float]) -> dict[str, float]:
    return {"rms_pitch_deg": rms[0], "rms_yaw_deg": rms[1]}
