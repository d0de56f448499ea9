"""A tiny fake PlantIO for the control-loop tests: scripted readings, recorded writes."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from evoctl.clock import SimClock
from evoctl.errors import PlantIOError


class FakeSample(NamedTuple):
    t: float
    pitch: float
    yaw: float
    pitch_rate: float
    yaw_rate: float
    seq: int


class FakeIO:
    """Plant I/O double: a first-order plant y += a * (u - y) per read, fully scriptable.

    ``delays[k]`` (s) is charged to the SimClock during read k (an overrun injection);
    ``fail_at`` makes read number ``fail_at`` raise PlantIOError; ``stale_from`` repeats the
    sequence number from that read on; ``nan_at`` returns a NaN pitch at that read.
    """

    def __init__(
        self,
        clock: SimClock,
        *,
        delays: dict[int, float] | None = None,
        fail_at: int | None = None,
        stale_from: int | None = None,
        nan_at: set[int] | None = None,
        a: float = 0.05,
    ) -> None:
        self.clock = clock
        self.delays = delays or {}
        self.fail_at = fail_at
        self.stale_from = stale_from
        self.nan_at = nan_at or set()
        self.a = a
        self.y = np.array([-0.7, 0.0])
        self.u = np.zeros(2)
        self.reads = 0
        self.writes: list[np.ndarray] = []
        self.opened = False
        self.closed = False
        self.seq = 0

    def _sample(self) -> FakeSample:
        return FakeSample(self.clock.now(), float(self.y[0]), float(self.y[1]), 0.0, 0.0, self.seq)

    def open(self) -> FakeSample:
        self.opened = True
        return self._sample()

    def read(self) -> FakeSample:
        k = self.reads
        self.reads += 1
        if k in self.delays:
            self.clock.advance(self.delays[k])
        if self.fail_at is not None and k >= self.fail_at:
            raise PlantIOError("fake link lost")
        if self.stale_from is None or k < self.stale_from:
            self.seq += 1
            self.y += self.a * (0.02 * self.u - self.y)
        s = self._sample()
        if k in self.nan_at:
            s = s._replace(pitch=float("nan"))
        return s

    def write(self, u: np.ndarray) -> None:
        self.u = np.array(u, dtype=float)
        self.writes.append(self.u.copy())

    def close(self) -> None:
        self.closed = True
        self.writes.append(np.zeros(2))


class ScriptedController:
    """A controller returning scripted outputs (to test the guard)."""

    def __init__(self, outputs: list[tuple[float, float]]) -> None:
        self.outputs = outputs
        self.k = 0
        self.gains = None

    def step(self, reference, measurement):  # noqa: ANN001
        out = self.outputs[min(self.k, len(self.outputs) - 1)]
        self.k += 1
        return np.array(out, dtype=float)

    def set_gains(self, gains) -> None:  # noqa: ANN001
        self.gains = gains


class HeliIO:
    """The simulated helicopter behind the loop's seam, stepped one period per read (tests only)."""

    def __init__(self, plant, clock: SimClock, ts: float) -> None:  # noqa: ANN001
        self.plant = plant
        self.clock = clock
        self.ts = ts
        self.u = np.zeros(2)
        self.seq = 0

    def _sample(self) -> FakeSample:
        m = self.plant.measure()
        return FakeSample(self.plant.time, m.pitch, m.yaw, m.pitch_rate, m.yaw_rate, self.seq)

    def open(self) -> FakeSample:
        return self._sample()

    def read(self) -> FakeSample:
        if self.clock.now() > 0.0:
            self.plant.step(self.u, self.ts)
        self.seq += 1
        return self._sample()

    def write(self, u: np.ndarray) -> None:
        self.u = np.array(u, dtype=float)

    def close(self) -> None:
        self.u = np.zeros(2)
