"""Exports of a run directory read back equal what the run holds (csv, mat, parquet)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io

from evoctl.errors import ConfigError, DataFileError
from evoctl.record import SAMPLE_COLUMNS, read_run
from evoctl.record.export import export_run
from tests.report.rundata import make_run

DATA_FILE_COLUMNS = ("t", "v_pitch", "v_yaw", "pitch", "yaw", "pitch_ref", "yaw_ref")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_run(tmp_path_factory.mktemp("export") / "run", duration=8.0)


def _check_samples(run_samples: dict[str, np.ndarray], get: dict[str, np.ndarray]) -> None:
    for name in SAMPLE_COLUMNS:
        if name == "controller":
            assert [str(x) for x in get[name]] == [str(x) for x in run_samples[name]]
        else:
            np.testing.assert_array_equal(np.asarray(get[name], dtype=float), run_samples[name])


def _check_events(events: list[dict], t, kind, reason, details) -> None:
    assert len(events) == len(t) > 0
    for i, ev in enumerate(events):
        assert float(t[i]) == ev["t"]
        assert kind[i] == ev["kind"]
        assert reason[i] == ev["reason"]
        assert json.loads(details[i]) == ev["details"]


def test_csv_round_trip(run_dir: Path, tmp_path: Path) -> None:
    run = read_run(run_dir)
    files = export_run(run_dir, "csv", tmp_path)
    assert [f.name for f in files] == ["samples.csv", "events.csv"]
    df = pd.read_csv(files[0])
    assert tuple(df.columns[: len(DATA_FILE_COLUMNS)]) == DATA_FILE_COLUMNS
    assert tuple(df.columns) == SAMPLE_COLUMNS
    _check_samples(run.samples, {c: df[c].to_numpy() for c in df.columns})
    ev = pd.read_csv(files[1], keep_default_na=False)
    _check_events(run.events, ev["t"], ev["kind"], ev["reason"], ev["details"])


def test_parquet_round_trip(run_dir: Path, tmp_path: Path) -> None:
    run = read_run(run_dir)
    files = export_run(run_dir, "parquet", tmp_path)
    df = pd.read_parquet(files[0])
    assert tuple(df.columns) == SAMPLE_COLUMNS
    assert df["gains_version"].dtype == np.int64
    _check_samples(run.samples, {c: df[c].to_numpy() for c in df.columns})
    ev = pd.read_parquet(files[1])
    _check_events(run.events, ev["t"], ev["kind"], ev["reason"], ev["details"])


def test_mat_round_trip(run_dir: Path, tmp_path: Path) -> None:
    run = read_run(run_dir)
    (path,) = export_run(run_dir, "mat", tmp_path)
    mat = scipy.io.loadmat(path)
    n = run.n_samples
    for name in DATA_FILE_COLUMNS:
        assert mat[name].shape == (n, 1), name
    got = {c: mat[c].ravel() for c in SAMPLE_COLUMNS if c != "controller"}
    got["controller"] = np.array([str(c[0]) for c in mat["controller"].ravel()])
    _check_samples(run.samples, got)
    ev = mat["events"].ravel()
    _check_events(
        run.events,
        [float(e["t"].ravel()[0]) for e in ev],
        [str(e["kind"][0]) for e in ev],
        [str(e["reason"][0]) if e["reason"].size else "" for e in ev],
        [str(e["details"][0]) for e in ev],
    )
    assert float(mat["Ts"].ravel()[0]) == run.meta["Ts"]


def test_default_out_is_the_run_directory(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", duration=2.0)
    files = export_run(run, "parquet")
    assert all(f.parent == run for f in files)


def test_cut_short_run_exports_what_it_holds_with_a_warning(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", duration=4.0, cut_short=True)
    with pytest.warns(UserWarning, match="cut short"):
        files = export_run(run, "csv", tmp_path / "out")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        held = read_run(run)
    assert len(pd.read_csv(files[0])) == held.n_samples > 0


def test_bad_format_and_bad_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="csv, mat, parquet"):
        export_run(tmp_path, "xlsx")
    with pytest.raises(DataFileError, match="meta.json"):
        export_run(tmp_path / "nothing", "csv")


def _python_csv(run, path: Path) -> None:
    """The csv writer the export had before Arrow's: repr() of every float, row by row."""
    import csv

    cols = [run.samples[c] for c in SAMPLE_COLUMNS]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(SAMPLE_COLUMNS)
        for i in range(run.n_samples):
            w.writerow(
                [
                    repr(float(col[i]))
                    if name not in ("gains_version", "overrun", "controller")
                    else str(col[i])
                    for name, col in zip(SAMPLE_COLUMNS, cols, strict=True)
                ]
            )


def test_csv_holds_what_the_python_writer_wrote(run_dir: Path, tmp_path: Path) -> None:
    from evoctl.datafile import read_data

    run = read_run(run_dir)
    (new,) = [f for f in export_run(run_dir, "csv", tmp_path / "new") if f.name == "samples.csv"]
    old = tmp_path / "old.csv"
    _python_csv(run, old)
    a, b = pd.read_csv(new), pd.read_csv(old)
    assert list(a.columns) == list(b.columns) and len(a) == len(b) == run.n_samples
    for c in a.columns:  # the same values, to the last bit
        if a[c].dtype.kind == "f":
            np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy())
        else:
            assert a[c].tolist() == b[c].tolist()
    # evoctl's own data-file reader takes the export as identification data
    da, db = read_data(new), read_data(old)
    for c in DATA_FILE_COLUMNS:
        np.testing.assert_array_equal(getattr(da, c), getattr(db, c))
