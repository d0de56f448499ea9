"""Quanser's LQR+I baseline on a run's scenario: its trajectory and its numbers per segment.

Every run simulates the baseline after its last sample (a compiled closed loop, some 25 ms for
120 s at 100 Hz) and writes its per-segment numbers beside the run's own in ``summary.json``
(:func:`with_baseline`, which remembers the last few: the runs of a campaign often share
one); the report draws its figures from the same trajectory
(:func:`simulate_baseline`), and campaigns read the numbers from the summary.

The baseline flies the run's scenario (set points, disturbances, plant changes) on the nonlinear
plant, from rest on the lower stop, without the identification excitation, designed for the
plant at the start and never retuned (docs/baseline.md). It reads the run's sensors: the same
encoder quantisation and sensor noise, the noise drawn from the stream the run's simulated plant
draws from (:func:`evoctl.runtime.streams.run_streams`), so that its voltage activity (mean
``|dV|`` per sample) is comparable with the PID's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from evoctl.control.lqr import quanser_lqri
from evoctl.metrics import Segment, segment_metrics
from evoctl.plants.drive import ClosedLoopRun, run_closed_loop
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, HeliParams
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig
from evoctl.runtime.fastpath import disturbance_table, reference_table
from evoctl.runtime.scenario import PlantEvent, Scenario
from evoctl.runtime.streams import run_streams

__all__ = [
    "BASELINE_FIELDS",
    "baseline_metrics",
    "params_at",
    "simulate_baseline",
    "with_baseline",
]

FloatArray = NDArray[np.float64]

BASELINE_FIELDS = {
    "itae_pitch": "itae_lqri_pitch",
    "itae_yaw": "itae_lqri_yaw",
    "max_abs_error_pitch_deg": "max_abs_error_lqri_pitch_deg",
    "max_abs_error_yaw_deg": "max_abs_error_lqri_yaw_deg",
    "mean_abs_du_pitch": "mean_abs_du_lqri_pitch",
    "mean_abs_du_yaw": "mean_abs_du_lqri_yaw",
}
"""A run's segment metric -> the name of the same metric of the baseline in ``summary.json``."""


def params_at(p0: HeliParams, scenario: Scenario | None, t: float) -> HeliParams:
    """Return the true parameters at ``t`` (s): the scenario's plant-event factors on ``p0``."""
    if scenario is None:
        return p0
    scales: dict[str, float] = {}
    for e in scenario.events:
        if e.t > t:
            break
        if isinstance(e, PlantEvent):
            scales.update(dict(e.scales))
    return p0._replace(**{k: getattr(p0, k) * f for k, f in scales.items()}) if scales else p0


def simulate_baseline(
    scenario: Scenario,
    p0: HeliParams,
    Ts: float,
    n: int,
    *,
    sensors: SensorConfig = ENCODER_SENSORS,
    seed: int | None = None,
    excitation: FloatArray | None = None,
) -> ClosedLoopRun:
    """Quanser's LQR+I on the nonlinear plant through ``n`` samples of the scenario.

    Parameters
    ----------
    scenario : Scenario
        Set points, disturbances and plant changes of the run.
    p0 : HeliParams
        The plant at the start (the controller is designed for it and never retuned).
    Ts : float
        Sample period (s).
    n : int
        Samples.
    sensors : SensorConfig
        The run's sensors (encoder quantisation on, no noise by default).
    seed : int, optional
        The run's seed, for the noise (the run's noise stream); used only with noise.
    excitation : ndarray, shape (n, 2), optional
        Voltages (V) added to the LQR+I's output, e.g. a run's identification excitation for a
        like-for-like comparison of voltage activity; None (the baseline of ``summary.json``
        and the report) leaves the excitation out.

    Returns
    -------
    ClosedLoopRun
        From rest on the lower stop.
    """
    changes = [
        (e.t, params_at(p0, scenario, e.t)) for e in scenario.events if isinstance(e, PlantEvent)
    ]
    t = np.arange(n, dtype=np.float64) * float(Ts)  # the driver's sample times
    rng = run_streams(seed).noise if sensors.has_noise else None
    return run_closed_loop(
        Heli2DOF(p0, sensors=sensors, rng=rng),
        quanser_lqri(p0, Ts),
        n,
        Ts,
        theta0=THETA_MIN,
        reference=reference_table(scenario, t),
        excitation=excitation,
        disturbance=disturbance_table(scenario, t),
        plant_changes=changes,
    )


def baseline_metrics(run: ClosedLoopRun, parts: Sequence[Segment]) -> list[dict[str, Any]]:
    """Return the baseline's segment metrics on ``parts``, named as in summary.json.

    Returns
    -------
    list of dict
        One per segment, the metrics of :data:`BASELINE_FIELDS` under their baseline names.
    """
    rows = segment_metrics(run.t, run.reference - run.measured, parts, run.voltages)
    return [{BASELINE_FIELDS[k]: row[k] for k in BASELINE_FIELDS} for row in rows]


def with_baseline(
    rows: list[dict[str, Any]],
    scenario: Scenario,
    Ts: float,
    n: int,
    *,
    sensors: SensorConfig = ENCODER_SENSORS,
    seed: int | None = None,
) -> list[dict[str, Any]]:
    """Return a run's segment rows with the baseline's metrics added (summary.json ``segments``).

    Parameters
    ----------
    rows : list of dict
        :func:`~evoctl.metrics.segment_metrics` of the run (``name``, ``t0``, ``t1``, ...).
    scenario, Ts, n, sensors, seed
        As for :func:`simulate_baseline`, with the scenario's initial plant; ``n`` the run's
        planned samples.

    Returns
    -------
    list of dict
        New rows: each run row followed by the baseline's fields of the same segment.
    """
    parts = tuple(Segment(str(r["name"]), float(r["t0"]), float(r["t1"])) for r in rows)
    if not parts or n < 1:
        return [dict(r) for r in rows]
    p0 = scenario.params()
    # everything simulate_baseline and baseline_metrics read; the seed only draws the noise
    noise_seed = seed if sensors.has_noise else None
    key: tuple[Any, ...] = (p0, scenario.events, float(Ts), int(n), sensors, noise_seed, parts)
    numbers = _CACHE.pop(key, None)
    if numbers is None:
        run = simulate_baseline(scenario, p0, Ts, n, sensors=sensors, seed=seed)
        numbers = baseline_metrics(run, parts)
    _CACHE[key] = numbers  # the newest last
    while len(_CACHE) > _CACHE_SIZE:
        del _CACHE[next(iter(_CACHE))]
    return [{**r, **b} for r, b in zip(rows, numbers, strict=True)]


_CACHE_SIZE = 16
_CACHE: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
""":func:`with_baseline`'s numbers by everything they depend on, the most recent last.

A campaign repeats a baseline wherever its cells share the plant, the scenario and the sensors
(a grid over learner or supervisor settings, or seeds without sensor noise): a worker then
simulates it once (some 25 ms of a ``paper`` run's 0.25 s), not per cell. The entries are
never handed out (each caller gets new dicts).
"""
