"""The learning layer: the two genetic loops of the paper on the sliding data window.

:class:`Learner` runs, in process, one *optimisation instance* at a time (paper section 3.4): the
identification loop (:class:`evoctl.ident.IdentificationLoop`, eq. 5, seeded with the model in
use) on the last N samples, then, when asked, the control-tuning loop
(:class:`evoctl.control.TuningLoop`, eq. 9, seeded with the live gains and the fallback) on the
model the supervisor keeps after seeing the identification (:func:`tune_model_for`, the same
rule as :meth:`evoctl.runtime.supervisor.Supervisor.on_identification`). It is deterministic
for a seed, and its state (both populations, both random streams) survives :meth:`get_state` /
:meth:`Learner.from_state`, so that a restarted worker continues where the last one stopped.

:class:`LearnerProcess` runs a :class:`Learner` in a separate process (the GA never runs in the
control loop's process, DESIGN.md "Layers and processes"): the worker reads the loop's
:class:`~evoctl.runtime.window.SharedWindow` by name, answers requests over a pipe, and beats a
shared heartbeat counter. The parent (:meth:`LearnerProcess.check`) restarts a crashed or hung
worker from the last state it sent (reliability.md G11).

Window rows are :data:`evoctl.runtime.window.WINDOW_COLUMNS`:
``t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref`` (s, V, V, rad, rad, rad, rad).

References
----------
Tan, Cheong and Peng, sections 3.1-3.4, eq. 10 and Table 1; Lennon and Passino (guarantee
policy: the running model and gains are injected into every instance); reliability.md G11
(optimizer crash or hang: heartbeat, restart, last good gains stay live).
"""

from __future__ import annotations

import copy
import math
import multiprocessing
import multiprocessing.connection
import time
import traceback
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from evoctl.control.closed_loop import REFERENCE_SCENARIO
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.control.tune import FALLBACK_GAINS, TuneResult, TuningLoop
from evoctl.errors import ConfigError
from evoctl.ga.result import History
from evoctl.ident.identify import IdentificationLoop, IdentStep
from evoctl.models.linear import LinearModel, check_model
from evoctl.runtime.supervisor import DEFAULT_REPLACE_IMPROVEMENT, tune_model_for

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "HEARTBEAT_INTERVAL_S",
    "InstanceResult",
    "Learner",
    "LearnerConfig",
    "LearnerProcess",
    "tune_model_for",
]

_NCOL = 7
_STATE_FORMAT = "evoctl-learner/1"

HEARTBEAT_INTERVAL_S = 0.05
"""Longest wait of the idle worker between two heartbeats (s)."""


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
    """

    t: float
    window: tuple[float, float]
    ident: IdentStep
    tune: TuneResult | None
    ident_history: History | None
    tune_history: History | None
    tuned_model: LinearModel | None = None
    n_samples: int = 0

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


def _check_window(window: npt.ArrayLike, minimum: int = 20) -> FloatArray:
    w = np.asarray(window, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != _NCOL:
        raise ConfigError(
            f"window must have shape (N, 7) (t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref), "
            f"got {w.shape}"
        )
    if w.shape[0] < minimum:
        raise ConfigError(f"window has {w.shape[0]} samples; at least {minimum} are needed")
    if not np.all(np.isfinite(w[:, :5])):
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
    """

    def __init__(
        self,
        config: LearnerConfig,
        *,
        rng: np.random.Generator,
        fallback: DecoupledGains | None = FALLBACK_GAINS,
    ) -> None:
        if not isinstance(config, LearnerConfig):
            raise ConfigError(f"config must be a LearnerConfig, got {config!r}")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {rng!r}")
        ident_rng, tune_rng = rng.spawn(2)
        self._setup(config, fallback, tune_rng)
        c = self._scaled
        self._ident = IdentificationLoop(
            c.ts,
            rng=ident_rng,
            structure=c.structure,
            population_size=c.ident_population,
            generations=c.ident_generations,
            immigrants=min(c.ident_immigrants, c.ident_population - 2),
        )

    def _setup(
        self, config: LearnerConfig, fallback: DecoupledGains | None, tune_rng: np.random.Generator
    ) -> None:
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

    def identify(self, window: npt.ArrayLike, *, model: LinearModel | None) -> IdentStep:
        """Run one identification instance on ``window`` (N, 7), seeded with ``model``."""
        return self._identify(_check_window(window), model)[0]

    def _identify(
        self, w: FloatArray, model: LinearModel | None
    ) -> tuple[IdentStep, History | None]:
        current = None if model is None else check_model(model)
        ga = self._ident.ga
        h0 = len(ga.history.best)
        step = self._ident.step(w[:, 1:3], w[:, 3:5], current=current, t0=float(w[0, 0]))
        h = ga.history
        # The engine's history spans every instance; keep this one's generations.
        hist = History(h.best[h0:].copy(), h.mean[h0:].copy())
        self._instances += 1
        return step, hist

    def tune(
        self,
        model: LinearModel,
        *,
        live_gains: DecoupledGains | None,
        trim: tuple[float, float] | None,
    ) -> TuneResult:
        """Run one tuning instance on ``model`` (live gains injected; ``trim`` in V)."""
        return self._tuner.run(check_model(model), live=live_gains, trim=trim)

    def instance(
        self,
        window: npt.ArrayLike,
        *,
        model: LinearModel,
        live_gains: DecoupledGains | None,
        tune: bool,
        replace_improvement: float = DEFAULT_REPLACE_IMPROVEMENT,
        anchor: LinearModel | None = None,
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
        replace_improvement : float
            The supervisor's replacement margin (nat): the gains are tuned on the evolved model
            when it beats ``model`` by this much on the window (it is then the supervisor's new
            model), else on ``model`` (:func:`tune_model_for`).
        anchor : LinearModel, optional
            The supervisor's anchor model, from which the replacement's step limit counts.

        Returns
        -------
        InstanceResult
        """
        w = _check_window(window)
        model = check_model(model)
        step, ident_hist = self._identify(w, model)
        tune_res = None
        tuned_model = None
        if tune:
            tuned_model = tune_model_for(step, model, replace_improvement, anchor)
            trim = (float(np.mean(w[:, 1])), float(np.mean(w[:, 2])))
            tune_res = self.tune(tuned_model, live_gains=live_gains, trim=trim)
        return InstanceResult(
            t=float(w[-1, 0]),
            window=(float(w[0, 0]), float(w[-1, 0])),
            ident=step,
            tune=tune_res,
            ident_history=ident_hist,
            tune_history=None if tune_res is None else tune_res.history,
            tuned_model=tuned_model,
            n_samples=int(w.shape[0]),
        )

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
    def from_state(cls, state: dict[str, Any]) -> Learner:
        """Rebuild a learner from :meth:`get_state`; it continues exactly as the original would."""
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
            self._setup(config, fallback, np.random.Generator(bit_generator))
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
) -> None:
    """Body of the learner process: answer instance requests on the shared window.

    Messages in: ``("instance", request_id, model, live_gains, tune, replace_improvement,
    anchor)`` or
    ``("stop",)``. Messages out: ``("result", request_id, InstanceResult, state)`` or
    ``("error", request_id, text)``. The heartbeat counter is bumped at least every
    :data:`HEARTBEAT_INTERVAL_S` while idle and between the two loops of an instance.
    """
    from evoctl.runtime.window import SharedWindow, decimate_rows

    def beat() -> None:
        # One writer (this process), no lock: a lock held by a killed worker would block the
        # parent's reads; a uint64 store is not torn on the hosts we run on.
        heartbeat.value += 1

    beat()
    if state is None:
        learner = Learner(config, rng=np.random.default_rng(seed), fallback=fallback)
    else:
        learner = Learner.from_state(state)
    # Spawned and forkserver children share the parent's resource tracker: untracking here
    # would drop the parent's registration of the block (the parent unlinks it).
    win = SharedWindow.attach(window_name)
    conn.send(("ready",))
    try:
        while True:
            beat()
            if not conn.poll(HEARTBEAT_INTERVAL_S):
                continue
            msg = conn.recv()
            if msg[0] == "stop":
                return
            _, rid, model, live, tune, improvement, anchor = msg
            beat()
            try:
                cfg = learner.config
                snap = win.snapshot(cfg.window * cfg.decimation)
                res = learner.instance(
                    decimate_rows(snap.data, cfg.decimation),
                    model=model,
                    live_gains=live,
                    tune=tune,
                    replace_improvement=improvement,
                    anchor=anchor,
                )
            except Exception as exc:  # reported to the parent; the worker goes on
                conn.send(("error", rid, f"{type(exc).__name__}: {exc}"))
                continue
            beat()
            conn.send(("result", rid, res, learner.get_state()))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    except Exception:
        traceback.print_exc()
        raise
    finally:
        win.close()


class LearnerProcess:
    """A :class:`Learner` in a separate process, watched and restarted by its parent.

    Parameters
    ----------
    config : LearnerConfig
    window_name : str
        Name of the loop's :class:`~evoctl.runtime.window.SharedWindow`.
    seed : int
        Seed of the learner's generator (the first worker; restarts continue from the state).
    hang_timeout : float
        A worker whose heartbeat has not moved for this long (in the units of ``now`` given to
        :meth:`check`, seconds) is declared hung and restarted.
    fallback : DecoupledGains or None
        Known-good gains of the tuning loop.
    start_method : {"spawn", "forkserver"}
        Multiprocessing start method (never ``fork``: the parent may run threads).
    start_timeout : float
        Longest wall time (s) :meth:`start` waits for the worker to report ready.

    Notes
    -----
    A worker is declared hung when its heartbeat counter has not changed over ``hang_timeout``
    in :meth:`check` calls; the counter moves at least every 50 ms while idle and between the
    two loops, so one loop longer than ``hang_timeout`` (far beyond the Table 1 budget, which
    takes milliseconds) would be taken for a hang. A restarted worker continues from the state
    sent with the last result; a request in flight when the worker died is sent again.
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
    ) -> None:
        if not isinstance(config, LearnerConfig):
            raise ConfigError(f"config must be a LearnerConfig, got {config!r}")
        if start_method not in ("spawn", "forkserver"):
            raise ConfigError(f"start_method must be 'spawn' or 'forkserver', got {start_method!r}")
        ht = hang_timeout
        if isinstance(ht, bool) or not isinstance(ht, int | float) or not ht > 0:
            raise ConfigError(f"hang_timeout must be a time > 0 (s), got {hang_timeout!r}")
        self._config = config
        self._window_name = str(window_name)
        self._seed = int(seed)
        self._hang_timeout = float(ht)
        self._fallback = fallback
        self._ctx: Any = multiprocessing.get_context(start_method)
        self._start_timeout = float(start_timeout)
        self._heartbeat = self._ctx.Value("Q", 0, lock=False)
        self._proc: Any = None
        self._conn: multiprocessing.connection.Connection | None = None
        self._state: dict[str, Any] | None = None
        self._pending: tuple[Any, ...] | None = None
        self._next_id = 1
        self._last_beat = -1
        self._ready = False
        self._launched_at = 0.0
        self._last_beat_time: float | None = None
        self._restarts = 0
        self.last_error: str | None = None
        """Text of the last error the worker reported for a request (the request is dropped)."""

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker and wait (at most ``start_timeout`` s) until it is ready."""
        if self._proc is not None:
            raise ConfigError("the learner process is already started")
        self._launch(wait=True)

    def _launch(self, *, wait: bool) -> None:
        """Start a worker; with ``wait``, block until it is ready (else :meth:`_take_ready`)."""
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
            ),
            name="evoctl-learner",
            daemon=True,
        )
        proc.start()
        child.close()  # so that the worker's death reads as EOF here
        self._proc = proc
        self._conn = parent
        self._last_beat_time = None
        self._ready = False
        self._launched_at = time.monotonic()
        if not wait:  # a restart from check(): the caller's loop must not stall meanwhile
            return
        # Bounded wait for "ready": the worker imports numpy and loads the compiled kernels.
        deadline = time.monotonic() + self._start_timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._terminate()
                raise ConfigError(
                    f"the learner process did not start within {self._start_timeout} s"
                )
            try:
                if parent.poll(min(remaining, 0.1)):
                    msg = parent.recv()
                    if msg[0] == "ready":
                        break
            except (EOFError, OSError):
                self._terminate()
                raise ConfigError("the learner process died while starting") from None
            if not proc.is_alive():
                self._terminate()
                raise ConfigError("the learner process died while starting")
        self._ready = True
        if self._pending is not None:
            self._send(self._pending)

    def _take_ready(self) -> bool:
        """Consume a restarted worker's "ready" without waiting; True once it is ready."""
        if self._ready:
            return True
        conn = self._conn
        try:
            while conn is not None and conn.poll(0):
                if conn.recv()[0] == "ready":
                    self._ready = True
                    if self._pending is not None:
                        self._send(self._pending)  # the request that was in flight
                    return True
        except (EOFError, OSError):
            pass  # died while starting: check() sees it
        return False

    def _send(self, msg: tuple[Any, ...]) -> bool:
        try:
            assert self._conn is not None
            self._conn.send(msg)
        except (OSError, ValueError):
            return False  # the worker is gone: check() restarts it and sends again
        return True

    def _terminate(self) -> None:
        proc = self._proc
        if proc is not None:
            if proc.is_alive():
                proc.kill()
            proc.join(timeout=5.0)
            proc.close()
        if self._conn is not None:
            self._conn.close()
        self._proc = None
        self._conn = None

    def stop(self) -> None:
        """Ask the worker to stop, then make sure it did (SIGKILL after 2 s)."""
        proc = self._proc
        if proc is None:
            return
        self._send(("stop",))
        proc.join(timeout=2.0)
        self._terminate()

    def kill(self) -> None:
        """SIGKILL the worker (for tests of the restart); :meth:`check` then restarts it."""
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
    def pid(self) -> int | None:
        """Process id of the worker (None when not running)."""
        return None if self._proc is None else self._proc.pid

    @property
    def state(self) -> dict[str, Any] | None:
        """The last learner state the worker sent (None before the first result)."""
        return self._state

    def request(
        self,
        *,
        model: LinearModel,
        live_gains: DecoupledGains | None,
        tune: bool,
        replace_improvement: float = DEFAULT_REPLACE_IMPROVEMENT,
        anchor: LinearModel | None = None,
    ) -> None:
        """Ask for one instance on the window as it is when the worker takes the request.

        Raises
        ------
        ConfigError
            If the process is not started or a request is still pending.
        """
        if self._proc is None:
            raise ConfigError("the learner process is not started")
        if self._pending is not None:
            raise ConfigError("a learner request is still pending: poll() for its result first")
        msg = (
            "instance",
            self._next_id,
            check_model(model),
            live_gains,
            bool(tune),
            float(replace_improvement),
            None if anchor is None else check_model(anchor),
        )
        self._next_id += 1
        self._pending = msg
        if self._take_ready():
            self._send(msg)

    def poll(self) -> InstanceResult | None:
        """Return the result of the pending request if it has arrived, else None.

        Never waits for the worker to compute (at most for the rest of a message being
        written). A request the worker failed on is dropped and its text kept in
        :attr:`last_error`.
        """
        conn = self._conn
        if conn is None or self._pending is None or not self._take_ready():
            return None
        try:
            while conn.poll(0):
                msg = conn.recv()
                if msg[0] not in ("result", "error") or msg[1] != self._pending[1]:
                    continue  # a stale answer (e.g. "ready") or one for an older request
                self._pending = None
                if msg[0] == "error":
                    self.last_error = str(msg[2])
                    return None
                self._state = msg[3]
                result: InstanceResult = msg[2]
                return result
        except (EOFError, OSError):
            return None  # the worker died mid-message: check() restarts it
        return None

    def check(self, now: float) -> str | None:
        """Watch the worker; restart it if it crashed or hung.

        Parameters
        ----------
        now : float
            Current time (s) on any monotonic clock, the same for every call.

        Returns
        -------
        str or None
            ``"crashed"`` (process dead) or ``"hung"`` (no heartbeat for ``hang_timeout``) when
            it had to restart the worker, else None.
        """
        if self._proc is None:
            return None
        cause = None
        if not self._proc.is_alive():
            cause = "crashed"
        elif not self._take_ready():  # still starting: it does not beat yet
            if time.monotonic() - self._launched_at > self._start_timeout:
                cause = "hung"
        else:
            beat = int(self._heartbeat.value)
            if beat != self._last_beat or self._last_beat_time is None:
                self._last_beat = beat
                self._last_beat_time = now
            elif now - self._last_beat_time > self._hang_timeout:
                cause = "hung"
        if cause is None:
            return None
        self._terminate()
        self._restarts += 1
        self._launch(wait=False)
        return cause

    def __enter__(self) -> LearnerProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
