"""The fallback hand-over (Simplex, docs/safety.md, G10).

Once the errors have been inside the envelope (so that the take-off from the stop does not trip
it), an error beyond ``envelope_deg`` (widened by a set-point step for the grace time after it)
or a pitch within ``stop_margin_deg`` of the stops engages the fallback controller at once. It is
released when the errors stay within ``release_fraction`` of the envelope, clear of the stops, for
``release_s``. A fallback the operator engaged is released only by the operator.

States: *disarmed* (before the errors were first inside the envelope), *watching* (the PID
drives), *engaged* (by a breach: released automatically; by the operator: *held* until the
operator releases it). The per-sample rules are compiled
(:mod:`evoctl.runtime.supervision.rules`, which keeps this machine's state); :class:`Fallback`
words their engagements and releases and takes the operator's commands.
"""

from __future__ import annotations

import math
from typing import Any

from evoctl.errors import ConfigError
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision import rules as _r
from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision
from evoctl.runtime.supervision.rules import Outcome, RowRules

__all__ = ["Fallback"]


class Fallback:
    """Whether the fallback drives the plant; the words for its engagements and releases.

    Parameters
    ----------
    config : SupervisorConfig
    rules : RowRules
        The per-sample rules and their state (shared with the tracking monitor).
    """

    def __init__(self, config: SupervisorConfig, rules: RowRules) -> None:
        self._c = config
        self._rules = rules

    @property
    def active(self) -> bool:
        """Whether the fallback controller drives the plant."""
        return self._rules.flag(_r.ACTIVE)

    def decided(self, outcome: int, details: dict[str, Any]) -> Decision:
        """Word an engagement (with every breach) or a release of the rules.

        Parameters
        ----------
        outcome : int
            The :class:`~evoctl.runtime.supervision.rules.Outcome` of the row.
        details : dict
            The decision's details (the errors in degrees).
        """
        if not outcome & Outcome.ENGAGED:
            c = self._c
            return Decision(
                EventKind.FALLBACK_RELEASED,
                f"errors within {c.release_fraction:g} x the envelope for {c.release_s:g} s",
                details,
            )
        v = self._rules.state
        breach = []
        if outcome & Outcome.PITCH_ERROR:
            breach.append(
                f"|pitch error| {math.degrees(abs(v[_r.OUT_EP])):.2f} > "
                f"{math.degrees(v[_r.OUT_LIM_P]):g} deg"
            )
        if outcome & Outcome.YAW_ERROR:
            breach.append(
                f"|yaw error| {math.degrees(abs(v[_r.OUT_EY])):.2f} > "
                f"{math.degrees(v[_r.OUT_LIM_Y]):g} deg"
            )
        if outcome & Outcome.NEAR_STOP:
            breach.append(
                f"|pitch| {math.degrees(abs(v[_r.OUT_PITCH])):.2f} deg within "
                f"{self._c.stop_margin_deg} deg of the stops"
            )
        return Decision(EventKind.FALLBACK_ENGAGED, "; ".join(breach), details)

    def engage_by_operator(self, why: dict[str, Any]) -> Decision:
        """Engage and hold the fallback (released only by :meth:`release_by_operator`)."""
        if self.active:
            raise ConfigError("the fallback already drives the plant")
        _r.engage(self._rules.state, True)
        return Decision(EventKind.FALLBACK_ENGAGED, "operator: switch to the fallback", why)

    def release_by_operator(self, why: dict[str, Any]) -> Decision:
        """Hand the plant back to the PID (the RMS window starts again)."""
        if not self.active:
            raise ConfigError("the PID already drives the plant")
        _r.release(self._rules.state)
        return Decision(EventKind.FALLBACK_RELEASED, "operator: back to the PID", why)
