"""Fault injection behind the plant I/O seam: broken sensors and actuators on demand.

:class:`FaultyIO` wraps any :class:`~evoctl.io.base.PlantIOBase` and alters what passes through
it while a scenario's :class:`~evoctl.runtime.scenario.FaultEvent` is active (times in seconds
from :meth:`FaultyIO.open` on the given clock):

Sensor faults (``pitch_sensor``, ``yaw_sensor``), on the angle and its rate estimate:

- ``off``: the sensor stops publishing: no new sample arrives (the whole sample, sequence
  number included, stays as it was at the onset: both encoders come in one sample);
- ``stuck``: the angle stays at its value at the onset, the rate estimate at 0;
- ``nan``: angle and rate are NaN (the rate estimate derives from the same encoder);
- ``garbage``: uniform random angle in [-2 pi, 2 pi] rad and rate in [-50, 50] rad/s, from a
  seeded generator ("like reading uninitialized memory");
- ``jump``: the angle is offset by ``value`` rad (a lost or spurious 2 pi of counts); the rate
  estimate is the plant's;
- ``delayed``: angle and rate are the ones of ``value`` seconds earlier (valid, late data);
- ``intermittent``: one sample out of ``value`` (counted from the onset) is NaN.

Actuator faults (``pitch_motor``, ``yaw_motor``), on the written voltage:

- ``loss``: the motor gives ``value`` times the commanded voltage (thrust loss);
- ``stuck``: the motor holds ``value`` volts whatever is written (also after a 0 V safe stop:
  a stuck amplifier ignores it).

:attr:`FaultyIO.corrupted` counts the reads and writes altered so far.

References
----------
PX4 failure injection (``failure <component> <type>``: off, stuck, garbage, wrong, slow,
delayed, intermittent), docs.px4.io/main/en/debug/failure_injection.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from evoctl.clock import Clock
from evoctl.errors import ConfigError
from evoctl.io.base import PlantIOBase, Sample
from evoctl.runtime.scenario import FAULT_TARGETS, FaultEvent

__all__ = ["FaultyIO"]

_SENSOR_INDEX = {"pitch_sensor": 1, "yaw_sensor": 2}  # fields of Sample: angle i, rate i + 2
_MOTOR_INDEX = {"pitch_motor": 0, "yaw_motor": 1}


class FaultyIO(PlantIOBase):
    """A plant I/O that injects the given faults into another one (module doc).

    Parameters
    ----------
    inner : PlantIOBase
        The plant I/O to wrap (closed); opened and closed with this one.
    faults : sequence of FaultEvent
        The faults, each active during ``[t, t + duration)``.
    clock : Clock
        Time source; fault times count from :meth:`open`.
    seed : int, optional
        Seed of the ``garbage`` values.
    """

    def __init__(
        self, inner: PlantIOBase, faults: Sequence[FaultEvent], clock: Clock, *, seed: int = 0
    ) -> None:
        super().__init__()
        for f in faults:
            if not isinstance(f, FaultEvent) or f.kind not in FAULT_TARGETS.get(f.target, ()):
                raise ConfigError(f"not a valid fault event: {f!r}")
        self.inner = inner
        self.faults = tuple(faults)
        self.clock = clock
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._t_open = 0.0
        self._onset: dict[int, tuple[Sample, int]] = {}  # fault index -> (sample, reads since)
        self._history: deque[Sample] = deque(maxlen=4096)
        self.corrupted = 0
        """Reads and writes altered by an active fault."""

    def _now(self) -> float:
        return self.clock.now() - self._t_open

    def _open(self) -> Sample:
        sample = self.inner.open()
        self._t_open = self.clock.now()
        self._rng = np.random.default_rng(self._seed)
        self._onset.clear()
        self._history.clear()
        self._history.append(sample)
        self.corrupted = 0
        return sample

    def _close(self) -> None:
        self.inner.close()

    def _read(self) -> Sample:
        sample = self.inner.read()
        if not self._history or sample.seq != self._history[-1].seq:
            self._history.append(sample)
        t = self._now()
        fields: list[float] = [
            sample.t,
            sample.pitch,
            sample.yaw,
            sample.pitch_rate,
            sample.yaw_rate,
        ]
        altered = False
        for n, f in enumerate(self.faults):
            i = _SENSOR_INDEX.get(f.target)
            if i is None:
                continue
            if not f.active(t):
                self._onset.pop(n, None)
                continue
            onset, reads = self._onset.get(n, (sample, 0))
            self._onset[n] = (onset, reads + 1)
            altered = True
            kind = f.kind
            if kind == "off":
                return self._count(onset)
            if kind == "stuck":
                fields[i], fields[i + 2] = onset[i], 0.0
            elif kind == "nan" or (kind == "intermittent" and reads % int(f.value or 2) == 0):
                fields[i] = fields[i + 2] = math.nan
            elif kind == "garbage":
                fields[i] = float(self._rng.uniform(-2 * math.pi, 2 * math.pi))
                fields[i + 2] = float(self._rng.uniform(-50.0, 50.0))
            elif kind == "jump":
                fields[i] += float(f.value or 0.0)
            elif kind == "delayed":
                old = self._delayed(sample.t - float(f.value or 0.0))
                fields[i], fields[i + 2] = old[i], old[i + 2]
        if not altered:
            return sample
        t_s, pitch, yaw, pitch_rate, yaw_rate = fields
        return self._count(Sample(t_s, pitch, yaw, pitch_rate, yaw_rate, sample.seq))

    def _count(self, sample: Sample) -> Sample:
        self.corrupted += 1
        return sample

    def _delayed(self, t: float) -> Sample:
        """Return the newest sample taken at or before plant time ``t`` (else the oldest)."""
        for s in reversed(self._history):
            if s.t <= t + 1e-12:
                return s
        return self._history[0]

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        u = [v_pitch, v_yaw]
        t = self._now()
        altered = False
        for f in self.faults:
            j = _MOTOR_INDEX.get(f.target)
            if j is None or not f.active(t):
                continue
            altered = True
            value = float(f.value or 0.0)
            u[j] = u[j] * value if f.kind == "loss" else value
        if altered:
            self.corrupted += 1
        self.inner.write(u)
