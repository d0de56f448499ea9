"""The closed-loop driver: a controller on the nonlinear helicopter, sample by sample.

One loop for every simulated experiment outside the real-time runtime: the step experiments
(:mod:`evoctl.control.experiment`), the report's LQR+I baseline on a run's scenario
(:mod:`evoctl.report.build`) and closed-loop identification data (``closed_loop_data`` fits its
interface: ``excitation`` is its added signal, ``voltages`` the delivered voltages it records).

One sample ``k`` at ``t_k = k Ts``: the plant changes listed for ``t <= t_k`` take effect, the
disturbance torques of ``t_k`` are applied, the reading ``y_k`` (taken at the end of the previous
sample, before ``u_k`` acts) and the true state are recorded, the controller computes
``u_k = C(r_k, y_k) + excitation_k``, the plant integrates ``Ts`` with ``u_k`` held (its
amplifiers saturate and the voltages they delivered are recorded), and a new reading is taken.
Arrays are time-major.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, HeliParams

FloatArray = npt.NDArray[np.float64]

__all__ = ["ClosedLoopRun", "Controller", "run_closed_loop"]


class Controller(Protocol):
    """What the driver needs of a controller: one output per sample."""

    def step(self, reference: Sequence[float], measurement: Sequence[float]) -> FloatArray:
        """Return ``[V_p, V_y]`` (V) for the references and the reading of this sample."""
        ...


class ClosedLoopRun(NamedTuple):
    """What :func:`run_closed_loop` recorded, one row per sample."""

    t: FloatArray
    """Sample times (n,) (s), ``k Ts`` from the reset."""
    reference: FloatArray
    """References (n, 2) ``[pitch_ref, yaw_ref]`` (rad)."""
    measured: FloatArray
    """Readings (n, 2) ``[pitch, yaw]`` (rad) at ``t_k``, before ``u_k`` acts."""
    states: FloatArray
    """True states (n, 4) ``[theta, psi, theta_dot, psi_dot]`` (rad, rad/s) at ``t_k``."""
    voltages: FloatArray
    """Voltages (n, 2) ``[V_p, V_y]`` (V) the amplifiers delivered over ``[t_k, t_k + Ts)``."""


def run_closed_loop(
    plant: Heli2DOF,
    controller: Controller,
    n: int,
    ts: float,
    *,
    theta0: float = THETA_MIN,
    reference: FloatArray | Callable[[float], Sequence[float]] | None = None,
    excitation: FloatArray | None = None,
    disturbance: Callable[[float], tuple[float, float]] | None = None,
    plant_changes: Sequence[tuple[float, HeliParams]] = (),
) -> ClosedLoopRun:
    """Reset the plant at rest at pitch ``theta0`` and run ``n`` samples in closed loop.

    Parameters
    ----------
    plant : Heli2DOF
        The plant (its parameters, sensors and noise source as configured); it is reset.
    controller : Controller
        Stepped once per sample with the reference and the reading; not reset here.
    n : int
        Samples, >= 1.
    ts : float
        Sample period (s), > 0.
    theta0 : float
        Initial pitch (rad), yaw 0, at rest; the lower stop by default.
    reference : ndarray (n, 2) or callable, optional
        References per sample (rad), or a function of ``t_k`` returning them; 0 by default.
    excitation : ndarray (n, 2), optional
        Voltages (V) added to the controller's output (identification excitation).
    disturbance : callable, optional
        ``disturbance(t_k) -> (tau_p, tau_y)`` (N m), applied from ``t_k`` on.
    plant_changes : sequence of (float, HeliParams)
        New parameters taking effect at the first sample at or after each time (s), in time
        order.

    Returns
    -------
    ClosedLoopRun
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ConfigError(f"n must be an integer >= 1, got {n!r}")
    if not (isinstance(ts, int | float) and np.isfinite(ts) and ts > 0.0):
        raise ConfigError(f"ts must be a finite period > 0 (s), got {ts!r}")
    t: FloatArray = np.arange(n, dtype=np.float64) * float(ts)
    if reference is None:
        ref = np.zeros((n, 2))
    elif callable(reference):
        ref = np.array([tuple(reference(float(tk))) for tk in t], dtype=np.float64)
    else:
        ref = np.asarray(reference, dtype=np.float64)
    if ref.shape != (n, 2):
        raise ConfigError(f"reference must have shape ({n}, 2), got {ref.shape}")
    if excitation is not None and np.shape(excitation) != (n, 2):
        raise ConfigError(f"excitation must have shape ({n}, 2), got {np.shape(excitation)}")
    changes = sorted(plant_changes, key=lambda c: c[0])
    measured = np.empty((n, 2))
    states = np.empty((n, 4))
    volts = np.empty((n, 2))
    meas = plant.reset(theta0=theta0)
    for k in range(n):
        tk = float(t[k])
        while changes and changes[0][0] <= tk + 1e-9:
            plant.set_params(changes.pop(0)[1])
        if disturbance is not None:
            plant.apply_disturbance(*disturbance(tk))
        measured[k] = (meas.pitch, meas.yaw)
        states[k] = plant.state[:4]
        u = controller.step(ref[k], meas)
        if excitation is not None:
            u = u + excitation[k]
        plant.step(u, ts)
        volts[k] = plant.applied_voltages
        meas = plant.measure()
    return ClosedLoopRun(t, ref, measured, states, volts)
