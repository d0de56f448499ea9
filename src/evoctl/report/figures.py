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


def _mark_plant_changes(ax: Any, times: Sequence[float], lo: float, hi: float) -> None:
    inside = [x for x in times if lo <= x <= hi]
    _mark(ax, inside, "tab:purple", "plant change" if inside else None)


def _tracking_axes(
    ax: Any,
    t: FloatArray,
    angle: FloatArray,
    ref: FloatArray,
    baseline: tuple[FloatArray, FloatArray] | None,
    name: str,
) -> None:
    ax.plot(t, _deg(ref), color="k", lw=1.0, ls="--", label=f"{name} set point")
    ax.plot(t, _deg(angle), color="tab:blue", lw=1.6, label="evolved PID")
    if baseline is not None:
        ax.plot(baseline[0], _deg(baseline[1]), color="tab:green", lw=1.0, alpha=0.8, label="LQR+I")
    ax.set_ylabel(f"{name} (deg)")
    ax.grid(True, alpha=0.3)


def disturbance_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    disturbances: Sequence[tuple[float, str]],
    *,
    baseline: FloatArray | None = None,
    plant_changes: Sequence[float] = (),
    before: float = 1.0,
    after: float = 5.0,
    title: str = "",
) -> Figure:
    """Each disturbance on its own axes, a few seconds around it (paper's Figure 8).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time (s).
    angles : ndarray, shape (n, 2)
        Measured ``[pitch, yaw]`` (rad).
    refs : ndarray, shape (n, 2)
        ``[pitch_ref, yaw_ref]`` (rad).
    disturbances : sequence of (float, str)
        Start time (s) and a label (axis and torque) of each disturbance: one column each.
    baseline : ndarray, shape (n, 2), optional
        ``[pitch, yaw]`` (rad) of the LQR+I baseline on the same scenario, at the times ``t``.
    plant_changes : sequence of float
        Times (s) of plant changes, marked where they fall inside a column.
    before, after : float
        Span shown before and after each disturbance start (s).
    title : str, optional

    Returns
    -------
    Figure
        Two rows (pitch, yaw), one column per disturbance.
    """
    if not disturbances:
        raise ValueError("no disturbances to show")
    k = len(disturbances)
    fig = Figure(figsize=(max(6.0, 3.6 * k), 6.5), dpi=_DPI, layout="constrained")
    axes = np.asarray(fig.subplots(2, k, squeeze=False))
    for j, (t0, label) in enumerate(disturbances):
        sel = (t >= t0 - before) & (t <= t0 + after)
        for row, name in enumerate(("pitch", "yaw")):
            ax = axes[row, j]
            b = None if baseline is None else (t[sel], baseline[sel, row])
            _tracking_axes(ax, t[sel], angles[sel, row], refs[sel, row], b, name)
            _mark(ax, [t0], "tab:red", "disturbance")
            _mark_plant_changes(ax, plant_changes, t0 - before, t0 + after)
            if row == 0:
                ax.set_title(f"{label} at {t0:g} s", fontsize=10)
            else:
                ax.set_xlabel("time (s)")
            if j == 0 and row == 0:
                ax.legend(loc="best", fontsize=7)
    fig.suptitle(title or "Evolved controller under external disturbances")
    return fig


def setpoint_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    set_times: Sequence[float],
    *,
    baseline: FloatArray | None = None,
    plant_changes: Sequence[float] = (),
    before: float = 2.0,
    after: float = 7.0,
    gap: float = 10.0,
    title: str = "",
) -> Figure:
    """Tracking of changing set points, pitch and yaw (paper's Figure 9).

    Set-point changes less than ``gap`` apart form one sequence, drawn in a column of its own
    from ``before`` seconds before its first change to ``after`` seconds after its last, so
    that what happens between sequences (disturbances, a plant change) stays out of view.

    Parameters
    ----------
    t, angles, refs
        As for :func:`disturbance_figure`.
    set_times : sequence of float
        Times (s) of the set-point changes, marked.
    baseline : ndarray, shape (n, 2), optional
        The LQR+I baseline's ``[pitch, yaw]`` (rad) at the times ``t``.
    plant_changes : sequence of float
        Times (s) of plant changes, marked where they fall inside a column.
    before, after, gap : float
        Spans (s), see above.
    title : str, optional

    Returns
    -------
    Figure
        Two rows (pitch, yaw), one column per sequence of set-point changes.
    """
    if not set_times:
        raise ValueError("no set-point changes to show")
    times = sorted(set_times)
    groups: list[list[float]] = [[times[0]]]
    for x in times[1:]:
        if x - groups[-1][-1] <= gap:
            groups[-1].append(x)
        else:
            groups.append([x])
    widths = [g[-1] - g[0] + before + after for g in groups]
    fig = Figure(figsize=(12, 7), dpi=_DPI, layout="constrained")
    axes = np.asarray(
        fig.subplots(2, len(groups), squeeze=False, gridspec_kw={"width_ratios": widths})
    )
    for j, g in enumerate(groups):
        lo, hi = g[0] - before, g[-1] + after
        sel = (t >= lo) & (t <= hi)
        for row, name in enumerate(("pitch", "yaw")):
            ax = axes[row, j]
            b = None if baseline is None else (t[sel], baseline[sel, row])
            _tracking_axes(ax, t[sel], angles[sel, row], refs[sel, row], b, name)
            _mark(ax, g, "tab:red", "set-point change")
            _mark_plant_changes(ax, plant_changes, lo, hi)
            if row == 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_title(f"({'ab'[row]}) {name}", loc="left")
                ax.legend(loc="best", fontsize=7)
    fig.suptitle(title or "Evolved controller tracking changing set points")
    return fig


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


def _final_best(hist: dict[str, list[float]] | None) -> float:
    if not hist or not hist.get("best"):
        return float("nan")
    return float(hist["best"][-1])


def convergence_figure(histories: Sequence[InstanceHistory], times: Sequence[float]) -> Figure:
    """How the two genetic loops converge: per instance over the run, and within instances.

    Parameters
    ----------
    histories : sequence of InstanceHistory
        One per instance, in the order of ``times``.
    times : sequence of float
        The time (s) each instance ended.

    Returns
    -------
    Figure
        Top row: the best fitness each instance ended with, against time (identification
        criterion left, tuning ITAE right). Bottom row: best (solid) and mean (dashed) per
        generation of the first, a middle and the last instance of each loop, coloured by time.
    """
    if len(histories) != len(times):
        raise ValueError("one time per instance history is needed")
    fig = Figure(figsize=(12, 7.5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(2, 2)
    tt = np.asarray(times, dtype=float)
    t_end = float(tt.max()) if tt.size else 1.0
    cmap = colormaps["viridis"]
    for col, key, name, unit in (
        (0, "ident", "identification loop", "criterion (nat)"),
        (1, "tune", "control-tuning loop", "ITAE (rad s$^2$)"),
    ):
        have = [
            k for k, h in enumerate(histories) if getattr(h, key) and getattr(h, key).get("best")
        ]
        top, bottom = axes[0, col], axes[1, col]
        if not have:
            for ax in (top, bottom):
                ax.text(0.5, 0.5, "no GA history recorded", ha="center", transform=ax.transAxes)
        else:
            best = np.array([_final_best(getattr(histories[k], key)) for k in have])
            sc = top.scatter(tt[have], best, c=tt[have], cmap=cmap, vmin=0.0, vmax=t_end, s=10)
            top.set_title(f"{name}: final best of {len(have)} instances")
            top.set_xlabel("time (s)")
            picks = sorted({have[0], have[len(have) // 2], have[-1]})
            for k in picks:
                hist = getattr(histories[k], key)
                color = cmap(tt[k] / max(t_end, 1e-9))
                b = np.asarray(hist["best"], dtype=float)
                bottom.plot(np.arange(b.size), b, color=color, lw=1.6, label=f"t = {tt[k]:.1f} s")
                if hist.get("mean"):
                    m = np.asarray(hist["mean"], dtype=float)
                    bottom.plot(np.arange(m.size), m, color=color, lw=0.8, ls="--")
            bottom.set_title(f"{name}: per generation")
            if key == "tune":  # the mean of a tuning population spans decades above the best
                bottom.set_yscale("log")
            bottom.legend(fontsize=8, title="solid: best, dashed: mean", title_fontsize=8)
            fig.colorbar(sc, ax=[top, bottom], label="time (s)", shrink=0.8)
        top.set_ylabel(unit)
        bottom.set_ylabel(unit)
        bottom.set_xlabel("generation")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
    fig.suptitle("GA convergence")
    return fig


_PHASES = (
    ("release jitter", "jitter_p50", "jitter_p99", "jitter_max"),
    ("read", "read_p50", None, "read_max"),
    ("compute", "compute_p50", None, "compute_max"),
    ("write", "write_p50", None, "write_max"),
)


def loop_timing_figure(
    *,
    Ts: float,
    overruns: int,
    loop_stats: dict[str, Any] | None = None,
    instance_times: FloatArray | None = None,
    T_M: FloatArray | None = None,
    T_C: FloatArray | None = None,
    budget: float | None = None,
    note: str = "",
) -> Figure:
    """Loop timing: deadlines and phases in real time, the compute per instance in both modes.

    Parameters
    ----------
    Ts : float
        Nominal period (s).
    overruns : int
        Cycles missed in the run.
    loop_stats : dict, optional
        The loop statistics of a wall-clock run (``summary.json`` ``loop.details``: release
        jitter and read/compute/write durations, s). None in fast mode, where the clock is
        simulated and every period is ``Ts`` by construction: only the compute panel is drawn.
    instance_times, T_M, T_C : ndarray, shape (k,), optional
        End time (s) and measured compute times (s) of each instance.
    budget : float, optional
        The compute time an instance is allowed (s): in fast mode the modelled latency charged
        to simulated time; drawn as a line.
    note : str, optional
        The figure's title.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(12 if loop_stats else 8, 4.5), dpi=_DPI, layout="constrained")
    axes: list[Any] = list(np.ravel(fig.subplots(1, 2 if loop_stats else 1, squeeze=False)))
    if loop_stats:
        ax = axes.pop(0)
        x = np.arange(len(_PHASES))
        for offset, col, label in ((-0.27, 1, "median"), (0.0, 2, "p99"), (0.27, 3, "max")):
            keys = [row[col] for row in _PHASES]
            values = [float(loop_stats.get(k, np.nan)) * 1e6 if k else np.nan for k in keys]
            ax.bar(x + offset, values, width=0.27, label=label)
        ax.axhline(Ts * 1e6, color="k", ls="--", lw=1, label=f"Ts = {Ts * 1e3:g} ms")
        ax.set_xticks(x, [row[0] for row in _PHASES])
        ax.set_yscale("log")
        ax.set_ylabel("time (us)")
        ax.set_title(f"deadlines and phases (wall clock): {overruns} overruns")
        ax.legend(fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    ax = axes[0]
    if instance_times is not None and T_M is not None and T_C is not None and T_M.size:
        ax.plot(instance_times, T_M * 1e3, ".", ms=4, label="T_M (identification)")
        ax.plot(instance_times, T_C * 1e3, "o", ms=5, mfc="none", label="T_C (tuning)")
        if budget is not None:
            ax.axhline(budget * 1e3, color="tab:red", ls="--", lw=1, label="charged latency")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no instance ended", ha="center", transform=ax.transAxes)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("compute time per instance (ms)")
    ax.set_title("measured compute per instance (paper: T_M = 20 s, T_C = 30 s)")
    ax.grid(True, alpha=0.3)
    fig.suptitle(note or "Loop timing")
    return fig
