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
    fig = figures.disturbance_figure(
        t, ang, ang, [(0.5, "pitch +0.4 N m"), (1.5, "yaw +0.3 N m")], baseline=ang
    )
    assert len(fig.axes) == 4  # pitch and yaw, one column per disturbance
    ymax = fig.axes[0].get_ylim()[1]
    assert ymax > 9.0  # plotted in degrees, not radians
    buf = io.BytesIO()
    figures.save_figure(fig, buf)
    assert buf.getvalue()[:4] == b"\x89PNG"


def test_no_pyplot_figures_left_open() -> None:
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    figures.convergence_figure([figures.InstanceHistory(0, None, None)], [1.0])
    figures.loop_timing_figure(Ts=0.01, overruns=0)
    assert plt.get_fignums() == before


def test_each_disturbance_gets_its_own_span_and_plant_changes_are_marked() -> None:
    t = np.arange(3000) * 0.01
    ang = np.zeros((3000, 2))
    fig = figures.disturbance_figure(
        t, ang, ang, [(5.0, "a"), (20.0, "b")], plant_changes=[21.0], before=1.0, after=5.0
    )
    spans = [ax.get_xlim() for ax in fig.axes[:2]]
    assert spans[0][0] >= 3.5 and spans[0][1] <= 10.5  # about 4-10 s, not the whole run
    marked = [
        k for k, ax in enumerate(fig.axes) if "plant change" in [x.get_label() for x in ax.lines]
    ]
    assert marked == [1, 3]  # pitch and yaw of the column that holds t = 21 s, not the other


def test_setpoint_and_disturbance_figures_refuse_when_there_is_nothing_to_show() -> None:
    t = np.arange(10) * 0.01
    ang = np.zeros((10, 2))
    for make in (figures.disturbance_figure, figures.setpoint_figure):
        try:
            make(t, ang, ang, [])
        except ValueError:
            continue
        raise AssertionError(f"{make.__name__} drew an empty figure")


def test_convergence_shows_three_instances_per_loop_with_a_colour_scale() -> None:
    rng = np.random.default_rng(0)
    hist = [
        figures.InstanceHistory(
            k,
            {"best": list(np.sort(rng.random(5))[::-1]), "mean": list(rng.random(5) + 1)},
            {"best": [3.0, 2.0], "mean": [4.0, 3.0]} if k % 50 == 0 else None,
        )
        for k in range(300)
    ]
    fig = figures.convergence_figure(hist, list(np.linspace(10, 120, 300)))
    bottom_ident = fig.axes[2]
    assert len(bottom_ident.get_lines()) == 6  # first, middle, last: best and mean each
    assert any(ax.get_label() == "<colorbar>" for ax in fig.axes)


def test_loop_timing_in_fast_mode_is_the_compute_panel_only() -> None:
    fig = figures.loop_timing_figure(
        Ts=0.01,
        overruns=0,
        instance_times=np.array([1.0, 2.0]),
        T_M=np.array([2e-4, 3e-4]),
        T_C=np.array([1.3e-3, np.nan]),
        budget=0.01,
    )
    assert len(fig.axes) == 1
    fig = figures.loop_timing_figure(
        Ts=0.01, overruns=3, loop_stats={"jitter_p50": 1e-5, "jitter_p99": 1e-4, "jitter_max": 1e-3}
    )
    assert len(fig.axes) == 2
