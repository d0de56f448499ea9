"""A report and the exports of a real fast-mode run of evoctl run (not a synthetic directory)."""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser

import numpy as np
import pytest

from evoctl.record import read_run
from evoctl.record.export import export_run
from evoctl.report.build import FIGURE_FILES, build_report
from evoctl.report.html import LONG_TABLE_ROWS
from evoctl.runtime.baseline import BASELINE_FIELDS
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

FIGURES = FIGURE_FILES  # the paper scenario has disturbances and set points: every figure

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper")
    run_dir = root / "run"
    run_experiment(RunOptions(scenario=load_scenario("paper"), out=run_dir, seed=4, duration=70.0))
    return run_dir, build_report(run_dir, root / "report")


def test_a_fast_run_reports_every_figure_and_exports(paper_run, tmp_path):
    run_dir, result = paper_run
    html = result.html.read_text(encoding="utf-8")
    for name in FIGURES:
        png = result.out_dir / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert 10_000 < png.stat().st_size < 2_000_000
        assert name in html
    assert "paper" in html and "seed" in html
    for fmt in ("csv", "mat", "parquet"):
        assert all(p.is_file() for p in export_run(run_dir, fmt, out=tmp_path / fmt))


class _Rows(HTMLParser):
    """The cells of every table row of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self.rows:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


KEYS = (  # the summary's key and the significant digits the page shows
    ("itae_pitch", 4),
    ("itae_yaw", 4),
    ("max_abs_error_pitch_deg", 3),
    ("max_abs_error_yaw_deg", 3),
    ("mean_abs_du_pitch", 3),
    ("mean_abs_du_yaw", 3),
)


def test_summary_and_report_agree_on_every_segment(paper_run):
    run_dir, result = paper_run
    summary = json.loads((run_dir / "summary.json").read_text())
    segs = summary["segments"]
    names = [s["name"] for s in segs]
    assert len(set(names)) == len(names) >= 5  # unique, one per scenario event time
    parser = _Rows()
    parser.feed(result.html.read_text(encoding="utf-8"))
    by_name = {r[0]: r for r in parser.rows if r and r[0] in names}
    assert set(by_name) == set(names)
    for seg in segs:
        cells = by_name[seg["name"]]
        assert cells[1] == f"{seg['t0']:g} to {seg['t1']:g}"
        run_cells = cells[2::2]  # run and LQR+I alternate after the name and the times
        assert len(run_cells) == len(KEYS)
        for (key, digits), cell in zip(KEYS, run_cells, strict=True):
            value = seg[key]
            assert math.isfinite(value) and value >= 0.0
            # the very same number, rounded for the page (a 0.3 % difference shows at 4 digits)
            assert cell == f"{value:.{digits}g}", (seg["name"], key)
        base_cells = cells[3::2]
        for (key, digits), cell in zip(KEYS, base_cells, strict=True):
            # the baseline's numbers of summary.json (docs/run-directory.md)
            value = seg[BASELINE_FIELDS[key]]
            assert math.isfinite(value) and value >= 0.0
            assert cell == f"{value:.{digits}g}", (seg["name"], key, "LQR+I")
    # the PID moves its voltages: mean |du| is positive somewhere on both axes
    assert max(s["mean_abs_du_pitch"] for s in segs) > 0.0
    assert max(s["mean_abs_du_yaw"] for s in segs) > 0.0


ALWAYS = {
    "fig6_bode.png",
    "fig7_step.png",
    "params_timeline.png",
    "convergence.png",
    "loop_timing.png",
}
SCENARIO_FIGURES = {  # Figure 8 needs disturbances, Figure 9 set-point changes after the start
    "takeoff": set(),
    "setpoints": {"fig9_setpoints.png"},
    "disturbances": {"fig8_disturbance.png"},
    "plant-change": {"fig9_setpoints.png"},
}


def _check_report(result, expected: set[str]) -> None:
    from matplotlib.image import imread

    written = {p.name for p in result.files} - {"report.html"}
    assert written == ALWAYS | expected
    assert not [w for w in result.warnings if "could not be drawn" in w], result.warnings
    html = result.html.read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == len(written)
    # figures come before the tables; the long per-instance table is collapsed
    assert html.index("<figure") < html.index('id="tables"')
    n_inst = len(
        [e for e in read_run(result.out_dir.parent / "run").events if e["kind"] == "instance"]
    )
    collapsed = "<details><summary><h2>Tuning time per instance" in html
    assert collapsed == (n_inst > LONG_TABLE_ROWS)
    assert "<details open><summary><h2>Tracking per segment" in html
    for name in written:  # drawn, not blank: a good share of the pixels is not background
        img = imread(result.out_dir / name)
        ink = np.mean(np.any(img[..., :3] < 0.9, axis=-1))
        assert ink > 0.03, (name, ink)


@pytest.mark.parametrize("name", sorted(SCENARIO_FIGURES))
def test_each_builtin_scenario_gets_the_figures_it_has_data_for(name, tmp_path):
    run_dir = tmp_path / "run"
    run_experiment(RunOptions(scenario=load_scenario(name), out=run_dir, seed=2))
    _check_report(build_report(run_dir, tmp_path / "report"), SCENARIO_FIGURES[name])


def test_the_paper_scenario_gets_both_tracking_figures(paper_run):
    _, result = paper_run
    _check_report(result, {"fig8_disturbance.png", "fig9_setpoints.png"})
