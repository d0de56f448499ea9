"""A report of a short run: every figure as a sane PNG, a page that references them."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from evoctl.cli import main
from evoctl.errors import DataFileError
from evoctl.plants.heli2dof import get_params
from evoctl.record import read_run
from evoctl.report import FIGURE_FILES, build_report, simulate_baseline
from evoctl.runtime.scenario import parse_scenario
from tests.report.rundata import TS, make_run, scenario_doc

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Reported(NamedTuple):
    """What ``evoctl report RUN_DIR --out OUT`` made of a run."""

    run_dir: Path
    out: Path
    exit_code: int
    stdout: str
    stderr: str

    @property
    def html(self) -> Path:
        return self.out / "report.html"


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Reported:
    # Built once, through the command line (its end-to-end test): a build draws every figure,
    # several CPU-seconds.
    where = tmp_path_factory.mktemp("report")
    run = make_run(where / "run", duration=24.0)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["report", str(run), "--out", str(where / "rep")])
    return Reported(run, where / "rep", code, out.getvalue(), err.getvalue())


def test_the_command_writes_every_figure_as_a_sane_png(report: Reported) -> None:
    assert report.exit_code == 0
    assert report.stderr == ""  # no warning
    written = [Path(line) for line in report.stdout.splitlines()]
    assert [p.name for p in written] == [*FIGURE_FILES, "report.html"]
    assert all(p.parent == report.out and p.is_file() for p in written)
    for name in FIGURE_FILES:
        data = (report.out / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert 10_000 < len(data) < 2_000_000, (name, len(data))


def test_html_references_figures_and_states_what_ran(report: Reported) -> None:
    page = report.html.read_text(encoding="utf-8")
    meta = read_run(report.run_dir).meta
    for name in FIGURE_FILES:
        assert f'href="{name}"' in page
    assert page.count("data:image/png;base64,") == len(FIGURE_FILES)
    # Offline: no external style sheet, script or image.
    assert not re.search(r'(src|href)="(https?:)?//', page)
    assert "<script" not in page
    assert "fixture" in page  # scenario name
    assert f"<th>seed</th><td>{meta['seed']}</td>" in page
    assert meta["versions"]["evoctl"] in page
    assert "K_pp" in page and "0.204" in page
    assert "T = N Ts + T_M + T_C" in page and "LQR+I" in page


def test_timing_table_rows_match_the_instances(report: Reported) -> None:
    page = report.html.read_text(encoding="utf-8")
    inst = [e for e in read_run(report.run_dir).events if e["kind"] == "instance"]
    assert len(inst) >= 3
    for e in inst:
        assert f"{e['details']['T']:.4g}" in page


def test_not_a_run_directory(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="meta.json"):
        build_report(tmp_path / "missing")


def test_baseline_follows_the_scenario() -> None:
    scenario = parse_scenario(scenario_doc(10.0), "fixture")
    run = simulate_baseline(scenario, get_params("quanser-2006"), TS, 1000)
    t, angles = run.t, run.measured
    assert run.voltages.shape == (1000, 2) and np.all(np.abs(run.voltages[:, 0]) <= 24.0)
    assert angles.shape == (1000, 2) and np.all(np.isfinite(angles))
    # Took off and tracks the 10 deg / 30 deg set points of t = 2.5 s before the push at 5 s.
    late = (t > 4.0) & (t < 5.0)
    assert np.all(np.abs(np.degrees(angles[late, 0]) - 10.0) < 5.0)
    assert np.all(np.abs(np.degrees(angles[late, 1]) - 30.0) < 10.0)
    # The pitch push of 0.4 N m at 5 s lifts the nose.
    assert np.max(angles[(t > 5.0) & (t < 6.0), 0]) > np.max(angles[late, 0])


def test_flat_scenario_form_of_meta_reads_as_the_toml_form() -> None:
    from evoctl.report.build import _scenario_doc

    toml_form = parse_scenario(scenario_doc(24.0), "fixture")
    flat = {
        "name": "fixture",
        "duration": 24.0,
        "params": "quanser-2006",
        "overrides": {},
        "events": [
            {"t": e["t"], "plant": {k.removesuffix("_scale"): v for k, v in e["plant"].items()}}
            if "plant" in e
            else e
            for e in scenario_doc(24.0)["events"]
        ],
        "excitation": {
            "kind": "prbs",
            "amplitude": list(toml_form.excitation.amplitude),
            "clock": 10,
        },
        "description": toml_form.description,
    }
    assert parse_scenario(_scenario_doc(flat), "fixture") == toml_form
