"""Campaign specifications: parsing, validation and the expansion into cells.

A campaign spec is a TOML document (docs/campaigns.md)::

    scenario = "paper"               # built-in name, or a scenario file (relative to the spec)
    seeds = [0, 1, 2]                # run seeds; every cell runs once per seed
    duration = 60.0                  # optional: cut the scenario's runs to this length (s)
    baseline = true                  # optional: also simulate Quanser's LQR+I per cell
    description = "optional text"

    [grid]                           # full factorial over these values
    K_pp_scale = [0.7, 1.0, 1.3]     # plant factors, as in a scenario's plant events
    ident_population = [10, 20]      # LearnerConfig fields
    replace_improvement = [0.5, 1.0] # SupervisorConfig fields

    [random]                         # Monte Carlo draws, crossed with the grid and the seeds
    count = 200
    seed = 0                         # numpy SeedSequence entropy of the draws
    B_y_scale = [0.7, 1.3]           # uniform on [low, high]

A cell is one run: a seed, one combination of grid values and one random draw. Its id is the
sha256 of the canonical JSON of everything that determines the run (scenario content, duration,
seed, plant factors, the complete learner and supervisor settings, the run options and the
evoctl version), so a re-run of a campaign recognises the cells it has already run.

Plant factors describe the unit under test, not a change during the run: they scale the
scenario's plant from t = 0 (a ``plant`` event at t = 0), while the initial model, the initial
gains and the LQR+I fallback stay designed for the nominal plant, as for a real unit whose
constants are off. The scenario's own plant events then act relative to that unit (their factors
are multiplied by the unit's).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evoctl import __version__
from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import HeliParams
from evoctl.runtime.learner import LearnerConfig
from evoctl.runtime.scenario import (
    BUILTIN_SCENARIOS,
    PlantEvent,
    Scenario,
    load_scenario,
)
from evoctl.runtime.supervisor import SupervisorConfig

__all__ = [
    "CELL_FORMAT",
    "LEARNER_KEYS",
    "MAX_CELLS",
    "PLANT_KEYS",
    "RUN_KEYS",
    "SUPERVISOR_KEYS",
    "CampaignSpec",
    "Cell",
    "canonical_json",
    "load_spec",
    "parse_spec",
    "scenario_dict",
    "unit_scenario",
]

CELL_FORMAT = "evoctl-campaign-cell/1"
"""Version of the cell configuration that is hashed into a cell id."""

MAX_CELLS = 1_000_000
"""Largest campaign accepted (cells)."""

MAX_SCALE = 100.0
"""Largest plant factor accepted (as in a scenario's plant events)."""

PLANT_KEYS = tuple(f"{name}_scale" for name in HeliParams._fields)
"""Plant factors a campaign may vary: ``NAME_scale`` for every HeliParams field."""

_PAIR = tuple[float, float]
_SUPPORTED = (float, int, str, _PAIR)


def _settings(cls: type, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """Return the fields of a settings dataclass a spec can give: numbers, strings, pairs."""
    hints = typing.get_type_hints(cls)
    return {
        f.name: hints[f.name]
        for f in dataclasses.fields(cls)
        if f.name not in skip and hints.get(f.name) in _SUPPORTED
    }


# The learner's decimation follows from Ts and is not a setting.
_LEARNER = _settings(LearnerConfig, skip=("decimation",))
_SUPERVISOR = _settings(SupervisorConfig)

LEARNER_KEYS = tuple(_LEARNER)
"""LearnerConfig fields a campaign may vary (window and genetic budgets)."""

SUPERVISOR_KEYS = tuple(_SUPERVISOR)
"""SupervisorConfig fields a campaign may vary (decision thresholds)."""

RUN_KEYS = ("Ts", "monitor_interval", "identification_range_deg")
"""RunOptions fields a campaign may vary."""

_RUN_DEFAULTS: dict[str, float] = {
    "Ts": 0.01,
    "monitor_interval": 0.5,
    "identification_range_deg": 6.0,
}
_TOP_KEYS = ("scenario", "seeds", "duration", "baseline", "description", "grid", "random")
_TYPES: dict[str, Any] = {
    **{k: float for k in PLANT_KEYS},
    **_LEARNER,
    **_SUPERVISOR,
    **{k: float for k in RUN_KEYS},
}
assert len(_TYPES) == len(PLANT_KEYS) + len(_LEARNER) + len(_SUPERVISOR) + len(RUN_KEYS), (
    "setting names must be unique across the configs"
)


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys, no spaces and no NaN: equal configurations give equal text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def scenario_dict(scenario: Scenario) -> dict[str, Any]:
    """Return the complete content of a scenario as plain JSON types (events carry their kind)."""
    d = dataclasses.asdict(scenario)
    d["events"] = [{"kind": type(e).__name__, **dataclasses.asdict(e)} for e in scenario.events]
    return d


@dataclass(frozen=True)
class Cell:
    """One run of a campaign.

    Attributes
    ----------
    index : int
        Position in the campaign (0-based), stable for a spec.
    cell_id : str
        sha256 (hex) of :attr:`config`'s canonical JSON.
    seed : int
        Run seed (sensor noise, excitation, genetic algorithms).
    values : dict
        The grid and random keys of this cell and their values (tuples for pair settings).
    scenario : Scenario
        The scenario as the spec names it (without the unit's plant factors).
    duration : float
        Run length (s).
    baseline : bool
        Whether the LQR+I baseline is simulated too.
    config : dict
        What the id hashes (plain JSON types).
    """

    index: int
    cell_id: str
    seed: int
    values: dict[str, Any]
    scenario: Scenario
    duration: float
    baseline: bool
    config: dict[str, Any]

    def plant_scales(self) -> dict[str, float]:
        """Return the unit's factors ``{HeliParams field: factor}`` (fields not given: 1)."""
        return {
            k.removesuffix("_scale"): float(v) for k, v in self.values.items() if k in PLANT_KEYS
        }

    def learner(self) -> LearnerConfig:
        """Return the learner settings of this cell."""
        return LearnerConfig(**{k: v for k, v in self.values.items() if k in LEARNER_KEYS})

    def supervisor(self) -> SupervisorConfig:
        """Return the supervisor settings of this cell."""
        return SupervisorConfig(**{k: v for k, v in self.values.items() if k in SUPERVISOR_KEYS})

    def run_settings(self) -> dict[str, float]:
        """``Ts``, ``monitor_interval`` and ``identification_range_deg`` of this cell."""
        return {k: float(self.values.get(k, d)) for k, d in _RUN_DEFAULTS.items()}


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec; build it with :func:`parse_spec` or :func:`load_spec`.

    Attributes
    ----------
    scenario : Scenario
    seeds : tuple of int
    grid : tuple of (key, tuple of values)
        In the order of the file.
    random : tuple of (key, (low, high))
        Ranges of the Monte Carlo keys, in the order of the file.
    random_count : int
        Draws (0 without ``[random]``).
    random_seed : int
        Entropy of the draws' SeedSequence.
    duration : float
        Run length (s).
    baseline : bool
    description : str
    doc : dict
        The decoded document (kept with the results).
    """

    scenario: Scenario
    seeds: tuple[int, ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    random: tuple[tuple[str, tuple[float, float]], ...]
    random_count: int
    random_seed: int
    duration: float
    baseline: bool
    description: str
    doc: dict[str, Any]

    @property
    def keys(self) -> tuple[str, ...]:
        """The varied keys: grid keys, then random keys."""
        return tuple(k for k, _ in self.grid) + tuple(k for k, _ in self.random)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return len(self.seeds) * math.prod(len(v) for _, v in self.grid) * max(1, self.random_count)

    def draws(self) -> list[dict[str, Any]]:
        """Return the Monte Carlo draws: one dict per draw (empty list without ``[random]``).

        Draw ``i`` uses ``default_rng(SeedSequence(random_seed, spawn_key=(i,)))`` and takes the
        keys in the order of the file, so a draw does not depend on ``count``.
        """
        out: list[dict[str, Any]] = []
        for i in range(self.random_count):
            rng = np.random.default_rng(np.random.SeedSequence(self.random_seed, spawn_key=(i,)))
            draw: dict[str, Any] = {}
            for key, (lo, hi) in self.random:
                if _TYPES[key] is int:
                    draw[key] = int(rng.integers(int(lo), int(hi) + 1))
                else:
                    draw[key] = float(rng.uniform(lo, hi))
            out.append(draw)
        return out

    def cells(self) -> list[Cell]:
        """All cells, in a stable order: draws, then grid combinations, then seeds."""
        draws = self.draws() or [{}]
        grid_keys = [k for k, _ in self.grid]
        combos = list(itertools.product(*(v for _, v in self.grid)))
        scen = scenario_dict(self.scenario)
        out: list[Cell] = []
        for draw in draws:
            for combo in combos:
                values = dict(zip(grid_keys, combo, strict=True))
                values.update(draw)
                for seed in self.seeds:
                    out.append(self._cell(len(out), seed, values, scen))
        return out

    def _cell(self, index: int, seed: int, values: dict[str, Any], scen: dict[str, Any]) -> Cell:
        cell = Cell(index, "", seed, values, self.scenario, self.duration, self.baseline, {})
        config = {
            "format": CELL_FORMAT,
            "evoctl": __version__,
            "scenario": scen,
            "duration": self.duration,
            "seed": seed,
            "plant_scales": cell.plant_scales(),
            "learner": _plain(dataclasses.asdict(cell.learner())),
            "supervisor": _plain(dataclasses.asdict(cell.supervisor())),
            "run": cell.run_settings(),
            "baseline": self.baseline,
        }
        cell_id = hashlib.sha256(canonical_json(config).encode()).hexdigest()
        return dataclasses.replace(cell, cell_id=cell_id, config=config)


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    """Return settings as JSON values; anything else (an object a setting holds) by repr."""
    ok = (type(None), bool, int, float, str, list, tuple)
    return {k: v if isinstance(v, ok) else repr(v) for k, v in d.items()}


def unit_scenario(scenario: Scenario, scales: dict[str, float]) -> Scenario:
    """Return the scenario on a unit whose constants are ``scales`` times the scenario's plant.

    Parameters
    ----------
    scenario : Scenario
    scales : dict
        ``{HeliParams field: factor}``.

    Returns
    -------
    Scenario
        With a plant event at t = 0 holding the factors (merged into one that is there), and every
        later plant event's factors multiplied by the unit's; unchanged without factors.
    """
    if not scales:
        return scenario
    events = []
    at_zero = False
    for e in scenario.events:
        if isinstance(e, PlantEvent):
            f = dict(scales)
            for name, factor in e.scales:
                f[name] = factor * scales.get(name, 1.0)
            at_zero |= e.t == 0.0
            e = PlantEvent(e.t, tuple(f.items()))
        events.append(e)
    if not at_zero:
        events.insert(0, PlantEvent(0.0, tuple(scales.items())))
    return dataclasses.replace(scenario, events=tuple(events))


# --- parsing ------------------------------------------------------------------------------------


def _err(key: str, msg: str) -> ConfigError:
    return ConfigError(f"sweep spec key {key!r} {msg}")


def _table(doc: dict[str, Any], key: str) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise _err(key, f"must be a table ([{key}]), got {type(value).__name__}")
    return value


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return (_is_int(x) or isinstance(x, float)) and math.isfinite(x)


def _check_setting(key: str, value: Any, where: str) -> Any:
    """Validate one value of a setting; return it as the config takes it."""
    tp = _TYPES[key]
    if tp is float:
        if not _is_number(value):
            raise _err(where, f"must hold finite numbers, got {value!r}")
        value = float(value)
    elif tp is int:
        if not _is_int(value):
            raise _err(where, f"must hold integers, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            raise _err(where, f"must hold strings, got {value!r}")
    else:  # a (pitch, yaw) pair
        if not (
            isinstance(value, list | tuple) and len(value) == 2 and all(map(_is_number, value))
        ):
            raise _err(where, f"must hold [pitch, yaw] pairs of numbers, got {value!r}")
        value = (float(value[0]), float(value[1]))
    if key in PLANT_KEYS:
        if not 0.0 < value <= MAX_SCALE:
            raise _err(where, f"must hold factors in (0, {MAX_SCALE:g}], got {value!r}")
    elif key in LEARNER_KEYS:
        try:
            LearnerConfig(**{key: value})
        except ConfigError as exc:
            raise _err(where, f"has an invalid value {value!r}: {exc}") from None
    elif key in SUPERVISOR_KEYS:
        try:
            SupervisorConfig(**{key: value})
        except (ConfigError, ValueError, TypeError) as exc:
            raise _err(where, f"has an invalid value {value!r}: {exc}") from None
    elif not value > 0.0:
        raise _err(where, f"must hold numbers > 0, got {value!r}")
    return value


def _check_name(key: str, where: str) -> None:
    if key not in _TYPES:
        raise ConfigError(
            f"sweep spec: unknown key {where!r}; allowed: plant factors ({', '.join(PLANT_KEYS)}), "
            f"learner settings ({', '.join(LEARNER_KEYS)}), supervisor settings "
            f"({', '.join(SUPERVISOR_KEYS)}), run settings ({', '.join(RUN_KEYS)})"
        )


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list | tuple) else v


def parse_spec(doc: dict[str, Any], base_dir: str | Path = ".") -> CampaignSpec:
    """Validate a decoded campaign spec.

    Parameters
    ----------
    doc : dict
        The document as :func:`tomllib.loads` returns it.
    base_dir : str or Path
        Directory that a relative scenario file name is relative to.

    Returns
    -------
    CampaignSpec

    Raises
    ------
    ConfigError
        Naming the offending key and what is allowed.
    """
    if not isinstance(doc, dict):
        raise ConfigError("sweep spec must be a table")
    for key in doc:
        if key not in _TOP_KEYS:
            raise ConfigError(f"sweep spec: unknown key {key!r}; allowed: {', '.join(_TOP_KEYS)}")
    if "scenario" not in doc:
        raise ConfigError("sweep spec: missing key 'scenario' (a built-in name or a scenario file)")
    name = doc["scenario"]
    if not isinstance(name, str) or not name:
        raise _err("scenario", f"must be a scenario name or file, got {name!r}")
    source = name if name in BUILTIN_SCENARIOS else str(Path(base_dir) / name)
    try:
        scenario = load_scenario(source)
    except ConfigError as exc:
        raise _err("scenario", f"is not usable: {exc}") from None

    if "seeds" not in doc:
        raise ConfigError("sweep spec: missing key 'seeds' (a list of run seeds, e.g. [0, 1, 2])")
    seeds = doc["seeds"]
    if not isinstance(seeds, list) or not seeds:
        raise _err("seeds", f"must be a non-empty list of integers, got {seeds!r}")
    for s in seeds:
        if not _is_int(s) or not 0 <= s < 2**63:
            raise _err("seeds", f"must hold integers >= 0, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise _err("seeds", f"must not repeat a seed, got {seeds!r}")

    duration = scenario.duration
    if "duration" in doc:
        d = doc["duration"]
        if not _is_number(d) or not 0.0 < d <= scenario.duration:
            raise _err("duration", f"must be a number in (0, {scenario.duration:g}] s, got {d!r}")
        duration = float(d)
    baseline = doc.get("baseline", True)
    if not isinstance(baseline, bool):
        raise _err("baseline", f"must be true or false, got {baseline!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise _err("description", f"must be a string, got {description!r}")

    grid: list[tuple[str, tuple[Any, ...]]] = []
    for key, values in _table(doc, "grid").items():
        where = f"grid.{key}"
        _check_name(key, where)
        if not isinstance(values, list) or not values:
            raise _err(where, f"must be a non-empty list of values, got {values!r}")
        checked = tuple(_check_setting(key, v, where) for v in values)
        if len({_hashable(v) for v in checked}) != len(checked):
            raise _err(where, f"must not repeat a value, got {values!r}")
        grid.append((key, checked))

    rand = _table(doc, "random")
    ranges: list[tuple[str, tuple[float, float]]] = []
    count = 0
    random_seed = 0
    if rand:
        if "count" not in rand:
            raise ConfigError("sweep spec: missing key 'random.count' (number of draws)")
        count = rand["count"]
        if not _is_int(count) or not 1 <= count <= MAX_CELLS:
            raise _err("random.count", f"must be an integer in [1, {MAX_CELLS}], got {count!r}")
        random_seed = rand.get("seed", 0)
        if not _is_int(random_seed) or random_seed < 0:
            raise _err("random.seed", f"must be an integer >= 0, got {random_seed!r}")
        for key, rng in rand.items():
            if key in ("count", "seed"):
                continue
            where = f"random.{key}"
            _check_name(key, where)
            if key in dict(grid):
                raise _err(where, "is in [grid] too; give each key in one table")
            if _TYPES[key] not in (float, int):
                raise _err(where, "cannot be drawn: only numeric settings have ranges")
            if not (isinstance(rng, list) and len(rng) == 2):
                raise _err(where, f"must be a range [low, high], got {rng!r}")
            lo, hi = (_check_setting(key, v, where) for v in rng)
            if not lo <= hi:
                raise _err(where, f"must have low <= high, got {rng!r}")
            ranges.append((key, (lo, hi)))
        if not ranges:
            raise ConfigError("sweep spec: [random] needs at least one key with a range")

    spec = CampaignSpec(
        scenario=scenario,
        seeds=tuple(seeds),
        grid=tuple(grid),
        random=tuple(ranges),
        random_count=count,
        random_seed=random_seed,
        duration=duration,
        baseline=baseline,
        description=description,
        doc=doc,
    )
    if spec.n_cells > MAX_CELLS:
        raise ConfigError(f"sweep spec gives {spec.n_cells} cells; at most {MAX_CELLS} are allowed")
    return spec


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec file (TOML); see :func:`parse_spec`.

    Raises
    ------
    ConfigError
        For an unreadable file, invalid TOML or an invalid spec.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read sweep spec {str(p)!r}: {exc}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"sweep spec {str(p)!r} is not valid TOML: {exc}") from None
    return parse_spec(doc, p.parent)
