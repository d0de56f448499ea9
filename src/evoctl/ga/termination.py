"""Termination criteria of a genetic algorithm run, composable and reporting progress.

A criterion is an immutable description (``MaxGenerations(20)``); :meth:`Termination.start`
opens a :class:`Tracker` for one run, which turns each :class:`~evoctl.ga.result.GenerationInfo`
into a progress value in [0, 1]. The run stops when the progress reaches 1, so a progress bar
can show it directly. Criteria compose::

    MaxGenerations(100) | TargetFitness(1e-6) | Stall(15)   # stop at the first one met
    MaxGenerations(5) & TimeBudget(0.005)                  # stop when both are met

``a | b`` has the progress ``max(a, b)``, ``a & b`` the progress ``min(a, b)``.
"""

from __future__ import annotations

import abc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from evoctl.errors import ConfigError
from evoctl.ga.result import GenerationInfo

__all__ = [
    "AllOf",
    "AnyOf",
    "MaxEvaluations",
    "MaxGenerations",
    "Stall",
    "TargetFitness",
    "Termination",
    "TimeBudget",
    "Tracker",
]

_BELOW_ONE = math.nextafter(1.0, 0.0)


class Tracker(Protocol):
    """The per-run state of a termination criterion."""

    def update(self, info: GenerationInfo) -> float:
        """Take the information of the latest generation; return the progress in [0, 1]."""
        ...

    def reason(self) -> str:
        """Say why the run stopped (meaningful once :meth:`update` has returned 1)."""
        ...


class Termination(abc.ABC):
    """Base class of termination criteria; subclasses implement :meth:`start`."""

    @abc.abstractmethod
    def start(self) -> Tracker:
        """Open a tracker for a new run (called once, when the run starts)."""

    def __or__(self, other: Termination) -> AnyOf:
        if not isinstance(other, Termination):
            return NotImplemented
        return AnyOf(self, other)

    def __and__(self, other: Termination) -> AllOf:
        if not isinstance(other, Termination):
            return NotImplemented
        return AllOf(self, other)


def _clip(p: float) -> float:
    return 0.0 if not p > 0.0 else (1.0 if p >= 1.0 else p)


def _check_count(value: int, name: str) -> int:
    if isinstance(value, bool) or int(value) != value or value < 0:
        raise ConfigError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


class _Leaf:
    __slots__ = ("_fn", "_reason")

    def __init__(self, fn: Callable[[GenerationInfo], float], reason: str) -> None:
        self._fn = fn
        self._reason = reason

    def update(self, info: GenerationInfo) -> float:
        return _clip(self._fn(info))

    def reason(self) -> str:
        return self._reason


@dataclass(frozen=True)
class MaxGenerations(Termination):
    """Stop after ``n`` generations bred in the run (0: evaluate the initial population only)."""

    n: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _check_count(self.n, "MaxGenerations.n"))

    def start(self) -> Tracker:  # noqa: D102
        n = self.n
        return _Leaf(
            (lambda info: 1.0) if n == 0 else (lambda info: info.nit / n),
            f"maximum number of generations ({n}) reached",
        )


@dataclass(frozen=True)
class MaxEvaluations(Termination):
    """Stop once ``n`` individuals have been evaluated in the run (checked between generations)."""

    n: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _check_count(self.n, "MaxEvaluations.n"))

    def start(self) -> Tracker:  # noqa: D102
        n = self.n
        return _Leaf(
            (lambda info: 1.0) if n == 0 else (lambda info: info.nfev / n),
            f"maximum number of evaluations ({n}) reached",
        )


@dataclass(frozen=True)
class TargetFitness(Termination):
    """Stop once the best fitness is ``<= value``.

    The progress is the fraction of the way from the first generation's best fitness to
    ``value``; it reaches 1 only when the target is met.
    """

    value: float

    def __post_init__(self) -> None:
        if math.isnan(float(self.value)):
            raise ConfigError("TargetFitness.value must not be NaN")
        object.__setattr__(self, "value", float(self.value))

    def start(self) -> Tracker:  # noqa: D102
        return _TargetTracker(self.value)


class _TargetTracker:
    __slots__ = ("_first", "_target")

    def __init__(self, target: float) -> None:
        self._target = target
        self._first = math.nan

    def update(self, info: GenerationInfo) -> float:
        best = info.best_fun
        if best <= self._target:
            return 1.0
        if math.isnan(self._first):
            self._first = best
        span = self._first - self._target
        if not (math.isfinite(span) and math.isfinite(best)) or span <= 0.0:
            return 0.0
        return min(_clip((self._first - best) / span), _BELOW_ONE)

    def reason(self) -> str:
        return f"target fitness ({self._target:g}) reached"


@dataclass(frozen=True)
class Stall(Termination):
    """Stop when the best fitness has not improved by more than ``tol`` for ``n`` generations.

    Improvement is measured against the best fitness at the last improvement:
    ``best < reference - tol``.
    """

    n: int
    tol: float = 0.0

    def __post_init__(self) -> None:
        n = _check_count(self.n, "Stall.n")
        if n < 1:
            raise ConfigError(f"Stall.n must be >= 1, got {n}")
        tol = float(self.tol)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ConfigError(f"Stall.tol must be finite and >= 0, got {self.tol!r}")
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "tol", tol)

    def start(self) -> Tracker:  # noqa: D102
        return _StallTracker(self.n, self.tol)


class _StallTracker:
    __slots__ = ("_n", "_ref", "_since", "_tol")

    def __init__(self, n: int, tol: float) -> None:
        self._n = n
        self._tol = tol
        self._ref = math.inf
        self._since = -1

    def update(self, info: GenerationInfo) -> float:
        if self._since < 0 or info.best_fun < self._ref - self._tol:
            self._ref = info.best_fun
            self._since = info.nit
            return 0.0
        return _clip((info.nit - self._since) / self._n)

    def reason(self) -> str:
        return f"no improvement for {self._n} generations"


@dataclass(frozen=True)
class TimeBudget(Termination):
    """Stop once ``seconds`` have passed since the run started, on ``clock``.

    The budget is checked between generations, so a run overshoots it by at most one
    generation. With ``anticipate=True`` the run instead stops as soon as one more generation,
    expected to take as long as the latest one, would overrun the budget: the choice for a hard
    deadline such as a control period.

    Parameters
    ----------
    seconds : float
        Budget (s), > 0.
    clock : callable() -> float
        Monotonic clock in seconds; ``time.perf_counter`` by default. Tests pass a fake clock.
    anticipate : bool
        Stop one generation early rather than overrun.
    """

    seconds: float
    clock: Callable[[], float] = field(default=time.perf_counter, compare=False)
    anticipate: bool = False

    def __post_init__(self) -> None:
        s = float(self.seconds)
        if not (math.isfinite(s) and s > 0.0):
            raise ConfigError(f"TimeBudget.seconds must be finite and > 0, got {self.seconds!r}")
        object.__setattr__(self, "seconds", s)

    def start(self) -> Tracker:  # noqa: D102
        return _TimeTracker(self.seconds, self.clock, self.anticipate)


class _TimeTracker:
    __slots__ = ("_anticipate", "_clock", "_last", "_seconds", "_t0")

    def __init__(self, seconds: float, clock: Callable[[], float], anticipate: bool) -> None:
        self._seconds = seconds
        self._clock = clock
        self._anticipate = anticipate
        self._t0 = clock()
        self._last = self._t0

    def update(self, info: GenerationInfo) -> float:
        now = self._clock()
        used = now - self._t0
        if self._anticipate:
            used += now - self._last
            self._last = now
        return _clip(used / self._seconds)

    def reason(self) -> str:
        return f"time budget ({self._seconds:g} s) used"


class _Composite(Termination):
    parts: tuple[Termination, ...]

    def __init__(self, *parts: Termination) -> None:
        flat: list[Termination] = []
        for p in parts:
            if not isinstance(p, Termination):
                raise ConfigError(f"a termination criterion is expected, got {type(p).__name__}")
            flat.extend(p.parts if isinstance(p, _Composite) and type(p) is type(self) else (p,))
        if not flat:
            raise ConfigError(f"{type(self).__name__} needs at least one criterion")
        self.parts = tuple(flat)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(repr, self.parts))})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, _Composite)
            and type(other) is type(self)
            and other.parts == self.parts
        )

    def __hash__(self) -> int:
        return hash((type(self), self.parts))


class AnyOf(_Composite):
    """Stop when any of the criteria is met; progress is the largest of theirs."""

    def start(self) -> Tracker:  # noqa: D102
        return _CompositeTracker([p.start() for p in self.parts], require_all=False)


class AllOf(_Composite):
    """Stop when all of the criteria are met; progress is the smallest of theirs."""

    def start(self) -> Tracker:  # noqa: D102
        return _CompositeTracker([p.start() for p in self.parts], require_all=True)


class _CompositeTracker:
    __slots__ = ("_all", "_parts", "_values")

    def __init__(self, parts: list[Tracker], require_all: bool) -> None:
        self._parts = parts
        self._all = require_all
        self._values = [0.0] * len(parts)

    def update(self, info: GenerationInfo) -> float:
        # Every part sees every generation (Stall and TimeBudget keep per-generation state).
        values = self._values
        for k, part in enumerate(self._parts):
            values[k] = part.update(info)
        return min(values) if self._all else max(values)

    def reason(self) -> str:
        met = [p.reason() for p, v in zip(self._parts, self._values, strict=True) if v >= 1.0]
        return "; ".join(met)
