"""The fault-injection matrix (``evoctl faults``): every fault, its expected response, checked.

Each row of :data:`FAULT_MATRIX` is one fault (a :class:`~evoctl.runtime.scenario.FaultEvent`)
flown in fast mode: the nominal simulated helicopter (``quanser-2006``, encoder quantisation,
seeded noise of 0.01 deg) starts in hover at pitch 0 with the PID's integrators preloaded
to the hover voltages, a PRBS excitation of 0.25 V per axis as in a run, the
:class:`~evoctl.runtime.sensor_guard.SensorGuard` and the
:class:`~evoctl.runtime.sensor_guard.CommandSlewLimiter` in the
:class:`~evoctl.runtime.loop.ControlLoop`, and the fault injected by
:class:`~evoctl.io.faulty.FaultyIO` at :data:`ONSET` s.

A row (:func:`run_fault`) holds:

``fault``
    The name.
``detected``
    Whether anything noticed the fault: a bridged sample or a latched fault.
``detected_ms``
    Time from the onset to the first detection (ms), None if undetected.
``action``
    ``bridged`` (held the last good value), ``latched`` (0 V, loop stopped; ``reason`` says
    which sensor and rule) or ``none``.
``max_pitch_deg``
    Largest |true pitch| (deg) from the onset until the latch (or the end of the run): after a
    latch the helicopter lands on its lower stop at 0 V, its safe state.
``hit_stop``
    Whether the true pitch came within 0.5 deg of a stop over the same interval.
``samples_lost``
    Samples whose reading or command the fault altered before the loop stopped.
``latched_ms``
    Time from the onset to the latch (ms), None without one (an extra key).
``expected``, ``passed``
    The documented expected response (:class:`Expected`) and whether the row meets it.

Link faults (loss, delay, duplication, reordering, forged and replayed datagrams over the UDP
plant server) come from :mod:`evoctl.io.linkfaults` with the same row shape, when it is
available.

References
----------
PX4 failure injection (docs.px4.io/main/en/debug/failure_injection); Quanser HIL watchdog.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from evoctl.clock import SimClock
from evoctl.control.pid import DecoupledPID, integral_state_for
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.io.faulty import FaultyIO
from evoctl.io.simulated import SimulatedIO
from evoctl.plants.heli2dof import (
    THETA_MAX,
    THETA_MIN,
    Heli2DOF,
    HeliParams,
    get_params,
    hover_voltages,
)
from evoctl.plants.sensors import Measurement, SensorConfig
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.scenario import Excitation, FaultEvent
from evoctl.runtime.sensor_guard import CommandSlewLimiter, SensorGuard

__all__ = [
    "FAULT_MATRIX",
    "ONSET",
    "ROW_KEYS",
    "Expected",
    "FaultCase",
    "fault_matrix",
    "run_fault",
]

ONSET = 2.0
"""Time of the fault's onset after the start in hover (s)."""
TS = 0.01
"""Loop period of the matrix runs (s)."""
ROW_KEYS = (
    "fault",
    "detected",
    "detected_ms",
    "action",
    "max_pitch_deg",
    "hit_stop",
    "samples_lost",
    "expected",
    "passed",
)
"""Keys of every row, link faults included."""
_STOP_BAND = math.radians(0.5)


@dataclass(frozen=True)
class Expected:
    """The documented response to a fault; a row passes when it meets all of it."""

    action: Literal["bridged", "latched", "none"]
    """What the loop must do."""
    within_ms: float | None = None
    """Latest detection after the onset (ms), for ``bridged`` and ``latched``."""
    may_hit_stop: bool = False
    """Whether reaching a stop before the action is acceptable (nothing could prevent it)."""
    max_pitch_deg: float | None = None
    """Bound on ``max_pitch_deg``, if any."""

    def describe(self) -> str:
        """One line for tables."""
        parts: list[str] = [self.action]
        if self.within_ms is not None:
            parts.append(f"<= {self.within_ms:g} ms")
        if self.max_pitch_deg is not None:
            parts.append(f"|pitch| <= {self.max_pitch_deg:g} deg")
        if not self.may_hit_stop:
            parts.append("no stop")
        return ", ".join(parts)


@dataclass(frozen=True)
class FaultCase:
    """One row of the matrix: the fault (its time is relative to :data:`ONSET`), the expectation."""

    name: str
    fault: FaultEvent
    expected: Expected
    duration: float = 5.0
    """Length of the run (s)."""
    why: str = ""
    """Why this response is the right one."""


def _f(target: str, kind: str, duration: float, value: float | None = None) -> FaultEvent:
    return FaultEvent(ONSET, target, kind, duration, value)


def _sensor_cases(axis: str) -> list[FaultCase]:
    target = f"{axis}_sensor"
    glitch = TS * 0.5  # active at exactly one sample
    latch = Expected("latched", within_ms=100.0)
    return [
        FaultCase(
            f"{axis}_nan_glitch",
            _f(target, "nan", glitch),
            Expected("bridged", within_ms=10.0, max_pitch_deg=3.0),
            why="one NaN sample is held over and counted",
        ),
        FaultCase(
            f"{axis}_jump_glitch",
            _f(target, "jump", glitch, 2 * math.pi),
            Expected("bridged", within_ms=10.0, max_pitch_deg=3.0),
            why="one 2 pi encoder jump is held over (no -24 V / +24 V kick)",
        ),
        FaultCase(
            f"{axis}_off",
            _f(target, "off", 1.0),
            Expected("latched", within_ms=50.0),
            why="no new sample for 3 periods: the loop's stale-data rule",
        ),
        FaultCase(
            f"{axis}_stuck",
            _f(target, "stuck", 3.0),
            Expected("latched", within_ms=1500.0, max_pitch_deg=10.0),
            why="unchanged reading while the excitation moves the voltage: rule stuck",
        ),
        FaultCase(f"{axis}_nan", _f(target, "nan", 1.0), latch, why="rule finite, 5 samples"),
        FaultCase(
            f"{axis}_garbage", _f(target, "garbage", 1.0), latch, why="rules range/rate, 5 samples"
        ),
        FaultCase(
            f"{axis}_jump",
            _f(target, "jump", 1.0, 2 * math.pi),
            latch,
            why="a persistent 2 pi offset: rule range or rate, 5 samples",
        ),
        FaultCase(
            f"{axis}_delayed",
            _f(target, "delayed", 2.0, 0.03),
            Expected("none", max_pitch_deg=10.0),
            why="30 ms of latency is valid data (no rule can see it); the PID rides it out",
        ),
        FaultCase(
            f"{axis}_intermittent",
            _f(target, "intermittent", 2.0, 2),
            Expected("latched", within_ms=500.0),
            why="every other sample NaN: the error density latches",
        ),
    ]


FAULT_MATRIX: tuple[FaultCase, ...] = (
    *_sensor_cases("pitch"),
    *_sensor_cases("yaw"),
    FaultCase(
        "pitch_motor_loss_30",
        _f("pitch_motor", "loss", 3.0, 0.7),
        Expected("none"),
        why="30 % thrust loss: the integrator makes up for it (17.9 V of 24 V)",
    ),
    FaultCase(
        "pitch_motor_loss_70",
        _f("pitch_motor", "loss", 3.0, 0.3),
        Expected("latched", within_ms=2500.0, may_hit_stop=True),
        why="70 % thrust loss is beyond the amplifier: it sinks to the stop, rule lower_stop",
    ),
    FaultCase(
        "pitch_motor_stuck_0v",
        _f("pitch_motor", "stuck", 3.0, 0.0),
        Expected("latched", within_ms=2500.0, may_hit_stop=True),
        why="a dead motor: it drops to the stop under full command, rule lower_stop",
    ),
    FaultCase(
        "pitch_motor_stuck_24v",
        _f("pitch_motor", "stuck", 3.0, 24.0),
        Expected("latched", within_ms=2500.0, may_hit_stop=True),
        why="full thrust stuck on: it climbs to the upper stop, rule upper_stop; 0 V cannot "
        "help a stuck amplifier (a hardware interlock must)",
    ),
    FaultCase(
        "yaw_motor_loss_50",
        _f("yaw_motor", "loss", 3.0, 0.5),
        Expected("none", max_pitch_deg=10.0),
        why="half the yaw thrust: yaw needs little voltage at rest",
    ),
    FaultCase(
        "yaw_motor_stuck_15v",
        _f("yaw_motor", "stuck", 7.0, 15.0),
        Expected("latched", within_ms=5500.0, max_pitch_deg=10.0),
        why="full yaw thrust stuck on: the yaw command saturates against it for 5 s, rule "
        "saturated (slow: a push beyond the motor's authority saturates it for seconds too)",
        duration=9.0,
    ),
)
"""The sensor and actuator rows, in the order printed."""


class _HoverStart(Heli2DOF):
    """The helicopter, reset in hover at pitch 0 instead of on the lower stop."""

    def reset(
        self,
        *,
        theta0: float = 0.0,
        psi0: float = 0.0,
        theta_dot0: float = 0.0,
        psi_dot0: float = 0.0,
    ) -> Measurement:
        return super().reset(theta0=theta0, psi0=psi0, theta_dot0=theta_dot0, psi_dot0=psi_dot0)


def run_fault(
    case: FaultCase, *, seed: int = 0, params: HeliParams | None = None
) -> dict[str, Any]:
    """Fly one fault and return its row (module doc), deterministic for a seed.

    ``params``: the plant (default: the nominal ``quanser-2006``).
    """
    params = get_params() if params is None else params
    rng = np.random.default_rng(seed)
    noise_rng, exc_rng, fault_seed = rng.spawn(3)
    sensors = SensorConfig(noise_std=(math.radians(0.01), math.radians(0.01)))
    plant = _HoverStart(params, sensors=sensors, rng=noise_rng)
    clock = SimClock()
    io = FaultyIO(
        SimulatedIO(plant, clock, ts=TS),
        (case.fault,),
        clock,
        seed=int(fault_seed.integers(2**31)),
    )
    pid = DecoupledPID(FALLBACK_GAINS, TS)
    hover = hover_voltages(params)
    pid.reset(
        z0=(
            integral_state_for(FALLBACK_GAINS.pitch, hover.v_pitch),
            integral_state_for(FALLBACK_GAINS.yaw, hover.v_yaw),
        )
    )
    n = round(case.duration / TS)
    guard = SensorGuard(TS)
    first_bridge: list[float] = []
    pitch_true: list[float] = []

    def hook(row: Any) -> None:
        if not first_bridge and guard.bridged:
            first_bridge.append(float(row[0]))
        pitch_true.append(float(plant.state[0]))

    loop = ControlLoop(
        io,
        pid,
        clock,
        Ts=TS,
        excitation=Excitation().signal(n, TS, exc_rng),
        hook=hook,
        guard=guard,
        slew=CommandSlewLimiter(),
    )
    loop.start()
    loop.run(n)
    loop.stop()
    # the latching step is not counted in loop.steps: it is scheduled at steps * TS
    t_latch = (loop.steps * TS) if loop.faulted else None
    detections = [t for t in (*first_bridge, t_latch) if t is not None and t >= ONSET - 1e-9]
    detected = bool(detections)
    detected_ms = (min(detections) - ONSET) * 1e3 if detected else None
    after = np.asarray(pitch_true[round(ONSET / TS) :])
    max_pitch = float(np.degrees(np.max(np.abs(after)))) if after.size else math.nan
    hit_stop = bool(
        after.size
        and (after.max() >= THETA_MAX - _STOP_BAND or after.min() <= THETA_MIN + _STOP_BAND)
    )
    action = "latched" if loop.faulted else "bridged" if detected else "none"
    e = case.expected
    passed = (
        action == e.action
        and (e.within_ms is None or (detected_ms is not None and detected_ms <= e.within_ms))
        and (e.may_hit_stop or not hit_stop)
        and (e.max_pitch_deg is None or max_pitch <= e.max_pitch_deg)
    )
    return {
        "fault": case.name,
        "detected": detected,
        "detected_ms": None if detected_ms is None else round(detected_ms, 3),
        "action": action,
        "max_pitch_deg": round(max_pitch, 3),
        "hit_stop": hit_stop,
        "samples_lost": io.corrupted,
        "latched_ms": None if t_latch is None else round((t_latch - ONSET) * 1e3, 3),
        "expected": e.describe(),
        "passed": bool(passed),
        "reason": loop.fault_reason,
    }


def fault_matrix(*, seed: int = 0, link: bool = True) -> tuple[list[dict[str, Any]], str | None]:
    """Run every row of :data:`FAULT_MATRIX` (and the link faults when available).

    Returns
    -------
    rows : list of dict
        One row per fault (:data:`ROW_KEYS`, plus ``latched_ms`` and ``reason``).
    note : str or None
        Why the link faults are missing, if they are.
    """
    rows = [run_fault(case, seed=seed) for case in FAULT_MATRIX]
    note = None
    if link:
        try:
            from evoctl.io.linkfaults import LINK_FAULTS, run_link_fault
        except ImportError as exc:
            note = f"link faults not run: evoctl.io.linkfaults is not available ({exc})"
        else:
            rows += [run_link_fault(name, seed=seed) for name in LINK_FAULTS]
    return rows, note
