"""Bode figure of an identified model against the empirical frequency response of the data.

Like the paper's Figure 6: magnitude and phase of the four channels (pitch and yaw from the pitch
and yaw motors). Drawn with matplotlib's Agg backend into a file; never shown on screen.

References
----------
Tan, Cheong, Peng, Figure 6 (frequency response of the identified model vs. the real plant).
"""

from __future__ import annotations

import os

import numpy as np

from evoctl.ident.fit import FrequencyResponseEstimate
from evoctl.ident.preprocess import BandPass
from evoctl.models.linear import LinearModel
from evoctl.models.response import frequency_response

_CHANNELS = (
    (0, 0, "pitch / V_p"),
    (0, 1, "pitch / V_y"),
    (1, 0, "yaw / V_p"),
    (1, 1, "yaw / V_y"),
)


def _phase_deg(g: np.ndarray) -> np.ndarray:
    """Phase in degrees, wrapped into [-360, 0): the double integrator's phase lies below 0."""
    return np.asarray(np.mod(np.degrees(np.angle(g)), 360.0) - 360.0)


def plot_bode(
    path: str | os.PathLike[str],
    model: LinearModel,
    estimate: FrequencyResponseEstimate,
    *,
    ts: float,
    band: BandPass | None = None,
    w_range: tuple[float, float] = (0.5, 60.0),
    title: str = "Identified model vs. empirical frequency response",
) -> None:
    """Write the Bode magnitude (dB) and phase (deg) of ``model`` and ``estimate`` to ``path``.

    Parameters
    ----------
    path : str or path-like
        Output image file (the format follows the suffix, e.g. ``.png``).
    model : LinearModel
        Identified model, drawn as its ZOH equivalent at ``ts`` (what the sampled data see).
    estimate : FrequencyResponseEstimate
        From :func:`evoctl.ident.empirical_frequency_response`.
    ts : float
        Sampling period (s).
    band : BandPass, optional
        Shaded as the band of the fit.
    w_range : tuple of float
        Frequency axis limits (rad/s): in rad/s like the paper's Figure 6 and the run report.
    title : str
        Figure title.
    """
    # The object-oriented API with the Agg canvas: no pyplot state, no window, any thread.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w_model = np.geomspace(w_range[0], min(w_range[1], 0.499 * 2.0 * np.pi / ts), 400)
    g_model = frequency_response(model, w_model, ts=ts)
    w_est = 2.0 * np.pi * estimate.f  # the estimate comes in Hz (scipy.signal.csd)
    sel = (w_est >= w_range[0]) & (w_est <= w_range[1])
    w_emp = w_est[sel]
    g_emp = estimate.g[sel]
    fig = Figure(figsize=(15, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4, sharex=True)
    for col, (i, j, name) in enumerate(_CHANNELS):
        ax_m = axes[0, col]
        ax_p = axes[1, col]
        ax_m.semilogx(w_emp, 20 * np.log10(np.abs(g_emp[:, i, j])), ".", ms=4, label="data (H1)")
        ax_m.semilogx(w_model, 20 * np.log10(np.abs(g_model[:, i, j])), "-", label="model")
        ax_p.semilogx(w_emp, _phase_deg(g_emp[:, i, j]), ".", ms=4)
        ax_p.semilogx(w_model, _phase_deg(g_model[:, i, j]), "-")
        ax_m.set_title(name)
        ax_m.set_ylabel("magnitude (dB, rad/V)")
        ax_p.set_ylabel("phase (deg)")
        ax_p.set_xlabel("frequency (rad/s)")
        ax_p.set_ylim(-370, 10)
        ax_p.set_yticks([-360, -270, -180, -90, 0])
        for ax in (ax_m, ax_p):
            ax.grid(True, which="both", alpha=0.3)
            if band is not None:
                lo, hi = 2.0 * np.pi * band.low_hz, 2.0 * np.pi * band.high_hz
                ax.axvspan(lo, hi, color="0.9", zorder=0)
    axes[0, 0].legend(loc="lower left")
    fig.suptitle(title)
    fig.savefig(os.fspath(path), dpi=110)


__all__ = ["plot_bode"]
