"""The supervisor's thresholds (:class:`SupervisorConfig`), validated once."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import PITCH_STOP_DEG
from evoctl.runtime.supervision.models import DEFAULT_REPLACE_IMPROVEMENT

__all__ = ["SupervisorConfig"]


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
        After a set-point change (when the references are given to
        :meth:`~evoctl.runtime.supervisor.Supervisor.on_sample`) the RMS window restarts and the
        degradation and satisfaction tests wait this long (s): a set-point step is not a
        degradation.
    instance_interval_s : float
        Least time between the starts of two instances (s). The paper runs them back to back
        (each took tens of seconds there); at 0.2 s the window moves by 20 of its 1000 samples
        between instances. Against 0.1 s it halves the identification work of a run with the
        same outcomes; at 0.3 s the final k11 of ``paper`` drifts up to 7 % from the changed
        plant at the 0.25 V excitation (docs/campaigns.md, "The instance interval").
    monitor_threshold : float
        While halted, the model in use is rated on the moving window (one evaluation of eq. 5,
        :meth:`~evoctl.runtime.supervisor.Supervisor.on_monitor`): evolution resumes when its
        criterion rises this far (nat) above its level at the halt. A 30 % drop of K_pp raises it by
        6-13 nat at hover; the window-to-window spread of a right model at hover is well under 1
        nat.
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
    instance_interval_s: float = 0.2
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
