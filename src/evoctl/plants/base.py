"""The plant seam: what every simulated helicopter offers, and the contract that checks it.

A :class:`Plant` is a running two-input, two-output plant with a true state: hold the voltages
``[V_p, V_y]`` for a sample period (:meth:`Plant.step`), read the sensors (:meth:`Plant.measure`).
:func:`check_plant` exercises an implementation the way Gymnasium's ``check_env`` does: it runs the
plant through short experiments and raises :class:`PlantContractError` at the first broken rule.
The test suite runs it over every plant implementation and configuration.

References
----------
docs/architecture.md, "Conventions ..." and "Layers"; docs/plant.md, "Signals and
conventions" (signs, stops, amplifier limits).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, V_P_MAX, V_Y_MAX
from evoctl.plants.sensors import Measurement


@runtime_checkable
class Plant(Protocol):
    """A running simulated helicopter (state ``[theta, psi, theta_dot, psi_dot]``, SI units)."""

    @property
    def time(self) -> float:
        """Plant time since the last reset (s)."""
        ...

    @property
    def state(self) -> npt.NDArray[np.float64]:
        """True state ``[theta, psi, theta_dot, psi_dot]`` (rad, rad/s), shape (4,), a copy."""
        ...

    def reset(self) -> Measurement:
        """Start a run at rest on the lower stop at time 0; return the first reading."""
        ...

    def step(self, u: Sequence[float] | npt.NDArray[np.float64], duration: float) -> None:
        """Hold ``u = [V_p, V_y]`` (V) for ``duration`` s, then take a sensor sample."""
        ...

    def measure(self) -> Measurement:
        """Return the latest sensor reading (no side effects)."""
        ...

    def apply_disturbance(self, tau_p: float, tau_y: float) -> None:
        """Hold external disturbance torques (N m) from the next step on."""
        ...


class PlantContractError(AssertionError):
    """A plant implementation breaks the :class:`Plant` contract (raised by :func:`check_plant`)."""


def _fail(check: str, detail: str) -> PlantContractError:
    return PlantContractError(f"plant contract: {check}: {detail}")


def _check_reading(m: object, check: str) -> Measurement:
    if not isinstance(m, Measurement):
        raise _fail(check, f"a reading must be a Measurement, got {type(m).__name__}")
    if not all(isinstance(v, float) and math.isfinite(v) for v in m):
        raise _fail(check, f"a reading must hold four finite floats, got {m!r}")
    return m


def _check_state(plant: Plant, check: str) -> npt.NDArray[np.float64]:
    x = plant.state
    if not isinstance(x, np.ndarray) or x.shape != (4,) or x.dtype != np.float64:
        raise _fail(check, f"state must be a float64 array of shape (4,), got {x!r}")
    if not np.all(np.isfinite(x)):
        raise _fail(check, f"state must be finite, got {x.tolist()}")
    if not THETA_MIN <= x[0] <= THETA_MAX:
        raise _fail(check, f"pitch {x[0]!r} rad is beyond the stops")
    return x


def _run(
    plant: Plant, u: Sequence[float], n: int, ts: float, check: str
) -> npt.NDArray[np.float64]:
    """Reset, hold ``u`` for ``n`` steps of ``ts``; return the state trajectory (n + 1, 4)."""
    plant.reset()
    xs = [_check_state(plant, check)]
    for _ in range(n):
        plant.step(u, ts)
        _check_reading(plant.measure(), check)
        xs.append(_check_state(plant, check))
    return np.array(xs)


def check_plant(plant: Plant, *, ts: float = 0.01) -> None:
    """Check that ``plant`` keeps the plant contract; raise :class:`PlantContractError` if not.

    The checks, in order: the protocol's members exist; ``reset`` returns a finite
    :class:`~evoctl.plants.sensors.Measurement` at time 0 on the lower stop and ``measure`` repeats
    it without side effects; time advances by each step's duration; the state stays finite and
    within the pitch stops; unpowered, the helicopter rests on the lower stop; a positive pitch
    voltage raises the nose and a positive yaw voltage turns yaw positive; voltages beyond the
    amplifier limits act as the limits; non-finite voltages act as 0 V; the input array is not
    modified; a bad duration or disturbance raises :class:`~evoctl.errors.ConfigError` and
    changes nothing; a positive pitch disturbance lifts the nose; the physics is deterministic
    (same inputs after reset, same states); ``reset`` starts over.

    Parameters
    ----------
    plant : Plant
        The implementation under test, in any state; it is left reset.
    ts : float
        Sample period of the experiments (s).

    Raises
    ------
    PlantContractError
        Naming the first rule that is broken.

    References
    ----------
    Gymnasium, ``gymnasium.utils.env_checker.check_env`` (the pattern); docs/plant.md, "Signals and
    conventions".
    """
    if not isinstance(plant, Plant):
        missing = [
            name
            for name in ("time", "state", "reset", "step", "measure", "apply_disturbance")
            if not hasattr(plant, name)
        ]
        raise _fail("protocol", f"missing members {missing}")

    check = "reset"
    first = _check_reading(plant.reset(), check)
    if plant.time != 0.0:
        raise _fail(check, f"time after reset must be 0.0, got {plant.time!r}")
    x0 = _check_state(plant, check)
    if x0[0] != THETA_MIN or np.any(x0[1:] != 0.0):
        raise _fail(check, f"reset must start at rest on the lower stop, got {x0.tolist()}")
    if plant.measure() != first or plant.measure() != first or plant.time != 0.0:
        raise _fail("measure", "measure() must repeat the latest reading without side effects")

    check = "time"
    plant.step((0.0, 0.0), ts)
    plant.step((0.0, 0.0), 2.5 * ts)
    if not math.isclose(plant.time, 3.5 * ts, rel_tol=1e-12):
        raise _fail(check, f"time after steps of {ts} and {2.5 * ts} s is {plant.time!r}")

    n = max(1, round(0.5 / ts))
    rest = _run(plant, (0.0, 0.0), n, ts, "rest")
    if np.any(rest[:, 0] != THETA_MIN) or np.any(rest[:, 2] != 0.0):
        raise _fail("rest", "unpowered, the helicopter must rest exactly on the lower stop")

    up = _run(plant, (V_P_MAX, 0.0), n, ts, "pitch sign")
    if not up[-1, 0] > THETA_MIN + 0.05:
        raise _fail("pitch sign", f"full pitch voltage must raise the nose, pitch {up[-1, 0]!r}")
    yaw = _run(plant, (0.0, V_Y_MAX), n, ts, "yaw sign")
    if not yaw[-1, 1] > 0.01:
        raise _fail("yaw sign", f"positive yaw voltage must turn yaw positive, yaw {yaw[-1, 1]!r}")

    full = _run(plant, (V_P_MAX, V_Y_MAX), n, ts, "saturation")
    over = _run(plant, (1e6, 1e6), n, ts, "saturation")
    if not np.array_equal(full, over):
        raise _fail("saturation", "voltages beyond the limits must act as the limits")
    low = _run(plant, (-V_P_MAX, -V_Y_MAX), n, ts, "saturation")
    under = _run(plant, (-1e6, -1e6), n, ts, "saturation")
    if not np.array_equal(low, under):
        raise _fail("saturation", "voltages below the negative limits must act as the limits")

    # Over 3 s at full thrust the pitch reaches any stop it is driven to and must stay within.
    _run(plant, (V_P_MAX, 0.0), max(1, round(3.0 / ts)), ts, "stops")

    zero = _run(plant, (0.0, 0.0), n, ts, "non-finite input")
    for bad in ((math.nan, math.nan), (math.inf, -math.inf), (math.nan, 0.0)):
        got = _run(plant, bad, n, ts, "non-finite input")
        if not np.array_equal(zero, got):
            raise _fail("non-finite input", f"voltages {bad} must act as 0 V")

    check = "input not modified"
    plant.reset()
    u = np.array([5.0, 1.0])
    plant.step(u, ts)
    if u.tolist() != [5.0, 1.0]:
        raise _fail(check, f"step must not modify its input, got {u.tolist()}")

    check = "bad arguments"
    before, t_before = plant.state, plant.time
    for duration in (0.0, -ts, math.nan, math.inf):
        try:
            plant.step((1.0, 1.0), duration)
        except ConfigError:
            pass
        else:
            raise _fail(check, f"step duration {duration!r} must raise ConfigError")
    for torque in ((math.nan, 0.0), (0.0, math.inf)):
        try:
            plant.apply_disturbance(*torque)
        except ConfigError:
            pass
        else:
            raise _fail(check, f"disturbance {torque!r} must raise ConfigError")
    if not np.array_equal(plant.state, before) or plant.time != t_before:
        raise _fail(check, "a rejected call must change nothing")

    check = "disturbance"
    plant.reset()
    plant.apply_disturbance(5.0, 0.0)
    for _ in range(n):
        plant.step((0.0, 0.0), ts)
    if not plant.state[0] > THETA_MIN + 0.05:
        raise _fail(check, "a positive pitch disturbance torque must raise the nose")
    plant.apply_disturbance(0.0, 0.0)

    check = "determinism"
    seq = [(V_P_MAX * k / n, -2.0 + 4.0 * k / n) for k in range(n)]
    runs = []
    for _ in range(2):
        plant.reset()
        xs = []
        for v in seq:
            plant.step(v, ts)
            xs.append(plant.state)
        runs.append(np.array(xs))
    if not np.array_equal(runs[0], runs[1]):
        raise _fail(check, "the same inputs after reset must give the same states")

    check = "reset"
    plant.apply_disturbance(5.0, 1.0)
    again = _check_reading(plant.reset(), check)
    if again != first or plant.time != 0.0:
        raise _fail(check, "reset must start over with the first reading at time 0")
    for _ in range(n):
        plant.step((0.0, 0.0), ts)
    if not np.array_equal(plant.state, x0):
        raise _fail(check, "reset must clear the disturbance torques")
    plant.reset()


__all__ = ["Plant", "PlantContractError", "check_plant"]
