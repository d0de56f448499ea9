"""The fallback hand-over (Simplex, docs/safety.md, G10).

Once the errors have been inside the envelope (so that the take-off from the stop does not trip
it), an error beyond ``envelope_deg`` (widened by a set-point step for the grace time after it)
or a pitch within ``stop_margin_deg`` of the stops engages the fallback controller at once. It is
released when the errors stay within ``release_fraction`` of the envelope, clear of the stops, for
``release_s``. A fallback the operator engaged is released only by the operator.
"""

from __future__ import annotations

import math
from typing import Any

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import PITCH_STOP_DEG
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision

__all__ = ["Fallback"]


class Fallback:
    """Whether the fallback drives the plant, and when it engages and is released.

    States: *disarmed* (before the errors were first inside the envelope), *watching* (the PID
    drives), *engaged* (by a breach: released automatically; by the operator: *held* until the
    operator releases it).
    """

    def __init__(self, config: SupervisorConfig) -> None:
        d2r = math.pi / 180.0
        self._env = (config.envelope_deg[0] * d2r, config.envelope_deg[1] * d2r)
        self._stop = (PITCH_STOP_DEG - config.stop_margin_deg) * d2r
        self._stop_margin_deg = config.stop_margin_deg
        self._release_fraction = config.release_fraction
        self._release_s = config.release_s
        self._armed = False
        self.active = False
        """Whether the fallback controller drives the plant."""
        self._held = False
        self._inside_since: float | None = None

    def on_sample(
        self,
        t: float,
        abs_errors: tuple[float, float],
        pitch: float,
        allowance: tuple[float, float],
        details: dict[str, Any],
    ) -> Decision | None:
        """Watch one sample; return ``fallback_engaged``, ``fallback_released`` or None.

        Parameters
        ----------
        t : float
            Sample time (s).
        abs_errors : tuple of float
            ``(|pitch error|, |yaw error|)`` (rad; inf for a non-finite error).
        pitch : float
            Measured pitch (rad).
        allowance : tuple of float
            Widening of the envelope (pitch, yaw) (rad): the size of a recent set-point step.
        details : dict
            The decision's details (the errors in degrees).
        """
        abs_p, abs_y = abs_errors
        if not self._armed and abs_p <= self._env[0] and abs_y <= self._env[1]:
            self._armed = True
        if self.active:
            return self._watch_release(t, abs_p, abs_y, pitch, details)
        if not self._armed:
            return None
        breach = self._breach(abs_p, abs_y, pitch, allowance)
        if not breach:
            return None
        self.active = True
        self._inside_since = None
        return Decision(EventKind.FALLBACK_ENGAGED, "; ".join(breach), details)

    def _breach(
        self, abs_p: float, abs_y: float, pitch: float, allowance: tuple[float, float]
    ) -> list[str]:
        breach = []
        lim_p = self._env[0] + allowance[0]
        lim_y = self._env[1] + allowance[1]
        if abs_p > lim_p:
            breach.append(f"|pitch error| {math.degrees(abs_p):.2f} > {math.degrees(lim_p):g} deg")
        if abs_y > lim_y:
            breach.append(f"|yaw error| {math.degrees(abs_y):.2f} > {math.degrees(lim_y):g} deg")
        if abs(pitch) > self._stop:
            breach.append(
                f"|pitch| {math.degrees(abs(pitch)):.2f} deg within {self._stop_margin_deg} deg "
                f"of the stops"
            )
        return breach

    def _watch_release(
        self, t: float, abs_p: float, abs_y: float, pitch: float, details: dict[str, Any]
    ) -> Decision | None:
        f = self._release_fraction
        inside = (
            abs_p <= f * self._env[0] and abs_y <= f * self._env[1] and abs(pitch) <= self._stop
        )
        if not inside:
            self._inside_since = None
        elif self._inside_since is None:
            self._inside_since = t
        since = self._inside_since
        if self._held or since is None or t - since < self._release_s:
            return None
        self.active = False
        self._inside_since = None
        return Decision(
            EventKind.FALLBACK_RELEASED,
            f"errors within {f:g} x the envelope for {self._release_s:g} s",
            details,
        )

    def engage_by_operator(self, why: dict[str, Any]) -> Decision:
        """Engage and hold the fallback (released only by :meth:`release_by_operator`)."""
        if self.active:
            raise ConfigError("the fallback already drives the plant")
        self.active = True
        self._held = True
        self._inside_since = None
        return Decision(EventKind.FALLBACK_ENGAGED, "operator: switch to the fallback", why)

    def release_by_operator(self, why: dict[str, Any]) -> Decision:
        """Hand the plant back to the PID."""
        if not self.active:
            raise ConfigError("the PID already drives the plant")
        self.active = False
        self._held = False
        self._inside_since = None
        return Decision(EventKind.FALLBACK_RELEASED, "operator: back to the PID", why)
