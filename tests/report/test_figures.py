"""The figure functions draw labelled axes and leave pyplot alone."""

from __future__ import annotations

import io

import numpy as np

from evoctl.models import frequency_response, from_params, step_response
from evoctl.plants.heli2dof import get_params
from evoctl.report import figures


def _labels(fig) -> list[tuple[str, str]]:
    return [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]


def test_bode_and_step_axes_have_units() -> None:
    m = from_params(get_params("quanser-2006"))
    w = np.logspace(-1, 2, 50)
    fig = figures.bode_figure(w, frequency_response(m, w), frequency_response(m, w))
    assert len(fig.axes) == 8
    assert all("(" in y for _, y in _labels(fig))
    assert any("rad/s" in x for x, _ in _labels(fig))
    t = np.linspace(0, 2, 50)
    fig = figures.step_figure(t, [step_response(m, t, j) for j in (0, 1)])
    assert all("deg" in y for _, y in _labels(fig))


def test_tracking_in_degrees_and_png() -> None:
    t = np.arange(200) * 0.01
    ang = np.column_stack([np.full(200, np.radians(10.0)), np.zeros(200)])
    fig = figures.disturbance_figure(t, ang, ang, [0.5])
    ymax = fig.axes[0].get_ylim()[1]
    assert ymax > 9.0  # plotted in degrees, not radians
    buf = io.BytesIO()
    figures.save_figure(fig, buf)
    assert buf.getvalue()[:4] == b"\x89PNG"


def test_no_pyplot_figures_left_open() -> None:
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    figures.convergence_figure([figures.InstanceHistory(0, None, None)])
    figures.loop_timing_figure(None, 0.01, 0)
    assert plt.get_fignums() == before
