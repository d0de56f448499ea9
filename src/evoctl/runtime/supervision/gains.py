"""Gain gating: which tuned gain set goes live (docs/safety.md, G9).

A candidate goes live only if its validation passed (finite, within bounds, closed-loop poles
within the margin on the model, not diverged), it was tuned on the supervisor's current model
(a candidate tuned on a model replaced since is stale), it beats the live gains' ITAE on the
same model by ``min_improvement`` (hysteresis, Morse-Mayne-Goodwin), it has integral action on
both axes, it differs from the live set, and at least ``min_dwell`` passed since the last swap or
fallback hand-back (dwell). Everything else is ``gains_rejected`` with every reason.

Integral action: without gravity feed-forward the integral voltage carries the hover (pitch:
gravity; yaw: the pitch rotor's reaction torque), and a swap to gains with ``kp ki = 0`` cannot
hand it over (:meth:`evoctl.control.pid.PID.set_gains`): the axis then holds that voltage by a
steady error. The tuning model works in deviations from hover and does not see it, so eq. 9 may
rate ``ki = 0`` best. Measured on a unit of the 200-unit campaign (every constant within
+-30 %, ``paper``): after a swap to yaw ``ki = 0`` at 77 s the yaw error sat at 3.4 deg (the
-9.4 V the yaw motor needs, through kp = 158 V/rad) until the end of the run.
"""

from __future__ import annotations

import math

from evoctl.control.gainsfile import gains_to_dict
from evoctl.control.pid import DecoupledGains
from evoctl.control.tune import TuneResult
from evoctl.models.linear import LinearModel, check_model
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision.decision import Decision

__all__ = ["GainGate"]


def _hysteresis(itae: float, live: float, min_improvement: float) -> str | None:
    """Why ``itae`` does not beat the live gains' ``live`` by ``min_improvement``, or None."""
    need = (1.0 - min_improvement) * live
    if math.isfinite(itae) and (itae <= need or not math.isfinite(live)):
        return None
    return (
        f"hysteresis: ITAE {itae:.6g} is not below {need:.6g} "
        f"({1.0 - min_improvement:g} x the live gains' {live:.6g})"
    )


class GainGate:
    """The live gains, their version and the dwell clock; reviews tuned candidates.

    Parameters
    ----------
    gains : DecoupledGains
        The gains running at the start (version 0).
    min_improvement : float
        Fraction by which a candidate's ITAE must beat the live gains' on the same model.
    min_dwell : float
        Least time between two swaps, and after a fallback hand-back (s).
    """

    def __init__(self, gains: DecoupledGains, min_improvement: float, min_dwell: float) -> None:
        self.gains = DecoupledGains(*gains)
        self.version = 0
        self._min_improvement = min_improvement
        self._min_dwell = min_dwell
        self._last_swap: float | None = None

    def dwelling(self, t: float) -> bool:
        """Whether a swap at ``t`` would come within the dwell time."""
        return self._last_swap is not None and t - self._last_swap < self._min_dwell

    def restart_dwell(self, t: float) -> None:
        """Count ``t`` as a swap for the dwell (the fallback's hand-back to the PID)."""
        self._last_swap = t

    def refusals(
        self, result: TuneResult, *, tuned_on: LinearModel | None, current: LinearModel
    ) -> list[str]:
        """Every reason why ``result``'s gains may not go live, dwell aside (``[]``: they may)."""
        reasons: list[str] = []
        v = result.validation
        if not v.passed:
            reasons.extend(v.reasons or ("validation failed",))
        if v.passed and not all(math.isfinite(float(x)) for g in result.gains for x in g):
            reasons.append("gains are not all finite")
        if tuned_on is None:
            reasons.append("tuned on an unknown model (the tuning result does not name it)")
        elif tuple(check_model(tuned_on)) != tuple(current):
            reasons.append("tuned on a stale model (not the supervisor's current one)")
        if result.live_itae is None:
            reasons.append("no ITAE of the live gains on the model to compare with")
        else:
            why = _hysteresis(float(result.itae), float(result.live_itae), self._min_improvement)
            if why is not None:
                reasons.append(why)
        for axis, g in zip(("pitch", "yaw"), result.gains, strict=True):
            if not float(g.kp) * float(g.ki) > 0.0:
                reasons.append(
                    f"no integral action on {axis} (kp ki = 0): the integral voltage that holds "
                    "the hover cannot be handed over"
                )
        if tuple(result.gains) == tuple(self.gains):
            reasons.append("the same gains as the live set")
        return reasons

    def review(
        self, t: float, result: TuneResult, *, tuned_on: LinearModel | None, current: LinearModel
    ) -> tuple[Decision, bool]:
        """Apply ``result``'s gains if they may go live at ``t``.

        Parameters
        ----------
        t : float
            Time of the decision (s).
        result : TuneResult
            The tuning loop's outcome.
        tuned_on : LinearModel or None
            The model the gains were tuned on (None: not known, refused).
        current : LinearModel
            The supervisor's model now.

        Returns
        -------
        decision : Decision
            ``gains_applied`` or ``gains_rejected``.
        too_early : bool
            True when the dwell time was the only reason to refuse (tune again later).
        """
        reasons = self.refusals(result, tuned_on=tuned_on, current=current)
        too_early = False
        if self.dwelling(t):
            assert self._last_swap is not None
            too_early = not reasons
            reasons.append(
                f"dwell: {t - self._last_swap:.3f} s since the last swap < {self._min_dwell:g} s"
            )
        if reasons:
            return (
                Decision(EventKind.GAINS_REJECTED, "; ".join(reasons), {"reasons": reasons}),
                too_early,
            )
        assert result.live_itae is not None  # a missing live ITAE is a refusal
        itae = float(result.itae)
        self.gains = DecoupledGains(*result.gains)
        self.version += 1
        self._last_swap = t
        return (
            Decision(
                EventKind.GAINS_APPLIED,
                f"version {self.version}: ITAE {itae:.6g} against the live gains' "
                f"{float(result.live_itae):.6g}",
                {"version": self.version, "gains": gains_to_dict(self.gains), "itae": itae},
            ),
            False,
        )
