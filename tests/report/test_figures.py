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
    fig = figures.disturbance_figure(t, ang, ang, [figures.Push(0.5, "pitch", 0.4, 0.5)])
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


def _data_lines(ax) -> list:
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]


def test_each_disturbance_has_its_own_panel_with_both_controllers() -> None:
    t = np.arange(3000) * 0.01
    ang = np.column_stack([0.01 * np.sin(t), 0.02 * np.cos(t)])
    pushes = [
        figures.Push(5.0, "pitch", 0.4, 0.5),
        figures.Push(12.0, "yaw", -0.3, 0.5),
        figures.Push(20.0, "pitch", -0.4, 0.5),
    ]
    fig = figures.disturbance_figure(
        t, ang, np.zeros_like(ang), pushes, baseline=(t, 0.5 * ang), plant_changes=[13.0]
    )
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    assert len(panels) == 3
    for ax, push in zip(panels, pushes, strict=True):
        assert push.axis in ax.get_ylabel() and f"{push.t:g} s" in ax.get_title()
        labels = [ln.get_label() for ln in _data_lines(ax)]
        assert {"evolved PID", "LQR+I", "set point"} <= set(labels)
        pid = next(ln for ln in _data_lines(ax) if ln.get_label() == "evolved PID")
        x = np.asarray(pid.get_xdata())
        assert x.min() >= -2.0 - 1e-9 and x.max() <= 6.0 + 1e-9 and x.size > 700
    # the plant change at 13 s falls 1 s after the yaw push only
    marks = [[ln for ln in ax.get_lines() if ln.get_label() == "plant change"] for ax in panels]
    assert [len(m) for m in marks] == [0, 1, 0]
    with np.testing.assert_raises(ValueError):
        figures.disturbance_figure(t, ang, ang, [])


def test_convergence_shows_three_instances_and_a_colour_map() -> None:
    rng = np.random.default_rng(0)
    hist = [
        figures.InstanceHistory(
            k,
            {
                "best": list(np.sort(rng.uniform(-5, 0, 5))[::-1]),
                "mean": list(rng.uniform(0, 1, 5)),
            },
            {"best": list(np.sort(rng.uniform(0.1, 2, 20))[::-1])} if k % 3 == 0 else None,
        )
        for k in range(40)
    ]
    fig = figures.convergence_figure(hist, [0.5 * k + 10 for k in range(40)], plant_changes=[15.0])
    top_ident, top_tune, bottom_ident, bottom_tune = fig.axes[:4]
    assert len([ln for ln in _data_lines(top_ident) if "best" in ln.get_label()]) == 3
    assert len([ln for ln in _data_lines(top_tune) if "best" in ln.get_label()]) == 3
    meshes = [c for c in bottom_ident.collections if hasattr(c, "get_array")]
    assert meshes and np.asarray(meshes[0].get_array()).size == 5 * 40
    tune_mesh = [c for c in bottom_tune.collections if hasattr(c, "get_array")][0]
    assert np.asarray(tune_mesh.get_array()).size == 20 * 14  # the 14 instances that tuned
    assert len(fig.axes) == 6  # two colour bars
    assert any(ln.get_label() == "plant change" for ln in bottom_ident.get_lines())


def test_fast_mode_loop_timing_shows_compute_against_the_period() -> None:
    times = np.arange(1, 51, dtype=float)
    t_m = np.full(50, 2e-4)
    t_c = np.where(np.arange(50) % 5 == 0, 2e-3, 0.0)
    t_c[7] = 0.03  # one instance over the 10 ms budget
    fig = figures.loop_timing_figure(
        None, 0.01, 0, instance_times=times, T_M=t_m, T_C=t_c, paper_T_M=20.0, paper_T_C=30.0
    )
    left, right = fig.axes
    assert sum(p.get_height() for p in left.patches) == 50  # every instance in the histogram
    assert "1 of 50 over Ts" in left.get_title()
    pts = {ln.get_label(): ln for ln in _data_lines(right) if ln.get_marker() == "."}
    assert len(pts["T_M (identification)"].get_xdata()) == 50
    assert len(pts["T_C (tuning)"].get_xdata()) == 11  # instances without tuning left out
    assert right.get_yscale() == "log"
