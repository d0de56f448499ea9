"""Scenarios: what happens to the helicopter during a run (docs/file-formats.md, "Scenario").

A scenario TOML document::

    duration = 40.0                  # s, > 0
    description = "optional text"

    [plant]                          # optional
    params = "quanser-2006"          # preset name (evoctl.plants.heli2dof.PRESETS)
    K_pp = 0.204                     # any HeliParams field overrides the preset

    [[events]]                       # any number, any order (sorted by t)
    t = 0.0                          # s, 0 <= t <= duration
    set = { pitch_ref_deg = 0.0, yaw_ref_deg = 0.0 }   # either or both

    [[events]]
    t = 10.0
    disturbance = { axis = "pitch", torque = 0.4, duration = 0.5 }   # N m, s

    [[events]]
    t = 20.0
    plant = { K_pp_scale = 0.7, B_y_scale = 1.5 }     # factors on the *initial* values

    [[events]]
    t = 30.0
    fault = { target = "pitch_sensor", kind = "stuck", duration = 1.0 }   # docs/scenarios.md

    [excitation]                     # optional; identification excitation on the voltages
    kind = "prbs"                    # "prbs" (default), "multisine" or "none"
    amplitude_pitch = 0.25           # V, in [0, 3]
    amplitude_yaw = 0.25             # V, in [0, 3]
    clock = 10                       # prbs: samples per bit (>= 1)
    w_low = 1.885                    # multisine: band (rad/s)
    w_high = 18.85

Each event table holds ``t`` and exactly one of ``set``, ``disturbance``, ``plant``, ``fault``.
Unknown keys are rejected with a :class:`~evoctl.errors.ConfigError` that names the key and the
allowed ones.
Set points are in degrees in the file (the UI) and in radians in :class:`Scenario`; the pitch set
point keeps :data:`MAX_PITCH_REF_DEG` (38 deg) from the stops, outside the supervisor's stop margin.
Several ``plant`` events do not compound: each factor scales the value at the start of the run.
A ``[plant]`` override must lie within a factor :data:`PARAM_FACTOR` (10) of the preset's value
(the cross torques ``K_py``, ``K_yp``: ``|value| <= 10 |preset value|``, zero allowed).

The multisine band is in rad/s, as every frequency in evoctl. The keys ``f_low`` and ``f_high``
(Hz) of earlier versions are still read, each converted to ``2 pi f`` rad/s with a
:class:`DeprecationWarning`; giving both forms of one edge is an error.

Faults (:class:`FaultEvent`, injected by :class:`evoctl.io.faulty.FaultyIO`): ``target`` is
``pitch_sensor``/``yaw_sensor`` with ``kind`` off, stuck, nan, garbage, jump (``offset_deg``,
default 360), delayed (``delay`` s, default 0.05) or intermittent (``every`` samples, default
2), or ``pitch_motor``/``yaw_motor`` with ``kind`` loss (``scale`` of the thrust, default 0.5)
or stuck (``voltage`` V, default 0); ``duration`` (s, > 0) is required.

:meth:`Scenario.to_doc` writes a scenario back as a document: ``parse_scenario(s.to_doc()) == s``.

The excitation is on by default and small (PRBS, 0.25 V per axis, bits of 0.1 s at 100 Hz): it
gives the identification persistent excitation from about 0.6 to 25 rad/s without spoiling tracking
(the hover voltage is about 12.5 V); see :mod:`evoctl.signals`. The amplitude is chosen by
measurement (docs/scenarios.md, "The excitation's amplitude"): at 0.5 V the excitation itself
cost the evolved PID half its margin over LQR+I on the pitch pushes of ``paper``; at 0.25 V the
identification still follows every plant change it did.

Built-in scenarios (:data:`BUILTIN_SCENARIOS`, files in ``evoctl/data/scenarios``): ``takeoff``,
``setpoints`` (the paper's Figure 9), ``disturbances`` (Figure 8), ``plant-change`` and ``paper``
(all of them in 120 s).

References
----------
Tan, Cheong and Peng, section 4, Figures 8 and 9; docs/plant.md (parameters, limits).
"""

from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from evoctl import signals
from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import (
    DEFAULT_PRESET,
    PRESETS,
    HeliParams,
    get_params,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "DisturbanceEvent",
    "Event",
    "Excitation",
    "FaultEvent",
    "PlantEvent",
    "Scenario",
    "SetEvent",
    "load_scenario",
    "parse_scenario",
]

BUILTIN_SCENARIOS = ("takeoff", "setpoints", "disturbances", "plant-change", "paper")
"""Names of the scenarios shipped with evoctl."""

MAX_TORQUE = 5.0
"""Largest disturbance torque accepted (N m), about twice the gravity torque on pitch."""
MAX_EXCITATION_V = 3.0
"""Largest excitation amplitude accepted (V)."""
MAX_YAW_REF_DEG = 360.0
"""Largest yaw set point accepted (deg)."""
MAX_PITCH_REF_DEG = 38.0
"""Largest |pitch set point| accepted (deg): 40.5 deg stops less the supervisor's 2.5 deg margin."""
PARAM_FACTOR = 10.0
"""A ``[plant]`` override must lie within this factor of the preset's value."""
SENSOR_FAULTS = ("off", "stuck", "nan", "garbage", "jump", "delayed", "intermittent")
"""Fault kinds of a sensor target."""
ACTUATOR_FAULTS = ("loss", "stuck")
"""Fault kinds of a motor target."""
FAULT_TARGETS = {
    "pitch_sensor": SENSOR_FAULTS,
    "yaw_sensor": SENSOR_FAULTS,
    "pitch_motor": ACTUATOR_FAULTS,
    "yaw_motor": ACTUATOR_FAULTS,
}
"""Fault targets and the kinds each accepts."""
# kind -> (parameter key in the file, default in file units, lower, upper bound)
_FAULT_PARAMS: dict[tuple[str, str], tuple[str, float, float, float]] = {
    ("sensor", "jump"): ("offset_deg", 360.0, -3600.0, 3600.0),
    ("sensor", "delayed"): ("delay", 0.05, 1e-3, 1.0),
    ("sensor", "intermittent"): ("every", 2, 2, 1000),
    ("motor", "loss"): ("scale", 0.5, 0.0, 1.0),
    ("motor", "stuck"): ("voltage", 0.0, -24.0, 24.0),
}

_TOP_KEYS = ("duration", "description", "plant", "events", "excitation")
_EVENT_KINDS = ("set", "disturbance", "plant", "fault")
_SET_KEYS = ("pitch_ref_deg", "yaw_ref_deg")
_DIST_KEYS = ("axis", "torque", "duration")
_AXES = ("pitch", "yaw")
_EXC_KINDS = ("prbs", "multisine", "none")
_EXC_KEYS = ("kind", "amplitude_pitch", "amplitude_yaw", "clock", "w_low", "w_high")
_EXC_HZ_KEYS = {"w_low": "f_low", "w_high": "f_high"}
"""The deprecated Hz key of each rad/s band key."""
MAX_EXCITATION_RAD_S = 2.0 * math.pi * 1e4
"""Largest multisine band edge accepted (rad/s); the loop's Nyquist limit applies as well."""
_SCALE_KEYS = tuple(f"{name}_scale" for name in HeliParams._fields)


@dataclass(frozen=True)
class SetEvent:
    """New set points from time ``t`` on (``None``: keep that axis's set point)."""

    t: float
    """Time (s)."""
    pitch_ref: float | None
    """Pitch set point (rad)."""
    yaw_ref: float | None
    """Yaw set point (rad)."""


@dataclass(frozen=True)
class DisturbanceEvent:
    """An external torque push on one axis during ``[t, t + duration)``."""

    t: float
    """Start (s)."""
    axis: Literal["pitch", "yaw"]
    """Axis pushed."""
    torque: float
    """Torque (N m), either sign."""
    duration: float
    """How long it lasts (s), > 0."""


@dataclass(frozen=True)
class PlantEvent:
    """A change of the plant: parameter ``name`` becomes ``factor`` times its initial value."""

    t: float
    """Time (s)."""
    scales: tuple[tuple[str, float], ...]
    """(HeliParams field, factor > 0) pairs."""


@dataclass(frozen=True)
class FaultEvent:
    """An injected sensor or actuator fault during ``[t, t + duration)`` (module doc).

    ``value`` is the kind's parameter in SI units (jump offset in rad, delay in s,
    intermittent period in samples, thrust scale, stuck voltage in V), None for the others.
    """

    t: float
    """Start (s)."""
    target: str
    """``pitch_sensor``, ``yaw_sensor``, ``pitch_motor`` or ``yaw_motor``."""
    kind: str
    """One of :data:`FAULT_TARGETS` [target]."""
    duration: float
    """How long it lasts (s), > 0."""
    value: float | None = None
    """The kind's parameter (SI), or None."""

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` (s)."""
        return self.t <= t < self.t + self.duration


Event = SetEvent | DisturbanceEvent | PlantEvent | FaultEvent
"""Any scenario event."""


@dataclass(frozen=True)
class Excitation:
    """Identification excitation added to the control voltages.

    Attributes
    ----------
    kind : {"prbs", "multisine", "none"}
        Signal type; "none" switches it off.
    amplitude : tuple of float
        Amplitudes (pitch, yaw) (V).
    clock : int
        PRBS samples per bit.
    w_low, w_high : float
        Multisine band (rad/s); 0.3 to 3 Hz by default.
    """

    kind: Literal["prbs", "multisine", "none"] = "prbs"
    amplitude: tuple[float, float] = (0.25, 0.25)
    clock: int = 10
    w_low: float = 2.0 * math.pi * 0.3
    w_high: float = 2.0 * math.pi * 3.0

    def signal(self, n: int, Ts: float, rng: np.random.Generator) -> NDArray[np.float64]:
        """Return the excitation voltages, shape (n, 2) [V_p, V_y] (V), for the loop.

        Parameters
        ----------
        n : int
            Number of samples (the loop repeats the signal cyclically), >= 1.
        Ts : float
            Sample period (s).
        rng : numpy.random.Generator
            Draws the PRBS phases (independent per axis, so the inputs are uncorrelated).

        Returns
        -------
        numpy.ndarray, shape (n, 2), float64
        """
        out = np.zeros((n, 2))
        if self.kind == "none":
            return out
        for j, amp in enumerate(self.amplitude):
            if self.kind == "prbs":
                out[:, j] = signals.prbs(n, amplitude=amp, rng=rng, clock=self.clock)
            else:
                s = signals.multisine(n, Ts, w_low=self.w_low, w_high=self.w_high, amplitude=amp)
                out[:, j] = np.roll(s, j * (n // 2))  # shifted copy: little cross-correlation
        return out


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; build it with :func:`load_scenario` or :func:`parse_scenario`."""

    name: str
    """Built-in name or file stem."""
    duration: float
    """Length of the run (s)."""
    params_name: str = DEFAULT_PRESET
    """Plant parameter preset."""
    overrides: tuple[tuple[str, float], ...] = ()
    """Parameter overrides of the preset."""
    events: tuple[Event, ...] = ()
    """Events sorted by time (stable for equal times)."""
    excitation: Excitation = field(default_factory=Excitation)
    """Identification excitation."""
    description: str = ""
    """Free text."""

    def params(self) -> HeliParams:
        """Return the plant parameters at the start of the run."""
        return get_params(self.params_name, **dict(self.overrides))

    def events_between(self, t0: float, t1: float) -> tuple[Event, ...]:
        """Return the events with ``t0 <= t < t1`` (s), in time order."""
        return tuple(e for e in self.events if t0 <= e.t < t1)

    def reference_at(self, t: float) -> tuple[float, float]:
        """Return the set points ``(pitch_ref, yaw_ref)`` (rad) in force at time ``t`` (s).

        Both are 0 before the first ``set`` event.
        """
        p = 0.0
        y = 0.0
        for e in self.events:
            if e.t > t:
                break
            if isinstance(e, SetEvent):
                if e.pitch_ref is not None:
                    p = e.pitch_ref
                if e.yaw_ref is not None:
                    y = e.yaw_ref
        return (p, y)

    def disturbance_at(self, t: float) -> tuple[float, float]:
        """Return the disturbance torques ``(tau_p, tau_y)`` (N m) acting at time ``t`` (s)."""
        tau = [0.0, 0.0]
        for e in self.events:
            if e.t > t:
                break
            if isinstance(e, DisturbanceEvent) and t < e.t + e.duration:
                tau[0 if e.axis == "pitch" else 1] += e.torque
        return (tau[0], tau[1])

    @property
    def faults(self) -> tuple[FaultEvent, ...]:
        """The fault events, in time order."""
        return tuple(e for e in self.events if isinstance(e, FaultEvent))

    def to_doc(self) -> dict[str, Any]:
        """Return the scenario as a TOML document (a dict): ``parse_scenario(s.to_doc()) == s``.

        Angles go back to degrees with the float that converts back to the same radians.
        """
        doc: dict[str, Any] = {"duration": self.duration}
        if self.description:
            doc["description"] = self.description
        doc["plant"] = {"params": self.params_name, **dict(self.overrides)}
        doc["events"] = [event_to_doc(e) for e in self.events]
        x = self.excitation
        doc["excitation"] = {
            "kind": x.kind,
            "amplitude_pitch": x.amplitude[0],
            "amplitude_yaw": x.amplitude[1],
            "clock": x.clock,
            "w_low": x.w_low,
            "w_high": x.w_high,
        }
        return doc

    def params_at(self, t: float) -> HeliParams:
        """Return the plant parameters in force at time ``t`` (s), after any plant events."""
        base = self.params()
        scales: dict[str, float] = {}
        for e in self.events:
            if e.t > t:
                break
            if isinstance(e, PlantEvent):
                scales.update(dict(e.scales))
        if not scales:
            return base
        return base._replace(**{k: getattr(base, k) * f for k, f in scales.items()})


def _to_degrees(rad: float) -> float:
    """Degrees whose ``math.radians`` is exactly ``rad`` when there is one (a few ulps away)."""
    d = math.degrees(rad)
    for direction in (math.inf, -math.inf):
        c = d
        for _ in range(4):
            if math.radians(c) == rad:
                return c
            c = math.nextafter(c, direction)
    return d


def event_to_doc(e: Event) -> dict[str, Any]:
    """Return one event as its ``[[events]]`` table (file units: degrees)."""
    if isinstance(e, SetEvent):
        s: dict[str, float] = {}
        if e.pitch_ref is not None:
            s["pitch_ref_deg"] = _to_degrees(e.pitch_ref)
        if e.yaw_ref is not None:
            s["yaw_ref_deg"] = _to_degrees(e.yaw_ref)
        return {"t": e.t, "set": s}
    if isinstance(e, DisturbanceEvent):
        return {
            "t": e.t,
            "disturbance": {"axis": e.axis, "torque": e.torque, "duration": e.duration},
        }
    if isinstance(e, PlantEvent):
        return {"t": e.t, "plant": {f"{k}_scale": v for k, v in e.scales}}
    f: dict[str, Any] = {"target": e.target, "kind": e.kind, "duration": e.duration}
    spec = _FAULT_PARAMS.get((_target_class(e.target), e.kind))
    if spec is not None and e.value is not None:
        key = spec[0]
        if key == "offset_deg":
            f[key] = _to_degrees(e.value)
        elif key == "every":
            f[key] = int(e.value)
        else:
            f[key] = e.value
    return {"t": e.t, "fault": f}


def _target_class(target: str) -> str:
    return "sensor" if target.endswith("_sensor") else "motor"


def _where(path: str) -> str:
    return f"scenario {path}" if path else "scenario"


def _check_keys(obj: Any, allowed: tuple[str, ...], path: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise ConfigError(f"{_where(path)} must be a table, got {type(obj).__name__}")
    for key in obj:
        if key not in allowed:
            raise ConfigError(f"{_where(path)}: unknown key {key!r}; allowed: {', '.join(allowed)}")
    return obj


def _number(obj: dict[str, Any], key: str, path: str, lo: float, hi: float) -> float:
    value = obj[key]
    name = f"{path}.{key}" if path else key
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"scenario key {name!r} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ConfigError(f"scenario key {name!r} must be in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _parse_event(ev: Any, i: int, duration: float) -> Event:
    path = f"events[{i}]"
    ev = _check_keys(ev, ("t", *_EVENT_KINDS), path)
    if "t" not in ev:
        raise ConfigError(f"scenario {path}: missing key 't' (time in s)")
    t = _number(ev, "t", path, 0.0, duration)
    kinds = [k for k in _EVENT_KINDS if k in ev]
    if len(kinds) != 1:
        raise ConfigError(
            f"scenario {path}: needs exactly one of {', '.join(_EVENT_KINDS)}, "
            f"got {kinds or 'none'}"
        )
    kind = kinds[0]
    sub_path = f"{path}.{kind}"
    if kind == "set":
        sub = _check_keys(ev["set"], _SET_KEYS, sub_path)
        if not sub:
            raise ConfigError(f"scenario {sub_path}: give pitch_ref_deg and/or yaw_ref_deg")
        p = y = None
        if "pitch_ref_deg" in sub:
            m = MAX_PITCH_REF_DEG
            p = math.radians(_number(sub, "pitch_ref_deg", sub_path, -m, m))
        if "yaw_ref_deg" in sub:
            m = MAX_YAW_REF_DEG
            y = math.radians(_number(sub, "yaw_ref_deg", sub_path, -m, m))
        return SetEvent(t, p, y)
    if kind == "disturbance":
        sub = _check_keys(ev["disturbance"], _DIST_KEYS, sub_path)
        for key in _DIST_KEYS:
            if key not in sub:
                raise ConfigError(f"scenario {sub_path}: missing key {key!r}")
        axis = sub["axis"]
        if axis not in _AXES:
            raise ConfigError(
                f"scenario key '{sub_path}.axis' must be one of {', '.join(_AXES)}, got {axis!r}"
            )
        torque = _number(sub, "torque", sub_path, -MAX_TORQUE, MAX_TORQUE)
        dur = _number(sub, "duration", sub_path, 0.0, math.inf)
        if dur <= 0.0:
            raise ConfigError(f"scenario key '{sub_path}.duration' must be > 0 s, got {dur!r}")
        return DisturbanceEvent(t, axis, torque, dur)
    if kind == "fault":
        return _parse_fault(ev["fault"], t, sub_path)
    sub = _check_keys(ev["plant"], _SCALE_KEYS, sub_path)
    if not sub:
        raise ConfigError(f"scenario {sub_path}: give at least one NAME_scale factor")
    scales = []
    for key in sub:
        f = _number(sub, key, sub_path, 0.0, 100.0)
        if f <= 0.0:
            raise ConfigError(f"scenario key '{sub_path}.{key}' must be > 0, got {f!r}")
        scales.append((key.removesuffix("_scale"), f))
    return PlantEvent(t, tuple(scales))


def _parse_fault(obj: Any, t: float, path: str) -> FaultEvent:
    keys = ("target", "kind", "duration", *sorted({v[0] for v in _FAULT_PARAMS.values()}))
    sub = _check_keys(obj, keys, path)
    for key in ("target", "kind", "duration"):
        if key not in sub:
            raise ConfigError(f"scenario {path}: missing key {key!r}")
    target = sub["target"]
    if not isinstance(target, str) or target not in FAULT_TARGETS:
        raise ConfigError(
            f"scenario key '{path}.target' must be one of {', '.join(FAULT_TARGETS)}, "
            f"got {target!r}"
        )
    kinds = FAULT_TARGETS[target]
    kind = sub["kind"]
    if kind not in kinds:
        raise ConfigError(
            f"scenario key '{path}.kind' for {target} must be one of {', '.join(kinds)}, "
            f"got {kind!r}"
        )
    dur = _number(sub, "duration", path, 0.0, 1e6)
    if dur <= 0.0:
        raise ConfigError(f"scenario key '{path}.duration' must be > 0 s, got {dur!r}")
    spec = _FAULT_PARAMS.get((_target_class(target), kind))
    allowed = {spec[0]} if spec is not None else set()
    for key in sub:
        if key not in ("target", "kind", "duration") and key not in allowed:
            raise ConfigError(
                f"scenario key '{path}.{key}' does not apply to a {kind} fault of {target}"
            )
    value: float | None = None
    if spec is not None:
        key, default, lo, hi = spec
        if key == "every":
            v = sub.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ConfigError(
                    f"scenario key '{path}.every' must be an int in [{lo:g}, {hi:g}], got {v!r}"
                )
            value = float(v)
        else:
            value = _number(sub, key, path, lo, hi) if key in sub else float(default)
            if key == "offset_deg":
                value = math.radians(value)
                if value == 0.0:  # 0, or so small that it is 0 rad (a subnormal's radians)
                    raise ConfigError(f"scenario key '{path}.offset_deg' must not be 0")
    return FaultEvent(t, target, kind, dur, value)


def _check_override(preset: HeliParams, key: str, value: float) -> None:
    ref = abs(getattr(preset, key))
    if key in ("K_py", "K_yp"):
        ok = abs(value) <= PARAM_FACTOR * ref
        allowed = f"|{key}| <= {PARAM_FACTOR * ref:.4g}"
    else:
        ok = ref / PARAM_FACTOR <= value <= ref * PARAM_FACTOR
        allowed = f"{ref / PARAM_FACTOR:.4g} <= {key} <= {ref * PARAM_FACTOR:.4g}"
    if not ok:
        raise ConfigError(
            f"scenario key 'plant.{key}' = {value!r} is outside its physical range ({allowed}: "
            f"within a factor {PARAM_FACTOR:g} of the preset's value)"
        )


def _parse_excitation(obj: Any) -> Excitation:
    path = "excitation"
    sub = _check_keys(obj, (*_EXC_KEYS, *_EXC_HZ_KEYS.values()), path)
    kind = sub.get("kind", "prbs")
    if kind not in _EXC_KINDS:
        raise ConfigError(
            f"scenario key 'excitation.kind' must be one of {', '.join(_EXC_KINDS)}, got {kind!r}"
        )
    d = Excitation()
    amp = [d.amplitude[0], d.amplitude[1]]
    for j, key in enumerate(("amplitude_pitch", "amplitude_yaw")):
        if key in sub:
            amp[j] = _number(sub, key, path, 0.0, MAX_EXCITATION_V)
    clock = d.clock
    if "clock" in sub:
        c = sub["clock"]
        if isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= 10_000:
            raise ConfigError(
                f"scenario key 'excitation.clock' must be an int in [1, 10000], got {c!r}"
            )
        clock = c
    w_low = _band_edge(sub, "w_low", d.w_low)
    w_high = _band_edge(sub, "w_high", d.w_high)
    if not 0.0 < w_low < w_high:
        raise ConfigError(
            f"scenario keys 'excitation.w_low' and 'w_high' need 0 < w_low < w_high (rad/s), "
            f"got {w_low!r}, {w_high!r}"
        )
    return Excitation(kind, (amp[0], amp[1]), clock, w_low, w_high)


def _band_edge(sub: dict[str, Any], key: str, default: float) -> float:
    """Return a multisine band edge (rad/s) from its key or the deprecated Hz key (module doc)."""
    old = _EXC_HZ_KEYS[key]
    if key in sub and old in sub:
        raise ConfigError(
            f"scenario keys 'excitation.{key}' (rad/s) and 'excitation.{old}' (Hz, deprecated) "
            f"give the same band edge: keep '{key}' only"
        )
    if old in sub:
        hz = _number(sub, old, "excitation", 0.0, MAX_EXCITATION_RAD_S / (2.0 * math.pi))
        warnings.warn(
            f"scenario key 'excitation.{old}' (Hz) is deprecated: write '{key}' = "
            f"{2.0 * math.pi * hz!r} (rad/s) instead (docs/file-formats.md)",
            DeprecationWarning,
            stacklevel=4,
        )
        return 2.0 * math.pi * hz
    if key in sub:
        return _number(sub, key, "excitation", 0.0, MAX_EXCITATION_RAD_S)
    return default


def parse_scenario(doc: dict[str, Any], name: str = "scenario") -> Scenario:
    """Validate a decoded scenario TOML document.

    Parameters
    ----------
    doc : dict
        The document as :func:`tomllib.loads` returns it.
    name : str, optional
        Name of the scenario.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        Naming the offending key and what is allowed.
    """
    doc = _check_keys(doc, _TOP_KEYS, "")
    if "duration" not in doc:
        raise ConfigError("scenario: missing key 'duration' (length of the run in s)")
    duration = _number(doc, "duration", "", 0.0, 1e6)
    if duration <= 0.0:
        raise ConfigError(f"scenario key 'duration' must be > 0 s, got {duration!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"scenario key 'description' must be a string, got {description!r}")
    params_name = DEFAULT_PRESET
    overrides: list[tuple[str, float]] = []
    if "plant" in doc:
        plant = _check_keys(doc["plant"], ("params", *HeliParams._fields), "plant")
        params_name = plant.get("params", DEFAULT_PRESET)
        if not isinstance(params_name, str) or params_name not in PRESETS:
            raise ConfigError(
                f"scenario key 'plant.params' must be one of {', '.join(sorted(PRESETS))}, "
                f"got {params_name!r}"
            )
        for key in HeliParams._fields:
            if key in plant:
                value = _number(plant, key, "plant", -math.inf, math.inf)
                _check_override(PRESETS[params_name], key, value)
                overrides.append((key, value))
        try:
            get_params(params_name, **dict(overrides))
        except ConfigError as exc:
            raise ConfigError(f"scenario [plant]: {exc}") from None
    events_raw = doc.get("events", [])
    if not isinstance(events_raw, list):
        raise ConfigError("scenario key 'events' must be an array of tables ([[events]])")
    events = [_parse_event(ev, i, duration) for i, ev in enumerate(events_raw)]
    events.sort(key=lambda e: e.t)
    excitation = _parse_excitation(doc["excitation"]) if "excitation" in doc else Excitation()
    return Scenario(
        name=name,
        duration=duration,
        params_name=params_name,
        overrides=tuple(overrides),
        events=tuple(events),
        excitation=excitation,
        description=description,
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

    Parameters
    ----------
    name_or_path : str or Path
        One of :data:`BUILTIN_SCENARIOS`, or the path of a ``.toml`` file.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        For an unknown name, an unreadable file, invalid TOML or an invalid document.
    """
    key = str(name_or_path)
    if key in BUILTIN_SCENARIOS:
        res = resources.files("evoctl").joinpath("data", "scenarios", f"{key}.toml")
        text = res.read_text(encoding="utf-8")
        name = key
    else:
        path = Path(key)
        if path.suffix != ".toml" or not path.is_file():
            raise ConfigError(
                f"unknown scenario {key!r}: give one of {', '.join(BUILTIN_SCENARIOS)} "
                "or the path of a .toml file"
            )
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"cannot read scenario file {key!r}: {exc}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"scenario file {key!r} is not UTF-8 text (a binary file?)") from None
        name = path.stem
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario {key!r} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"scenario {key!r}: TOML nested too deeply") from None
    return parse_scenario(doc, name)
