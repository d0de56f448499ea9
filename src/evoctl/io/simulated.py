"""The simulated helicopter behind the plant I/O seam, advanced to the clock's time.

:class:`SimulatedIO` holds the last written voltages (zero-order hold) and, whenever it is
read or written, first advances the simulated :class:`~evoctl.plants.heli2dof.Heli2DOF` to
the clock's current time in whole sample periods ``ts``. Whole periods keep the plant's
velocity filter at the discretisation of one period (the rig's sample rate) however late the
caller is, and make a run on a :class:`~evoctl.clock.SimClock` exactly reproducible.

References
----------
docs/architecture.md, "Layers" (sim in-process); docs/plant.md, "Signals and conventions".
"""

from __future__ import annotations

import math

from evoctl.clock import Clock
from evoctl.errors import ConfigError
from evoctl.io.base import PlantIOBase, Sample
from evoctl.plants.heli2dof import Heli2DOF, HeliParams

__all__ = ["SimulatedIO"]

# Tolerance on "a whole period has passed", so that a clock at exactly t0 + k ts that reads
# back as t0 + k ts - 1 ulp still counts k periods.
_PERIOD_EPS = 1e-9


class SimulatedIO(PlantIOBase):
    """A :class:`~evoctl.io.base.PlantIO` over an in-process simulated helicopter.

    Parameters
    ----------
    plant : Heli2DOF
        The simulator; :meth:`open` resets it (at rest on the lower stop, time 0).
    clock : Clock
        Time source; the plant is advanced to ``clock.now()`` at every read and write.
    ts : float
        Sample period of the plant (s), finite and in (0, 1].

    Notes
    -----
    The voltages written at time ``t`` act from the start of the period that contains ``t``
    onward, as if the amplifiers latched them at the sample instant (the control loop writes
    right after its read, early in the period). ``Sample.t`` is the plant time since
    :meth:`open` and ``Sample.seq`` the number of whole periods since then.
    """

    def __init__(self, plant: Heli2DOF, clock: Clock, *, ts: float) -> None:
        super().__init__()
        if not isinstance(plant, Heli2DOF):
            raise ConfigError(f"plant must be a Heli2DOF, got {type(plant).__name__}")
        if not (isinstance(ts, int | float) and math.isfinite(ts) and 0.0 < ts <= 1.0):
            raise ConfigError(f"ts must be a sample period in (0, 1] s, got {ts!r}")
        self._plant = plant
        self._clock = clock
        self._ts = float(ts)
        self._t_open = 0.0
        self._k = 0
        self._u = (0.0, 0.0)
        self._sample = Sample(0.0, 0.0, 0.0, 0.0, 0.0, 0)

    @property
    def plant(self) -> Heli2DOF:
        """The simulated helicopter (read its true state for tests and the recorder)."""
        return self._plant

    @property
    def ts(self) -> float:
        """Sample period (s)."""
        return self._ts

    @property
    def held_voltage(self) -> tuple[float, float]:
        """Voltages held on the motors now (V)."""
        return self._u

    def _advance(self) -> None:
        target = math.floor((self._clock.now() - self._t_open) / self._ts + _PERIOD_EPS)
        if target <= self._k:
            return
        plant, u, ts = self._plant, self._u, self._ts
        for _ in range(target - self._k):
            plant.step(u, ts)
        self._k = target
        m = plant.measure()
        self._sample = Sample(plant.time, m.pitch, m.yaw, m.pitch_rate, m.yaw_rate, target)

    def _open(self) -> Sample:
        m = self._plant.reset()
        self._t_open = self._clock.now()
        self._k = 0
        self._u = (0.0, 0.0)
        self._sample = Sample(0.0, m.pitch, m.yaw, m.pitch_rate, m.yaw_rate, 0)
        return self._sample

    def _read(self) -> Sample:
        self._advance()
        return self._sample

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        self._advance()
        self._u = (v_pitch, v_yaw)

    def _close(self) -> None:
        self._advance()
        self._u = (0.0, 0.0)

    def apply_disturbance(self, tau_p: float, tau_y: float) -> None:
        """Hold disturbance torques (N m) on the plant from now on (scenario hook)."""
        self._advance()
        self._plant.apply_disturbance(tau_p, tau_y)

    def set_params(self, params: HeliParams) -> None:
        """Change the plant's physical parameters from now on (scenario hook)."""
        self._advance()
        self._plant.set_params(params)
