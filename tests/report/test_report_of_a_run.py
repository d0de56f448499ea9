"""A report and the exports of a real fast-mode run of evoctl run (not a synthetic directory)."""

from __future__ import annotations

from evoctl.record.export import export_run
from evoctl.report.build import build_report
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

FIGURES = (
    "fig6_bode.png",
    "fig7_step.png",
    "fig8_disturbance.png",
    "fig9_setpoints.png",
    "params_timeline.png",
    "convergence.png",
    "loop_timing.png",
)


def test_a_fast_run_reports_every_figure_and_exports(tmp_path):
    run_dir = tmp_path / "run"
    run_experiment(RunOptions(scenario=load_scenario("paper"), out=run_dir, seed=4, duration=70.0))
    result = build_report(run_dir, tmp_path / "report")
    html = result.html.read_text(encoding="utf-8")
    for name in FIGURES:
        png = tmp_path / "report" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert 10_000 < png.stat().st_size < 2_000_000
        assert name in html
    assert "paper" in html and "seed" in html
    for fmt in ("csv", "mat", "parquet"):
        assert all(p.is_file() for p in export_run(run_dir, fmt, out=tmp_path / fmt))
