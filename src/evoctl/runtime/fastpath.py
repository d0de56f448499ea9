"""Fast mode in compiled chunks: many samples of the control loop in one call, same numbers.

In fast mode nothing waits for the wall clock, and most samples of a run are alike: the
simulated plant advances one period, the sensor guard finds the reading plausible, the PID
computes its voltages, the excitation is added, the slew limit is applied and the row is
recorded. :func:`advance_chunk` runs that sequence for many samples in one compiled call,
exactly as :meth:`evoctl.runtime.loop.ControlLoop.step` does it one sample at a time over
:class:`~evoctl.io.simulated.SimulatedIO`, :class:`~evoctl.plants.heli2dof.Heli2DOF`,
:class:`~evoctl.runtime.sensor_guard.SensorGuard`, :class:`~evoctl.control.pid.DecoupledPID` and
:class:`~evoctl.runtime.sensor_guard.CommandSlewLimiter`. The rules are not written here a
second time: the chunk calls the compiled functions the per-sample path calls (the plant's
:func:`~evoctl.plants._kernels.step_and_sample`, the sensor guard's
:func:`~evoctl.runtime._sample_kernels.guard_check`, the PID's
:func:`~evoctl.control._kernels.pid_step` or the LQR+I's
:func:`~evoctl.control._lqr_kernels.lqri_step`, the loop's
:func:`~evoctl.runtime._sample_kernels.command`, the limiter's
:func:`~evoctl.runtime._sample_kernels.slew_apply`, the row's
:func:`~evoctl.runtime._sample_kernels.fill_row`), on the same state arrays, in the same order,
with the same sensor-noise rows (numba without ``fastmath``). What this module adds is the
sequence itself, the simulated I/O's period counting and the stale-reading check.

A chunk stops before any sample that is not ordinary: a reading the guard would bridge or a
rule that would latch, a stale reading, a command the loop would refuse. That sample then goes
through the per-sample path, which knows what to do. The caller (:mod:`evoctl.runtime.run`)
ends chunks where the run's own logic may act (a scenario event, a disturbance change, the
learner's next chance to act, a progress report) and feeds each row to the supervisor; where the
supervisor decides something, the rows after that one are computed again from the state before
the chunk (:class:`ChunkRunner` keeps it), so every decision acts from the next sample on, as in
the per-sample path.

The state is copied into one working buffer once and stays there across chunks; it is written
back (:meth:`ChunkRunner.sync`) only when something outside the kernel reads or changes the
objects. The guard and the slew limiter hand over their state arrays whole
(``SensorGuard.state``, ``CommandSlewLimiter.state``); the loop, the simulated I/O, the plant
and the PID are read and written through private attributes, so this module changes with them.
``tests/runtime/test_fastpath.py`` runs whole experiments both ways and compares every sample
and event.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from evoctl._copy import copy1
from evoctl._jit import njit
from evoctl.control._kernels import pid_step
from evoctl.control._lqr_kernels import lqri_step
from evoctl.io.base import Sample
from evoctl.plants._kernels import step_and_sample
from evoctl.runtime._sample_kernels import (
    G_LEN,
    I_LEN,
    PLAUSIBLE,
    S_LEN,
    command,
    fill_row,
    guard_check,
    slew_apply,
)
from evoctl.schema import N_COLUMNS

if TYPE_CHECKING:
    from evoctl.control.lqr import LQRI
    from evoctl.control.pid import DecoupledPID
    from evoctl.io.simulated import SimulatedIO
    from evoctl.runtime.loop import ControlLoop
    from evoctl.runtime.scenario import Scenario
    from evoctl.runtime.sensor_guard import CommandSlewLimiter, SensorGuard

__all__ = [
    "ChunkRunner",
    "advance_chunk",
    "disturbance_table",
    "reference_table",
]

FloatArray = NDArray[np.float64]


# Integer bookkeeping: plant periods done, noise rows used, non-finite inputs, last sequence
# number seen (-1: none).
_I_IOK, _I_NOISE, _I_BAD, _I_SEQ = range(4)
# The controller a chunk runs: the PID, or the LQR+I fallback.
CTL_PID, CTL_LQRI = 0, 1


@njit
def advance_chunk(
    n: int,
    w: np.ndarray,
    p: np.ndarray,
    cfg: np.ndarray,
    s: np.ndarray,
    y: np.ndarray,
    coef: np.ndarray,
    noise: np.ndarray,
    tau_p: float,
    tau_y: float,
    ts: float,
    t0: float,
    Ts: float,
    t_open: float,
    held: np.ndarray,
    plant_time: np.ndarray,
    ints: np.ndarray,
    g: np.ndarray,
    gk: np.ndarray,
    pid_p: np.ndarray,
    pid_y: np.ndarray,
    pid_k: np.ndarray,
    ctl: int,
    lq_c: np.ndarray,
    lq_st: np.ndarray,
    loop_u: np.ndarray,
    last_good: np.ndarray,
    lim: np.ndarray,
    prev_ref: np.ndarray,
    refs: np.ndarray,
    exc: np.ndarray,
    exc_scale: float,
    k0: int,
    slew: np.ndarray,
    slew_max: np.ndarray,
    row_const: np.ndarray,
    times: np.ndarray,
    rows: np.ndarray,
) -> int:
    """Run up to ``n`` ordinary samples of the control loop; return how many ran.

    Parameters (state arrays are updated in place; on return they hold the state after the
    samples that ran, never a half-run sample)
    ----------
    n : int
        Samples asked for.
    w, p, cfg, s, y, coef : numpy.ndarray
        The plant's workspace (8,), parameters, configuration, sensor state (8,), last reading
        (4,) and velocity-filter coefficients for the period ``ts``
        (:func:`evoctl.plants._kernels.step_and_sample`).
    noise : numpy.ndarray, shape (m, 2)
        The sensor-noise rows the next plant periods use, in order.
    tau_p, tau_y : float
        Disturbance torques held on the plant (N m).
    ts : float
        Plant period (s).
    t0, Ts : float
        The loop's first release (clock time, s) and period (s): sample ``k`` is released at
        ``t0 + k Ts`` and recorded at ``(t0 + k Ts) - t0``, as :meth:`ControlLoop.step` does.
    t_open : float
        Clock time the plant was armed at (s): the read at clock time ``t`` advances it to
        ``floor((t - t_open) / ts + 1e-9)`` periods (:meth:`SimulatedIO._advance`).
    held : numpy.ndarray, shape (2,)
        The voltages held on the plant (V).
    plant_time : numpy.ndarray, shape (1,)
        Plant time (s).
    ints : numpy.ndarray of int64, shape (4,)
        Plant periods done, noise rows used, non-finite plant inputs, last sequence number
        read (-1: none).
    g, gk : numpy.ndarray
        Sensor-guard state and constants (:mod:`evoctl.runtime._sample_kernels`).
    pid_p, pid_y : numpy.ndarray, shape (N_STATE,)
        PID states of pitch and yaw.
    pid_k : numpy.ndarray, shape (13,)
        ``kp, ki, kd, u_min, u_max, tf`` of pitch, the same of yaw, then ``T``.
    ctl : int
        The controller: ``CTL_PID`` (``pid_*``) or ``CTL_LQRI`` (``lq_*``).
    lq_c, lq_st : numpy.ndarray
        LQR+I configuration and state (:mod:`evoctl.control._lqr_kernels`).
    loop_u, last_good : numpy.ndarray, shape (2,)
        The loop's last written and last good command (V).
    lim : numpy.ndarray, shape (2,)
        The loop's amplifier limits (V).
    prev_ref : numpy.ndarray, shape (2,)
        The previous sample's set points (rad).
    refs : numpy.ndarray, shape (n, 2)
        Set points of each sample (rad).
    exc : numpy.ndarray, shape (n_exc, 2)
        Excitation voltages (V), row ``k mod n_exc`` at loop step ``k``; empty for none.
    exc_scale : float
        Factor on the excitation.
    k0 : int
        Loop step index of the first sample.
    slew, slew_max : numpy.ndarray
        The slew limiter's state (S_LEN,) and limits (2,) (V) (:mod:`._sample_kernels`).
    row_const : numpy.ndarray, shape (4,)
        ``tau_p, tau_y, gains_version, controller`` recorded in every row.
    times : numpy.ndarray, shape (>= n,)
        Output release times ``t0 + k Ts`` of the samples (clock time, s).
    rows : numpy.ndarray, shape (>= n, len(SAMPLE_COLUMNS))
        Output sample rows.
    """
    bw = np.empty(8)
    bs = np.empty(8)
    by = np.empty(4)
    bg = np.empty(g.shape[0])
    bpp = np.empty(pid_p.shape[0])
    bpy = np.empty(pid_y.shape[0])
    blq = np.empty(lq_st.shape[0])
    meas = np.empty(4)
    u = np.empty(2)
    info = np.empty(I_LEN)
    # np.bool_, not a literal True: numba would compile guard_check for Literal[bool](True)
    # beside the bool that SensorGuard passes (one more signature to compile).
    has_ref = np.bool_(True)
    T = pid_k[12]
    tau_row = row_const[0:2]
    for j in range(n):
        # Keep the state before this sample: an extraordinary sample is undone and left to
        # the per-sample path.
        copy1(bw, w)
        copy1(bs, s)
        copy1(by, y)
        copy1(bg, g)
        copy1(bpp, pid_p)
        copy1(bpy, pid_y)
        copy1(blq, lq_st)
        b_time = plant_time[0]
        b_iok = ints[_I_IOK]
        b_noise = ints[_I_NOISE]
        b_bad = ints[_I_BAD]
        ok = True
        # -- read: advance the plant to this sample in whole periods (SimulatedIO._advance)
        t_sched = t0 + float(k0 + j) * Ts
        target = int(math.floor((t_sched - t_open) / ts + 1e-9))
        while ints[_I_IOK] < target:
            ni = ints[_I_NOISE]
            bad = step_and_sample(
                w, p, cfg, held[0], held[1], tau_p, tau_y, ts, s, coef,
                noise[ni, 0], noise[ni, 1], y,
            )  # fmt: skip
            ints[_I_NOISE] = ni + 1
            ints[_I_BAD] += bad
            plant_time[0] += ts
            ints[_I_IOK] += 1
        seq = ints[_I_IOK]
        if seq == ints[_I_SEQ]:
            ok = False  # a stale reading: the per-sample path counts it
        for i in range(4):
            meas[i] = y[i]
        # -- sensor guard (SensorGuard.check): a reading it would bridge, or a rule that
        # would latch, is left to the per-sample path
        if ok and guard_check(g, gk, meas, loop_u, refs[j], has_ref, info) != PLAUSIBLE:  # type: ignore[arg-type]
            ok = False
        # -- controller (DecoupledPID.step without feed-forward, or LQRI.step) and the loop's
        # command guard
        if ok:
            pitch = meas[0]
            yaw = meas[1]
            r0 = refs[j, 0]
            r1 = refs[j, 1]
            if ctl == CTL_PID:
                u0 = pid_step(
                    pid_p, pid_k[0], pid_k[1], pid_k[2], r0 - pitch, T, pid_k[3], pid_k[4],
                    pid_k[5], 0.0,
                )  # fmt: skip
                u1 = pid_step(
                    pid_y, pid_k[6], pid_k[7], pid_k[8], r1 - yaw, T, pid_k[9], pid_k[10],
                    pid_k[11], 0.0,
                )  # fmt: skip
            else:
                u0, u1 = lqri_step(lq_st, lq_c, r0, r1, pitch, yaw, meas[2], meas[3])
            # the command guard and the excitation (a refused command: per sample)
            if not command(u, u0, u1, lim, last_good, exc, k0 + j, exc_scale):
                ok = False
        if not ok:
            copy1(w, bw)
            copy1(s, bs)
            copy1(y, by)
            copy1(g, bg)
            copy1(pid_p, bpp)
            copy1(pid_y, bpy)
            copy1(lq_st, blq)
            plant_time[0] = b_time
            ints[_I_IOK] = b_iok
            ints[_I_NOISE] = b_noise
            ints[_I_BAD] = b_bad
            return j
        ints[_I_SEQ] = seq
        # -- slew limit (CommandSlewLimiter.apply); a set-point change is exempt
        exempt = r0 != prev_ref[0] or r1 != prev_ref[1]
        prev_ref[0] = r0
        prev_ref[1] = r1
        slew_apply(slew, slew_max, u, exempt)
        # -- write: within the limits, so the seam passes the command unchanged
        loop_u[0] = u[0]
        loop_u[1] = u[1]
        held[0] = u[0]
        held[1] = u[1]
        times[j] = t_sched
        fill_row(
            rows[j], t_sched - t0, u, pitch, yaw, refs[j], tau_row, row_const[2], row_const[3],
            0.0,
        )  # fmt: skip
    return n


def _after(t: FloatArray, ordered: bool, t0: float) -> slice | NDArray[np.bool_]:
    """Return the samples of ``t`` at or after ``t0``: a slice of sorted times, else a mask."""
    if ordered:
        return slice(int(np.searchsorted(t, t0, side="left")), None)
    return t >= t0


def _within(t: FloatArray, ordered: bool, t0: float, t1: float) -> slice | NDArray[np.bool_]:
    """Return the samples of ``t`` in ``[t0, t1)``: a slice of sorted times, else a mask."""
    if ordered:
        lo, hi = np.searchsorted(t, (t0, t1), side="left").tolist()
        return slice(lo, max(lo, hi))
    return (t >= t0) & (t < t1)


def _is_sorted(t: FloatArray) -> bool:
    # (a run's sample times are: each event then takes a slice, not a mask over the run)
    return bool(np.all(t[1:] >= t[:-1]))


def reference_table(scenario: Scenario, t: FloatArray) -> FloatArray:
    """:meth:`Scenario.reference_at` at every time of ``t`` (s); shape (len(t), 2) (rad)."""
    from evoctl.runtime.scenario import SetEvent

    out = np.zeros((t.shape[0], 2))
    ordered = _is_sorted(t)
    for e in scenario.events:  # in time order: a later set point overrides an earlier one
        if isinstance(e, SetEvent):
            on = _after(t, ordered, e.t)
            if e.pitch_ref is not None:
                out[on, 0] = e.pitch_ref
            if e.yaw_ref is not None:
                out[on, 1] = e.yaw_ref
    return out


def disturbance_table(scenario: Scenario, t: FloatArray) -> FloatArray:
    """:meth:`Scenario.disturbance_at` at every time of ``t`` (s); shape (len(t), 2) (N m)."""
    from evoctl.runtime.scenario import DisturbanceEvent

    out = np.zeros((t.shape[0], 2))
    ordered = _is_sorted(t)
    for e in scenario.events:  # summed in event order, as disturbance_at does
        if isinstance(e, DisturbanceEvent):
            on = _within(t, ordered, e.t, e.t + e.duration)
            out[on, 0 if e.axis == "pitch" else 1] += e.torque
    return out


class ChunkRunner:
    """Advance a fast-mode :class:`~evoctl.runtime.loop.ControlLoop` in compiled chunks.

    Parameters
    ----------
    loop : ControlLoop
        The loop, on a :class:`~evoctl.clock.SimClock`, over ``io``, with ``guard`` and
        ``slew``; started (its first release set).
    io : SimulatedIO
        The loop's plant I/O.
    pid : DecoupledPID
        The PID; chunks run while it (or ``fallback``) is the loop's controller.
    refs : numpy.ndarray, shape (n_steps, 2)
        Set points of every loop step (rad): ``loop.reference`` at each step's time.
    fallback : LQRI, optional
        The LQR+I fallback; while it flies, chunks run it (else those samples go per sample).

    Notes
    -----
    The state of the objects is copied into arrays once (the first :meth:`compute` after a
    :meth:`sync`) and stays there across chunks: :meth:`compute` runs a chunk from the state
    after the last :meth:`accept`, as often as asked (a chunk can be computed again shorter when
    the supervisor decided at one of its rows), :meth:`accept` makes the last one happen, and
    :meth:`sync` writes the arrays back to the objects. Between a :meth:`compute` and the next
    :meth:`sync` the objects are as they were: whoever reads or changes them (a per-sample
    step, a scenario event, a decision, a progress report, the end of the run) calls
    :meth:`sync` first. :meth:`commit` is :meth:`accept` then :meth:`sync`.
    """

    def __init__(
        self,
        loop: ControlLoop,
        io: SimulatedIO,
        pid: DecoupledPID,
        refs: FloatArray,
        fallback: LQRI | None = None,
    ) -> None:
        assert loop.guard is not None and loop.slew is not None
        self.loop = loop
        self.io = io
        self.plant = io.plant
        self.pid = pid
        self.fallback = fallback
        self._lq_c = np.zeros(0) if fallback is None else fallback._c
        self.guard: SensorGuard = loop.guard  # type: ignore[assignment]
        self.slew: CommandSlewLimiter = loop.slew  # type: ignore[assignment]
        self.refs = np.ascontiguousarray(refs, dtype=np.float64)
        self._exc = loop._exc
        self._rows = np.zeros((0, N_COLUMNS))
        # The working state: views into one buffer (one copy saves it, one restores it).
        n_pid = pid.pitch._state.shape[0]
        n_lq = 0 if fallback is None else fallback._st.shape[0]
        sizes = (8, 8, 4, 2, 1, G_LEN, n_pid, n_pid, n_lq, 2, 2, 2, S_LEN)
        self._state = np.zeros(sum(sizes))
        self._saved = np.zeros_like(self._state)
        views = []
        at = 0
        for size in sizes:
            views.append(self._state[at : at + size])
            at += size
        (self._w, self._s, self._y, self._held, self._ptime, self._g, self._pid_p,
         self._pid_y, self._lq_st, self._u, self._last_good, self._prev_ref,
         self._slew) = views  # fmt: skip
        self._ints = np.zeros(4, dtype=np.int64)
        self._saved_ints = np.zeros(4, dtype=np.int64)
        self._pid_k = np.zeros(13)
        self._pid_gains: tuple[object, object] | None = None
        self._row_const = np.zeros(4)
        self._noise = np.zeros((0, 2))
        self._times = np.zeros(0)
        self._coef = np.zeros(0)
        self._ctl = CTL_PID  # the controller the chunks run (fixed while the state is live)
        self._live = False  # the arrays hold the newest state, the objects are behind
        self._k = 0  # loop step of the next sample (while live)
        self._k_synced = 0  # loop step the objects stand at
        self._n = 0  # samples of the last compute, not yet accepted
        self._mark = 0  # of those, how many happened (mark)
        self._last_row = np.zeros(N_COLUMNS)

    def ready(self) -> bool:
        """Whether the next sample may run in a chunk (else :meth:`sync`, then ``loop.step()``).

        The loop must be running the PID (gravity feed-forward off) with no gain change
        waiting, or the LQR+I fallback, the guard unlatched, the plant the simulated one, the
        clock not past the next release, the loop's reference the scenario's. While the state
        is in the arrays, only the schedule can have changed (nothing else touches the
        objects before a :meth:`sync`, and a chunk ends before anything that would latch).
        """
        loop = self.loop
        schedule = loop.schedule
        if self._live:
            k = self._k
            return k < self.refs.shape[0] and loop.clock.now() <= schedule.t0 + k * schedule.period
        pid = self.pid
        if loop.faulted or loop._stopped or not loop._started:
            return False
        if loop.controller is pid:
            if pid.gravity_ff != 0.0 or pid.pitch._pending is not None:
                return False
            if pid.yaw._pending is not None:
                return False
        elif self.fallback is None or loop.controller is not self.fallback:
            return False
        if self.guard.latched is not None or self.io._plant is not self.plant:
            return False
        if schedule.k >= self.refs.shape[0]:
            return False
        return loop.clock.now() <= schedule.next_release()

    def compute(self, n: int) -> FloatArray:
        """Run up to ``n`` samples from the state after the last :meth:`accept`; return their rows.

        The rows (shape (m, len(SAMPLE_COLUMNS)), m <= n, a buffer reused by the next call)
        stop before the first sample that needs the per-sample path. Nothing is changed on
        the objects.
        """
        if not self._live:
            self._pack()
        elif self._n:  # computed but not accepted: start again from the state before it
            self._state[:] = self._saved
            self._ints[:] = self._saved_ints
        loop = self.loop
        io = self.io
        plant = self.plant
        schedule = loop.schedule
        Ts = schedule.period
        k0 = self._k
        n = min(n, self.refs.shape[0] - k0)
        if self._rows.shape[0] < n:
            size = max(n, 2 * self._rows.shape[0])
            self._rows = np.zeros((size, N_COLUMNS))
            self._times = np.zeros(size)
        if n > 0:  # plant periods up to the last sample's read, as SimulatedIO._advance counts
            t_last = schedule.t0 + (k0 + n - 1) * Ts
            target = math.floor((t_last - io._t_open) / io._ts + 1e-9)
            need = int(self._ints[_I_NOISE]) + max(0, target - int(self._ints[_I_IOK]))
            if need > self._noise.shape[0]:  # looking further ahead never changes the noise
                self._noise = plant.noise_ahead(max(need, self._noise.shape[0] + 256))
        self._saved[:] = self._state
        self._saved_ints[:] = self._ints
        m = advance_chunk(
            n,
            self._w,
            plant._p,
            plant._cfg,
            self._s,
            self._y,
            self._coef,
            self._noise,
            plant._tau_p,
            plant._tau_y,
            io._ts,
            schedule.t0,
            Ts,
            io._t_open,
            self._held,
            self._ptime,
            self._ints,
            self._g,
            self.guard.constants,
            self._pid_p,
            self._pid_y,
            self._pid_k,
            self._ctl,
            self._lq_c,
            self._lq_st,
            self._u,
            self._last_good,
            loop._lim,
            self._prev_ref,
            self.refs[k0 : k0 + n],
            self._exc,
            float(loop.excitation_scale),
            k0,
            self._slew,
            self.slew.limits,
            self._row_const,
            self._times,
            self._rows,
        )
        self._n = m
        self._mark = 0
        return self._rows[:m]

    @property
    def pending(self) -> bool:
        """Whether samples were computed and not accepted (nor cut by :meth:`sync`)."""
        return self._n > 0

    def mark(self, m: int) -> None:
        """Say that the first ``m`` samples of the last :meth:`compute` happened.

        A :meth:`sync` before :meth:`accept` then keeps those ``m`` (it computes them again on
        their own) and drops the rest: the chunk is cut after them.
        """
        self._mark = m

    def accept(self) -> None:
        """Let the samples of the last :meth:`compute` happen (the objects follow at :meth:`sync`).

        The clock moves to the last one's release, as after its step.
        """
        m = self._n
        if m == 0:
            return
        self._k += m
        self._last_row[:] = self._rows[m - 1]
        self.loop.clock.sleep_until(float(self._times[m - 1]))
        self._n = 0

    def commit(self) -> None:
        """:meth:`accept`, then :meth:`sync`."""
        self.accept()
        self.sync()

    def _pack(self) -> None:
        loop = self.loop
        io = self.io
        plant = self.plant
        self._w[:] = plant._w
        self._s[:] = plant._s
        self._y[:] = plant._y
        self._held[0] = io._u[0]
        self._held[1] = io._u[1]
        self._ptime[0] = plant._time
        ints = self._ints
        ints[_I_IOK] = io._k
        ints[_I_NOISE] = 0
        ints[_I_BAD] = plant._nonfinite
        ints[_I_SEQ] = -1 if loop._last_seq is None else loop._last_seq
        self._g[:] = self.guard.state
        pid = self.pid
        self._pid_p[:] = pid.pitch._state
        self._pid_y[:] = pid.yaw._state
        gains = (pid.pitch._gains, pid.yaw._gains)
        if gains != self._pid_gains:  # the gains change a few times per run
            k = self._pid_k
            for i, axis in enumerate((pid.pitch, pid.yaw)):
                g = axis._gains
                k[6 * i : 6 * i + 6] = (g.kp, g.ki, g.kd, axis._u_min, axis._u_max, axis._tf)
            k[12] = pid.pitch._Ts
            self._pid_gains = gains
        if self.fallback is not None:
            self._lq_st[:] = self.fallback._st
        self._ctl = CTL_PID if loop.controller is pid else CTL_LQRI
        rc = self._row_const
        rc[0] = loop.disturbance[0]
        rc[1] = loop.disturbance[1]
        rc[2] = loop.gains_version
        rc[3] = loop.controller_code
        self._u[:] = loop._u
        self._last_good[:] = loop._last_good
        self._prev_ref[:] = loop._prev_ref
        self._slew[:] = self.slew.state
        coef = plant._coef.get(io._ts)
        self._coef = coef if coef is not None else plant._filter_for(io._ts)
        self._noise = plant.noise_ahead(0)
        self._k = self._k_synced = loop.schedule.k
        self._n = 0
        self._live = True

    def sync(self) -> None:
        """Write the state after the accepted samples back to the objects; idempotent."""
        if not self._live:
            return
        if self._n:  # computed but not accepted: keep the samples that happened (mark)
            if self._mark:
                cut = self._mark
                assert self.compute(cut).shape[0] == cut
                self.accept()
            else:
                self._state[:] = self._saved
                self._ints[:] = self._saved_ints
                self._n = 0
        self._live = False
        m = self._k - self._k_synced
        if m == 0:
            return
        loop = self.loop
        io = self.io
        plant = self.plant
        ints = self._ints
        # plant and simulated I/O
        plant._w[:] = self._w
        plant._s[:] = self._s
        plant._y[:] = self._y
        plant._time = float(self._ptime[0])
        plant._nonfinite = int(ints[_I_BAD])
        plant.skip_noise(int(ints[_I_NOISE]))
        if int(ints[_I_IOK]) > io._k:
            io._k = int(ints[_I_IOK])
            mp, my, mpr, myr = self._y.tolist()
            io._sample = Sample(plant.time, mp, my, mpr, myr, io._k)
        u = self._u.tolist()
        io._u = (u[0], u[1])
        # guard, PID, slew
        self.guard.state[:] = self._g
        if self._ctl == CTL_PID:
            pid = self.pid
            pid.pitch._state[:] = self._pid_p
            pid.yaw._state[:] = self._pid_y
            pid.pitch._started = True
            pid.yaw._started = True
        else:
            assert self.fallback is not None
            self.fallback._st[:] = self._lq_st
        self.slew.state[:] = self._slew
        # the loop: commands, reference, measurement, counters, statistics, the last row
        loop._u[:] = self._u
        loop._last_good[:] = self._last_good
        loop._prev_ref[:] = self._prev_ref
        loop._ref[:] = self._prev_ref
        loop._meas[:] = self._y
        loop._last_seq = int(ints[_I_SEQ])
        loop._stale_run = 0
        schedule = loop.schedule
        cap = loop._cap
        # the statistics ring keeps the last `cap` steps: only those are written
        n_w = min(m, cap)
        k_first = self._k - n_w
        t_sched = schedule.t0 + np.arange(k_first, self._k, dtype=np.float64) * schedule.period
        s_first = loop._steps + m - n_w
        i0 = s_first % cap
        if i0 + n_w <= cap:
            idx: slice | NDArray[np.intp] = slice(i0, i0 + n_w)
        else:
            idx = np.arange(s_first, s_first + n_w) % cap
        loop._release[idx] = t_sched
        loop._jitter[idx] = 0.0
        loop._t_read[idx] = 0.0
        loop._t_comp[idx] = 0.0
        loop._t_write[idx] = 0.0
        loop._steps += m
        schedule.on_time(m)
        loop.row[:] = self._last_row
        self._k_synced = self._k
