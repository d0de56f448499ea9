"""The control loop: read the plant, step the PID, write the voltages, every Ts, absolute deadlines.

One :meth:`ControlLoop.step` is one sample k, released at ``t_k = t0 + k Ts`` on the loop's
:class:`~evoctl.clock.Clock`:

1. Overrun check (before sleeping): if the previous step ended after ``t_k``, the
   ``ceil(lateness / Ts)`` missed cycles are counted (:func:`evoctl.clock.missed_periods`, the
   plant server's rule too) and the schedule moves forward by as many periods; missed cycles
   are never run as a burst (ros2_control ``sleep_for_periodic_cycle``).
   An optional overrun policy (``max_lateness``, ``max_consecutive_overruns``) turns a large
   or repeated overrun into a latched fault (0 V, stop).
2. Sleep until ``t_k``; release jitter = release time - ``t_k``.
3. Gains: the newest :class:`~evoctl.runtime.mailbox.GainSet` in the mailbox, if any, goes to
   the controller (bumpless, :meth:`evoctl.control.pid.DecoupledPID.set_gains`) and acts from
   this very sample on. Non-finite gains are refused and counted.
4. ``io.read()``. A :class:`~evoctl.errors.PlantIOError`, or the same sample sequence number for
   ``stale_periods`` reads in a row, writes 0 V, latches :attr:`ControlLoop.faulted` and stops.
5. Controller step on ``reference`` and the measured pitch and yaw, plus the excitation.
   With a ``guard`` (:mod:`evoctl.runtime.sensor_guard`), the measurement is checked and
   bridged first; a latched sensor fault writes 0 V and stops.
6. Safety guard: a non-finite command, or one outside the amplifier limits, is never written;
   the last good command (0 V before the first) is written instead and a command fault counted.
   With a ``slew`` limiter, the per-sample change of the command is bounded.
7. ``io.write(u)``; the sample row (:data:`~evoctl.record.rundir.SAMPLE_COLUMNS`) is filled
   and the per-step ``hook`` gets it.

The rules of steps 5-7 (the sensor guard, the command guard and excitation, the slew limit, the
row) are compiled functions (:mod:`evoctl.runtime._sample_kernels`, the PID's
:func:`~evoctl.control._kernels.pid_step`), the same ones the fast mode's chunks call
(:mod:`evoctl.runtime.fastpath`); a loop loads them when it is built, so that no first call
falls into a period.

Statistics (:class:`LoopStats`) come from preallocated arrays (the last ``stats_capacity``
steps): the hot path allocates only the controller's small output array.

References
----------
ros-controls/ros2_control ``controller_manager/src/sleeping_policies.cpp``; docs/safety.md,
G1, G2, G5, G8, G12; Tan, Cheong and Peng, eq. 6-8.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from evoctl.clock import Clock, PeriodicSchedule, SimClock
from evoctl.control.pid import PITCH_LIMIT_V, YAW_LIMIT_V, DecoupledGains
from evoctl.errors import ConfigError, PlantIOError
from evoctl.runtime import _sample_kernels
from evoctl.runtime._sample_kernels import command, fill_row
from evoctl.runtime.mailbox import GainSet
from evoctl.schema import CONTROLLER_CODES, CONTROLLER_PID, N_COLUMNS

__all__ = [
    "CommandLimiter",
    "ControlLoop",
    "Controller",
    "GainSource",
    "GainsSettable",
    "LoopStats",
    "MeasurementGuard",
    "PlantIOLike",
    "SampleLike",
]

FloatArray = NDArray[np.float64]


class SampleLike(Protocol):
    """What the loop reads from a sample of :class:`PlantIOLike` (``evoctl.io.base.Sample``)."""

    @property
    def pitch(self) -> float:
        """Measured pitch (rad)."""
        ...

    @property
    def yaw(self) -> float:
        """Measured yaw (rad)."""
        ...

    @property
    def pitch_rate(self) -> float:
        """Estimated pitch rate (rad/s)."""
        ...

    @property
    def yaw_rate(self) -> float:
        """Estimated yaw rate (rad/s)."""
        ...

    @property
    def seq(self) -> int:
        """Sequence number, new for every fresh measurement."""
        ...


class PlantIOLike(Protocol):
    """The plant I/O seam as the loop uses it (``evoctl.io.base.PlantIO``)."""

    def open(self) -> Any:
        """Arm the plant and return the first sample."""
        ...

    def read(self) -> Any:
        """Return the latest sample (a :class:`SampleLike`); raise PlantIOError on failure."""
        ...

    def write(self, u: FloatArray) -> None:
        """Send the voltages ``[V_p, V_y]`` (V)."""
        ...

    def close(self) -> None:
        """Zero the motors and release the plant."""
        ...


class Controller(Protocol):
    """A two-axis controller (:class:`evoctl.control.pid.DecoupledPID`, the LQR+I fallback)."""

    def step(
        self, reference: Sequence[float] | FloatArray, measurement: Sequence[float] | FloatArray
    ) -> Any:
        """Return ``[V_p, V_y]`` (V) for one sample."""
        ...


class GainsSettable(Protocol):
    """A controller that takes new gains (:class:`evoctl.control.pid.DecoupledPID`)."""

    def set_gains(self, gains: DecoupledGains) -> None:
        """Change gains bumplessly from the next step on."""
        ...


class MeasurementGuard(Protocol):
    """Sensor plausibility (:class:`evoctl.runtime.sensor_guard.SensorGuard`)."""

    def check(self, meas: FloatArray, u: FloatArray, ref: FloatArray) -> str | None:
        """Bridge ``meas`` in place; return a fault reason once a fault latched.

        ``u``: the last written voltages (V); ``ref``: this sample's set points (rad).
        """
        ...


class CommandLimiter(Protocol):
    """Command slew limit (:class:`evoctl.runtime.sensor_guard.CommandSlewLimiter`)."""

    def apply(self, u: FloatArray, exempt: bool = False) -> None:
        """Limit ``u`` in place; ``exempt`` on a set-point change."""
        ...


class GainSource(Protocol):
    """A latest-value mailbox of gain sets (:mod:`evoctl.runtime.mailbox`)."""

    def take(self) -> GainSet | None:
        """Return the newest gain set once, or ``None``; never block."""
        ...


@dataclass(frozen=True)
class LoopStats:
    """Deadline and fault statistics of a control loop (times in seconds).

    Percentiles cover the last ``stats_capacity`` steps; counters cover the whole run.
    """

    steps: int
    """Steps run."""
    overruns: int
    """Missed cycles, ``sum ceil(lateness / Ts)``, counted at the next release."""
    period_p50: float
    """Median time between consecutive releases (s)."""
    jitter_p50: float
    """Median release jitter, release time minus scheduled time (s)."""
    jitter_p99: float
    """99th percentile of the release jitter (s)."""
    jitter_max: float
    """Largest release jitter (s)."""
    read_p50: float
    """Median duration of ``io.read`` (s)."""
    read_max: float
    """Longest ``io.read`` (s)."""
    compute_p50: float
    """Median duration of the gain pick-up, controller step and guard (s)."""
    compute_max: float
    """Longest compute phase (s)."""
    write_p50: float
    """Median duration of ``io.write`` (s)."""
    write_max: float
    """Longest ``io.write`` (s)."""
    command_faults: int
    """Commands refused by the guard (non-finite or beyond the limits)."""
    sensor_faults: int
    """Samples with a non-finite pitch or yaw."""
    stale_reads: int
    """Reads that returned an already seen sample."""
    gain_swaps: int
    """Gain sets applied."""
    rejected_gains: int
    """Gain sets refused (non-finite values)."""
    faulted: bool
    """Whether the loop latched a fault and stopped."""
    fault_reason: str | None
    """Why it faulted, or ``None``."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON (``summary.json`` key ``loop``)."""
        return asdict(self)


def _pct(x: FloatArray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else math.nan


class ControlLoop:
    """Run a two-axis controller against a plant every ``Ts`` seconds on absolute deadlines.

    Parameters
    ----------
    io : PlantIOLike
        The plant (``open``/``read``/``write``/``close``). The loop opens it at the first step
        (or :meth:`start`) and closes it in :meth:`stop`.
    controller : Controller
        Usually a :class:`~evoctl.control.pid.DecoupledPID` with the same ``Ts``.
    clock : Clock
        Wall clock (real time) or :class:`~evoctl.clock.SimClock` (fast mode, tests).
    Ts : float, optional
        Period (s), in [1e-4, 1]; 0.01 by default, 0.001 (1 kHz) supported.
    mailbox : GainSource, optional
        Where new gain sets come from; polled once per step, never blocking.
    reference : callable, optional
        ``reference(t) -> (pitch_ref, yaw_ref)`` (rad) at the scheduled time ``t`` (s from the
        first release), e.g. :meth:`evoctl.runtime.scenario.Scenario.reference_at`. Without it
        the loop uses :attr:`reference_value`, which the caller may change between steps.
    excitation : numpy.ndarray, shape (n, 2), optional
        Voltages (V) added to the controller's command, row ``k mod n`` at step k
        (identification excitation); the sum is clipped to the limits.
    hook : callable, optional
        ``hook(row)`` after each write, with the sample row (shape (len(SAMPLE_COLUMNS),), a
        buffer reused at every step: copy to keep). Keep it cheap: it runs inside the period.
    limits : tuple of float, optional
        Amplifier limits ``(V_p_max, V_y_max)`` (V) for the guard; +-24 V and +-15 V.
    stale_periods : int, optional
        Consecutive reads of an unchanged sample that latch a fault (3).
    stats_capacity : int, optional
        Steps kept for the timing percentiles (ring buffer), default 200000.
    gains_version : int, optional
        Identifier of the initial gains, recorded until the first swap (0).
    max_lateness : float, optional
        Overrun policy: a step that ends more than this many seconds after the next deadline
        latches a fault (0 V, stop). ``None`` (default): count and continue, as suits a
        simulation; with hardware set it (e.g. 0.02 s), as Simulink Real-Time and dSPACE stop
        at an overrun by default.
    max_consecutive_overruns : int, optional
        Overrun policy: more than this many overrunning steps in a row latch a fault (e.g. 3);
        ``None`` (default): no limit.
    guard : MeasurementGuard, optional
        Checks and bridges each measurement before the controller sees it; a latched sensor
        fault writes 0 V and stops the loop (:mod:`evoctl.runtime.sensor_guard`).
    slew : CommandLimiter, optional
        Limits the per-sample change of the written command (a set-point change is exempt).

    Attributes
    ----------
    row : numpy.ndarray
        The last sample row (see ``hook``).
    disturbance : numpy.ndarray, shape (2,)
        Disturbance torques (N m) that the caller applies to the plant, recorded in each row.
    controller_code : int
        Recorded in column ``controller``: 0 PID, 1 fallback
        (:data:`~evoctl.record.rundir.CONTROLLER_CODES`); set with :meth:`use_controller`.
    """

    def __init__(
        self,
        io: PlantIOLike,
        controller: Controller,
        clock: Clock,
        *,
        Ts: float = 0.01,
        mailbox: GainSource | None = None,
        reference: Callable[[float], tuple[float, float]] | None = None,
        excitation: FloatArray | None = None,
        hook: Callable[[FloatArray], None] | None = None,
        limits: tuple[float, float] = (PITCH_LIMIT_V, YAW_LIMIT_V),
        stale_periods: int = 3,
        stats_capacity: int = 200_000,
        gains_version: int = 0,
        max_lateness: float | None = None,
        max_consecutive_overruns: int | None = None,
        guard: MeasurementGuard | None = None,
        slew: CommandLimiter | None = None,
    ) -> None:
        if not (isinstance(Ts, int | float) and 1e-4 <= Ts <= 1.0):
            raise ConfigError(f"Ts must be a period in [1e-4, 1] s, got {Ts!r}")
        if not (isinstance(stale_periods, int) and stale_periods >= 1):
            raise ConfigError(f"stale_periods must be an int >= 1, got {stale_periods!r}")
        if not (isinstance(stats_capacity, int) and stats_capacity >= 16):
            raise ConfigError(f"stats_capacity must be an int >= 16, got {stats_capacity!r}")
        if max_lateness is not None and not (
            isinstance(max_lateness, int | float) and max_lateness > 0
        ):
            raise ConfigError(f"max_lateness must be a time > 0 s or None, got {max_lateness!r}")
        if max_consecutive_overruns is not None and not (
            isinstance(max_consecutive_overruns, int) and max_consecutive_overruns >= 0
        ):
            raise ConfigError(
                "max_consecutive_overruns must be an int >= 0 or None, "
                f"got {max_consecutive_overruns!r}"
            )
        self._max_late = max_lateness
        self._max_consec = max_consecutive_overruns
        lim = np.asarray(limits, dtype=np.float64)
        if lim.shape != (2,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ConfigError(f"limits must be two finite voltages > 0 (V), got {limits!r}")
        if excitation is None:
            excitation = np.zeros((0, 2))  # no rows: nothing added
        else:
            excitation = np.ascontiguousarray(excitation, dtype=np.float64)
            if excitation.ndim != 2 or excitation.shape[1] != 2 or excitation.shape[0] < 1:
                raise ConfigError(f"excitation must have shape (n, 2), got {np.shape(excitation)}")
            if not np.all(np.isfinite(excitation)):
                raise ConfigError("excitation must be finite")
        self.io = io
        self.controller = controller
        self.clock = clock
        self._Ts = float(Ts)
        self.mailbox = mailbox
        self.reference = reference
        self.reference_value = np.zeros(2)
        """Constant reference ``[pitch_ref, yaw_ref]`` (rad) used when ``reference`` is None."""
        self._exc = excitation
        self.excitation_scale = 1.0
        """Factor on the excitation (0 switches it off); the operator console changes it."""
        self.hook = hook
        self.guard = guard
        self.slew = slew
        self._lim = lim
        self._stale_limit = stale_periods
        self._cap = stats_capacity
        self.row = np.zeros(N_COLUMNS)
        self.disturbance = np.zeros(2)
        self.controller_code = CONTROLLER_PID
        self.gains_version = int(gains_version)
        self._last_good = np.zeros(2)
        self._zero = np.zeros(2)
        self._u = np.zeros(2)
        # [pitch, yaw, pitch_rate, yaw_rate]: a PID reads the angles, the LQR+I fallback all four.
        self._meas = np.zeros(4)
        self._ref = np.zeros(2)
        self._prev_ref = np.zeros(2)
        # Preallocated statistics (ring buffers over the last `stats_capacity` steps).
        self._release = np.zeros(stats_capacity)
        self._jitter = np.zeros(stats_capacity)
        self._t_read = np.zeros(stats_capacity)
        self._t_comp = np.zeros(stats_capacity)
        self._t_write = np.zeros(stats_capacity)
        self._started = False
        self._opened = False
        self._stopped = False
        self.schedule = PeriodicSchedule(Ts)
        """Releases of the steps (:class:`evoctl.clock.PeriodicSchedule`): ``t0 + k Ts``."""
        self._steps = 0
        self._command_faults = 0
        self._sensor_faults = 0
        self._stale_reads = 0
        self._stale_run = 0
        self._last_seq: int | None = None
        self._swaps = 0
        self._rejected = 0
        self.faulted = False
        """Latched after a read failure or stale data; the loop then refuses to step."""
        self.fault_reason: str | None = None
        """Why the loop faulted."""
        self.fault_kind: str | None = None
        """``"plant"`` (read or write failed, stale data) or ``"overrun"`` (overrun policy)."""
        # The compiled rules a step calls (command guard, sensor guard, slew limit): loaded now,
        # not inside the first period.
        _sample_kernels.warm_up()

    @property
    def Ts(self) -> float:
        """Period (s)."""
        return self._Ts

    @property
    def steps(self) -> int:
        """Steps run so far."""
        return self._steps

    @property
    def overruns(self) -> int:
        """Missed cycles so far."""
        return self.schedule.overruns

    @property
    def t0(self) -> float:
        """Clock time of the first release (s)."""
        return self.schedule.t0

    def next_release(self) -> float:
        """Scheduled clock time of the next step (s), before any overrun correction."""
        return self.schedule.next_release()

    def open(self) -> None:
        """Open (arm) the plant without starting the schedule; :meth:`start` does it if needed.

        Raises
        ------
        PlantIOError
            If the plant cannot be reached.
        """
        if not self._opened:
            self.io.open()
            self._opened = True

    def start(self) -> None:
        """Open the plant and set the first deadline just ahead (called by the first step).

        The first release is a quarter period (at most 1 ms) after now: a deadline of exactly
        now would already be past when the first step looks at it, and count as a missed cycle.
        """
        if self._started:
            return
        self.open()
        self.schedule.start(self.clock.now() + min(0.25 * self._Ts, 1e-3))
        self._started = True

    def stop(self) -> None:
        """Close the plant (which zeroes the motors). Idempotent."""
        if self._opened and not self._stopped:
            self._stopped = True
            self.io.close()

    def _fault(self, reason: str, kind: str = "plant") -> bool:
        self.faulted = True
        self.fault_reason = reason
        self.fault_kind = kind
        try:
            self.io.write(self._zero)
        except PlantIOError:
            pass  # already failed: nothing more to do than to latch
        return False

    def take_gains(self) -> None:
        """Hand the newest gain set of the mailbox, if any, to the controller (step 3).

        Each :meth:`step` does it; a caller that advances the loop by other means (the fast
        mode's compiled chunks, :mod:`evoctl.runtime.fastpath`) does it before each chunk.
        """
        gs = self.mailbox.take() if self.mailbox is not None else None
        if gs is not None:
            set_gains = getattr(self.controller, "set_gains", None)
            try:
                if set_gains is None:  # the running controller (LQR+I) takes no gains
                    raise ConfigError(f"{type(self.controller).__name__} takes no gains")
                set_gains(gs.gains)
            except ConfigError:
                self._rejected += 1
            else:
                self._swaps += 1
                self.gains_version = gs.version

    def step(self) -> bool:
        """Run one sample; return False if the loop is (or just became) faulted or stopped."""
        if self.faulted or self._stopped:
            return False
        if not self._started:
            self.start()
        clock = self.clock
        # Overrun handling before sleeping: skip the missed cycles, no catch-up burst.
        schedule = self.schedule
        t_due = schedule.next_release()
        now = clock.now()
        missed = schedule.catch_up(now)
        t_sched = schedule.next_release()
        if missed:
            lateness = now - t_due
            if self._max_late is not None and lateness > self._max_late:
                return self._fault(
                    f"overrun policy: step ended {lateness * 1e3:.1f} ms after its "
                    f"deadline (limit {self._max_late * 1e3:.1f} ms)",
                    "overrun",
                )
            if self._max_consec is not None and schedule.consecutive > self._max_consec:
                return self._fault(
                    f"overrun policy: {schedule.consecutive} overrunning steps in a row "
                    f"(limit {self._max_consec})",
                    "overrun",
                )
        clock.sleep_until(t_sched)
        t_rel = clock.now()
        i = self._steps % self._cap
        self._release[i] = t_rel
        self._jitter[i] = t_rel - t_sched

        try:
            sample = self.io.read()
        except PlantIOError as exc:
            return self._fault(f"plant read failed: {exc}")
        t_a = clock.now()
        seq = sample.seq
        if seq == self._last_seq:
            self._stale_reads += 1
            self._stale_run += 1
            if self._stale_run >= self._stale_limit:
                return self._fault(
                    f"stale plant data: sample {seq} seen {self._stale_run + 1} times"
                )
        else:
            self._stale_run = 0
        self._last_seq = seq
        pitch = sample.pitch
        yaw = sample.yaw
        if not (math.isfinite(pitch) and math.isfinite(yaw)):
            self._sensor_faults += 1

        self.take_gains()
        t_rel_s = t_sched - schedule.t0
        ref = self._ref
        if self.reference is not None:
            r = self.reference(t_rel_s)
            ref[0] = r[0]
            ref[1] = r[1]
        else:
            ref[:] = self.reference_value
        meas = self._meas
        meas[0] = pitch
        meas[1] = yaw
        meas[2] = sample.pitch_rate
        meas[3] = sample.yaw_rate
        ref_changed = ref[0] != self._prev_ref[0] or ref[1] != self._prev_ref[1]
        self._prev_ref[:] = ref
        if self.guard is not None:
            reason = self.guard.check(meas, self._u, ref)
            if reason is not None:
                return self._fault(reason)
            pitch = meas[0]  # the bridged values are the ones controlled and recorded
            yaw = meas[1]
        out = self.controller.step(ref, meas)
        u = self._u
        if not command(
            u,
            float(out[0]),
            float(out[1]),
            self._lim,
            self._last_good,
            self._exc,
            schedule.k,
            float(self.excitation_scale),
        ):
            self._command_faults += 1
        if self.slew is not None:
            self.slew.apply(u, ref_changed)
        t_b = clock.now()
        try:
            self.io.write(u)
        except PlantIOError as exc:
            return self._fault(f"plant write failed: {exc}")
        t_c = clock.now()
        self._t_read[i] = t_a - t_rel
        self._t_comp[i] = t_b - t_a
        self._t_write[i] = t_c - t_b

        row = self.row
        fill_row(
            row,
            t_rel_s,
            u,
            float(pitch),
            float(yaw),
            ref,
            self.disturbance,
            float(self.gains_version),
            float(self.controller_code),
            float(missed),
        )
        self._steps += 1
        schedule.advance()
        if self.hook is not None:
            self.hook(row)
        return True

    def run(
        self, n_steps: int | None = None, *, until: float | None = None, disable_gc: bool = True
    ) -> LoopStats:
        """Step until ``n_steps`` more steps ran, the scheduled time reaches ``until``, or a fault.

        Parameters
        ----------
        n_steps : int, optional
            Number of steps to run (>= 0).
        until : float, optional
            Stop before the first step scheduled at or after ``until`` seconds from the first
            release. At least one of ``n_steps`` and ``until`` is required.
        disable_gc : bool, optional
            Suspend the cyclic garbage collector while running (its pauses are a latency hazard;
            the loop creates no reference cycles). Restored afterwards. On a wall clock a full
            collection comes first, so that the pause falls before the first release; on a
            :class:`~evoctl.clock.SimClock` a pause costs no simulated time, and the
            collection (tens of milliseconds of a large heap) is left out.

        Returns
        -------
        LoopStats
        """
        if n_steps is None and until is None:
            raise ConfigError("run needs n_steps or until")
        if n_steps is not None and not (isinstance(n_steps, int) and n_steps >= 0):
            raise ConfigError(f"n_steps must be an int >= 0, got {n_steps!r}")
        was_enabled = gc.isenabled()
        if disable_gc:
            if not isinstance(self.clock, SimClock):
                gc.collect()
            gc.disable()
        try:
            done = 0
            if not self._started and not self.faulted:
                self.start()
            while n_steps is None or done < n_steps:
                if until is not None and self.schedule.k * self._Ts >= until - 1e-12:
                    break
                if not self.step():
                    break
                done += 1
        finally:
            if disable_gc and was_enabled:
                gc.enable()
        return self.stats()

    def stats(self) -> LoopStats:
        """Return the statistics so far (allocates; call outside the hot path)."""
        n = min(self._steps, self._cap)
        if self._steps <= self._cap:
            rel = self._release[:n]
        else:  # ring buffer: put it back in time order for the periods
            j = self._steps % self._cap
            rel = np.concatenate([self._release[j:], self._release[:j]])
        jit = self._jitter[:n]
        period = np.diff(rel) if n > 1 else np.zeros(0)
        return LoopStats(
            steps=self._steps,
            overruns=self.schedule.overruns,
            period_p50=_pct(period, 50),
            jitter_p50=_pct(jit, 50),
            jitter_p99=_pct(jit, 99),
            jitter_max=float(jit.max()) if n else math.nan,
            read_p50=_pct(self._t_read[:n], 50),
            read_max=float(self._t_read[:n].max()) if n else math.nan,
            compute_p50=_pct(self._t_comp[:n], 50),
            compute_max=float(self._t_comp[:n].max()) if n else math.nan,
            write_p50=_pct(self._t_write[:n], 50),
            write_max=float(self._t_write[:n].max()) if n else math.nan,
            command_faults=self._command_faults,
            sensor_faults=self._sensor_faults,
            stale_reads=self._stale_reads,
            gain_swaps=self._swaps,
            rejected_gains=self._rejected,
            faulted=self.faulted,
            fault_reason=self.fault_reason,
        )

    def use_controller(self, controller: Controller, code: int) -> None:
        """Let ``controller`` drive the plant from the next step on, recorded as ``code``.

        The caller makes the switch bumpless (it sets the new controller's integrators to the
        voltages now applied) before handing it over.

        Parameters
        ----------
        controller : Controller
            The controller to run.
        code : int
            Its entry in column ``controller``: an index of
            :data:`~evoctl.record.rundir.CONTROLLER_CODES` (0 PID, 1 fallback).

        Raises
        ------
        ConfigError
            If ``code`` is not a controller code.
        """
        if isinstance(code, bool) or code not in range(len(CONTROLLER_CODES)):
            raise ConfigError(
                f"controller code must be one of 0..{len(CONTROLLER_CODES) - 1} "
                f"({', '.join(CONTROLLER_CODES)}), got {code!r}"
            )
        self.controller = controller
        self.controller_code = int(code)
