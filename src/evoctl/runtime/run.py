"""The real-time genetic identification and control experiment (``evoctl run``).

One run puts the pieces of the paper's Figure 2 together: the control loop
(:class:`~evoctl.runtime.loop.ControlLoop`) drives the plant with the decoupled PID; every
sample goes to the run directory and to the sliding window of the last N samples; the learning
layer (:class:`~evoctl.runtime.learner.Learner`) runs optimisation instances of the genetic
identification loop and, when asked, of the control-tuning loop on that window; the
:class:`~evoctl.runtime.supervisor.Supervisor` decides what its results do (replace the model,
retune, apply validated gains, halt or resume evolution, hand over to the LQR+I fallback) and
each decision becomes an event with its reason.

Two clocks, one logic:

- ``fast``: a simulated clock, one process. An instance runs the moment it is asked for; its
  result reaches the supervisor ``ceil((T_M + T_C) / Ts)`` samples later, so the measured
  compute time is charged to simulated time as in the paper's ``T = N Ts + T_M + T_C``, while
  the loop itself keeps its deadlines (the learner is a separate process on the real system).
  A run is deterministic for a seed as long as every instance takes less than one period
  (about 1.5 ms against 10 ms at Table 1's budgets): then each outcome acts at the next sample.
- ``realtime``: the wall clock; the learner runs in its own process
  (:class:`~evoctl.runtime.learner.LearnerProcess`) on a shared-memory window, and the loop
  only polls it; status updates run in the slack before the next deadline.
"""

from __future__ import annotations

import gc
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from evoctl import __version__
from evoctl.clock import Clock, MonotonicClock, SimClock
from evoctl.control.gainsfile import gains_to_dict
from evoctl.control.lqr import LQRI, quanser_lqri
from evoctl.control.pid import DecoupledGains, DecoupledPID, integral_state_for
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError
from evoctl.ident.criterion import criterion_batch, prepare_window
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
    read_run,
)
from evoctl.runtime.learner import InstanceResult, Learner, LearnerConfig, LearnerProcess
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.mailbox import GainSet, LatestValueMailbox
from evoctl.runtime.metrics import adaptation_latencies, segment_metrics, segments
from evoctl.runtime.scenario import DisturbanceEvent, PlantEvent, Scenario, SetEvent
from evoctl.runtime.supervisor import Decision, Supervisor, SupervisorConfig
from evoctl.runtime.window import WINDOW_COLUMNS, SharedWindow, decimate_rows

__all__ = ["RunOptions", "RunStatus", "run_experiment"]

FloatArray = NDArray[np.float64]

_WINDOW_INDEX = np.array([COLUMN_INDEX[c] for c in WINDOW_COLUMNS])


@dataclass(frozen=True)
class RunOptions:
    """What to run.

    Parameters
    ----------
    scenario : Scenario
        Events, plant and excitation (:func:`evoctl.runtime.scenario.load_scenario`).
    out : Path
        Run directory to create.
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
        Gains at take-off (a known-good set; the fallback of the tuning loop too).
    identification_range_deg : float
        The learner uses a window only when the pitch stays within this many degrees of hover
        throughout: the paper's model structure holds near theta = 0.
    """

    scenario: Scenario
    out: Path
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
    return {"best": [float(x) for x in h.best], "mean": [float(x) for x in h.mean]}


def _scenario_dict(scenario: Scenario) -> dict[str, Any]:
    events: list[dict[str, Any]] = []
    for e in scenario.events:
        if isinstance(e, SetEvent):
            s: dict[str, float] = {}
            if e.pitch_ref is not None:
                s["pitch_ref_deg"] = math.degrees(e.pitch_ref)
            if e.yaw_ref is not None:
                s["yaw_ref_deg"] = math.degrees(e.yaw_ref)
            events.append({"t": e.t, "set": s})
        elif isinstance(e, DisturbanceEvent):
            d = {"axis": e.axis, "torque": e.torque, "duration": e.duration}
            events.append({"t": e.t, "disturbance": d})
        else:
            events.append({"t": e.t, "plant": {f"{k}_scale": v for k, v in e.scales}})
    return {
        "name": scenario.name,
        "duration": scenario.duration,
        "params": scenario.params_name,
        "overrides": dict(scenario.overrides),
        "events": events,
        "excitation": asdict(scenario.excitation),
        "description": scenario.description,
    }


class _Experiment:
    """The state of one run; :func:`run_experiment` is its only user."""

    def __init__(self, options: RunOptions, on_status: Callable[[RunStatus], None] | None):
        self.o = options
        self.on_status = on_status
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
        rng = np.random.default_rng(options.seed)
        noise_rng, excitation_rng, learner_rng = rng.spawn(3)
        params = options.scenario.params()
        self.nominal_model = from_params(params)
        self.io: PlantIOBase
        self.plant: Heli2DOF | None = None
        if options.plant == "sim":
            self.plant = Heli2DOF(params, sensors=options.sensors, rng=noise_rng)
            self.io = SimulatedIO(self.plant, self.clock, ts=Ts)
        else:
            from evoctl.io.network import NetworkIO, parse_udp_url

            host, port = parse_udp_url(options.plant)
            # The link counts as lost after the plant server's own watchdog time (100 ms): on a
            # shared host, scheduling stalls of a few periods happen without a fault.
            self.io = NetworkIO(
                host, port, ts=Ts, clock=self.clock, stale_periods=max(3.0, 0.1 / Ts)
            )
        self.pid = DecoupledPID(options.initial_gains, Ts)
        self.fallback: LQRI = quanser_lqri(params, Ts)
        self.mailbox: LatestValueMailbox[GainSet] = LatestValueMailbox()
        self.learner_config = replace(options.learner, decimation=decimation).scaled()
        self.window = SharedWindow.create(self.learner_config.window * decimation)
        excitation = options.scenario.excitation
        exc = None
        if excitation.kind != "none":
            # Made at the learner's rate and held over each block, so that its spectrum (PRBS
            # bit length, multisine band) does not depend on the loop's rate.
            n_slow = -(-self.n_steps // decimation)
            slow = excitation.signal(n_slow, options.learner.ts, excitation_rng)
            exc = np.repeat(slow, decimation, axis=0)[: self.n_steps]
        self.writer = RunWriter(options.out, config=self._config(params), Ts=Ts, seed=options.seed)
        self.loop = ControlLoop(
            self.io,
            self.pid,
            self.clock,
            Ts=Ts,
            mailbox=self.mailbox,
            reference=options.scenario.reference_at,
            excitation=exc,
            hook=self._record,
            # as the network link: a remote plant may skip a few periods without a fault
            stale_periods=3 if options.plant == "sim" else max(3, round(0.1 / Ts)),
        )
        self.supervisor = Supervisor(
            options.supervisor, model=self.nominal_model, gains=options.initial_gains
        )
        self.learner: Learner | None = None
        self.process: LearnerProcess | None = None
        if options.mode == "fast":
            self.learner = Learner(self.learner_config, rng=learner_rng)
        else:
            self.process = LearnerProcess(
                self.learner_config,
                window_name=self.window.name,
                seed=options.seed,
            )
        self.events = list(options.scenario.events)
        self.next_event = 0
        self.tau = (0.0, 0.0)
        # The instance whose outcome is still "computing" (fast mode): due time, window, result.
        self.pending: tuple[float, FloatArray, InstanceResult] | None = None
        self.next_monitor = 0.0
        self.pitch_range = math.radians(options.identification_range_deg)
        self.next_try = 0.0
        self.instances: list[dict[str, Any]] = []
        self.n_replacements = 0
        self.n_retunes = 0
        self.wall0 = time.perf_counter()
        self.next_status = 0.0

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
            "evoctl": __version__,
        }

    # -- per sample ------------------------------------------------------------------------------

    def _record(self, row: FloatArray) -> None:
        self.writer.append(row)
        self.window.push(row[_WINDOW_INDEX])

    def _event(self, t: float, kind: str, reason: str, details: dict[str, Any] | None = None):
        self.writer.event(t, kind, reason, details or {})

    def _apply_scenario(self, t: float) -> None:
        """Let the scenario's events up to time ``t`` act (the set points act via the loop)."""
        while self.next_event < len(self.events) and self.events[self.next_event].t <= t + 1e-9:
            event = self.events[self.next_event]
            self.next_event += 1
            details = _scenario_dict(Scenario("e", 1.0, events=(event,)))["events"][0]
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
        for d in decisions:
            self._event(t, d.kind, d.reason, d.details)
            if d.kind == "model_replaced":
                self.n_replacements += 1
            elif d.kind == "retune":
                self.n_retunes += 1
            elif d.kind == "gains_applied" and not self.supervisor.fallback_active:
                # (under the fallback the PID takes the supervisor's gains at the hand-back)
                self.mailbox.post(GainSet(self.supervisor.gains_version, self.supervisor.gains))
            elif d.kind == "fallback_engaged":
                self._switch_to_fallback()
            elif d.kind == "fallback_released":
                self._switch_to_pid()

    def _applied(self) -> tuple[float, float]:
        row = self.loop.row
        return (float(row[COLUMN_INDEX["v_pitch"]]), float(row[COLUMN_INDEX["v_yaw"]]))

    def _switch_to_fallback(self) -> None:
        # Bumpless hand-over: the fallback's integrators start at the voltages now applied.
        pitch_ref = float(self.loop.row[COLUMN_INDEX["pitch_ref"]])
        self.fallback.reset(self.fallback.integrators_for(self._applied(), pitch_ref))
        self.loop.controller = self.fallback
        self.loop.controller_code = CONTROLLER_FALLBACK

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
        self.loop.controller = self.pid
        self.loop.controller_code = CONTROLLER_PID

    # -- the learning layer ----------------------------------------------------------------------

    def _window_ready(self) -> FloatArray | None:
        lc = self.learner_config
        data = decimate_rows(self.window.snapshot(lc.window * lc.decimation).data, lc.decimation)
        if data.shape[0] < self.learner_config.window:
            return None
        # The model is the linearisation at hover: a window that strays far from it (a set-point
        # step to 10 deg, the take-off) would bias it (gravity adds a stiffness it lacks).
        if np.any(np.abs(data[:, 3]) > self.pitch_range):
            return None
        return data

    def _instance_record(
        self, t: float, window: FloatArray, result: InstanceResult, decision: str
    ) -> None:
        tune = result.tune
        n = window.shape[0]
        record = {
            "index": len(self.instances),
            "window": [float(window[0, 0]), float(window[-1, 0])],
            "T_M": result.T_M,
            "T_C": result.T_C,
            "T": result.T(n, self.learner_config.ts),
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
            "ident_history": _history(result.ident_history),
            "tune_history": _history(result.tune_history),
        }
        self._event(t, "instance", decision, record)
        self.instances.append(
            {"t": t, "T_M": result.T_M, "T_C": result.T_C, "T": record["T"], "decision": decision}
        )

    def _may_start(self, t: float) -> bool:
        """Look at the window for a new instance at most once per instance interval."""
        if t < self.next_try - 1e-9:
            return False
        self.next_try = t + self.supervisor.config.instance_interval_s
        return True

    def _monitor(self, t: float) -> bool:
        """While halted, rate the model in use now and then; True if evolution stays halted."""
        sup = self.supervisor
        if sup.evolving:
            return False
        if t >= self.next_monitor:
            self.next_monitor = t + self.o.monitor_interval
            window = self._window_ready()
            if window is not None:
                prepared = prepare_window(window[:, 1:3], window[:, 3:5], self.learner_config.ts)
                rating = criterion_batch(prepared, np.array([tuple(sup.model)]))[0]
                self._decide(t, sup.on_monitor(t, float(rating)))
        return not sup.evolving

    def _learn_fast(self, t: float) -> None:
        """Fast mode: run an instance when due; its outcome acts T_M + T_C later (module doc)."""
        assert self.learner is not None
        if self.pending is not None:
            if t + 1e-9 >= self.pending[0]:
                _, used, result = self.pending
                self.pending = None
                self._deliver(t, used, result)
            return
        if self._monitor(t) or not self._may_start(t):
            return
        window = self._window_ready()
        if window is None:
            return
        run, with_tuning = self.supervisor.wants_instance(t)  # a yes commits: start it now
        if not run:
            return
        sup = self.supervisor
        result = self.learner.instance(
            window,
            model=sup.model,
            live_gains=sup.gains,
            tune=with_tuning,
            replace_improvement=sup.config.replace_improvement,
            anchor=sup.anchor,
        )
        delay = math.ceil((result.T_M + result.T_C) / self.o.Ts - 1e-9) * self.o.Ts
        self.pending = (t + max(delay, self.o.Ts), window, result)

    def _deliver(self, t: float, window: FloatArray, result: InstanceResult) -> None:
        decisions = self.supervisor.on_identification(t, result.ident)
        if result.tune is not None:
            decisions += self.supervisor.on_tuning(t, result.tune)
        kinds = [d.kind for d in decisions]
        self._instance_record(t, window, result, ", ".join(kinds) if kinds else "no change")
        self._decide(t, decisions)

    def _learn_realtime(self, t: float, now: float) -> None:
        assert self.process is not None
        cause = self.process.check(now)
        if cause is not None:  # the restarted worker gets the pending request again
            self._event(t, "learner_restarted", f"learner {cause}; restarted", {"cause": cause})
        result = self.process.poll()
        if result is not None:
            lc = self.learner_config
            rows = self.window.snapshot(lc.window * lc.decimation).data
            self._deliver(t, decimate_rows(rows, lc.decimation), result)
            return
        if self.process.busy:
            return
        if self._monitor(t) or not self._may_start(t) or self._window_ready() is None:
            return
        run, with_tuning = self.supervisor.wants_instance(t)  # a yes commits: start it now
        if not run:
            return
        sup = self.supervisor
        self.process.request(
            model=sup.model,
            live_gains=sup.gains,
            tune=with_tuning,
            replace_improvement=sup.config.replace_improvement,
            anchor=sup.anchor,
        )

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

    def run(self) -> dict[str, Any]:
        Ts = self.o.Ts
        realtime = self.o.mode == "realtime"
        self._event(0.0, "start", f"{self.o.mode} run of scenario {self.o.scenario.name!r}")
        gc_was_enabled = gc.isenabled()
        # A full collection of this heap (numpy, scipy, numba) takes tens of milliseconds: move
        # what exists out of the collector's reach and suspend it while the loop runs (the loop
        # makes no reference cycles). In real time it would miss deadlines; in fast mode a pause
        # inside an instance would charge more than a period and change the run.
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            if self.process is not None:
                self.process.start()
            self.loop.start()
            for k in range(self.n_steps):
                t = k * Ts
                self._apply_scenario(t)
                if not self.loop.step():
                    self._event(
                        t,
                        "fault",
                        self.loop.fault_reason or "loop stopped",
                        {"cause": self.loop.fault_reason},
                    )
                    break
                row = self.loop.row
                pitch, yaw = row[COLUMN_INDEX["pitch"]], row[COLUMN_INDEX["yaw"]]
                refs = row[COLUMN_INDEX["pitch_ref"]], row[COLUMN_INDEX["yaw_ref"]]
                decisions = self.supervisor.on_sample(
                    t, refs[0] - pitch, refs[1] - yaw, pitch, pitch_ref=refs[0], yaw_ref=refs[1]
                )
                self._decide(t, decisions)
                if realtime:
                    now = self.clock.now()
                    slack = self.loop.next_release() - now
                    if slack > 0.3 * Ts:  # the learner and the display only use spare time
                        self._learn_realtime(t, now)
                        if self.on_status is not None and now >= self.next_status:
                            self.on_status(self._status(t))
                            self.next_status = now + 0.25
                else:
                    self._learn_fast(t)
                    if self.on_status is not None and t >= self.next_status:
                        self.on_status(self._status(t))
                        self.next_status = t + 1.0
            t_end = self.loop.steps * Ts
            self._event(t_end, "end", "run complete")
        except BaseException:
            self.writer.close(None)  # what was recorded stays readable; no summary
            raise
        finally:
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
            stats = self.loop.stats()
            self.loop.stop()
            if self.process is not None:
                self.process.stop()
            self.window.close()
            self.window.unlink()
        summary = self._summary(stats.as_dict())
        self.writer.close(summary)
        if self.on_status is not None:
            self.on_status(self._status(self.loop.steps * Ts))
        return summary

    def _summary(self, loop_stats: dict[str, Any]) -> dict[str, Any]:
        self.writer.sync()
        with warnings.catch_warnings():  # the run is complete; summary.json comes next
            warnings.simplefilter("ignore")
            samples = read_run(self.o.out).samples
        t = samples["t"]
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
            "adaptation_latency_s": adaptation_latencies(t, error, scenario),
            "segments": segment_metrics(t, error, parts),
            "final_model": _model_dict(self.supervisor.model),
            "final_gains": gains_to_dict(self.supervisor.gains),
            "wall_time_s": time.perf_counter() - self.wall0,
        }


def run_experiment(
    options: RunOptions, *, on_status: Callable[[RunStatus], None] | None = None
) -> dict[str, Any]:
    """Run the experiment and write its run directory; return the summary (summary.json).

    Parameters
    ----------
    options : RunOptions
    on_status : callable, optional
        Called with a :class:`RunStatus` about once per simulated second (fast) or four times
        per wall second (real time), and at the end.

    Returns
    -------
    dict
        The summary written to ``summary.json`` (docs/run-directory.md).
    """
    if Path(options.out).exists() and any(Path(options.out).iterdir()):
        raise ConfigError(f"run directory {str(options.out)!r} exists and is not empty")
    return _Experiment(options, on_status).run()
