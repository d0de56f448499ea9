"""The learning layer: the two genetic loops of the paper on the sliding data window.

:class:`Learner` runs, in process, one *optimisation instance* at a time (paper section 3.4): the
identification loop (:class:`evoctl.ident.IdentificationLoop`, eq. 5, seeded with the model in
use) on the last N samples, then, when asked, the control-tuning loop
(:class:`evoctl.control.TuningLoop`, eq. 9, seeded with the live gains and the fallback) on the
model the supervisor keeps after seeing the identification (the request's
:class:`~evoctl.runtime.supervision.models.ModelChoice`, the rule
:meth:`evoctl.runtime.supervisor.Supervisor.on_identification` decides with, bound to the
supervisor's model, anchor and margin). It is deterministic
for a seed, and its state (both populations, both random streams) survives :meth:`get_state` /
:meth:`Learner.from_state`, so that a restarted worker continues where the last one stopped.

:class:`LearnerBackend` is the one seam the run uses, with two backends:

- :class:`InProcessLearner` (fast mode): runs a request at once, on the window it is given, and
  hands the outcome over ``compute_latency`` seconds of simulated time later. The latency is a
  modelled value, never the measured one, so that a run is deterministic for a seed whatever
  the host's load (the measured T_M and T_C are still reported).
- :class:`LearnerProcess` (real time): a :class:`Learner` in a separate process: the worker
  reads the loop's :class:`~evoctl.runtime.window.SharedWindow` by name, answers requests over a
  pipe, and its genetic loops beat a heartbeat counter in shared memory after every generation
  (:mod:`evoctl.ga.heartbeat`), so a busy worker beats however large its budget, while one that
  is stopped, or stuck anywhere outside its generations, does not. A :class:`RestartPolicy`
  decides when a worker with a request is hung, how long to back off before each restart and
  when to give up; restarts run on a thread of their own, never on the caller's (the control
  loop's).

Both answer an :class:`InstanceRequest` with an :class:`InstanceResult` and a
:class:`RatingRequest` (the supervisor's monitoring while evolution is halted) with a
:class:`Rating`; each outcome carries the (decimated) window it was computed on.

Window rows are :data:`evoctl.runtime.window.WINDOW_COLUMNS`:
``t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref`` (s, V, V, rad, rad, rad, rad).

References
----------
Tan, Cheong and Peng, sections 3.1-3.4, eq. 10 and Table 1; Lennon and Passino (guarantee
policy: the running model and gains are injected into every instance); docs/safety.md, G11
(optimizer crash or hang: heartbeat, restart, last good gains stay live).
"""

from __future__ import annotations

import collections
import copy
import math
import multiprocessing
import multiprocessing.connection
import os
import pickle
import struct
import threading
import time
import traceback
from dataclasses import asdict, dataclass, replace
from typing import Any, NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from evoctl.control.closed_loop import REFERENCE_SCENARIO
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.control.tune import FALLBACK_GAINS, TuneResult, TuningLoop
from evoctl.errors import ConfigError
from evoctl.ga.heartbeat import check_heartbeat, new_heartbeat
from evoctl.ga.result import History
from evoctl.ident.identify import IdentificationLoop, IdentStep
from evoctl.models.linear import LinearModel, check_model, from_params
from evoctl.plants.heli2dof import get_params
from evoctl.runtime._window_kernels import finite_columns
from evoctl.runtime.supervision.models import ModelChoice
from evoctl.schema import (
    ANGLES,
    TIME,
    VOLTAGES,
    WINDOW_INDEX,
    WINDOW_WIDTH,
    angles,
    times,
    voltages,
)

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "InProcessLearner",
    "InstanceRequest",
    "InstanceResult",
    "Learner",
    "LearnerBackend",
    "LearnerConfig",
    "LearnerIncident",
    "LearnerProcess",
    "Rating",
    "RatingRequest",
    "RestartPolicy",
]

_STATE_FORMAT = "evoctl-learner/1"


def _positive_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"LearnerConfig.{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class LearnerConfig:
    """Budgets and window of the learning layer (Table 1 by default).

    Parameters
    ----------
    ts : float
        Sampling period of the window (s).
    window : int
        N, samples per optimisation instance (paper: 1000, 10 s at 0.01 s).
    structure : {"paper", "extended"}
        Identified structure (:mod:`evoctl.models.structures`).
    ident_population, ident_generations : int
        Identification loop budget per instance (Table 1: 10 and 5).
    tune_population, tune_generations : int
        Tuning loop budget per instance (Table 1: 30 and 20).
    budget_scale : float
        Factor on the four budget numbers (rounded; at least 2 individuals and 1 generation),
        applied by :meth:`scaled`.
    ident_immigrants : int
        Local immigrants of the identification loop (see
        :class:`~evoctl.ident.IdentificationLoop`); lowered to ``population - 2`` when the
        scaled population is smaller.
    decimation : int
        Loop samples per learner sample: a loop faster than ``ts`` (1 kHz against the paper's
        100 Hz) fills the shared window with ``window * decimation`` rows, which the learner
        averages in blocks (:func:`evoctl.runtime.window.decimate_rows`).
    """

    ts: float = 0.01
    window: int = 1000
    structure: str = "paper"
    ident_population: int = 10
    ident_generations: int = 5
    tune_population: int = 30
    tune_generations: int = 20
    budget_scale: float = 1.0
    ident_immigrants: int = 2
    decimation: int = 1

    def __post_init__(self) -> None:
        ts = self.ts
        if isinstance(ts, bool) or not isinstance(ts, int | float) or not 0.0 < ts <= 0.1:
            raise ConfigError(f"LearnerConfig.ts must be a period in (0, 0.1] s, got {ts!r}")
        _positive_int(self.window, "window", 20)
        _positive_int(self.decimation, "decimation", 1)
        if self.structure not in ("paper", "extended"):
            raise ConfigError(
                f"LearnerConfig.structure must be 'paper' or 'extended', got {self.structure!r}"
            )
        for name, low in (
            ("ident_population", 2),
            ("ident_generations", 1),
            ("tune_population", 2),
            ("tune_generations", 1),
            ("ident_immigrants", 0),
        ):
            _positive_int(getattr(self, name), name, low)
        s = self.budget_scale
        if (
            isinstance(s, bool)
            or not isinstance(s, int | float)
            or not (math.isfinite(s) and s > 0.0)
        ):
            raise ConfigError(f"LearnerConfig.budget_scale must be a number > 0, got {s!r}")

    def scaled(self) -> LearnerConfig:
        """Return the config with ``budget_scale`` applied to the budgets (and set to 1)."""
        s = float(self.budget_scale)

        def pop(n: int) -> int:
            return max(2, round(n * s))

        def gens(n: int) -> int:
            return max(1, round(n * s))

        return replace(
            self,
            ident_population=pop(self.ident_population),
            ident_generations=gens(self.ident_generations),
            tune_population=pop(self.tune_population),
            tune_generations=gens(self.tune_generations),
            budget_scale=1.0,
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (e.g. for meta.json's ``budget``)."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class InstanceResult:
    """Outcome of one optimisation instance of the two genetic loops.

    Attributes
    ----------
    t : float
        Time of the window's last sample (s).
    window : tuple of float
        ``(t0, t1)``: times of the window's first and last samples (s).
    ident : IdentStep
        The identification loop's outcome (model, criterion, current_criterion, T_M, nfev).
    tune : TuneResult or None
        The tuning loop's outcome; None when no tuning was asked for.
    ident_history, tune_history : History or None
        Best and mean fitness per generation of this instance.
    tuned_model : LinearModel or None
        The model the gains were tuned on (None without tuning).
    n_samples : int
        Samples in the window.
    data : numpy.ndarray, shape (n_samples, 7), optional
        The window the instance was computed on (learner rate, window columns).
    generations : (int, int) or None
        The budget it ran with: generations of the identification and the tuning loop.
    """

    t: float
    window: tuple[float, float]
    ident: IdentStep
    tune: TuneResult | None
    ident_history: History | None
    tune_history: History | None
    tuned_model: LinearModel | None = None
    n_samples: int = 0
    data: FloatArray | None = None
    generations: tuple[int, int] | None = None

    @property
    def T_M(self) -> float:
        """Compute time of the identification loop (s)."""
        return float(self.ident.T_M)

    @property
    def T_C(self) -> float:
        """Compute time of the tuning loop (s); 0 without tuning."""
        return 0.0 if self.tune is None else float(self.tune.T_C)

    def T(self, n: int, ts: float) -> float:
        """Eq. 10: ``T = N Ts + T_M + T_C`` (s) for a window of ``n`` samples at ``ts``."""
        return n * ts + self.T_M + self.T_C


@dataclass(frozen=True, eq=False)
class Rating:
    """Eq. 5 of the model in use on a window: what the supervisor monitors while halted.

    Attributes
    ----------
    t : float
        Time of the window's last sample (s).
    window : tuple of float
        Times of the window's first and last samples (s).
    criterion : float
        Eq. 5 (nat).
    data : numpy.ndarray, shape (N, 7)
        The window rated.
    """

    t: float
    window: tuple[float, float]
    criterion: float
    data: FloatArray


@dataclass(frozen=True)
class InstanceRequest:
    """Ask for one optimisation instance (see :meth:`Learner.instance`)."""

    model: LinearModel
    live_gains: DecoupledGains | None
    tune: bool
    choice: ModelChoice | None = None
    """The supervisor's model-replacement rule (:attr:`~evoctl.runtime.supervisor.Supervisor.
    model_choice`, its ``model`` is ``model``): the instance tunes on the model it keeps. None:
    the rule's default margin, counted from ``model``."""
    generations: tuple[int, int] | None = None
    """Generations of this instance's identification and tuning loops (the operator's budget,
    docs/console.md); None: the config's."""


@dataclass(frozen=True)
class RatingRequest:
    """Ask for eq. 5 of ``model`` on the window (see :meth:`Learner.rate`)."""

    model: LinearModel


Outcome = InstanceResult | Rating
"""What a backend hands back for a request."""


class LearnerIncident(NamedTuple):
    """Something the run must record about its learner (an event)."""

    kind: str
    """``"learner_restarted"`` or ``"learner_given_up"``."""
    reason: str
    """In words."""
    details: dict[str, Any]
    """For the event's details."""


class LearnerBackend(Protocol):
    """The learning layer as the run sees it; :class:`InProcessLearner`, :class:`LearnerProcess`.

    Times ``now`` are the caller's clock (simulated in fast mode, wall in real time), the same
    for every call.
    """

    @property
    def busy(self) -> bool:
        """Whether a request awaits its outcome (one at a time)."""
        ...

    @property
    def gave_up(self) -> bool:
        """Whether the backend stopped for good (takes no more requests)."""
        ...

    def start(self) -> None:
        """Get ready (start a worker)."""
        ...

    def stop(self) -> None:
        """Release everything (stop a worker). Idempotent."""
        ...

    def submit(
        self, request: InstanceRequest | RatingRequest, window: FloatArray, now: float
    ) -> None:
        """Start ``request``; ``window`` (N, 7) is the data as the caller sees it now."""
        ...

    def poll(self, now: float) -> Outcome | None:
        """Return the pending outcome once it is available, else None; never wait."""
        ...

    def watch(self, now: float) -> LearnerIncident | None:
        """Look after the backend (restart a dead worker); an incident to record, or None."""
        ...


def _check_window(window: npt.ArrayLike, minimum: int = 20) -> FloatArray:
    w = np.asarray(window, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != WINDOW_WIDTH:
        raise ConfigError(
            f"window must have shape (N, 7) (t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref), "
            f"got {w.shape}"
        )
    if w.shape[0] < minimum:
        raise ConfigError(f"window has {w.shape[0]} samples; at least {minimum} are needed")
    if not finite_columns(w, WINDOW_INDEX["pitch_ref"]):
        raise ConfigError("window holds non-finite times, voltages or angles")
    return w


class Learner:
    """The two genetic loops, in process, deterministic for a seed.

    Parameters
    ----------
    config : LearnerConfig
        Budgets (scaled by ``config.budget_scale``) and window.
    rng : numpy.random.Generator
        The only source of randomness; split into one stream per loop.
    fallback : DecoupledGains or None
        Known-good gains injected into every tuning instance (guarantee policy).
    heartbeat : ndarray of int64, optional
        Element 0 is incremented after every generation of either loop (and once when a request
        begins and once when it ends): a watcher sees a busy learner beat. Not part of the state.
    """

    def __init__(
        self,
        config: LearnerConfig,
        *,
        rng: np.random.Generator,
        fallback: DecoupledGains | None = FALLBACK_GAINS,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> None:
        if not isinstance(config, LearnerConfig):
            raise ConfigError(f"config must be a LearnerConfig, got {config!r}")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {rng!r}")
        ident_rng, tune_rng = rng.spawn(2)
        self._setup(config, fallback, tune_rng, heartbeat)
        c = self._scaled
        self._ident = _identification_loop(c, ident_rng)

    def _setup(
        self,
        config: LearnerConfig,
        fallback: DecoupledGains | None,
        tune_rng: np.random.Generator,
        heartbeat: npt.NDArray[np.int64] | None,
    ) -> None:
        self._heartbeat = new_heartbeat() if heartbeat is None else check_heartbeat(heartbeat)
        self._config = config
        self._scaled = config.scaled()
        self._fallback = fallback
        self._tune_rng = tune_rng
        scenario = REFERENCE_SCENARIO
        if not math.isclose(scenario.ts, self._scaled.ts, rel_tol=1e-12):
            scenario = replace(scenario, ts=float(self._scaled.ts))
        self._tuner = TuningLoop(
            rng=tune_rng,
            population_size=self._scaled.tune_population,
            generations=self._scaled.tune_generations,
            fallback=fallback,
            scenario=scenario,
        )
        self._instances = 0

    @property
    def config(self) -> LearnerConfig:
        """The config as given."""
        return self._config

    @property
    def budget(self) -> LearnerConfig:
        """The config with the budget scale applied (what runs)."""
        return self._scaled

    @property
    def instances(self) -> int:
        """Identification instances run so far."""
        return self._instances

    @property
    def heartbeat(self) -> npt.NDArray[np.int64]:
        """The heartbeat counter (element 0), incremented per generation of either loop."""
        return self._heartbeat

    def identify(self, window: npt.ArrayLike, *, model: LinearModel | None) -> IdentStep:
        """Run one identification instance on ``window`` (N, 7), seeded with ``model``."""
        return self._identify(_check_window(window), model)[0]

    def _identify(
        self, w: FloatArray, model: LinearModel | None
    ) -> tuple[IdentStep, History | None]:
        current = None if model is None else check_model(model)
        step = self._ident.step(
            voltages(w), angles(w), current=current, t0=float(times(w)[0]),
            heartbeat=self._heartbeat,
        )  # fmt: skip
        self._instances += 1
        return step, step.history

    def tune(
        self,
        model: LinearModel,
        *,
        live_gains: DecoupledGains | None,
        trim: tuple[float, float] | None,
    ) -> TuneResult:
        """Run one tuning instance on ``model`` (live gains injected; ``trim`` in V)."""
        return self._tuner.run(
            check_model(model), live=live_gains, trim=trim, heartbeat=self._heartbeat
        )

    def instance(
        self,
        window: npt.ArrayLike,
        *,
        model: LinearModel,
        live_gains: DecoupledGains | None,
        tune: bool,
        choice: ModelChoice | None = None,
        generations: tuple[int, int] | None = None,
    ) -> InstanceResult:
        """Run one optimisation instance: identification, then tuning when asked.

        Parameters
        ----------
        window : array_like, shape (N, 7)
            Rows ``t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref`` (oldest first).
        model : LinearModel
            The model in use (injected into the identification population).
        live_gains : DecoupledGains or None
            The gains running now (injected into the tuning population; hysteresis reference).
        tune : bool
            Whether to run the tuning loop after the identification.
        choice : ModelChoice, optional
            The supervisor's model-replacement rule on ``model``: the gains are tuned on the
            model it keeps after the identification (the evolved one when it replaces
            ``model``: it is then the supervisor's new model). None: the default margin, the
            step limit counted from ``model``.
        generations : (int, int), optional
            Generations of the identification and the tuning loop for this instance (each
            >= 1); the config's when None. The populations and their sizes carry over.

        Returns
        -------
        InstanceResult
        """
        w = _check_window(window)
        model = check_model(model)
        if choice is None:
            choice = ModelChoice(model, model)
        elif choice.model != model:
            raise ConfigError("the model-replacement rule must be bound to the model in use")
        self._use_generations(generations)
        step, ident_hist = self._identify(w, model)
        tune_res = None
        tuned_model = None
        if tune:
            tuned_model = choice.kept(step)
            trim = (
                float(np.mean(w[:, WINDOW_INDEX["v_pitch"]])),
                float(np.mean(w[:, WINDOW_INDEX["v_yaw"]])),
            )
            tune_res = self.tune(tuned_model, live_gains=live_gains, trim=trim)
        return InstanceResult(
            t=float(times(w)[-1]),
            window=(float(times(w)[0]), float(times(w)[-1])),
            ident=step,
            tune=tune_res,
            ident_history=ident_hist,
            tune_history=None if tune_res is None else tune_res.history,
            tuned_model=tuned_model,
            n_samples=int(w.shape[0]),
            data=w,
            generations=(self._ident._generations, self._tuner._generations),
        )

    def _use_generations(self, generations: tuple[int, int] | None) -> None:
        c = self._scaled
        if generations is None:
            generations = (c.ident_generations, c.tune_generations)
        ident, tune = generations
        _positive_int(ident, "ident_generations", 1)
        _positive_int(tune, "tune_generations", 1)
        # Both loops read their generation count at the start of each instance; setting it
        # between instances changes the budget and nothing else (populations, streams).
        self._ident._generations = int(ident)
        self._tuner._generations = int(tune)

    def rate(self, window: npt.ArrayLike, model: LinearModel) -> Rating:
        """Rate ``model`` on ``window`` (N, 7) with eq. 5: the supervisor's monitoring."""
        w = _check_window(window)
        # eq. 5 as criterion_batch gives it on prepare_window of the data, with the loop's band
        # (the learner's period) and its basis store: the window is checked once, above
        value = self._ident.rate(voltages(w), angles(w), check_model(model))
        return Rating(t=float(w[-1, 0]), window=(float(w[0, 0]), float(w[-1, 0])),
                      criterion=value, data=w)  # fmt: skip

    def answer(self, request: InstanceRequest | RatingRequest, window: FloatArray) -> Outcome:
        """Answer one request on ``window`` (both backends go through here)."""
        self._heartbeat[0] += 1
        try:
            if isinstance(request, RatingRequest):
                return self.rate(window, request.model)
            return self.instance(
                window,
                model=request.model,
                live_gains=request.live_gains,
                tune=request.tune,
                choice=request.choice,
                generations=request.generations,
            )
        finally:
            self._heartbeat[0] += 1

    def get_state(self) -> dict[str, Any]:
        """Picklable state of both loops (populations, random streams) for :meth:`from_state`."""
        pop = self._tuner.population
        fb = self._fallback
        return {
            "format": _STATE_FORMAT,
            "config": self._config.as_dict(),
            "fallback": None if fb is None else [list(fb.pitch), list(fb.yaw)],
            "ident": self._ident.get_state(),
            "tune_rng": copy.deepcopy(self._tune_rng.bit_generator.state),
            "tune_population": None if pop is None else pop.copy(),
            "instances": self._instances,
        }

    @classmethod
    def from_state(
        cls, state: dict[str, Any], *, heartbeat: npt.NDArray[np.int64] | None = None
    ) -> Learner:
        """Rebuild a learner from :meth:`get_state`; it continues exactly as the original would.

        ``heartbeat`` is as for the constructor (it is not part of the state).
        """
        heartbeat = None if heartbeat is None else check_heartbeat(heartbeat)
        try:
            if state["format"] != _STATE_FORMAT:
                raise ValueError(f"format {state['format']!r}")
            config = LearnerConfig(**state["config"])
            fb = state["fallback"]
            fallback = None if fb is None else DecoupledGains(PIDGains(*fb[0]), PIDGains(*fb[1]))
            rs = state["tune_rng"]
            bit_generator = getattr(np.random, rs["bit_generator"])()
            bit_generator.state = rs
            self = cls.__new__(cls)
            self._setup(config, fallback, np.random.Generator(bit_generator), heartbeat)
            pop = state["tune_population"]
            if pop is not None:
                # TuningLoop keeps its last population privately and offers no setter; it is
                # the only state besides the generator (tune.py, TuningLoop.run).
                self._tuner._population = np.array(pop, dtype=np.float64)
            self._ident = IdentificationLoop.from_state(state["ident"])
            self._instances = int(state["instances"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"learner state is incomplete or malformed: {exc!r}") from None
        return self


class InProcessLearner:
    """The fast-mode backend: a :class:`Learner` in the caller's process, modelled latency.

    A request runs at once on the window given to :meth:`submit`; its outcome is handed over
    by :meth:`poll` from ``now + compute_latency`` on. The host's measured compute time never
    enters the simulated time: a run is deterministic for a seed, with or without load.

    Parameters
    ----------
    learner : Learner
    compute_latency : float
        Simulated time (s, >= 0) from a request to its outcome, the ``T_M + T_C`` charged in
        eq. 10's ``T = N Ts + T_M + T_C``.
    """

    def __init__(self, learner: Learner, *, compute_latency: float) -> None:
        cl = compute_latency
        if (
            isinstance(cl, bool)
            or not isinstance(cl, int | float)
            or not (math.isfinite(cl) and cl >= 0)
        ):
            raise ConfigError(f"compute_latency must be a time >= 0 (s), got {cl!r}")
        self.learner = learner
        self.compute_latency = float(cl)
        self._pending: tuple[float, Outcome] | None = None

    @property
    def busy(self) -> bool:
        """Whether an outcome is still "computing"."""
        return self._pending is not None

    @property
    def gave_up(self) -> bool:
        """Never: nothing can die here."""
        return False

    def start(self) -> None:
        """Nothing to start."""

    def stop(self) -> None:
        """Drop a pending outcome."""
        self._pending = None

    def submit(
        self, request: InstanceRequest | RatingRequest, window: FloatArray, now: float
    ) -> None:
        """Run ``request`` on ``window`` now; its outcome is due ``compute_latency`` later."""
        if self._pending is not None:
            raise ConfigError("a learner request is still pending: poll() for its result first")
        self._pending = (now + self.compute_latency, self.learner.answer(request, window))

    def poll(self, now: float) -> Outcome | None:
        """Return the pending outcome once ``now`` reaches its due time, else None."""
        p = self._pending
        if p is None or now + 1e-9 < p[0]:
            return None
        self._pending = None
        return p[1]

    def watch(self, now: float) -> LearnerIncident | None:
        """Nothing can die here."""
        return None


# --------------------------------------------------------------------------------------------
# The worker process


def _worker_main(
    conn: multiprocessing.connection.Connection,
    heartbeat: Any,
    window_name: str,
    seed: int,
    config: LearnerConfig,
    fallback: DecoupledGains | None,
    state: dict[str, Any] | None,
    nice: bool,
) -> None:
    """Body of the learner process: answer requests on the shared window.

    Messages in: ``("request", request_id, InstanceRequest | RatingRequest)`` or ``("stop",)``.
    Messages out: ``("ready",)``, ``("result", request_id, outcome, state)`` or
    ``("error", request_id, text)``. The learner's loops beat ``heartbeat`` (a shared int64
    array) after every generation, and once when a request begins and ends; an idle worker does
    not beat. Before "ready" one instance on a made-up window, by a copy of the learner, loads
    (or compiles) every kernel, so that no request waits for a compilation without beating.
    """
    from evoctl.runtime.window import SharedWindow, decimate_rows

    if nice:
        from evoctl.runtime.realtime import make_background

        make_background()
    beat = np.frombuffer(heartbeat, dtype=np.int64)  # a view: writes land in shared memory
    if state is None:
        learner = Learner(config, rng=np.random.default_rng(seed), fallback=fallback,
                          heartbeat=beat)  # fmt: skip
    else:
        learner = Learner.from_state(state, heartbeat=beat)
    _warm_up(learner)
    # Spawned and forkserver children share the parent's resource tracker: untracking here
    # would drop the parent's registration of the block (the parent unlinks it).
    win = SharedWindow.attach(window_name)
    conn.send(("ready",))
    try:
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                return
            _, rid, request = msg
            try:
                cfg = learner.config
                snap = win.snapshot(cfg.window * cfg.decimation)
                res = learner.answer(request, decimate_rows(snap.data, cfg.decimation))
            except Exception as exc:  # reported to the parent; the worker goes on
                conn.send(("error", rid, f"{type(exc).__name__}: {exc}"))
                continue
            state_out = learner.get_state() if isinstance(res, InstanceResult) else None
            conn.send(("result", rid, res, state_out))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    except Exception:
        traceback.print_exc()
        raise
    finally:
        win.close()


def _identification_loop(c: LearnerConfig, rng: np.random.Generator) -> IdentificationLoop:
    """Build the learner's identification loop for the scaled config ``c``."""
    return IdentificationLoop(
        c.ts,
        rng=rng,
        structure=c.structure,
        population_size=c.ident_population,
        generations=c.ident_generations,
        immigrants=min(c.ident_immigrants, c.ident_population - 2),
    )


def _made_up_window(c: LearnerConfig) -> FloatArray:
    """Return a window (c.window, 7) of seeded noise (not degenerate data) to warm kernels on."""
    rng = np.random.default_rng(0)
    w = np.zeros((c.window, WINDOW_WIDTH))
    w[:, TIME] = np.arange(c.window) * c.ts
    w[:, VOLTAGES] = rng.normal(size=(c.window, 2))
    w[:, ANGLES] = np.cumsum(0.01 * rng.normal(size=(c.window, 2)), axis=0)
    return w


def _warm_up(learner: Learner) -> None:
    """Answer an instance (tuning included) and a rating with a copy of ``learner``.

    On a made-up window and the nominal model; the copy has its own generators and heartbeat,
    so that neither the learner's random streams nor the watcher see anything of it.
    """
    w = _made_up_window(learner.budget)
    spare = Learner.from_state(learner.get_state())
    nominal = from_params(get_params())
    spare.answer(InstanceRequest(nominal, FALLBACK_GAINS, True), w)
    spare.answer(RatingRequest(nominal), w)


def warm_up_identification(config: LearnerConfig) -> None:
    """Load (or compile) the kernels of a learner's identification and rating, not tuning's.

    What :meth:`Learner.instance` (without tuning) and :meth:`Learner.rate` run, on a made-up
    window, with a loop of its own: the first ``evoctl run`` calls this in a second process
    while it compiles the tuning loop, so that its learner finds these kernels cached. (A
    :class:`Learner` would compile the tuning loop on construction.)
    """
    c = config.scaled()
    w = _check_window(_made_up_window(c))
    nominal = from_params(get_params())
    ident = _identification_loop(c, np.random.default_rng(0))
    for _ in range(2):  # the second instance also injects immigrants around the best
        ident.step(voltages(w), angles(w), current=nominal, t0=float(times(w)[0]),
                   heartbeat=new_heartbeat())  # fmt: skip
    ident.rate(voltages(w), angles(w), nominal)


class _Inbox:
    """Messages from the worker, read without ever waiting for the rest of one.

    ``Connection.recv`` returns only a whole message: once a result larger than the socket's
    buffer has begun to arrive, it waits until the worker has written the rest, and a worker at
    the lowest priority on a busy CPU can take hundreds of milliseconds for that (measured:
    a 621 ms stall of a SCHED_FIFO loop at 100 Hz). Here the bytes available are read into a
    buffer (non-blocking) and only complete frames (``multiprocessing``'s 4-byte big-endian
    length, then the pickle) are unpickled.
    """

    _CHUNK = 1 << 20

    def __init__(self, conn: multiprocessing.connection.Connection) -> None:
        self._fd = conn.fileno()
        os.set_blocking(self._fd, False)
        self._buf = bytearray()
        self.messages: collections.deque[Any] = collections.deque()

    def pull(self) -> None:
        """Read what is available and queue the complete messages; EOFError once closed."""
        while True:
            try:
                chunk = os.read(self._fd, self._CHUNK)
            except BlockingIOError:
                break
            if not chunk:
                self._frames()
                raise EOFError("the learner process closed its pipe")
            self._buf += chunk
            if len(chunk) < self._CHUNK:
                break
        self._frames()

    def _frames(self) -> None:
        buf = self._buf
        while len(buf) >= 4:
            (n,) = struct.unpack("!i", buf[:4])
            start = 4
            if n == -1:  # a frame of 2 GiB or more: an 8-byte length follows
                if len(buf) < 12:
                    return
                (n,) = struct.unpack("!Q", buf[4:12])
                start = 12
            if len(buf) < start + n:
                return
            self.messages.append(pickle.loads(bytes(buf[start : start + n])))
            del buf[: start + n]


@dataclass(frozen=True)
class RestartPolicy:
    """When a learner worker counts as hung, and how it is restarted.

    Parameters
    ----------
    hang_timeout : float
        A worker with a request whose heartbeat has not moved for this long (s) is hung. The
        genetic loops beat after every generation however long an instance takes, so a large
        budget is not a hang; an idle worker does not beat and is never hung.
    backoff : float
        Wait (s) before the first restart; doubled for each further one, up to ``backoff_max``.
    backoff_max : float
        Longest wait before a restart (s).
    max_restarts : int
        Restarts allowed in a run; after that the learner is given up and the run goes on with
        the last good gains.
    """

    hang_timeout: float = 2.0
    backoff: float = 0.5
    backoff_max: float = 8.0
    max_restarts: int = 5

    def __post_init__(self) -> None:
        for name in ("hang_timeout", "backoff", "backoff_max"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v >= 0)
            ):
                raise ConfigError(f"RestartPolicy.{name} must be a time >= 0 (s), got {v!r}")
        if self.hang_timeout <= 0:
            raise ConfigError(f"hang_timeout must be a time > 0 (s), got {self.hang_timeout!r}")
        _positive_int(self.max_restarts, "max_restarts", 0)

    def delay(self, restart: int) -> float:
        """Wait (s) before restart number ``restart`` (1 for the first)."""
        return min(self.backoff * 2.0 ** max(restart - 1, 0), self.backoff_max)


class LearnerProcess:
    """The real-time backend: a :class:`Learner` in a separate process, watched and restarted.

    Parameters
    ----------
    config : LearnerConfig
    window_name : str
        Name of the loop's :class:`~evoctl.runtime.window.SharedWindow`.
    seed : int
        Seed of the learner's generator (the first worker; restarts continue from the state).
    hang_timeout : float
        Shorthand for ``policy.hang_timeout`` (s) when no ``policy`` is given.
    fallback : DecoupledGains or None
        Known-good gains of the tuning loop.
    start_method : {"spawn", "forkserver"}
        Multiprocessing start method (never ``fork``: the parent may run threads).
    start_timeout : float
        Longest wall time (s) :meth:`start` waits for the worker to report ready, and a
        restarted worker may take before it counts as hung.
    policy : RestartPolicy, optional
        Hang detection, backoff and restart limit.
    background : bool
        Whether the worker lowers itself to the background class
        (:func:`evoctl.runtime.realtime.make_background`: SCHED_IDLE, the other CPUs).

    Notes
    -----
    A restarted worker continues from the state sent with the last result; a request in flight
    when the worker died is sent again. :meth:`watch` (or :meth:`check`) only notices a dead or
    hung worker; the kill, the backoff and the new worker's start run on a thread of their own.
    """

    def __init__(
        self,
        config: LearnerConfig,
        *,
        window_name: str,
        seed: int,
        hang_timeout: float = 2.0,
        fallback: DecoupledGains | None = FALLBACK_GAINS,
        start_method: str = "spawn",
        start_timeout: float = 60.0,
        policy: RestartPolicy | None = None,
        background: bool = False,
    ) -> None:
        if not isinstance(config, LearnerConfig):
            raise ConfigError(f"config must be a LearnerConfig, got {config!r}")
        if start_method not in ("spawn", "forkserver"):
            raise ConfigError(f"start_method must be 'spawn' or 'forkserver', got {start_method!r}")
        self._policy = policy if policy is not None else RestartPolicy(hang_timeout=hang_timeout)
        self._config = config
        self._window_name = str(window_name)
        self._seed = int(seed)
        self._fallback = fallback
        self._background = bool(background)
        self._ctx: Any = multiprocessing.get_context(start_method)
        self._start_timeout = float(start_timeout)
        # Shared memory that every worker (the restarted ones too) beats, the parent reads.
        self._heartbeat = self._ctx.RawArray("q", 1)
        self._proc: Any = None
        self._conn: multiprocessing.connection.Connection | None = None
        self._inbox: _Inbox | None = None
        self._state: dict[str, Any] | None = None
        self._pending: tuple[Any, ...] | None = None
        self._next_id = 1
        self._last_beat = -1
        self._ready = False
        self._launched_at = 0.0
        self._last_beat_time: float | None = None
        self._restarts = 0
        self._restarter: Any = None  # the thread doing a restart, while it runs
        self._gave_up = False
        self._started = False
        self._restart_t0: float | None = None
        self.restart_times: list[float] = []
        """Wall time (s) from the decision to restart to the new worker's "ready", per restart."""
        self.last_error: str | None = None
        """Text of the last error the worker reported for a request (the request is dropped)."""

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker and wait (at most ``start_timeout`` s) until it is ready."""
        if self._started:
            raise ConfigError("the learner process is already started")
        self._started = True
        self._launch()
        deadline = time.monotonic() + self._start_timeout
        conn, proc = self._conn, self._proc
        assert conn is not None
        # Bounded wait for "ready": the worker imports numpy and loads the compiled kernels.
        while not self._ready:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._terminate()
                raise ConfigError(
                    f"the learner process did not start within {self._start_timeout} s"
                )
            try:
                if conn.poll(min(remaining, 0.1)):
                    self._take_ready()
            except (EOFError, OSError):
                self._terminate()
                raise ConfigError("the learner process died while starting") from None
            if not self._ready and not proc.is_alive():
                self._terminate()
                raise ConfigError("the learner process died while starting")

    def _launch(self) -> None:
        """Start a worker; :meth:`_take_ready` later sees its "ready"."""
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main,
            args=(
                child,
                self._heartbeat,
                self._window_name,
                self._seed,
                self._config,
                self._fallback,
                self._state,
                self._background,
            ),
            name="evoctl-learner",
            daemon=True,
        )
        proc.start()
        child.close()  # so that the worker's death reads as EOF here
        self._last_beat_time = None
        self._ready = False
        self._launched_at = time.monotonic()
        self._inbox = _Inbox(parent)
        self._proc = proc
        self._conn = parent

    def _restart(self, delay: float) -> None:
        """Body of the restart thread: kill the old worker, back off, start a new one."""
        t0 = time.monotonic()
        try:
            self._terminate()
            time.sleep(delay)
            if self._started:
                self._launch()
                self._restart_t0 = t0
        finally:  # whatever happened, watch() may look again (and restart again)
            self._restarter = None

    def _take_ready(self) -> bool:
        """Consume a restarted worker's "ready" without waiting; True once it is ready."""
        if self._ready:
            return True
        inbox = self._inbox
        if self._restarter is not None or inbox is None:
            return False
        try:
            inbox.pull()
        except (EOFError, OSError):
            pass  # died while starting: watch() sees it
        while inbox.messages:
            if inbox.messages.popleft()[0] != "ready":
                continue
            self._ready = True
            t0 = self._restart_t0
            if t0 is not None:
                self.restart_times.append(time.monotonic() - t0)
                self._restart_t0 = None
            if self._pending is not None:
                self._send(self._pending)  # the request that was in flight
            return True
        return False

    def _send(self, msg: tuple[Any, ...]) -> bool:
        try:
            assert self._conn is not None
            self._conn.send(msg)
        except (OSError, ValueError, AssertionError):
            return False  # the worker is gone: watch() restarts it and sends again
        return True

    def _terminate(self) -> None:
        proc, conn = self._proc, self._conn
        self._proc = None
        self._conn = None
        self._inbox = None
        self._ready = False
        if proc is not None:
            if proc.is_alive():
                proc.kill()
            proc.join(timeout=5.0)
            if proc.exitcode is not None:  # else (a very loaded host) it is reaped later
                proc.close()
        if conn is not None:
            conn.close()

    def stop(self) -> None:
        """Ask the worker to stop, then make sure it did (SIGKILL after 2 s). Idempotent."""
        self._started = False
        restarter = self._restarter
        if restarter is not None:
            restarter.join(timeout=10.0)
        proc = self._proc
        if proc is None:
            return
        self._send(("stop",))
        proc.join(timeout=2.0)
        self._terminate()

    def kill(self) -> None:
        """SIGKILL the worker (for tests of the restart); :meth:`watch` then restarts it."""
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5.0)

    # -- requests ------------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """Whether a request awaits its result."""
        return self._pending is not None

    @property
    def restarts(self) -> int:
        """Times the worker was restarted."""
        return self._restarts

    @property
    def gave_up(self) -> bool:
        """Whether the restart limit was reached (no worker runs any more)."""
        return self._gave_up

    @property
    def restarting(self) -> bool:
        """Whether a restart is under way."""
        return self._restarter is not None

    @property
    def pid(self) -> int | None:
        """Process id of the worker (None when not running)."""
        proc = self._proc
        return None if proc is None else proc.pid

    @property
    def state(self) -> dict[str, Any] | None:
        """The last learner state the worker sent (None before the first result)."""
        return self._state

    def submit(
        self, request: InstanceRequest | RatingRequest, window: FloatArray, now: float
    ) -> None:
        """Send ``request``; the worker computes on the shared window as it is when it starts.

        ``window`` (the caller's view) is not sent; the outcome carries the worker's own.

        Raises
        ------
        ConfigError
            If the process is not started or a request is still pending.
        """
        if not self._started:
            raise ConfigError("the learner process is not started")
        if self._pending is not None:
            raise ConfigError("a learner request is still pending: poll() for its result first")
        if isinstance(request, InstanceRequest):
            request = replace(request, model=check_model(request.model), tune=bool(request.tune))
        msg = ("request", self._next_id, request)
        self._next_id += 1
        self._pending = msg
        if self._take_ready():
            self._send(msg)

    def request(
        self,
        *,
        model: LinearModel,
        live_gains: DecoupledGains | None,
        tune: bool,
        choice: ModelChoice | None = None,
    ) -> None:
        """Ask for one instance (:meth:`submit` of an :class:`InstanceRequest`)."""
        req = InstanceRequest(model, live_gains, tune, choice)
        self.submit(req, np.zeros((0, WINDOW_WIDTH)), 0.0)

    def poll(self, now: float = 0.0) -> Any:
        """Return the outcome of the pending request if it has arrived, else None.

        Never waits, neither for the worker to compute nor for the rest of a message being
        written (:class:`_Inbox`). A request the worker failed on is dropped and its text kept in
        :attr:`last_error`.
        """
        inbox = self._inbox
        if inbox is None or self._pending is None or not self._take_ready():
            return None
        try:
            inbox.pull()
        except (EOFError, OSError):
            pass  # the worker died: watch() restarts it; complete messages still count
        while inbox.messages:
            msg = inbox.messages.popleft()
            if msg[0] not in ("result", "error") or msg[1] != self._pending[1]:
                continue  # a stale answer (e.g. "ready") or one for an older request
            self._pending = None
            if msg[0] == "error":
                self.last_error = str(msg[2])
                return None
            if msg[3] is not None:
                self._state = msg[3]
            return msg[2]
        return None

    def watch(self, now: float) -> LearnerIncident | None:
        """Watch the worker; restart it (on a thread) if it crashed or hung.

        Parameters
        ----------
        now : float
            Current time (s) on any monotonic clock, the same for every call.

        Returns
        -------
        LearnerIncident or None
            ``learner_restarted`` when a restart was started, ``learner_given_up`` when the
            limit was reached (once), else None.
        """
        cause = self._diagnose(now)
        if cause is None:
            return None
        if self._restarts >= self._policy.max_restarts:
            self._gave_up = True
            self._pending = None
            self._started = False
            threading.Thread(
                target=self._terminate, name="evoctl-learner-stop", daemon=True
            ).start()
            return LearnerIncident(
                "learner_given_up",
                f"learner {cause} after {self._restarts} restarts (limit "
                f"{self._policy.max_restarts}); the run goes on with the last good gains",
                {"cause": cause, "restarts": self._restarts},
            )
        self._restarts += 1
        delay = self._policy.delay(self._restarts)
        self._ready = False
        th = threading.Thread(
            target=self._restart, args=(delay,), name="evoctl-learner-restart", daemon=True
        )
        self._restarter = th
        th.start()
        return LearnerIncident(
            "learner_restarted",
            f"learner {cause}; restart {self._restarts} of at most "
            f"{self._policy.max_restarts} after {delay:.1f} s",
            {"cause": cause, "restart": self._restarts, "backoff_s": delay},
        )

    def _diagnose(self, now: float) -> str | None:
        """``"crashed"``, ``"hung"`` or None (healthy, starting, or being restarted)."""
        proc = self._proc
        if not self._started or self._restarter is not None or proc is None:
            return None
        if not proc.is_alive():
            return "crashed"
        if not self._take_ready():  # still starting: it does not beat yet
            if time.monotonic() - self._launched_at > self._start_timeout:
                return "hung"
            return None
        if self._pending is None:  # idle: a worker waiting for a request does not beat
            self._last_beat_time = None
            return None
        beat = int(self._heartbeat[0])
        if beat != self._last_beat or self._last_beat_time is None:
            self._last_beat = beat
            self._last_beat_time = now
        elif now - self._last_beat_time > self._policy.hang_timeout:
            return "hung"
        return None

    def check(self, now: float) -> str | None:
        """:meth:`watch`, answering only the cause (``"crashed"``/``"hung"``) of a restart."""
        incident = self.watch(now)
        return None if incident is None else str(incident.details["cause"])

    def __enter__(self) -> LearnerProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
