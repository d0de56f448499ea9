"""The report's figures: one function per figure, each returning a matplotlib Figure.

The functions take plain data (arrays in SI units and radians, models, event times) and draw
angles in degrees. They use :class:`matplotlib.figure.Figure` directly, never pyplot, so nothing
global is touched and nothing is shown; :func:`save_figure` writes a PNG with the Agg renderer.

References
----------
Tan, Cheong and Peng, section 4: Figure 6 (frequency responses of the identified model against
the plant), Figure 7 (open-loop step responses), Figure 8 (disturbances), Figure 9 (set points).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import numpy as np
import numpy.typing as npt
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from evoctl.control.pid import DecoupledGains
from evoctl.models.linear import LinearModel

__all__ = [
    "CHANNELS",
    "GAIN_NAMES",
    "InstanceHistory",
    "bode_figure",
    "convergence_figure",
    "disturbance_figure",
    "loop_timing_figure",
    "params_timeline_figure",
    "save_figure",
    "setpoint_figure",
    "step_figure",
]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]

CHANNELS = (
    ((0, 0), "pitch / $V_p$"),
    ((0, 1), "pitch / $V_y$"),
    ((1, 0), "yaw / $V_p$"),
    ((1, 1), "yaw / $V_y$"),
)
"""The four channels ``((output, input), label)``: G11, G12, G21, G22 of the paper's Figure 6."""

GAIN_NAMES = ("kp", "ki", "kd")
"""The PID gains per axis (eq. 6), in plot order."""

_DPI = 100
_MODEL_STYLE = {"color": "tab:blue", "lw": 1.8, "label": "identified model"}
_TRUE_STYLE = {"color": "tab:red", "lw": 1.4, "ls": "--", "label": "plant (true linearisation)"}
_EMP_STYLE = {
    "color": "0.35",
    "marker": ".",
    "ls": "none",
    "ms": 3,
    "label": "plant (empirical, from data)",
}


def save_figure(fig: Figure, path: str | os.PathLike[str] | BinaryIO) -> None:
    """Write ``fig`` as a PNG with the Agg renderer to a file path or a binary file object."""
    FigureCanvasAgg(fig)
    target = Path(path) if isinstance(path, str | os.PathLike) else path
    fig.savefig(target, format="png", dpi=_DPI)


def _deg(x: npt.ArrayLike) -> FloatArray:
    return np.degrees(np.asarray(x, dtype=np.float64))


def _mark(ax: Any, times: Sequence[float], color: str, label: str | None = None) -> None:
    for i, t in enumerate(times):
        ax.axvline(t, color=color, lw=0.9, ls=":", label=label if i == 0 else None)


def bode_figure(
    omega: FloatArray,
    model_response: ComplexArray,
    true_response: ComplexArray | None = None,
    empirical: tuple[FloatArray, ComplexArray] | None = None,
    *,
    title: str = "",
) -> Figure:
    """Bode magnitude and phase of the identified model against the plant, four channels.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Frequencies (rad/s) of ``model_response`` and ``true_response``.
    model_response : ndarray, shape (n, 2, 2), complex
        ``G[i, output, input]`` of the identified model (rad/V),
        :func:`evoctl.models.frequency_response`.
    true_response : ndarray, shape (n, 2, 2), complex, optional
        The plant's true linearisation at the same frequencies (when the plant is simulated).
    empirical : tuple (omega_e, G_e), optional
        An empirical estimate from data: frequencies (rad/s), shape (m,), and responses, shape
        (m, 2, 2); NaN entries are skipped.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
        Two rows of four panels: magnitude (dB) and phase (deg) against frequency (rad/s).
    """
    fig = Figure(figsize=(14, 6.5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(2, 4, sharex=True)
    for col, ((i, j), label) in enumerate(CHANNELS):
        ax_m, ax_p = axes[0, col], axes[1, col]
        ax_m.semilogx(omega, 20 * np.log10(np.abs(model_response[:, i, j])), **_MODEL_STYLE)
        ax_p.semilogx(omega, np.degrees(np.angle(model_response[:, i, j])), **_MODEL_STYLE)
        if true_response is not None:
            ax_m.semilogx(omega, 20 * np.log10(np.abs(true_response[:, i, j])), **_TRUE_STYLE)
            ax_p.semilogx(omega, np.degrees(np.angle(true_response[:, i, j])), **_TRUE_STYLE)
        if empirical is not None:
            w_e, g_e = empirical
            g = g_e[:, i, j]
            ok = np.isfinite(g) & (np.abs(g) > 0)
            ax_m.semilogx(w_e[ok], 20 * np.log10(np.abs(g[ok])), **_EMP_STYLE)
            ax_p.semilogx(w_e[ok], np.degrees(np.angle(g[ok])), **_EMP_STYLE)
        ax_m.set_title(f"({'abcd'[col]}) {label}")
        ax_m.set_ylabel("magnitude (dB re 1 rad/V)")
        ax_p.set_ylabel("phase (deg)")
        ax_p.set_xlabel("frequency (rad/s)")
        ax_p.set_ylim(-200, 200)
        ax_p.set_yticks([-180, -90, 0, 90, 180])
        for ax in (ax_m, ax_p):
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlim(float(omega[0]), float(omega[-1]))
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(title or "Frequency response of the identified model vs. the plant")
    return fig


def step_figure(
    t: FloatArray,
    model_steps: Sequence[FloatArray],
    true_steps: Sequence[FloatArray] | None = None,
    *,
    amplitude: float = 1.0,
    title: str = "",
) -> Figure:
    """Open-loop step responses of the identified model against the plant, four channels.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time since the step (s).
    model_steps : sequence of two ndarrays, shape (n, 2)
        ``[pitch, yaw]`` (rad) after a step of ``V_p`` (first) and of ``V_y`` (second),
        :func:`evoctl.models.step_response`.
    true_steps : sequence of two ndarrays, shape (n, 2), optional
        The same for the plant's true linearisation.
    amplitude : float, optional
        Step height (V), for the labels.
    title : str, optional

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(12, 7), dpi=_DPI, layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for k, ((i, j), label) in enumerate(CHANNELS):
        ax = axes.flat[k]
        ax.plot(t, _deg(model_steps[j][:, i]), **_MODEL_STYLE)
        if true_steps is not None:
            ax.plot(t, _deg(true_steps[j][:, i]), **_TRUE_STYLE)
        ax.set_title(f"({'abcd'[k]}) {label}, {amplitude:g} V step")
        ax.set_ylabel(f"{'pitch' if i == 0 else 'yaw'} (deg)")
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time since the step (s)")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle(title or "Open-loop step response of the identified model vs. the plant")
    return fig


def _tracking_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    marks: Sequence[float],
    mark_label: str,
    baseline: tuple[FloatArray, FloatArray] | None,
    title: str,
) -> Figure:
    fig = Figure(figsize=(12, 7), dpi=_DPI, layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for k, name in enumerate(("pitch", "yaw")):
        ax = axes[k]
        ax.plot(t, _deg(refs[:, k]), color="k", lw=1.0, ls="--", label=f"{name} set point")
        ax.plot(t, _deg(angles[:, k]), color="tab:blue", lw=1.6, label=f"{name}, evolved PID")
        if baseline is not None:
            tb, yb = baseline
            ax.plot(tb, _deg(yb[:, k]), color="tab:green", lw=1.0, alpha=0.8, label="LQR+I")
        _mark(ax, marks, "tab:red", mark_label)
        ax.set_ylabel(f"{name} (deg)")
        ax.set_title(f"({'ab'[k]}) {name}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(title)
    return fig


def disturbance_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    disturbance_times: Sequence[float],
    *,
    baseline: tuple[FloatArray, FloatArray] | None = None,
    title: str = "",
) -> Figure:
    """Pitch and yaw with their set points during the disturbance segment (paper's Figure 8).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time (s).
    angles : ndarray, shape (n, 2)
        Measured ``[pitch, yaw]`` (rad).
    refs : ndarray, shape (n, 2)
        ``[pitch_ref, yaw_ref]`` (rad).
    disturbance_times : sequence of float
        Start times of the disturbances (s), marked by vertical lines.
    baseline : tuple (t_b, angles_b), optional
        The LQR+I baseline on the same scenario: times (s) and ``[pitch, yaw]`` (rad).
    title : str, optional

    Returns
    -------
    Figure
    """
    return _tracking_figure(
        t,
        angles,
        refs,
        disturbance_times,
        "disturbance",
        baseline,
        title or "Evolved controller under external disturbances",
    )


def setpoint_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    set_times: Sequence[float],
    *,
    baseline: tuple[FloatArray, FloatArray] | None = None,
    title: str = "",
) -> Figure:
    """Tracking of changing set points, pitch and yaw (paper's Figure 9).

    Parameters are those of :func:`disturbance_figure`, with the set-point change times
    ``set_times`` (s) marked.
    """
    return _tracking_figure(
        t,
        angles,
        refs,
        set_times,
        "set-point change",
        baseline,
        title or "Evolved controller tracking changing set points",
    )


def params_timeline_figure(
    model_times: FloatArray,
    models: Sequence[LinearModel],
    gain_times: FloatArray,
    gains: Sequence[DecoupledGains],
    *,
    end_time: float,
    replacement_times: Sequence[float] = (),
    retune_times: Sequence[float] = (),
    candidate_times: FloatArray | None = None,
    candidates: Sequence[LinearModel] = (),
    true_times: FloatArray | None = None,
    true_models: Sequence[LinearModel] = (),
) -> Figure:
    """Model parameters k11..a_y and the PID gains over time, replacements and retunes marked.

    Parameters
    ----------
    model_times : ndarray, shape (m,)
        Times (s) from which each model of ``models`` is in use (first: the initial model).
    models : sequence of LinearModel, length m
    gain_times : ndarray, shape (g,)
        Times (s) from which each gain set is live (first: the initial gains).
    gains : sequence of DecoupledGains, length g
    end_time : float
        End of the run (s); the last values are held to it.
    replacement_times, retune_times : sequence of float
        Model replacements and gain swaps (s), marked by vertical lines.
    candidate_times, candidates : optional
        The best model of every instance (markers).
    true_times, true_models : optional
        The plant's true linearisation over time (a dashed line).

    Returns
    -------
    Figure
        Six model panels and six gain panels.
    """
    fig = Figure(figsize=(14, 9), dpi=_DPI, layout="constrained")
    axes = fig.subplots(4, 3, sharex=True)
    units = ("rad/(s$^2$ V)",) * 4 + ("1/s", "1/s")
    t_m = np.append(np.asarray(model_times, dtype=float), end_time)
    for k, name in enumerate(LinearModel._fields):
        ax = axes.flat[k]
        vals = [m[k] for m in models]
        if vals:
            ax.step(t_m, [*vals, vals[-1]], where="post", color="tab:blue", label="model in use")
        if candidate_times is not None and len(candidates):
            ax.plot(
                candidate_times,
                [c[k] for c in candidates],
                "o",
                ms=3,
                color="tab:orange",
                label="instance best",
            )
        if true_times is not None and len(true_models):
            ax.step(
                true_times,
                [m[k] for m in true_models],
                where="post",
                color="tab:red",
                ls="--",
                lw=1,
                label="plant (true)",
            )
        _mark(ax, replacement_times, "tab:purple")
        ax.set_ylabel(f"{name} ({units[k]})")
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="best")
    t_g = np.append(np.asarray(gain_times, dtype=float), end_time)
    gain_units = {"kp": "V/rad", "ki": "1/s", "kd": "s"}
    for a, axis_name in enumerate(("pitch", "yaw")):
        for k, gname in enumerate(GAIN_NAMES):
            ax = axes.flat[6 + 3 * a + k]
            vals = [getattr(getattr(g, axis_name), gname) for g in gains]
            if vals:
                ax.step(t_g, [*vals, vals[-1]], where="post", color="tab:green")
            else:
                ax.text(0.5, 0.5, "no gains recorded", ha="center", transform=ax.transAxes)
            _mark(ax, retune_times, "tab:olive")
            ax.set_ylabel(f"{axis_name} {gname} ({gain_units[gname]})")
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(
        "Model parameters and gains over time (purple: model replaced, olive: gains applied)"
    )
    return fig


class InstanceHistory(NamedTuple):
    """GA progress of one optimisation instance, as in the ``instance`` events."""

    instance: int
    """Instance number."""
    ident: dict[str, list[float]] | None
    """Identification loop ``{"best": [...], "mean": [...]}`` per generation, or None."""
    tune: dict[str, list[float]] | None
    """Control-tuning loop ``{"best": [...], "mean": [...]}`` per generation, or None."""


def convergence_figure(histories: Sequence[InstanceHistory]) -> Figure:
    """GA best and mean fitness per generation of every instance, both loops.

    Parameters
    ----------
    histories : sequence of InstanceHistory

    Returns
    -------
    Figure
        Left: identification (criterion, lower is better); right: tuning (ITAE).
    """
    fig = Figure(figsize=(12, 5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, 2)
    n = max(1, len(histories))
    cmap = colormaps["viridis"]
    for ax, key, name in (
        (axes[0], "ident", "identification loop: criterion"),
        (axes[1], "tune", "control-tuning loop: ITAE"),
    ):
        drawn = False
        for k, h in enumerate(histories):
            hist = getattr(h, key)
            if not hist or not hist.get("best"):
                continue
            color = cmap(k / max(1, n - 1))
            best = np.asarray(hist["best"], dtype=float)
            gens = np.arange(best.shape[0])
            ax.plot(gens, best, color=color, lw=1.5, label="best" if not drawn else None)
            if hist.get("mean"):
                mean = np.asarray(hist["mean"], dtype=float)
                ax.plot(
                    np.arange(mean.shape[0]),
                    mean,
                    color=color,
                    lw=0.8,
                    ls="--",
                    label="mean" if not drawn else None,
                )
            drawn = True
        if not drawn:
            ax.text(0.5, 0.5, "no GA history recorded", ha="center", transform=ax.transAxes)
        ax.set_title(name)
        ax.set_xlabel("generation")
        ax.set_ylabel("fitness (criterion)" if key == "ident" else "ITAE (rad s$^2$)")
        ax.grid(True, alpha=0.3)
        if drawn:
            ax.legend(fontsize=8, title=f"{len(histories)} instances (colour: index)")
    fig.suptitle("GA convergence per instance")
    return fig


def loop_timing_figure(
    periods: FloatArray | None,
    Ts: float,
    overruns: int,
    *,
    instance_times: FloatArray | None = None,
    T_M: FloatArray | None = None,
    T_C: FloatArray | None = None,
    note: str = "",
) -> Figure:
    """Loop period histogram with overruns, or the charged compute time in fast mode.

    Parameters
    ----------
    periods : ndarray, shape (n,), or None
        Measured periods between samples (s); None in fast mode (a simulated clock has no
        wall-clock periods).
    Ts : float
        Nominal period (s), marked.
    overruns : int
        Cycles missed in the run.
    instance_times, T_M, T_C : ndarray, shape (k,), optional
        End time (s) and charged compute times (s) of each instance, drawn as bars.
    note : str, optional
        A line of text written on the figure.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(12, 4.5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, 2)
    ax = axes[0]
    if periods is not None and periods.size:
        ax.hist(periods * 1e3, bins=60, color="tab:blue", log=True)
        ax.axvline(Ts * 1e3, color="k", ls="--", lw=1, label=f"Ts = {Ts * 1e3:g} ms")
        ax.set_xlabel("period (ms)")
        ax.set_ylabel("samples")
        ax.legend(fontsize=8)
        ax.set_title(f"loop period, {overruns} overruns")
    else:
        ax.text(
            0.5,
            0.5,
            "fast mode: simulated clock,\nno wall-clock loop periods"
            f"\n({overruns} overruns recorded)",
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
        ax.set_xlabel("period (ms)")
        ax.set_ylabel("samples")
        ax.set_title("loop period")
    ax = axes[1]
    if instance_times is not None and T_M is not None and T_C is not None and T_M.size:
        idx = np.arange(T_M.shape[0])
        ax.bar(idx - 0.2, T_M * 1e3, width=0.4, label="T_M (identification)")
        ax.bar(idx + 0.2, T_C * 1e3, width=0.4, label="T_C (tuning)")
        ax.set_xlabel("instance")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no instance ended", ha="center", transform=ax.transAxes)
        ax.set_xlabel("instance")
    ax.set_ylabel("charged compute time (ms)")
    ax.set_title("compute time per instance (paper: T_M = 20 s, T_C = 30 s)")
    ax.grid(True, alpha=0.3)
    fig.suptitle(note or "Loop timing")
    return fig
