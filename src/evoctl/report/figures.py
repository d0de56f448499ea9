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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from evoctl.control.pid import DecoupledGains
from evoctl.models.linear import LinearModel

__all__ = [
    "CHANNELS",
    "GAIN_NAMES",
    "InstanceHistory",
    "Push",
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
    """Mark the plant changes that fall inside ``[lo, hi]`` (s) on ``ax``."""
    inside = [t for t in times if lo <= t <= hi]
    for i, t in enumerate(inside):
        ax.axvline(t, color="tab:brown", lw=1.4, ls="-.", label="plant change" if i == 0 else None)


class Push(NamedTuple):
    """A disturbance of the scenario, for :func:`disturbance_figure`."""

    t: float
    """Start (s)."""
    axis: str
    """``"pitch"`` or ``"yaw"``."""
    torque: float
    """Torque (N m)."""
    duration: float
    """Length (s)."""


def disturbance_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    pushes: Sequence[Push],
    *,
    baseline: tuple[FloatArray, FloatArray] | None = None,
    plant_changes: Sequence[float] = (),
    before: float = 2.0,
    after: float = 6.0,
    title: str = "",
) -> Figure:
    """Each disturbance on its own axes: the pushed axis around it, PID and LQR+I (Figure 8).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time (s).
    angles : ndarray, shape (n, 2)
        Measured ``[pitch, yaw]`` (rad).
    refs : ndarray, shape (n, 2)
        ``[pitch_ref, yaw_ref]`` (rad).
    pushes : sequence of Push
        The disturbances, one panel each; the push is shaded.
    baseline : tuple (t_b, angles_b), optional
        The LQR+I baseline on the same scenario: times (s) and ``[pitch, yaw]`` (rad).
    plant_changes : sequence of float
        Times of plant changes (s), marked where they fall inside a panel.
    before, after : float
        Span shown before and after each push's start (s).
    title : str, optional

    Returns
    -------
    Figure

    Raises
    ------
    ValueError
        Without pushes or samples.
    """
    if not pushes or t.size < 2:
        raise ValueError("no disturbance within the run")
    ncols = min(4, len(pushes))
    nrows = -(-len(pushes) // ncols)
    fig = Figure(figsize=(3.6 * ncols + 1.0, 3.2 * nrows + 0.8), dpi=_DPI, layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, push in zip(axes, pushes, strict=False):
        k = 0 if push.axis == "pitch" else 1
        lo, hi = push.t - before, push.t + after
        sel = (t >= lo) & (t <= hi)
        ax.plot(t[sel] - push.t, _deg(refs[sel, k]), color="k", lw=1.0, ls="--", label="set point")
        ax.plot(
            t[sel] - push.t, _deg(angles[sel, k]), color="tab:blue", lw=1.6, label="evolved PID"
        )
        if baseline is not None:
            tb, yb = baseline
            sb = (tb >= lo) & (tb <= hi)
            ax.plot(tb[sb] - push.t, _deg(yb[sb, k]), color="tab:green", lw=1.2, label="LQR+I")
        ax.axvspan(0.0, push.duration, color="tab:red", alpha=0.15, label="push")
        _mark_plant_changes(ax, [x - push.t for x in plant_changes], -before, after)
        ax.set_title(f"{push.axis} {push.torque:+g} N m at {push.t:g} s", fontsize=10)
        ax.set_xlabel("time from the push (s)")
        ax.set_ylabel(f"{push.axis} (deg)")
        ax.grid(True, alpha=0.3)
    for ax in axes[len(pushes) :]:
        ax.set_axis_off()
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title or "Disturbance rejection: each push, evolved PID against LQR+I")
    return fig


def setpoint_figure(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    set_times: Sequence[float],
    *,
    baseline: tuple[FloatArray, FloatArray] | None = None,
    plant_changes: Sequence[float] = (),
    before: float = 2.0,
    after: float = 7.0,
    gap: float = 10.0,
    title: str = "",
) -> Figure:
    """Tracking of changing set points, pitch and yaw (paper's Figure 9).

    ``t``, ``angles``, ``refs``, ``baseline``, ``plant_changes`` and ``title`` are those of
    :func:`disturbance_figure`; the set-point change times ``set_times`` (s) are marked.
    Changes less than ``gap`` seconds apart form one sequence, drawn in a column of its own
    from ``before`` seconds before its first change to ``after`` seconds after its last, so
    that what happens between sequences (pushes, a plant change) stays out of this figure.

    Raises
    ------
    ValueError
        Without set-point changes or samples.
    """
    if not len(set_times) or t.size < 2:
        raise ValueError("no set-point change within the run")
    times = sorted(float(x) for x in set_times)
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
        for k, name in enumerate(("pitch", "yaw")):
            ax = axes[k, j]
            ax.plot(t[sel], _deg(refs[sel, k]), color="k", lw=1.0, ls="--", label="set point")
            ax.plot(t[sel], _deg(angles[sel, k]), color="tab:blue", lw=1.6, label="evolved PID")
            if baseline is not None:
                tb, yb = baseline
                bsel = (tb >= lo) & (tb <= hi)
                ax.plot(tb[bsel], _deg(yb[bsel, k]), color="tab:green", lw=1.0, label="LQR+I")
            _mark(ax, g, "tab:red", "set-point change")
            _mark_plant_changes(ax, plant_changes, lo, hi)
            ax.set_ylabel(f"{name} (deg)")
            ax.grid(True, alpha=0.3)
            if k == 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_title(f"({'ab'[k]}) {name}", loc="left")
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
    plant_changes: Sequence[float] = (),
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
    plant_changes : sequence of float
        Times of plant changes (s), marked on every panel.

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
        _mark_plant_changes(ax, plant_changes, 0.0, end_time)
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
            _mark_plant_changes(ax, plant_changes, 0.0, end_time)
            ax.set_ylabel(f"{axis_name} {gname} ({gain_units[gname]})")
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(
        "Model parameters and gains over time (purple: model replaced, olive: gains applied, "
        "brown: plant changed)"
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


def _best_matrix(
    histories: Sequence[InstanceHistory], key: str
) -> tuple[list[int], FloatArray] | None:
    """Best fitness per generation (rows) of the instances that ran loop ``key`` (columns)."""
    cols = [
        (k, np.asarray(getattr(h, key)["best"], dtype=float))
        for k, h in enumerate(histories)
        if getattr(h, key) and getattr(h, key).get("best")
    ]
    if not cols:
        return None
    n_gen = max(c.shape[0] for _, c in cols)
    out = np.full((n_gen, len(cols)), np.nan)
    for j, (_, c) in enumerate(cols):
        out[: c.shape[0], j] = c
    return [k for k, _ in cols], out


def convergence_figure(
    histories: Sequence[InstanceHistory],
    times: Sequence[float] | None = None,
    *,
    plant_changes: Sequence[float] = (),
) -> Figure:
    """GA convergence of both loops: three instances in full, and every instance as a colour map.

    Parameters
    ----------
    histories : sequence of InstanceHistory
        In time order.
    times : sequence of float, optional
        End time (s) of each instance; instance order by default.
    plant_changes : sequence of float
        Times of plant changes (s), marked on the colour maps.

    Returns
    -------
    Figure
        Columns: identification (eq. 5 criterion, lower is better), tuning (ITAE, log scale).
        Top: best and mean per generation of the first, a middle and the last instance.
        Bottom: best per generation (rows) of every instance (columns, at its time), coloured.
    """
    from matplotlib.colors import LogNorm

    fig = Figure(figsize=(13, 8), dpi=_DPI, layout="constrained")
    axes = fig.subplots(2, 2)
    x_all = np.asarray(
        times if times is not None else np.arange(len(histories)), dtype=float
    ).reshape(-1)
    for col, key, name in (
        (0, "ident", "identification loop: criterion (eq. 5)"),
        (1, "tune", "control-tuning loop: ITAE (eq. 9)"),
    ):
        top, bottom = axes[0, col], axes[1, col]
        found = _best_matrix(histories, key)
        if found is None:
            for ax in (top, bottom):
                ax.text(0.5, 0.5, "no GA history recorded", ha="center", transform=ax.transAxes)
            top.set_title(name)
            continue
        idx, best = found
        picks = sorted({idx[0], idx[len(idx) // 2], idx[-1]})
        for k, color in zip(picks, ("tab:blue", "tab:orange", "tab:green"), strict=False):
            hist = getattr(histories[k], key)
            label = f"instance {histories[k].instance} (t = {x_all[k]:.1f} s)"
            b = np.asarray(hist["best"], dtype=float)
            top.plot(np.arange(b.size), b, color=color, lw=1.6, label=label + ", best")
            if hist.get("mean"):
                m = np.asarray(hist["mean"], dtype=float)
                top.plot(np.arange(m.size), m, color=color, lw=0.9, ls="--", label="mean")
        if key == "tune":
            top.set_yscale("log")
        top.set_title(name)
        top.set_xlabel("generation")
        top.set_ylabel("fitness")
        top.grid(True, alpha=0.3)
        top.legend(fontsize=7, loc="best")
        x = x_all[idx]
        edges = np.concatenate(
            [
                [x[0] - 0.5 * (x[1] - x[0]) if x.size > 1 else x[0] - 0.5],
                0.5 * (x[1:] + x[:-1]),
                [x[-1] + 0.5 * (x[-1] - x[-2]) if x.size > 1 else x[-1] + 0.5],
            ]
        )
        finite = best[np.isfinite(best)]
        norm = None
        if key == "tune" and finite.size and np.all(finite > 0):
            norm = LogNorm(vmin=float(finite.min()), vmax=float(finite.max()))
        mesh = bottom.pcolormesh(
            edges, np.arange(best.shape[0] + 1) - 0.5, best, cmap="viridis", norm=norm
        )
        fig.colorbar(mesh, ax=bottom, label="best fitness (darker is better)")
        _mark_plant_changes(bottom, plant_changes, float(edges[0]), float(edges[-1]))
        bottom.set_xlabel("instance end time (s)" if times is not None else "instance")
        bottom.set_ylabel("generation")
        bottom.set_title(f"best per generation, {len(idx)} instances")
        if any(edges[0] <= x <= edges[-1] for x in plant_changes):
            bottom.legend(fontsize=7, loc="upper right")
    fig.suptitle("GA convergence")
    return fig


def loop_timing_figure(
    periods: FloatArray | None,
    Ts: float,
    overruns: int,
    *,
    instance_times: FloatArray | None = None,
    T_M: FloatArray | None = None,
    T_C: FloatArray | None = None,
    paper_T_M: float = 20.0,
    paper_T_C: float = 30.0,
    note: str = "",
) -> Figure:
    """Loop timing: the periods (real time) or the compute per instance (fast mode), and T_M, T_C.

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
        End time (s) and compute times (s) of each instance.
    paper_T_M, paper_T_C : float
        The paper's times per instance (s), marked for comparison.
    note : str, optional
        A line of text written on the figure.

    Returns
    -------
    Figure
        Right: T_M and T_C of each instance over time (log scale) against one sample period
        (the budget within which an outcome acts at the next sample) and the paper's times.
        Left, real time: histogram of the loop periods; fast mode: histogram of
        ``T_M + T_C`` per instance against ``Ts``.
    """
    fig = Figure(figsize=(12, 4.5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, 2)
    have = instance_times is not None and T_M is not None and T_C is not None and T_M.size > 0
    ax = axes[0]
    if periods is not None and periods.size:
        ax.hist(periods * 1e3, bins=60, color="tab:blue", log=True)
        ax.axvline(Ts * 1e3, color="k", ls="--", lw=1, label=f"Ts = {Ts * 1e3:g} ms")
        ax.set_xlabel("period (ms)")
        ax.set_ylabel("samples")
        ax.legend(fontsize=8)
        ax.set_title(f"loop period (wall clock), {overruns} overruns")
    elif have:
        assert T_M is not None and T_C is not None
        total = (np.nan_to_num(T_M) + np.nan_to_num(T_C)) * 1e3
        over = int(np.count_nonzero(total > Ts * 1e3))
        # log-spaced bins: the first instances (kernels loading) take 100x the others
        pos = total[total > 0]
        lo = min(float(pos.min()) if pos.size else Ts * 1e3, Ts * 1e3) / 2
        hi = max(float(total.max()), Ts * 1e3) * 2
        ax.hist(np.clip(total, lo, None), bins=np.geomspace(lo, hi, 40), color="tab:blue")
        ax.set_xscale("log")
        ax.axvline(Ts * 1e3, color="k", ls="--", lw=1, label=f"budget: Ts = {Ts * 1e3:g} ms")
        ax.set_xlabel("T_M + T_C per instance (ms, log scale)")
        ax.set_ylabel("instances")
        ax.legend(fontsize=8)
        ax.set_title(f"compute per instance (simulated clock): {over} of {total.size} over Ts")
    else:
        ax.text(0.5, 0.5, "no loop periods and no instances", ha="center", transform=ax.transAxes)
        ax.set_title("loop timing")
    ax = axes[1]
    if have:
        assert instance_times is not None and T_M is not None and T_C is not None
        ax.semilogy(instance_times, T_M, ".", color="tab:orange", label="T_M (identification)")
        tuned = T_C > 0
        ax.semilogy(instance_times[tuned], T_C[tuned], ".", color="tab:green", label="T_C (tuning)")
        ax.axhline(Ts, color="k", ls="--", lw=1, label=f"one period Ts = {Ts:g} s")
        ax.axhline(
            paper_T_M, color="tab:orange", ls=":", lw=1, label=f"paper T_M = {paper_T_M:g} s"
        )
        ax.axhline(paper_T_C, color="tab:green", ls=":", lw=1, label=f"paper T_C = {paper_T_C:g} s")
        ax.set_xlabel("instance end time (s)")
        ax.legend(fontsize=7, loc="center right")
    else:
        ax.text(0.5, 0.5, "no instance ended", ha="center", transform=ax.transAxes)
        ax.set_xlabel("instance end time (s)")
    ax.set_ylabel("compute time (s)")
    ax.set_title("T_M and T_C per instance")
    ax.grid(True, alpha=0.3, which="both")
    fig.suptitle(note or "Loop timing")
    return fig
