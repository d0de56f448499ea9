"""The real-time genetic identification and control experiment (``evoctl run``).

One run puts the pieces of the paper's Figure 2 together: the control loop
(:class:`~evoctl.runtime.loop.ControlLoop`) drives the plant with the decoupled PID; every
sample goes to the run directory and to the sliding window of the last N samples; the learning
layer (:class:`~evoctl.runtime.learner.Learner`) runs optimisation instances of the genetic
identification loop and, when asked, of the control-tuning loop on that window; the
:class:`~evoctl.runtime.supervisor.Supervisor` decides what its results do (replace the model,
retune, apply validated gains, halt or resume evolution, hand over to the LQR+I fallback) and
each decision becomes an event with its reason.

Two clocks, one logic, one learner seam (:class:`~evoctl.runtime.learner.LearnerBackend`):

- ``fast``: a simulated clock, one process (:class:`~evoctl.runtime.learner.InProcessLearner`).
  A request runs the moment it is made; its outcome reaches the supervisor ``compute_latency``
  seconds of simulated time later (one period by default): a modelled ``T_M + T_C`` of the
  paper's ``T = N Ts + T_M + T_C``, never the measured one, so that a run is deterministic for
  a seed on any host under any load. The measured T_M and T_C are still recorded.
- ``realtime``: the wall clock; the learner runs in its own process
  (:class:`~evoctl.runtime.learner.LearnerProcess`, lowest priority, the other CPUs) on a
  shared-memory window, and the loop only polls it in the slack before the next deadline. With
  ``rt_priority`` the loop's thread asks for SCHED_FIFO, one CPU and locked memory
  (:mod:`evoctl.runtime.realtime`); what it got is ``rt`` in meta.json and summary.json.

How a run ends is ``end`` in summary.json (``reason``, ``exit_code``): 0 complete, 3 plant
fault or lost link, 4 overrun limit, 5 recorder failure, 128 + N on signal N (130 SIGINT,
143 SIGTERM). In every case the loop writes 0 V and disarms the plant, and the run directory
gets its ``end`` event and summary.json (as far as the disk allows).
"""

from __future__ import annotations

import gc
import math
import os
import shutil
import signal
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from evoctl import __version__
from evoctl.clock import Clock, MonotonicClock, SimClock
from evoctl.control.gainsfile import gains_to_dict
from evoctl.control.lqr import LQRI, quanser_lqri
from evoctl.control.pid import DecoupledGains, DecoupledPID, integral_state_for
from evoctl.control.tune import FALLBACK_GAINS, start_gains
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.base import PlantIOBase
from evoctl.io.simulated import SimulatedIO
from evoctl.models import LinearModel, from_params
from evoctl.plants.heli2dof import Heli2DOF
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig
from evoctl.record.rundir import (
    COLUMN_INDEX,
    CONTROLLER_FALLBACK,
    CONTROLLER_PID,
    RunWriter,
    read_samples,
)
from evoctl.runtime.baseline import with_baseline
from evoctl.runtime.fastpath import ChunkRunner, disturbance_table, reference_table
from evoctl.runtime.learner import (
    InProcessLearner,
    InstanceRequest,
    InstanceResult,
    Learner,
    LearnerBackend,
    LearnerConfig,
    LearnerProcess,
    Rating,
    RatingRequest,
)
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.mailbox import GainSet, LatestValueMailbox
from evoctl.runtime.metrics import adaptation_latencies, segment_metrics, segments
from evoctl.runtime.operator import Budget
from evoctl.runtime.realtime import RTStatus, enter_realtime, leave_realtime
from evoctl.runtime.scenario import (
    Excitation,
    PlantEvent,
    Scenario,
    event_to_doc,
)
from evoctl.runtime.sensor_guard import (
    CommandSlewLimiter,
    GuardConfig,
    SensorGuard,
    default_slew,
    motor_coupling,
)
from evoctl.runtime.streams import run_streams
from evoctl.runtime.supervisor import Decision, EventKind, Supervisor, SupervisorConfig
from evoctl.runtime.window import OutOfRangeCount, SharedWindow, decimate_rows
from evoctl.schema import WINDOW_FROM_SAMPLE, WINDOW_INDEX

if TYPE_CHECKING:
    from evoctl.runtime.operator import ConsoleLink

__all__ = [
    "EXIT_OK",
    "EXIT_OVERRUN",
    "EXIT_PLANT",
    "EXIT_RECORDER",
    "RunOptions",
    "RunStatus",
    "excitation_rows",
    "run_experiment",
]

EXIT_OK = 0
"""The run completed."""
EXIT_PLANT = 3
"""A plant fault or a lost link ended the run (also: the plant could not be reached)."""
EXIT_OVERRUN = 4
"""The overrun limit ended the run."""
EXIT_RECORDER = 5
"""Writing the run directory failed (disk full, file-size limit)."""

FloatArray = NDArray[np.float64]

_SUMMARY_COLUMNS = ("t", "pitch", "yaw", "pitch_ref", "yaw_ref", "v_pitch", "v_yaw", "controller")
"""The sample columns summary.json's metrics are computed from."""

_CHUNK = 128
"""Most samples of a fast-mode chunk: what a decision inside it costs to compute again."""


@dataclass(frozen=True)
class RunOptions:
    """What to run.

    Parameters
    ----------
    scenario : Scenario
        Events, plant and excitation (:func:`evoctl.runtime.scenario.load_scenario`).
    out : Path or None
        Run directory to create. None (fast mode only): no run directory, no files; the
        summary is only returned (a campaign cell that would remove the directory).
    mode : {"fast", "realtime"}
        Simulated or wall clock.
    plant : str
        ``"sim"`` (the embedded simulator) or ``"udp://HOST:PORT"`` (a plant server).
    seed : int
        Seed of the sensor noise, the excitation and the genetic algorithms.
    duration : float, optional
        Run length (s); the scenario's by default.
    Ts : float
        Control period (s).
    learner : LearnerConfig
        Window and genetic budgets (Table 1 by default).
    supervisor : SupervisorConfig
        Decision thresholds.
    monitor_interval : float
        While evolution is halted, how often the model in use is rated on the window (s).
    sensors : SensorConfig
        Sensor model of the simulated plant.
    initial_gains : DecoupledGains
        Known-good gains: the take-off's when ``tune_at_start`` is off or its gains fail
        validation.
    tune_at_start : bool
        Tune on the prior (nominal) model before the start and fly those gains from the first
        sample if they pass validation (:func:`evoctl.control.tune.start_gains`).
    identification_range_deg : float
        The learner uses a window only when the pitch stays within this many degrees of hover
        throughout: the paper's model structure holds near theta = 0.
    compute_latency : float, optional
        Fast mode: simulated time (s) from a learner request to its outcome, the modelled
        ``T_M + T_C``; one period ``Ts`` by default. Ignored in real time (the wall clock).
    rt_priority : int
        Real time: SCHED_FIFO priority of the loop (1-99) with pinning and mlockall; 0 = off.
    max_overruns : int, optional
        End the run (exit 4) after this many overrunning steps in a row; 0 = no limit. Default:
        10 for a network plant, no limit for the simulator.
    key_file : Path, optional
        Key file of the plant server's link (``udp://`` plants); the default key file if None.
    """

    scenario: Scenario
    out: Path | None
    mode: Literal["fast", "realtime"] = "fast"
    plant: str = "sim"
    seed: int = 0
    duration: float | None = None
    Ts: float = 0.01
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    monitor_interval: float = 0.5
    sensors: SensorConfig = ENCODER_SENSORS
    initial_gains: DecoupledGains = FALLBACK_GAINS
    identification_range_deg: float = 6.0
    compute_latency: float | None = None
    rt_priority: int = 0
    max_overruns: int | None = None
    key_file: Path | None = None
    tune_at_start: bool = True
    chunked: bool = True
    """Fast mode on the simulator: advance the loop in compiled chunks between the points where
    the run may decide something (:mod:`evoctl.runtime.fastpath`), with the same samples and
    events as one :meth:`~evoctl.runtime.loop.ControlLoop.step` per sample (``False``)."""

    @property
    def run_duration(self) -> float:
        """Length of the run (s)."""
        return self.scenario.duration if self.duration is None else float(self.duration)


@dataclass(frozen=True)
class RunStatus:
    """A snapshot for a progress display."""

    t: float
    duration: float
    wall: float
    pitch: float
    yaw: float
    pitch_ref: float
    yaw_ref: float
    model: LinearModel
    gains: DecoupledGains
    gains_version: int
    instances: int
    model_replacements: int
    retunes: int
    evolving: bool
    fallback: bool
    overruns: int
    jitter_p99: float


def _model_dict(model: LinearModel) -> dict[str, float]:
    return {k: float(v) for k, v in model._asdict().items()}


def _history(h: Any) -> dict[str, list[float]] | None:
    if h is None:
        return None
    # (tolist: the same Python floats as float() of each element, without a numpy scalar each)
    return {
        "best": np.asarray(h.best, dtype=np.float64).tolist(),
        "mean": np.asarray(h.mean, dtype=np.float64).tolist(),
    }


def _generations(result: InstanceResult) -> dict[str, int | None] | None:
    """Return the budget an instance ran with (instance events, docs/run-directory.md)."""
    if result.generations is None:
        return None
    ident, tune = result.generations
    return {"ident": ident, "tune": tune if result.tune is not None else None}


def _scenario_dict(scenario: Scenario) -> dict[str, Any]:
    """Return the scenario as meta.json holds it, events in TOML form (docs/run-directory.md)."""
    events = [event_to_doc(e) for e in scenario.events]
    return {
        "name": scenario.name,
        "duration": scenario.duration,
        "params": scenario.params_name,
        "overrides": dict(scenario.overrides),
        "events": events,
        "excitation": asdict(scenario.excitation),
        "description": scenario.description,
    }


def excitation_rows(
    excitation: Excitation,
    n_steps: int,
    decimation: int,
    learner_ts: float,
    rng: np.random.Generator,
) -> FloatArray | None:
    """Return the excitation voltages the loop adds to the controller's output, per sample.

    Parameters
    ----------
    excitation : Excitation
        The scenario's excitation.
    n_steps : int
        Samples of the run.
    decimation : int
        Loop samples per learner sample.
    learner_ts : float
        The learner's sample time (s).
    rng : numpy.random.Generator
        The run's excitation stream (:func:`evoctl.runtime.streams.run_streams`).

    Returns
    -------
    numpy.ndarray, shape (n_steps, 2), or None
        ``[V_p, V_y]`` (V); None without an excitation. Made at the learner's rate and held over
        each block, so that its spectrum (PRBS bit length, multisine band) does not depend on the
        loop's rate.
    """
    if excitation.kind == "none":
        return None
    slow = excitation.signal(-(-n_steps // decimation), learner_ts, rng)
    return np.repeat(slow, decimation, axis=0)[:n_steps]


class _Experiment:
    """The state of one run; :func:`run_experiment` is its only user."""

    def __init__(
        self,
        options: RunOptions,
        on_status: Callable[[RunStatus], None] | None,
        console: ConsoleLink | None = None,
    ):
        self.o = options
        self.on_status = on_status
        self.console = console  # operator console hooks (evoctl.runtime.operator), or None
        self.duration = options.run_duration
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"duration must be > 0 s, got {self.duration!r}")
        Ts = options.Ts
        # The learner keeps its own rate (the paper's 100 Hz): a faster loop's samples are
        # averaged in blocks before the genetic loops see them.
        decimation = round(options.learner.ts / Ts)
        if decimation < 1 or not math.isclose(decimation * Ts, options.learner.ts, rel_tol=1e-6):
            raise ConfigError(
                f"the learner's sample time ({options.learner.ts!r} s) must be a whole multiple "
                f"of the loop's period Ts ({Ts!r} s)"
            )
        self.n_steps = round(self.duration / Ts)
        self.clock: Clock = SimClock() if options.mode == "fast" else MonotonicClock()
        streams = run_streams(options.seed)
        params = options.scenario.params()
        self.nominal_model = from_params(params)
        if options.tune_at_start:
            gains = _start_gains(self.nominal_model, options.seed, options.initial_gains)
            options = self.o = replace(options, initial_gains=gains)
        self.io: PlantIOBase
        self.plant: Heli2DOF | None = None
        if options.plant == "sim":
            self.plant = Heli2DOF(params, sensors=options.sensors, rng=streams.noise)
            self.io = SimulatedIO(self.plant, self.clock, ts=Ts)
        else:
            from evoctl.io.auth import load_key
            from evoctl.io.network import NetworkIO, parse_udp_url

            host, port = parse_udp_url(options.plant)
            # The link counts as lost after the plant server's own watchdog time (100 ms): on a
            # shared host, scheduling stalls of a few periods happen without a fault.
            self.io = NetworkIO(
                host,
                port,
                key=load_key(options.key_file),
                ts=Ts,
                clock=self.clock,
                stale_periods=max(3.0, 0.1 / Ts),
            )
        if options.scenario.faults:  # injected behind the seam: the loop cannot tell
            from evoctl.io.faulty import FaultyIO

            self.io = FaultyIO(self.io, options.scenario.faults, self.clock, seed=options.seed)
        # the stuck rule weighs the motors' cross coupling of the plant flown (docs/safety.md)
        self.guard = SensorGuard(Ts, GuardConfig(stuck_coupling=motor_coupling(params)))
        self.slew = CommandSlewLimiter(default_slew(Ts))
        self.pid = DecoupledPID(options.initial_gains, Ts)
        self.fallback: LQRI = quanser_lqri(params, Ts)
        rt = options.rt_priority
        if isinstance(rt, bool) or not isinstance(rt, int) or not 0 <= rt <= 99:
            raise ConfigError(f"rt priority must be an integer in [0, 99], got {rt!r}")
        if options.mode == "fast" and rt:
            raise ConfigError("real-time priority applies to real-time runs only (--realtime)")
        max_overruns = options.max_overruns
        if max_overruns is None:
            max_overruns = 0 if options.plant == "sim" else 10
        if isinstance(max_overruns, bool) or not isinstance(max_overruns, int) or max_overruns < 0:
            raise ConfigError(f"max overruns must be an integer >= 0, got {max_overruns!r}")
        self.max_overruns = max_overruns
        latency = Ts if options.compute_latency is None else options.compute_latency
        if not (isinstance(latency, int | float) and math.isfinite(latency) and latency >= 0):
            raise ConfigError(f"compute latency must be a time >= 0 s, got {latency!r}")
        self.compute_latency = float(latency)
        self.mailbox: LatestValueMailbox[GainSet] = LatestValueMailbox()
        self.learner_config = replace(options.learner, decimation=decimation).scaled()
        # generations per instance; an operator's budget command changes it between samples
        lc = self.learner_config
        self.budget = Budget(lc.ident_generations, lc.tune_generations)
        self.window = SharedWindow.create(self.learner_config.window * decimation)
        exc = excitation_rows(
            options.scenario.excitation,
            self.n_steps,
            decimation,
            options.learner.ts,
            streams.excitation,
        )
        if options.out is None and options.mode != "fast":
            raise ConfigError("a real-time run needs a run directory")
        self.out_existed = options.out is not None and Path(options.out).exists()
        # what the loop gets from the OS; _start raises it in real time (and rewrites meta.json)
        self.rt = RTStatus("other", 0, [], False)
        # real time: the Arrow writes in a process of their own, off the loop's interpreter lock;
        # fast mode: in this thread (a recorder thread would only compete for that lock)
        self.writer = RunWriter(
            options.out,
            config=self._config(params),
            Ts=Ts,
            seed=options.seed,
            process=options.mode == "realtime",
            inline=options.mode == "fast",
            keep=_SUMMARY_COLUMNS if options.mode == "fast" else (),
            meta={"rt": self.rt.as_dict()},
            durable=options.mode != "fast",  # a fast run's seed reproduces its files
        )
        self.loop = ControlLoop(
            self.io,
            self.pid,
            self.clock,
            Ts=Ts,
            mailbox=self.mailbox,
            reference=(
                options.scenario.reference_at
                if console is None  # console hook: operator set points override the scenario's
                else console.reference(options.scenario.reference_at)
            ),
            excitation=exc,
            hook=self._record,
            # as the network link: a remote plant may skip a few periods without a fault
            stale_periods=3 if options.plant == "sim" else max(3, round(0.1 / Ts)),
            max_consecutive_overruns=(max_overruns - 1) if max_overruns else None,
            guard=self.guard,
            slew=self.slew,
        )
        self.supervisor = Supervisor(
            options.supervisor, model=self.nominal_model, gains=options.initial_gains
        )
        self.learner: LearnerBackend
        if options.mode == "fast":
            self.learner = InProcessLearner(
                Learner(self.learner_config, rng=streams.learner),
                compute_latency=self.compute_latency,
            )
        else:
            self.learner = LearnerProcess(
                self.learner_config,
                window_name=self.window.name,
                seed=options.seed,
                background=True,
            )
        self.stop_signal: int | None = None
        self.events = list(options.scenario.events)
        self.next_event = 0
        self.tau = (0.0, 0.0)
        self.next_monitor = 0.0
        self.pitch_range = math.radians(options.identification_range_deg)
        # at the learner's rate the ring is the window: a running count decides its readiness
        self._pitch_out = (
            OutOfRangeCount(self.window, WINDOW_INDEX["pitch"], self.pitch_range)
            if decimation == 1
            else None
        )
        self.next_try = 0.0
        self.instances: list[dict[str, Any]] = []
        self.event_counts: dict[str, int] = {}  # events recorded, by kind (summary.json)
        self.n_replacements = 0
        self.n_retunes = 0
        self.wall0 = time.perf_counter()
        self.next_status = 0.0
        self._chunks: ChunkRunner | None = None  # fast mode in chunks (_chunk_runner)
        self._gains_seen = 0  # the mailbox's last post a chunked run handed to the loop
        self._act_k = -1  # the learner's next chance in a chunked run, -1: to find (_learn_next)
        if console is not None:  # console hook: what the operator's commands act on
            from evoctl.runtime.operator import RunHandles

            console.bind(
                RunHandles(
                    loop=self.loop,
                    supervisor=self.supervisor,
                    to_pid=self._switch_to_pid,
                    to_fallback=self._switch_to_fallback,
                    event=self._event,
                    has_excitation=exc is not None,
                    budget=self.budget,
                    learner=self.learner,
                )
            )

    # -- set-up ----------------------------------------------------------------------------------

    def _config(self, params: Any) -> dict[str, Any]:
        o = self.o
        lc = o.learner.scaled()
        return {
            "mode": o.mode,
            "plant": {
                "kind": "sim" if o.plant == "sim" else "udp",
                "address": None if o.plant == "sim" else o.plant,
                "preset": o.scenario.params_name,
                "params": params._asdict(),
                "sensors": asdict(o.sensors),
            },
            "scenario": _scenario_dict(o.scenario),
            "duration": self.duration,
            "window": lc.window,
            "budget": {
                "scale": o.learner.budget_scale,
                "ident_population": lc.ident_population,
                "ident_generations": lc.ident_generations,
                "tune_population": lc.tune_population,
                "tune_generations": lc.tune_generations,
            },
            "monitor_interval": o.monitor_interval,
            "identification_range_deg": o.identification_range_deg,
            "initial_model": _model_dict(from_params(params)),
            "initial_gains": gains_to_dict(o.initial_gains),
            "fallback": "lqr+i",
            "supervisor": asdict(o.supervisor),
            "compute_latency": self.compute_latency if o.mode == "fast" else None,
            "max_overruns": self.max_overruns,
            "rt_priority": o.rt_priority,
            "evoctl": __version__,
        }

    # -- per sample ------------------------------------------------------------------------------

    def _record(self, row: FloatArray) -> None:
        self.writer.append(row)
        self.window.push(row[WINDOW_FROM_SAMPLE])
        if self.console is not None:  # console hook: publish the sample (never blocks)
            self.console.sample(row)

    def _event(self, t: float, kind: str, reason: str, details: dict[str, Any] | None = None):
        self.writer.event(t, kind, reason, details or {})
        self.event_counts[kind] = self.event_counts.get(kind, 0) + 1
        if self.console is not None:  # console hook: publish the event (never blocks)
            self.console.event(t, kind, reason, details or {})

    def _apply_scenario(self, t: float) -> None:
        """Let the scenario's events up to time ``t`` act (the set points act via the loop)."""
        while self.next_event < len(self.events) and self.events[self.next_event].t <= t + 1e-9:
            event = self.events[self.next_event]
            self.next_event += 1
            details = event_to_doc(event)
            details.pop("t")
            if isinstance(event, PlantEvent):
                if self.plant is None:
                    self._event(t, "scenario", "plant change not applied: not a simulated plant")
                    continue
                self.plant.set_params(self.o.scenario.params_at(event.t))
            self._event(event.t, "scenario", type(event).__name__, details)
        tau = self.o.scenario.disturbance_at(t)
        if tau != self.tau and self.plant is not None:
            self.plant.apply_disturbance(*tau)
            self.loop.disturbance[:] = tau
            self.tau = tau

    def _decide(self, t: float, decisions: list[Decision]) -> None:
        if decisions and self._chunks is not None:
            self._chunks.sync()  # a decision may act on the loop's objects
            self._act_k = -1  # a halt or a resume moves the learner's next chance (_learn_next)
        for d in decisions:
            self._event(t, d.kind.value, d.reason, d.details)
            kind = d.kind
            if kind is EventKind.MODEL_REPLACED:
                self.n_replacements += 1
            elif kind is EventKind.RETUNE:
                self.n_retunes += 1
            elif kind is EventKind.GAINS_APPLIED and not self.supervisor.fallback_active:
                # (under the fallback the PID takes the supervisor's gains at the hand-back)
                self.mailbox.post(GainSet(self.supervisor.gains_version, self.supervisor.gains))
            elif kind is EventKind.FALLBACK_ENGAGED:
                self._switch_to_fallback()
            elif kind is EventKind.FALLBACK_RELEASED:
                self._switch_to_pid()

    def _applied(self) -> tuple[float, float]:
        row = self.loop.row
        return (float(row[COLUMN_INDEX["v_pitch"]]), float(row[COLUMN_INDEX["v_yaw"]]))

    def _switch_to_fallback(self) -> None:
        # Bumpless hand-over: the fallback's integrators start at the voltages now applied.
        pitch_ref = float(self.loop.row[COLUMN_INDEX["pitch_ref"]])
        self.fallback.reset(self.fallback.integrators_for(self._applied(), pitch_ref))
        self.loop.use_controller(self.fallback, CONTROLLER_FALLBACK)

    def _switch_to_pid(self) -> None:
        gains = self.supervisor.gains
        z = []
        for axis_gains, volts in zip(gains, self._applied(), strict=True):
            try:
                z.append(integral_state_for(axis_gains, volts))
            except ConfigError:  # no integral action on this axis
                z.append(0.0)
        self.pid.set_gains(gains)
        self.pid.reset(z0=(z[0], z[1]))
        self.loop.use_controller(self.pid, CONTROLLER_PID)

    # -- the learning layer ----------------------------------------------------------------------

    def _window_ready(self) -> tuple[bool, FloatArray | None]:
        """Whether the learner may use the window now, and its rows if the test copied them.

        The model is the linearisation at hover: a window that strays far from it (a set-point
        step to 10 deg, the take-off) would bias it (gravity adds a stiffness it lacks), so the
        pitch must stay within the identification range throughout. At the learner's own rate
        the ring holds exactly the window's rows and a running count of those out of range
        decides without a copy (the rows are then taken by :meth:`_window_rows`); a faster loop
        averages its rows first, and the test needs that copy.
        """
        lc = self.learner_config
        if self.window.count < lc.window * lc.decimation:  # not one window so far
            return False, None
        if self._pitch_out is not None:
            return self._pitch_out.count() == 0, None
        data = decimate_rows(self.window.snapshot(lc.window * lc.decimation).data, lc.decimation)
        if data.shape[0] < lc.window:
            return False, None
        if np.any(np.abs(data[:, WINDOW_INDEX["pitch"]]) > self.pitch_range):
            return False, None
        return True, data

    def _window_rows(self, data: FloatArray | None) -> FloatArray:
        """Return the window's rows for the learner: ``data`` from the test, else a copy."""
        if data is not None:
            return data
        return self.window.snapshot(self.learner_config.window).data

    def _instance_record(self, t: float, result: InstanceResult, decision: str) -> None:
        T = result.T(result.n_samples, self.learner_config.ts)
        # Without a run directory or a console nothing reads the event's details: not built.
        details = (
            self._instance_details(result, decision, len(self.instances), T)
            if self.writer.path is not None or self.console is not None
            else None
        )
        self._event(t, "instance", decision, details)
        self.instances.append(
            {"t": t, "T_M": result.T_M, "T_C": result.T_C, "T": T, "decision": decision}
        )

    @staticmethod
    def _instance_details(
        result: InstanceResult, decision: str, index: int, T: float
    ) -> dict[str, Any]:
        """Return an instance event's details (docs/run-directory.md)."""
        tune = result.tune
        return {
            "index": index,
            "window": [float(result.window[0]), float(result.window[1])],
            "T_M": result.T_M,
            "T_C": result.T_C,
            "T": T,
            "model": _model_dict(result.ident.model),
            "criterion": float(result.ident.criterion),
            "current_criterion": float(result.ident.current_criterion),
            "warnings": list(result.ident.warnings),
            "excluded_s": [list(span) for span in result.ident.excluded],
            "gains": gains_to_dict(tune.gains) if tune is not None else None,
            "itae": float(tune.itae) if tune is not None else None,
            "live_itae": (
                float(tune.live_itae) if tune is not None and tune.live_itae is not None else None
            ),
            "validation": (
                {"passed": bool(tune.validation.passed), "reasons": list(tune.validation.reasons)}
                if tune is not None
                else None
            ),
            "decision": decision,
            "generations": _generations(result),
            "ident_history": _history(result.ident_history),
            "tune_history": _history(result.tune_history),
        }

    def _may_start(self, t: float) -> bool:
        """Look at the window for a new instance at most once per instance interval."""
        if t < self.next_try - 1e-9:
            return False
        self.next_try = t + self.supervisor.config.instance_interval_s
        return True

    def _learn(self, t: float, now: float) -> None:
        """Drive the learning layer: one code path for both backends (``now``: its clock)."""
        learner = self.learner
        incident = learner.watch(now)
        if incident is not None:
            self._event(t, incident.kind, incident.reason, incident.details)
        outcome = learner.poll(now)
        if isinstance(outcome, Rating):
            self._decide(t, self.supervisor.on_monitor(t, outcome.criterion))
            return
        if isinstance(outcome, InstanceResult):
            self._deliver(t, outcome)
            return
        if learner.busy or learner.gave_up:  # given up: the last good gains stay live
            return
        sup = self.supervisor
        if not sup.evolving:  # halted: the learner rates the model in use now and then
            if t >= self.next_monitor:
                self.next_monitor = t + self.o.monitor_interval
                ready, data = self._window_ready()
                if ready:
                    learner.submit(RatingRequest(sup.model), self._window_rows(data), now)
            return
        if not self._may_start(t):
            return
        ready, data = self._window_ready()
        if not ready:
            return
        run, with_tuning = sup.wants_instance(t)  # a yes commits: start it now
        if not run:
            return
        window = self._window_rows(data)  # (copied only for an instance that starts)
        request = InstanceRequest(
            model=sup.model,
            live_gains=sup.gains,
            tune=with_tuning,
            choice=sup.model_choice,
            generations=self.budget.generations,
        )
        learner.submit(request, window, now)

    def _deliver(self, t: float, result: InstanceResult) -> None:
        decisions = self.supervisor.on_identification(t, result.ident)
        if result.tune is not None:
            decisions += self.supervisor.on_tuning(t, result.tune, model=result.tuned_model)
        kinds = [d.kind for d in decisions]
        self._instance_record(t, result, ", ".join(kinds) if kinds else "no change")
        self._decide(t, decisions)

    # -- the run ---------------------------------------------------------------------------------

    def _status(self, t: float) -> RunStatus:
        row = self.loop.row
        stats = self.loop.stats() if self.o.mode == "realtime" else None
        sup = self.supervisor
        return RunStatus(
            t=t,
            duration=self.duration,
            wall=time.perf_counter() - self.wall0,
            pitch=float(row[COLUMN_INDEX["pitch"]]),
            yaw=float(row[COLUMN_INDEX["yaw"]]),
            pitch_ref=float(row[COLUMN_INDEX["pitch_ref"]]),
            yaw_ref=float(row[COLUMN_INDEX["yaw_ref"]]),
            model=sup.model,
            gains=sup.gains,
            gains_version=sup.gains_version,
            instances=len(self.instances),
            model_replacements=self.n_replacements,
            retunes=self.n_retunes,
            evolving=sup.evolving,
            fallback=sup.fallback_active,
            overruns=self.loop.overruns,
            jitter_p99=stats.jitter_p99 if stats is not None else 0.0,
        )

    def _on_signal(self, signum: int, frame: Any) -> None:
        # Only a flag: the loop ends at the next sample boundary, writes 0 V and disarms.
        self.stop_signal = signum

    def _start(self) -> None:
        """Start the learner, raise the loop's priority, then reach the plant (in that order).

        The worker is spawned before any priority is raised (it cannot inherit it), and the
        plant is armed last, right before the first sample, so that nothing slow (spawning,
        collecting, locking memory, writing meta.json) lies between its arming and the first
        command.

        Raises
        ------
        PlantIOError
            If the plant cannot be reached; then nothing is left behind (run directory,
            shared memory, worker).
        """
        self.learner.start()
        self._warm_up()
        # A full collection of this heap (numpy, scipy, numba) takes tens of milliseconds:
        # move what exists out of the collector's reach and suspend it while the loop runs
        # (the loop makes no reference cycles). Collecting first keeps the frozen heap small,
        # which only a real-time loop needs: in fast mode it cost 0.05-0.3 s per run and
        # bought nothing (nothing waits for a deadline).
        if self.o.mode == "realtime":
            gc.collect()
        gc.freeze()
        gc.disable()
        if self.o.mode == "realtime":
            self.rt = enter_realtime(self.o.rt_priority)
            tid = self.writer.thread_id
            if self.rt.policy == "fifo" and tid is not None:
                # The recorder thread (normal priority) shares the loop's CPU: whenever it holds
                # the interpreter lock the loop wants, the loop blocks and the CPU is the
                # recorder's at once, so it releases the lock within its short critical
                # section. On the workers' busy CPU it would wait for that CPU first. Measured
                # (100 Hz, 20 s, load 18): jitter p99 12-16 us here against 23-24 us there.
                try:
                    os.sched_setaffinity(tid, set(self.rt.cpus))
                except OSError:
                    pass
            for refusal in self.rt.refused:
                warnings.warn(f"real time: {refusal}", RuntimeWarning, stacklevel=3)
        self.writer.set_meta("rt", self.rt.as_dict())
        try:
            self.loop.open()
        except PlantIOError:
            leave_realtime(self.rt)
            self.rt = RTStatus("other", 0, [], False)
            self._discard()
            raise

    def _warm_up(self) -> None:
        """Real time: make every first call of the per-sample path happen before the first period.

        Measured inside the first period of a real-time run: 6-88 ms for the plant's first step
        (it derives its sensor filter for the period, and loads compiled kernels) and 3.5 ms for
        the PID's first step. The plant is reset when it is armed, so its state is untouched;
        the controllers are scratch copies.
        """
        if self.o.mode != "realtime":
            return
        Ts = self.o.Ts
        params = self.o.scenario.params()
        if self.plant is not None:
            self.plant.step((0.0, 0.0), Ts)
            self.plant.measure()
        meas = [0.0, 0.0, 0.0, 0.0]
        DecoupledPID(self.o.initial_gains, Ts).step(np.zeros(2), meas)
        quanser_lqri(params, Ts).step(np.zeros(2), meas)

    def _discard(self) -> None:
        """Remove what this run created (the plant was never reached)."""
        self.learner.stop()
        self.writer.close(None)
        self.window.close()
        self.window.unlink()
        if self.o.out is None:
            return
        out = Path(self.o.out)
        if self.out_existed:
            for child in out.iterdir():
                if child.is_dir():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        else:
            shutil.rmtree(out, ignore_errors=True)

    def _end_reason(self, t: float) -> tuple[str, int]:
        """Return why the loop stopped early and the exit code; ``("", 0)`` if it did not."""
        if self.stop_signal is not None:
            name = signal.Signals(self.stop_signal).name
            return f"{name} received: motors at 0 V, plant disarmed", 128 + self.stop_signal
        if self.writer.failure is not None:
            return f"recorder failed ({self.writer.failure})", EXIT_RECORDER
        if self.loop.faulted:
            reason = self.loop.fault_reason or "loop stopped"
            details = {
                "cause": reason,
                "kind": self.loop.fault_kind,
                "sensor_guard": self.guard.latched,
            }
            self._event(t, "fault", reason, details)
            code = EXIT_OVERRUN if self.loop.fault_kind == "overrun" else EXIT_PLANT
            return reason, code
        return "", EXIT_OK

    def run(self) -> dict[str, Any]:
        Ts = self.o.Ts
        realtime = self.o.mode == "realtime"
        handlers: dict[signal.Signals, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                handlers[signum] = signal.signal(signum, self._on_signal)
            # A file-size limit must fail the write (EFBIG, a recorder failure), not kill us.
            handlers[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        gc_was_enabled = gc.isenabled()
        reason, code = "run complete", EXIT_OK
        try:
            self._start()
            self._event(0.0, "start", f"{self.o.mode} run of scenario {self.o.scenario.name!r}")
            self._apply_scenario(0.0)  # before the first release, which it would delay
            self.loop.start()
            chunks = self._chunk_runner()
            for k in range(self.n_steps if chunks is None else 0):
                t = k * Ts
                if self.stop_signal is not None or self.writer.failure is not None:
                    break
                self._apply_scenario(t)
                if not self.loop.step():
                    break
                row = self.loop.row
                # Python floats, as the chunked path hands them over (the same numbers)
                pitch, yaw = float(row[COLUMN_INDEX["pitch"]]), float(row[COLUMN_INDEX["yaw"]])
                refs = float(row[COLUMN_INDEX["pitch_ref"]]), float(row[COLUMN_INDEX["yaw_ref"]])
                if self.console is None or not self.console.stopped:
                    decisions = self.supervisor.on_sample(
                        t, refs[0] - pitch, refs[1] - yaw, pitch, pitch_ref=refs[0], yaw_ref=refs[1]
                    )
                    self._decide(t, decisions)
                if self.console is not None:  # console hook: operator commands, then status
                    self._decide(t, self.console.poll(t))
                    if not realtime:
                        self.console.status(t, t)
                if realtime:
                    now = self.clock.now()
                    slack = self.loop.next_release() - now
                    if slack > 0.3 * Ts:  # the learner and the display only use spare time
                        self._learn(t, now)
                        if self.console is not None:  # console hook: status in the slack
                            self.console.status(t, now)
                        if self.on_status is not None and now >= self.next_status:
                            self.on_status(self._status(t))
                            self.next_status = now + 0.25
                else:
                    self._learn(t, t)
                    if self.on_status is not None and t >= self.next_status:
                        self.on_status(self._status(t))
                        self.next_status = t + 1.0
            if chunks is not None:
                self._run_chunked(chunks)
            t_end = self.loop.steps * Ts
            early, early_code = self._end_reason(t_end)
            if early:
                reason, code = early, early_code
            self._event(t_end, "end", reason, {"exit_code": code})
        except PlantIOError:
            raise  # nothing was left behind (_start)
        except BaseException:
            self.writer.close(None)  # what was recorded stays readable; no summary
            raise
        finally:
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
            stats = self.loop.stats()
            self.loop.stop()
            leave_realtime(self.rt)
            self.learner.stop()
            self.window.close()
            self.window.unlink()
            for signum, handler in handlers.items():
                signal.signal(signum, handler)
        summary = self._summary(stats.as_dict())
        summary["end"] = {"reason": reason, "exit_code": code}
        try:
            self.writer.close(summary)
        except OSError as exc:  # the disk is full: the summary is at least returned
            summary["end"]["summary_written"] = f"no: {exc}"
        if self.writer.failure is not None and code == EXIT_OK:
            summary["end"] = {"reason": f"recorder failed ({self.writer.failure})",
                              "exit_code": EXIT_RECORDER}  # fmt: skip
        if self.on_status is not None:
            self.on_status(self._status(self.loop.steps * Ts))
        return summary

    # -- fast mode in compiled chunks --------------------------------------------------------

    def _chunk_runner(self) -> ChunkRunner | None:
        """Return the chunk runner when this run can use it (fast, simulator, no console)."""
        o = self.o
        if not (
            o.chunked
            and o.mode == "fast"
            and self.console is None
            and isinstance(self.io, SimulatedIO)
            and isinstance(self.learner, InProcessLearner)
            and self.loop.reference == o.scenario.reference_at
        ):
            return None
        loop = self.loop
        ks = np.arange(self.n_steps, dtype=np.float64)  # k Ts as in the loop: k is exact
        # the times the loop asks its reference at: (t0 + k Ts) - t0
        t_rel: FloatArray = (loop.t0 + ks * loop.Ts) - loop.t0
        refs = reference_table(o.scenario, t_rel)
        runner = ChunkRunner(loop, self.io, self.pid, refs, fallback=self.fallback)
        # Samples where _apply_scenario acts: an event falls due, or the disturbance changes.
        t: FloatArray = ks * o.Ts
        due = [int(np.searchsorted(t + 1e-9, e.t, side="left")) for e in self.events]
        tau = disturbance_table(o.scenario, t)
        changes = np.flatnonzero(np.any(tau[1:] != tau[:-1], axis=1)) + 1
        self._scenario_ks = sorted({k for k in due if k < self.n_steps} | set(changes.tolist()))
        self._learner_due = math.inf
        self._act_k = -1
        self._chunks = runner
        self._gains_seen = self.mailbox.posted
        return runner

    def _learn_next(self, k: int) -> int:
        """Return the first sample from ``k`` on where :meth:`_learn` can do anything (fast mode).

        The tests of :meth:`_learn` and :meth:`_may_start` at ``t = j Ts``, in their order: an
        outcome due (the in-process learner's ``t + 1e-9 >= due``), the monitor's time while
        evolution is halted (``t >= next_monitor``), the instance interval while it runs
        (``t >= next_try - 1e-9``). Their inputs change only where the learner acts or the
        supervisor decides: the sample is found once after each of those (``_act_k = -1``) and
        kept, not looked for at every piece of a chunk. ``n_steps`` if not within the run.
        """
        if self._act_k >= 0:
            return self._act_k
        # each test as j Ts + a >= b: the same comparisons of the same floats (t + 0.0 is t)
        if self.learner.busy:
            a, b = 1e-9, self._learner_due
        elif not self.supervisor.evolving:
            a, b = 0.0, self.next_monitor
        else:
            a, b = 0.0, self.next_try - 1e-9
        Ts = self.o.Ts
        last = self.n_steps
        j = k
        if math.isfinite(b):  # start near where it turns (as _first)
            j = min(max(k, math.floor(b / Ts) - 2), last)
            while j > k and (j - 1) * Ts + a >= b:
                j -= 1
        while j < last and not j * Ts + a >= b:
            j += 1
        self._act_k = j
        return j

    def _first(self, k: int, last: int, test: Callable[[float], bool], near: float) -> int:
        """Return the first sample in ``[k, last]`` whose time passes ``test``, else ``last``.

        ``test`` is monotone in time (false, then true); ``near`` is about where it turns, so
        that only a few samples are tried.
        """
        Ts = self.o.Ts
        j = k
        if math.isfinite(near):
            j = min(max(k, math.floor(near / Ts) - 2), last)
            while j > k and test((j - 1) * Ts):
                j -= 1
        while j < last and not test(j * Ts):
            j += 1
        return j

    def _learn_tracked(self, t: float) -> None:
        was_busy = self.learner.busy
        self._learn(t, t)
        if self.learner.busy and not was_busy:  # submitted: InProcessLearner's due time
            self._learner_due = t + self.compute_latency
        self._act_k = -1  # (_learn_next)

    def _run_chunked(self, chunks: ChunkRunner) -> None:
        """Run the fast-mode main loop: :meth:`run`'s per-sample loop, in compiled chunks.

        A chunk runs up to the next sample where something outside the loop acts on it: a
        scenario event or disturbance change (applied before that sample), a progress report
        (after that sample), at most :data:`_CHUNK` samples. Within it, the supervisor takes
        the rows up to the learner's next chance to act, then the learner acts, and so on; the
        first decision (the supervisor's or one from the learner's results) ends the chunk
        there: its rows after that sample are computed again. Samples the chunk cannot run (the
        guard bridges a glitch, a gain change is pending) go through
        ``loop.step()``. The window takes each piece's rows before the learner acts; the writer
        takes a chunk's rows at its end, so that a failed write ends the run after that chunk.
        """
        Ts = self.o.Ts
        loop = self.loop
        sup = self.supervisor
        n = self.n_steps
        scenario_ks = self._scenario_ks
        next_s = 0  # index into scenario_ks
        i_p, i_y = COLUMN_INDEX["pitch"], COLUMN_INDEX["yaw"]
        i_pr, i_yr = COLUMN_INDEX["pitch_ref"], COLUMN_INDEX["yaw_ref"]
        supervised = [i_p, i_y, i_pr, i_yr]
        k = 0
        while k < n:
            if self.stop_signal is not None or self.writer.failure is not None:
                break
            t = k * Ts
            while next_s < len(scenario_ks) and scenario_ks[next_s] < k:
                next_s += 1
            if next_s < len(scenario_ks) and scenario_ks[next_s] == k:
                chunks.sync()
                self._apply_scenario(t)
            if loop.faulted or loop._stopped:
                break
            if self.mailbox.posted != self._gains_seen:
                # as the step would: the chunk must see the gains it flies
                chunks.sync()
                loop.take_gains()
                self._gains_seen = self.mailbox.posted
            rows = None
            if chunks.ready():
                # The chunk's last sample: before the next scenario sample or at the next
                # progress report.
                end = scenario_ks[next_s + 1] if next_s + 1 < len(scenario_ks) else n
                if next_s < len(scenario_ks) and scenario_ks[next_s] > k:
                    end = scenario_ks[next_s]
                last = min(end, k + _CHUNK) - 1
                if self.on_status is not None:
                    status = self._first(k, last, lambda t: t >= self.next_status, self.next_status)
                    last = min(last, status)
                rows = chunks.compute(last + 1 - k)
            if rows is None or rows.shape[0] == 0:
                # the per-sample path for this one sample (run's loop body)
                chunks.sync()
                if not loop.step():
                    break
                row = loop.row
                pitch, yaw = float(row[i_p]), float(row[i_y])
                refs = float(row[i_pr]), float(row[i_yr])
                decisions = sup.on_sample(
                    t, refs[0] - pitch, refs[1] - yaw, pitch, pitch_ref=refs[0], yaw_ref=refs[1]
                )
                if decisions:
                    self._decide(t, decisions)
                self._after_sample(k)
                k += 1
                continue
            m = rows.shape[0]
            # the supervisor's inputs as contiguous columns, once per chunk (not per piece)
            times = np.arange(k, k + m, dtype=np.float64) * Ts  # k Ts, exact
            cols = rows[:, supervised].T.copy()  # (4, m): pitch, yaw, pitch_ref, yaw_ref
            done = 0  # rows of the chunk that happened
            while done < m:
                # The supervisor takes the rows up to the learner's next chance to act, or up
                # to the first where it decides something.
                b = min(self._learn_next(k + done), k + m - 1) + 1 - k
                end, decisions = sup.on_block(times, cols, done, b)
                self.window.push_sample_rows(rows[done:end])  # before the learner looks at it
                done = end
                # Simulated time charged meanwhile (an injected delay) makes the next sample
                # late: the per-sample path takes it.
                late = loop.clock.now() > loop.schedule.t0 + (k + done - 1) * Ts
                if done == m:
                    chunks.accept()
                else:  # a decision from here on cuts the chunk after this sample
                    chunks.mark(done)
                    if late or self.stop_signal is not None:
                        chunks.sync()  # (a signal ends the run here)
                if decisions:
                    self._decide((k + done - 1) * Ts, decisions)
                self._after_sample(k + done - 1)
                if not chunks.pending:  # all happened, or cut (the objects are in step)
                    break
            # The writer takes the rows that happened once per chunk: the same batches (the
            # rows in order; the events wait for the next batch anyway). A cut computed them
            # again in the same buffer, the same numbers.
            self.writer.append_rows(rows[:done])
            k += done
        chunks.sync()

    def _after_sample(self, k: int) -> None:
        """Drive the learning layer and the progress report after sample ``k`` (fast)."""
        t = k * self.o.Ts
        if self._learn_next(k) == k:
            self._learn_tracked(t)
        if self.on_status is not None and t >= self.next_status:
            if self._chunks is not None:
                self._chunks.sync()  # the status reads the loop's last row
            self.on_status(self._status(t))
            self.next_status = t + 1.0

    def _summary(self, loop_stats: dict[str, Any]) -> dict[str, Any]:
        self.writer.sync()
        if self.o.mode == "fast":  # the writer kept the columns as it wrote them
            samples = self.writer.kept()
            fallback = samples["controller"] == float(CONTROLLER_FALLBACK)
        else:
            with warnings.catch_warnings():  # the run is complete; summary.json comes next
                warnings.simplefilter("ignore")
                try:
                    # the columns the metrics use; not the events (hundreds of kB of JSON)
                    assert self.o.out is not None  # (real time has a directory)
                    samples = read_samples(self.o.out, _SUMMARY_COLUMNS)
                except Exception:  # noqa: BLE001 - a failed recorder may have left no readable log
                    samples = {c: np.zeros(0) for c in _SUMMARY_COLUMNS}
            fallback = samples["controller"] == "fallback"
        t = samples["t"]
        n = int(t.shape[0])
        recorded: dict[str, Any] = {
            "samples": n,
            "fallback_samples": int(np.count_nonzero(fallback)),
        }
        for axis in ("pitch", "yaw"):  # mean |v[k] - v[k-1]| per sample (V), as per segment
            v = samples[f"v_{axis}"]
            recorded[f"mean_abs_du_{axis}"] = (
                float(np.mean(np.abs(np.diff(v)))) if n > 1 else math.nan
            )
        error = np.column_stack(
            [samples["pitch_ref"] - samples["pitch"], samples["yaw_ref"] - samples["yaw"]]
        )
        scenario = self.o.scenario
        parts = segments(scenario, self.duration)
        loop = {
            "clock": "simulated" if self.o.mode == "fast" else "wall",
            "period_p50": loop_stats["period_p50"],
            "jitter_p99": loop_stats["jitter_p99"],
            "jitter_max": loop_stats["jitter_max"],
            "overruns": loop_stats["overruns"],
            "steps": loop_stats["steps"],
            "details": loop_stats,
        }
        return {
            "scenario": scenario.name,
            "mode": self.o.mode,
            "seed": self.o.seed,
            "instances": self.instances,
            "loop": loop,
            "model_replacements": self.n_replacements,
            "retunes": self.n_retunes,
            "recorded": recorded,
            "event_counts": dict(self.event_counts),
            "adaptation_latency_s": adaptation_latencies(t, error, scenario),
            "segments": with_baseline(  # the LQR+I's numbers beside the run's
                segment_metrics(
                    t, error, parts, np.column_stack([samples["v_pitch"], samples["v_yaw"]])
                ),
                scenario,
                self.o.Ts,
                self.n_steps,
                sensors=self.o.sensors,
                seed=self.o.seed,
            ),
            "final_model": _model_dict(self.supervisor.model),
            "final_gains": gains_to_dict(self.supervisor.gains),
            "sensor_guard": self.guard.stats(),
            "slew_limit": self.slew.stats(),
            "wall_time_s": time.perf_counter() - self.wall0,
            "rt": self.rt.as_dict(),
            "learner": {
                "restarts": getattr(self.learner, "restarts", 0),
                "restart_times_s": list(getattr(self.learner, "restart_times", [])),
                "given_up": self.learner.gave_up,
            },
        }


def _start_gains(model: LinearModel, seed: int | None, fallback: DecoupledGains) -> DecoupledGains:
    """Return the take-off's gains: :func:`start_gains` on the prior model, the run's stream.

    They depend on the model, the seed and the fallback alone (the start-tuning stream serves
    nothing else), so a process remembers them (:data:`_START_GAINS`): the cells of a campaign
    start from the nominal model whatever their unit, and those of one seed would tune the same
    gains again (some 3 ms a ``paper`` run). A run without a seed draws fresh entropy and
    always tunes.
    """
    if seed is None:
        gains, _ = start_gains(model, rng=run_streams(None).start_tuning, fallback=fallback)
        return gains
    # the floats' bytes: equal as numbers is not enough (0.0 and -0.0)
    key = (np.array(model, np.float64).tobytes(), int(seed), np.array(fallback).tobytes())
    if key in _START_GAINS:
        gains = _START_GAINS.pop(key)
    else:
        gains, _ = start_gains(model, rng=run_streams(seed).start_tuning, fallback=fallback)
    _START_GAINS[key] = gains  # the newest last
    while len(_START_GAINS) > 64:
        del _START_GAINS[next(iter(_START_GAINS))]
    return gains


_START_GAINS: dict[tuple[bytes, int, bytes], DecoupledGains] = {}
""":func:`_start_gains` by model, seed and fallback, the most recent last (at most 64)."""


def run_experiment(
    options: RunOptions,
    *,
    on_status: Callable[[RunStatus], None] | None = None,
    console: ConsoleLink | None = None,
) -> dict[str, Any]:
    """Run the experiment and write its run directory; return the summary (summary.json).

    Parameters
    ----------
    options : RunOptions
    on_status : callable, optional
        Called with a :class:`RunStatus` about once per simulated second (fast) or four times
        per wall second (real time), and at the end.
    console : evoctl.runtime.operator.ConsoleLink, optional
        The operator console's hooks: every sample, event and a status go to it without
        blocking, and its commands act at sample boundaries (docs/console.md).

    Returns
    -------
    dict
        The summary written to ``summary.json`` (docs/run-directory.md).
    """
    out = options.out
    if out is not None and Path(out).exists() and any(Path(out).iterdir()):
        raise ConfigError(f"run directory {str(options.out)!r} exists and is not empty")
    return _Experiment(options, on_status, console).run()
