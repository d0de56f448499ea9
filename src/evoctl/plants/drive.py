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

A controller that offers its compiled closed loop (:class:`CompiledController`, e.g.
:class:`evoctl.control.lqr.LQRI`) on the simulator itself runs in compiled code between plant
changes: the same operations in the same order, the same sensor-noise rows, the same numbers
(``tests/plants/test_drive.py`` compares both paths byte for byte). Other controllers run sample
by sample in Python.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, HeliParams

FloatArray = npt.NDArray[np.float64]

__all__ = ["ClosedLoopRun", "CompiledController", "Controller", "run_closed_loop"]


class Controller(Protocol):
    """What the driver needs of a controller: one output per sample."""

    def step(self, reference: Sequence[float], measurement: Sequence[float]) -> FloatArray:
        """Return ``[V_p, V_y]`` (V) for the references and the reading of this sample."""
        ...


@runtime_checkable
class CompiledController(Protocol):
    """A controller with a compiled closed loop on :class:`~evoctl.plants.heli2dof.Heli2DOF`."""

    def closed_loop_kernel(self) -> tuple[Callable[..., int], FloatArray, FloatArray]:
        """Return ``(kernel, config, state)``.

        ``kernel`` has the signature of :func:`evoctl.control._lqr_kernels.closed_loop_lqri` and
        updates ``state`` in place.
        """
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
    disturbance: FloatArray | Callable[[float], tuple[float, float]] | None = None,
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
    disturbance : ndarray (n, 2) or callable, optional
        Torques ``(tau_p, tau_y)`` (N m) per sample, or ``disturbance(t_k)`` returning them,
        applied from ``t_k`` on.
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
    tau: FloatArray | None = None
    if callable(disturbance):
        tau = np.array([tuple(disturbance(float(tk))) for tk in t], dtype=np.float64)
    elif disturbance is not None:
        tau = np.asarray(disturbance, dtype=np.float64)
    if tau is not None and tau.shape != (n, 2):
        raise ConfigError(f"disturbance must have shape ({n}, 2), got {tau.shape}")
    changes = sorted(plant_changes, key=lambda c: c[0])
    measured = np.empty((n, 2))
    states = np.empty((n, 4))
    volts = np.empty((n, 2))
    meas = plant.reset(theta0=theta0)
    if type(plant) is Heli2DOF and isinstance(controller, CompiledController):
        _run_compiled(plant, controller, ts, ref, excitation, tau, changes, measured, states, volts)
        return ClosedLoopRun(t, ref, measured, states, volts)
    for k in range(n):
        tk = float(t[k])
        while changes and changes[0][0] <= tk + 1e-9:
            plant.set_params(changes.pop(0)[1])
        if tau is not None:
            plant.apply_disturbance(float(tau[k, 0]), float(tau[k, 1]))
        measured[k] = (meas.pitch, meas.yaw)
        states[k] = plant.state[:4]
        u = controller.step(ref[k], meas)
        if excitation is not None:
            u = u + excitation[k]
        plant.step(u, ts)
        volts[k] = plant.applied_voltages
        meas = plant.measure()
    return ClosedLoopRun(t, ref, measured, states, volts)


def _run_compiled(
    plant: Heli2DOF,
    controller: CompiledController,
    ts: float,
    ref: FloatArray,
    excitation: FloatArray | None,
    tau: FloatArray | None,
    changes: list[tuple[float, HeliParams]],
    measured: FloatArray,
    states: FloatArray,
    volts: FloatArray,
) -> None:
    """Run the loop of :func:`run_closed_loop` in compiled stretches between plant changes.

    Works on the plant's own arrays (this module's sibling ``Heli2DOF`` keeps them as
    ``_w, _p, _cfg, _s, _y``) and leaves the plant as the per-sample loop would: its time, its
    count of non-finite inputs, the noise rows used, the torques held.
    """
    n = ref.shape[0]
    d = float(ts)
    kernel, config, state = controller.closed_loop_kernel()
    coef = plant._coef.get(d)
    if coef is None:
        coef = plant._filter_for(d)
    exc = np.zeros((0, 2)) if excitation is None else np.ascontiguousarray(excitation, np.float64)
    torques = np.zeros((n, 2)) if tau is None else np.ascontiguousarray(tau)
    t = np.arange(n, dtype=np.float64) * d
    # the first sample of each plant change: where run_closed_loop's loop applies it
    starts = [int(np.searchsorted(t + 1e-9, tc, side="left")) for tc, _ in changes]
    ptime = np.array([plant._time])
    refs = np.ascontiguousarray(ref, dtype=np.float64)
    k = 0
    i = 0
    while k < n:
        while i < len(changes) and starts[i] <= k:
            plant.set_params(changes[i][1])
            i += 1
        end = min(starts[i], n) if i < len(changes) else n
        noise = plant.noise_ahead(end - k)
        plant._nonfinite += kernel(
            config, state, plant._w, plant._p, plant._cfg, plant._s, plant._y, coef, ptime,
            refs, exc, torques, noise, d, k, end, measured, states, volts,
        )  # fmt: skip
        plant.skip_noise(end - k)
        k = end
    plant._time = float(ptime[0])
    if tau is not None:
        plant.apply_disturbance(float(torques[n - 1, 0]), float(torques[n - 1, 1]))
