"""``evoctl report`` and ``evoctl export`` end to end through evoctl.cli.main."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import scipy.io

from evoctl.cli import main
from evoctl.report import FIGURE_FILES
from tests.report.rundata import make_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_run(tmp_path_factory.mktemp("cli") / "run", duration=10.0)


# `evoctl report RUN_DIR --out DIR` of a complete run, end to end: tests/report/test_build.py
# (its module fixture; one build serves the figure and page checks there).


def test_export_all_formats(run_dir: Path, tmp_path: Path) -> None:
    for fmt in ("csv", "mat", "parquet"):
        assert main(["export", str(run_dir), "--format", fmt, "--out", str(tmp_path)]) == 0
    n = len(pd.read_csv(tmp_path / "samples.csv"))
    assert n == len(pd.read_parquet(tmp_path / "samples.parquet")) > 0
    assert scipy.io.loadmat(tmp_path / "run.mat")["t"].shape == (n, 1)


# A second full build of the figures (about 3 s of CPU; the fast set builds the report of a
# complete run in tests/report/test_build.py, and reads cut-short runs in tests/record).
@pytest.mark.slow
def test_cut_short_run_warns_on_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = make_run(tmp_path / "run", duration=6.0, cut_short=True)
    assert main(["report", str(run)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "cut short" in err
    # what the cut-short run holds is reported
    assert {p.name for p in (run / "report").iterdir()} == {*FIGURE_FILES, "report.html"}
    page = (run / "report" / "report.html").read_text(encoding="utf-8")
    assert "cut short" in page and "summary.json is missing" in page


def test_bad_run_dir_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "nope"
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "meta.json" in err
    assert main(["export", str(bad), "--format", "csv"]) == 2
    assert "meta.json" in capsys.readouterr().err


def test_bad_format_exits_2(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(run_dir), "--format", "xlsx"]) == 2
    assert "csv, mat, parquet" in capsys.readouterr().err
