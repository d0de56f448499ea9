"""Operator commands: validate them, apply them at a sample boundary, tell the console.

An operator (the console's page, :mod:`evoctl.client`) sends commands; the run takes them from
a non-blocking channel once per sample (:meth:`ConsoleLink.poll`), checks each against the
plant's limits and the run's state (:func:`validate`), applies the accepted ones before the next
sample, records every command in ``events.jsonl`` (kind ``operator``, ``details.source =
"operator"``) and answers each with ``ok`` or the reason of its refusal.

Commands (JSON objects, angles in degrees at this interface):

=========================================  ====================================================
``{"action": "setpoint", "pitch_deg": p,   Set points per axis (either may be left out); they
"yaw_deg": y}``                            hold until the operator sets another.
``{"action": "excitation", "on": b,        Identification excitation on/off and its amplitude
"scale": s}``                              as a factor of the scenario's (0..3).
``halt`` / ``resume`` / ``retune``         The genetic loops, through the supervisor.
``fallback`` / ``pid``                     Hand over to the LQR+I fallback, held until ``pid``.
``estop`` / ``arm``                        Emergency stop: 0 V on both motors, the supervisor
                                           suspended, latched until ``arm``.
``{"action": "budget", "scale": s}`` or    The genetic budget: generations per instance of the
``{"action": "budget",                     identification and the tuning loop, as a factor of
"ident_generations": n,                    the run's (0.1..10) or as counts (1..10 times the
"tune_generations": m}``                   run's); from the next instance on (:class:`Budget`).
=========================================  ====================================================

The run side also publishes what the console shows: every sample row, every event, and a
status message a few times per second (:meth:`ConsoleLink.status`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from evoctl.control.gainsfile import gains_to_dict
from evoctl.control.pid import DecoupledGains
from evoctl.errors import ConfigError
from evoctl.runtime.supervisor import PITCH_STOP_DEG, Decision, Supervisor
from evoctl.schema import COL_PITCH_REF, COL_T, COL_YAW_REF

__all__ = [
    "ACTIONS",
    "Budget",
    "ConsoleLink",
    "OperatorLimits",
    "RunHandles",
    "validate",
]

FloatArray = NDArray[np.float64]

ACTIONS = (
    "setpoint",
    "excitation",
    "halt",
    "resume",
    "retune",
    "fallback",
    "pid",
    "estop",
    "arm",
    "budget",
)
"""Every operator action."""


@dataclass(frozen=True)
class OperatorLimits:
    """What an operator may ask for (degrees, seconds).

    Parameters
    ----------
    stop_margin_deg : float
        A pitch set point must stay this far inside the mechanical stops (+-40.5 deg): the
        supervisor's own stop margin, so a set point never asks for a pitch that engages the
        fallback.
    yaw_max_deg : float
        Largest yaw set point magnitude.
    pitch_step_deg, yaw_step_deg : float
        Largest change of a set point in one command (rate limit on the reference).
    setpoint_interval_s : float
        Least run time between two set-point commands.
    excitation_max_scale : float
        Largest excitation amplitude factor.
    budget_min_scale, budget_max_scale : float
        Range of the genetic budget as a factor of the run's own (its generations per
        instance); a count of generations may go down to 1 and up to the largest factor.
    """

    stop_margin_deg: float = 2.5
    yaw_max_deg: float = 180.0
    pitch_step_deg: float = 20.0
    yaw_step_deg: float = 90.0
    setpoint_interval_s: float = 0.5
    excitation_max_scale: float = 3.0
    budget_min_scale: float = 0.1
    budget_max_scale: float = 10.0

    @property
    def pitch_max_deg(self) -> float:
        """Largest pitch set point magnitude (deg), exclusive."""
        return PITCH_STOP_DEG - self.stop_margin_deg


@dataclass
class Budget:
    """The genetic loops' budget: generations per instance, the run's and the operator's.

    The run makes one from its learner config and puts :attr:`generations` into every
    :class:`~evoctl.runtime.learner.InstanceRequest`; an operator ``budget`` command changes it
    between two samples, so it holds from the next instance on. Population sizes stay: the
    populations carry over from one instance to the next.

    Parameters
    ----------
    base_ident, base_tune : int
        The run's generations per instance (Table 1 times ``--budget``), >= 1.
    ident, tune : int, optional
        Generations of the next instance; the run's by default.
    scale : float or None
        The factor of the run's the operator asked for; None when they gave counts.
    """

    base_ident: int
    base_tune: int
    ident: int = 0
    tune: int = 0
    scale: float | None = 1.0

    def __post_init__(self) -> None:
        self.ident = self.ident or self.base_ident
        self.tune = self.tune or self.base_tune

    @property
    def generations(self) -> tuple[int, int]:
        """(identification, tuning) generations of the next instance."""
        return (self.ident, self.tune)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for the status and the events."""
        return {
            "ident_generations": self.ident,
            "tune_generations": self.tune,
            "base_ident_generations": self.base_ident,
            "base_tune_generations": self.base_tune,
            "scale": self.scale,
        }


@dataclass
class _State:
    """What the validation looks at."""

    t: float
    pitch_ref: float
    yaw_ref: float
    evolving: bool
    fallback: bool
    estop: bool
    has_excitation: bool
    last_setpoint_t: float | None
    retune_pending: bool
    budget: Budget | None = None
    learner_gave_up: bool = False


def _number(cmd: dict[str, Any], key: str) -> float | None:
    if key not in cmd or cmd[key] is None:
        return None
    v = cmd[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{key} must be a finite number, got {v!r}")
    return float(v)


def _count(cmd: dict[str, Any], key: str) -> int | None:
    if key not in cmd or cmd[key] is None:
        return None
    v = cmd[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{key} must be a whole number of generations, got {v!r}")
    return int(v)


def _validate_budget(cmd: dict[str, Any], state: _State, limits: OperatorLimits) -> dict[str, Any]:
    b = state.budget
    if b is None:
        raise ConfigError("this run has no genetic budget to change")
    if state.learner_gave_up:
        raise ConfigError("the learner has given up: no instance will run")
    scale = _number(cmd, "scale")
    counts = {"ident": _count(cmd, "ident_generations"), "tune": _count(cmd, "tune_generations")}
    given = [k for k, v in counts.items() if v is not None]
    if scale is None and not given:
        raise ConfigError("budget needs scale or ident_generations/tune_generations")
    if scale is not None and given:
        raise ConfigError("budget takes scale or generation counts, not both")
    lo, hi = limits.budget_min_scale, limits.budget_max_scale
    base = {"ident": b.base_ident, "tune": b.base_tune}
    if scale is not None:
        if not lo <= scale <= hi:
            raise ConfigError(f"budget scale {scale:g} outside [{lo:g}, {hi:g}] of the run's")
        new = {k: max(1, round(n * scale)) for k, n in base.items()}
    else:
        new = {"ident": b.ident, "tune": b.tune}
        for k in given:
            n = counts[k]
            top = max(1, math.floor(base[k] * hi))
            assert n is not None
            if not 1 <= n <= top:
                raise ConfigError(
                    f"{k}_generations {n} outside [1, {top}] ({hi:g} times the run's {base[k]})"
                )
            new[k] = n
    if (new["ident"], new["tune"]) == b.generations:
        raise ConfigError(
            f"the budget is already {b.ident} identification and {b.tune} tuning generations"
        )
    return {"action": "budget", "ident": new["ident"], "tune": new["tune"], "scale": scale}


def validate(cmd: dict[str, Any], state: _State, limits: OperatorLimits) -> dict[str, Any]:
    """Check one command against the limits and the run's state.

    Parameters
    ----------
    cmd : dict
        The command (module docstring).
    state : _State
        The run now.
    limits : OperatorLimits

    Returns
    -------
    dict
        The normalised command (``setpoint``: both axes in rad, the missing one unchanged).

    Raises
    ------
    ConfigError
        With the reason of the refusal.
    """
    action = cmd.get("action")
    if action not in ACTIONS:
        raise ConfigError(f"unknown action {action!r}; one of {', '.join(ACTIONS)}")
    if state.estop and action != "arm":
        raise ConfigError("emergency stop latched: arm first")
    if action == "arm":
        if not state.estop:
            raise ConfigError("not stopped: nothing to arm")
        return {"action": "arm"}
    if action == "setpoint":
        p = _number(cmd, "pitch_deg")
        y = _number(cmd, "yaw_deg")
        if p is None and y is None:
            raise ConfigError("setpoint needs pitch_deg or yaw_deg")
        out = {"action": "setpoint", "pitch": state.pitch_ref, "yaw": state.yaw_ref}
        if p is not None:
            if not abs(p) < limits.pitch_max_deg:
                raise ConfigError(
                    f"pitch set point {p:g} deg is within {limits.stop_margin_deg:g} deg of the "
                    f"stops (|pitch| < {limits.pitch_max_deg:g} deg)"
                )
            step = abs(p - math.degrees(state.pitch_ref))
            if step > limits.pitch_step_deg:
                raise ConfigError(
                    f"pitch step {step:.3g} deg > {limits.pitch_step_deg:g} deg in one command"
                )
            out["pitch"] = math.radians(p)
        if y is not None:
            if not abs(y) <= limits.yaw_max_deg:
                raise ConfigError(f"yaw set point {y:g} deg beyond +-{limits.yaw_max_deg:g} deg")
            step = abs(y - math.degrees(state.yaw_ref))
            if step > limits.yaw_step_deg:
                raise ConfigError(
                    f"yaw step {step:.3g} deg > {limits.yaw_step_deg:g} deg in one command"
                )
            out["yaw"] = math.radians(y)
        if state.last_setpoint_t is not None:
            dt = state.t - state.last_setpoint_t
            if dt < limits.setpoint_interval_s:
                raise ConfigError(
                    f"rate: {dt:.2f} s since the last set point < {limits.setpoint_interval_s:g} s"
                )
        return out
    if action == "excitation":
        if not state.has_excitation:
            raise ConfigError("this run's scenario has no excitation")
        on = cmd.get("on")
        if on is not None and not isinstance(on, bool):
            raise ConfigError(f"on must be true or false, got {on!r}")
        scale = _number(cmd, "scale")
        if on is None and scale is None:
            raise ConfigError("excitation needs on or scale")
        if scale is not None and not 0.0 <= scale <= limits.excitation_max_scale:
            raise ConfigError(
                f"excitation scale {scale:g} outside [0, {limits.excitation_max_scale:g}]"
            )
        return {"action": "excitation", "on": on, "scale": scale}
    if action == "budget":
        return _validate_budget(cmd, state, limits)
    if action == "halt" and not state.evolving:
        raise ConfigError("the genetic loops are already halted")
    if action == "resume" and state.evolving:
        raise ConfigError("the genetic loops are already evolving")
    if action == "retune":
        if not state.evolving:
            raise ConfigError("the genetic loops are halted: resume first")
        if state.retune_pending:
            raise ConfigError("a retune is already pending")
    if action == "fallback" and state.fallback:
        raise ConfigError("the fallback already drives the plant")
    if action == "pid" and not state.fallback:
        raise ConfigError("the PID already drives the plant")
    if action == "halt" and state.fallback:
        raise ConfigError("the fallback drives the plant: the loops stay on until the hand-back")
    return {"action": action}


class _Stopped:
    """The emergency-stop controller: 0 V on both motors, whatever the gains."""

    def __init__(self) -> None:
        self._zero = np.zeros(2)

    def step(self, reference: Any, measurement: Any) -> FloatArray:
        return self._zero

    def set_gains(self, gains: DecoupledGains) -> None:
        pass


@dataclass
class RunHandles:
    """What of a run the operator acts on (given by the run at start).

    Attributes
    ----------
    loop : Any
        The :class:`~evoctl.runtime.loop.ControlLoop` (its ``controller`` and
        ``excitation_scale``).
    supervisor : Supervisor
    to_pid, to_fallback : callable
        The run's bumpless switches of the controller.
    event : callable
        ``event(t, kind, reason, details)``: records an event (and publishes it).
    has_excitation : bool
        Whether the scenario excites the plant.
    budget : Budget, optional
        The genetic budget the run puts into its instance requests (None: not adjustable).
    learner : LearnerBackend, optional
        The learning layer (its ``gave_up``).
    """

    loop: Any
    supervisor: Supervisor
    to_pid: Callable[[], None]
    to_fallback: Callable[[], None]
    event: Callable[[float, str, str, dict[str, Any]], None]
    has_excitation: bool
    budget: Budget | None = None
    learner: Any = None


@dataclass
class ConsoleLink:
    """The run's end of the console channel: the hooks of :mod:`evoctl.runtime.run`.

    Parameters
    ----------
    channel : evoctl.console.channel.Channel
        The shared block (or anything with ``publish_sample``, ``publish`` and ``commands``).
    limits : OperatorLimits
    status_interval : float
        Least time between two status messages (s; run time in fast mode, wall time in real
        time).
    """

    channel: Any
    limits: OperatorLimits = field(default_factory=OperatorLimits)
    status_interval: float = 0.1
    stopped: bool = False
    """Emergency stop latched: the run suspends the supervisor while it is."""

    def __post_init__(self) -> None:
        self._h: RunHandles | None = None
        self._override: list[float | None] = [None, None]
        self._last_setpoint: float | None = None
        self._excitation_on = True
        self._excitation_scale = 1.0
        self._next_status = -math.inf
        self._stats: dict[str, Any] = {}
        self._next_stats = -math.inf

    # -- set-up ----------------------------------------------------------------------------

    def reference(
        self, base: Callable[[float], tuple[float, float]]
    ) -> Callable[[float], tuple[float, float]]:
        """Wrap the scenario's reference: an operator set point holds on its axis."""
        override = self._override

        def ref(t: float) -> tuple[float, float]:
            p, y = base(t)
            op, oy = override
            return (p if op is None else op, y if oy is None else oy)

        return ref

    def bind(self, handles: RunHandles) -> None:
        """Give the link the run's parts it acts on; call once before the first sample."""
        self._h = handles
        self.channel.publish(
            {"op": "hello", "Ts": float(handles.loop.Ts), "limits": _limits_dict(self.limits)}
        )

    # -- publishing --------------------------------------------------------------------------

    def sample(self, row: FloatArray) -> None:
        """Publish one sample row (never blocks)."""
        self.channel.publish_sample(row)

    def event(self, t: float, kind: str, reason: str, details: dict[str, Any]) -> None:
        """Publish one event of the run (never blocks; dropped if the console is behind)."""
        self.channel.publish(
            {"op": "event", "t": float(t), "kind": kind, "reason": reason, "details": details}
        )

    def status(self, t: float, now: float) -> None:
        """Publish the run's state if ``status_interval`` passed since the last (``now``: s)."""
        if now < self._next_status:
            return
        self._next_status = now + self.status_interval
        h = self._h
        if h is None:
            return
        sup = h.supervisor
        loop = h.loop
        if now >= self._next_stats:  # the percentiles cost a little: once a second
            self._next_stats = now + 1.0
            st = loop.stats()
            self._stats = {
                "period_p50": st.period_p50,
                "jitter_p50": st.jitter_p50,
                "jitter_p99": st.jitter_p99,
                "jitter_max": st.jitter_max,
            }
        self.channel.publish(
            {
                "op": "status",
                "t": float(t),
                "model": {k: float(v) for k, v in sup.model._asdict().items()},
                "gains": gains_to_dict(sup.gains),
                "gains_version": sup.gains_version,
                "evolving": sup.evolving,
                "fallback": sup.fallback_active,
                "retune_pending": sup.retune_pending,
                "estop": self.stopped,
                "excitation": {"on": self._excitation_on, "scale": self._excitation_scale},
                "budget": None if h.budget is None else h.budget.as_dict(),
                "loop": {"steps": loop.steps, "overruns": loop.overruns, **self._stats},
            }
        )

    # -- commands ----------------------------------------------------------------------------

    def _state(self, t: float) -> _State:
        h = self._h
        assert h is not None
        row = h.loop.row
        return _State(
            t=t,
            pitch_ref=float(row[COL_PITCH_REF]),
            yaw_ref=float(row[COL_YAW_REF]),
            evolving=h.supervisor.evolving,
            fallback=h.supervisor.fallback_active,
            estop=self.stopped,
            has_excitation=h.has_excitation,
            last_setpoint_t=self._last_setpoint,
            retune_pending=h.supervisor.retune_pending is not None,
            budget=h.budget,
            learner_gave_up=bool(getattr(h.learner, "gave_up", False)),
        )

    def poll(self, t: float) -> list[Decision]:
        """Take the commands that arrived, apply the valid ones, answer each.

        Called once per sample, after the sample (so a command acts from the next one on).
        ``t`` is the run's time of that sample; events and answers carry the sample row's own
        time (the same unless the loop skipped overrun cycles).

        Returns
        -------
        list of Decision
            The supervisor's decisions the commands caused (``halt``, ``resume``, ``retune``,
            ``fallback_engaged``, ``fallback_released``), for the run to record and act on.
        """
        cmds = self.channel.commands()
        if not cmds:
            return []
        assert self._h is not None
        # On the samples' time scale (the loop's scheduled time, which skips overrun cycles):
        # the command acts on every sample after the row just taken.
        t = float(self._h.loop.row[COL_T])
        out: list[Decision] = []
        for cmd in cmds:
            out.extend(self._one(t, cmd))
        return out

    def _one(self, t: float, cmd: dict[str, Any]) -> list[Decision]:
        h = self._h
        assert h is not None
        cid = cmd.get("id")
        body = {k: v for k, v in cmd.items() if k != "id"}
        try:
            c = validate(body, self._state(t), self.limits)
            decisions, applied = self._apply(t, c)
        except ConfigError as exc:
            reason = str(exc)
            h.event(
                t,
                "operator",
                f"refused {body.get('action')!r}: {reason}",
                {"source": "operator", "command": body, "accepted": False, "reason": reason},
            )
            self.channel.publish(
                {"op": "reply", "id": cid, "ok": False, "reason": reason, "t": float(t)}
            )
            return []
        h.event(
            t,
            "operator",
            f"{c['action']} {_describe(applied)}".strip(),
            {"source": "operator", "command": body, "accepted": True, "applied": applied},
        )
        self.channel.publish(
            {"op": "reply", "id": cid, "ok": True, "reason": "", "t": float(t), "applied": applied}
        )
        return decisions

    def _apply(self, t: float, c: dict[str, Any]) -> tuple[list[Decision], dict[str, Any]]:
        h = self._h
        assert h is not None
        action = c["action"]
        sup = h.supervisor
        if action == "setpoint":
            self._override[0] = c["pitch"]
            self._override[1] = c["yaw"]
            self._last_setpoint = t
            return [], {
                "pitch_ref_deg": math.degrees(c["pitch"]),
                "yaw_ref_deg": math.degrees(c["yaw"]),
            }
        if action == "excitation":
            if c["on"] is not None:
                self._excitation_on = c["on"]
            if c["scale"] is not None:
                self._excitation_scale = c["scale"]
            h.loop.excitation_scale = self._excitation_scale if self._excitation_on else 0.0
            return [], {"on": self._excitation_on, "scale": self._excitation_scale}
        if action == "budget":
            assert h.budget is not None  # validate() refuses a budget without one
            h.budget.ident, h.budget.tune, h.budget.scale = c["ident"], c["tune"], c["scale"]
            applied = {"ident_generations": c["ident"], "tune_generations": c["tune"]}
            return [], applied if c["scale"] is None else {**applied, "scale": c["scale"]}
        if action == "estop":
            self.stopped = True
            h.loop.use_controller(_Stopped(), h.loop.controller_code)
            h.loop.excitation_scale = 0.0
            return [], {"volts": [0.0, 0.0]}
        if action == "arm":
            self.stopped = False
            h.loop.excitation_scale = self._excitation_scale if self._excitation_on else 0.0
            # Bumpless from 0 V: the run's own switch resets the integrators to what is applied.
            if sup.fallback_active:
                h.to_fallback()
            else:
                h.to_pid()
            return [], {"controller": "fallback" if sup.fallback_active else "pid"}
        return sup.operator_command(t, action), {}


def _describe(applied: dict[str, Any]) -> str:
    return ", ".join(
        f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in applied.items()
    )


def _limits_dict(limits: OperatorLimits) -> dict[str, float]:
    return {
        "pitch_max_deg": limits.pitch_max_deg,
        "yaw_max_deg": limits.yaw_max_deg,
        "pitch_step_deg": limits.pitch_step_deg,
        "yaw_step_deg": limits.yaw_step_deg,
        "setpoint_interval_s": limits.setpoint_interval_s,
        "excitation_max_scale": limits.excitation_max_scale,
        "budget_min_scale": limits.budget_min_scale,
        "budget_max_scale": limits.budget_max_scale,
    }
