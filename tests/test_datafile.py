"""Data files: round trips and the errors that name file, column and row."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evoctl.datafile import (
    COLUMNS,
    DATA_COLUMNS,
    INPUT_COLUMNS,
    DataTable,
    read_data,
    write_data,
)
from evoctl.errors import ConfigError, DataFileError


def _table(n: int = 5, **extra: object) -> DataTable:
    t = np.arange(n) * 0.01
    cols = {
        "v_pitch": np.linspace(0, 12, n),
        "v_yaw": np.linspace(0, -3, n),
        "pitch": np.linspace(-0.7, 0.1, n),
        "yaw": np.linspace(0, 1, n),
    }
    cols.update(extra)  # type: ignore[arg-type]
    return DataTable(t=t, **cols)  # type: ignore[arg-type]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("suffix", [".csv", ".mat"])
def test_round_trip_is_exact(tmp_path: Path, suffix: str) -> None:
    table = _table(7, pitch_ref=np.full(7, 0.1), yaw_ref=np.full(7, 1 / 3))
    path = tmp_path / f"run{suffix}"
    write_data(path, table)
    back = read_data(path)
    assert back.columns == COLUMNS and back.n == 7
    for name in COLUMNS:
        assert np.array_equal(back.column(name), table.column(name))
    assert back.source == str(path)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.tuples(
            st.floats(0.001, 10.0),
            st.floats(-1000.0, 1000.0),
            st.floats(-1000.0, 1000.0),
        ),
        min_size=1,
        max_size=40,
    ),
    st.sampled_from([".csv", ".mat"]),
)
def test_round_trip_of_any_valid_table(tmp_path: Path, rows: list, suffix: str) -> None:
    steps, vp, vy = (np.array(c) for c in zip(*rows, strict=True))
    table = DataTable(t=np.cumsum(steps), v_pitch=vp, v_yaw=vy)
    path = tmp_path / f"x{suffix}"
    write_data(path, table)
    back = read_data(path, required=INPUT_COLUMNS)
    assert back.columns == ("t", "v_pitch", "v_yaw")
    for name in back.columns:
        assert np.array_equal(back.column(name), table.column(name))


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.text(max_size=200))
def test_garbage_csv_raises_only_data_file_errors(tmp_path: Path, text: str) -> None:
    path = tmp_path / "garbage.csv"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        table = read_data(path, required=("t",))
    except DataFileError as exc:
        assert str(path) in str(exc)
    else:
        assert np.all(np.diff(table.t) > 0) and np.all(np.isfinite(table.t))


def test_csv_details(tmp_path: Path) -> None:
    path = _write(
        tmp_path / "a.csv",
        "\ufeff# a comment\n t , v_pitch,v_yaw, note\n\n0, 1.5 ,2,x\n0.01,2,3,y\n",
    )
    table = read_data(path, required=INPUT_COLUMNS)
    assert table.columns == ("t", "v_pitch", "v_yaw")
    assert table.v_pitch.tolist() == [1.5, 2.0]
    assert table.pitch is None
    with pytest.raises(ValueError):
        table.t[0] = 5.0  # read-only


@pytest.mark.parametrize(
    ("text", "required", "expected"),
    [
        ("t,v_pitch\n0,1\n", INPUT_COLUMNS, r"missing column\(s\) \['v_yaw'\]"),
        ("v_pitch,v_yaw\n1,2\n", INPUT_COLUMNS, r"missing column\(s\) \['t'\]"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.01,nan,2\n", INPUT_COLUMNS, r"'v_pitch', row 2 \(line 3\)"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.01,1,inf\n", INPUT_COLUMNS, r"'v_yaw', row 2 .*not a finite"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.01,1e6,2\n", INPUT_COLUMNS, r"'v_pitch', row 2 .*exceeds"),
        ("t,v_pitch,v_yaw,pitch\n0,1,2,3\n1,1,2,2e3\n", INPUT_COLUMNS, r"'pitch', row 2 .*rad"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.02,1,2\n0.01,1,2\n", INPUT_COLUMNS, r"'t', row 3 .*increase"),
        ("t,v_pitch,v_yaw\n0,1,2\n0,1,2\n", INPUT_COLUMNS, r"'t', row 2 .*does not increase"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.01,abc,2\n", INPUT_COLUMNS, r"'v_pitch', row 2 .*'abc'"),
        ("t,v_pitch,v_yaw\n0,1,2\n0.01,,2\n", INPUT_COLUMNS, r"'v_pitch', row 2 .*not a number"),
        ("t,v_pitch,v_yaw\n0,1\n", INPUT_COLUMNS, r"row 1 \(line 2\) has 2 fields"),
        ("t,t,v_pitch\n0,1,2\n", INPUT_COLUMNS, r"'t' appears twice"),
        ("t;v_pitch;v_yaw\n0;1;2\n", INPUT_COLUMNS, r"not comma-separated"),
        ("", INPUT_COLUMNS, r"empty file"),
        ("t,v_pitch,v_yaw\n", INPUT_COLUMNS, r"no data rows"),
    ],
)
def test_bad_csv_files(tmp_path: Path, text: str, required: tuple, expected: str) -> None:
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(DataFileError, match=expected) as info:
        read_data(path, required=required)
    assert str(path) in str(info.value)


def test_bad_mat_files(tmp_path: Path) -> None:
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, {"t": np.arange(3.0), "v_pitch": np.ones(3), "v_yaw": np.ones(2)})
    with pytest.raises(DataFileError, match="'v_yaw' has 2 values"):
        read_data(path, required=INPUT_COLUMNS)
    scipy.io.savemat(path, {"t": np.arange(3.0), "v_pitch": np.ones((3, 2)), "v_yaw": np.ones(3)})
    with pytest.raises(DataFileError, match="'v_pitch' must be a vector"):
        read_data(path, required=INPUT_COLUMNS)
    scipy.io.savemat(path, {"t": np.arange(3.0), "v_pitch": "abc", "v_yaw": np.ones(3)})
    with pytest.raises(DataFileError, match="'v_pitch' must be real numbers"):
        read_data(path, required=INPUT_COLUMNS)
    scipy.io.savemat(path, {"t": [0.0, 1.0, np.nan], "v_pitch": np.ones(3), "v_yaw": np.ones(3)})
    with pytest.raises(DataFileError, match="'t', row 3"):
        read_data(path, required=INPUT_COLUMNS)
    scipy.io.savemat(path, {"t": np.arange(3.0), "v_pitch": np.ones(3)})
    with pytest.raises(DataFileError, match="missing"):
        read_data(path, required=INPUT_COLUMNS)
    path.write_bytes(b"not a mat file at all")
    with pytest.raises(DataFileError, match="cannot read"):
        read_data(path, required=INPUT_COLUMNS)


def test_mat_row_vectors_and_integers(tmp_path: Path) -> None:
    path = tmp_path / "ok.mat"
    scipy.io.savemat(path, {"t": np.arange(4).reshape(1, 4), "v_pitch": [1, 2, 3, 4]})
    table = read_data(path, required=("v_pitch",))
    assert table.t.tolist() == [0.0, 1.0, 2.0, 3.0] and table.v_pitch.dtype == np.float64


def test_paths_and_arguments(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="no such data file"):
        read_data(tmp_path / "missing.csv")
    with pytest.raises(DataFileError, match=r"allowed: \['.csv', '.mat'\]"):
        read_data(tmp_path / "data.txt")
    with pytest.raises(ConfigError, match="unknown data column"):
        read_data(tmp_path / "x.csv", required=("t", "speed"))
    with pytest.raises(DataFileError, match="does not exist"):
        write_data(tmp_path / "nodir" / "x.csv", _table())
    with pytest.raises(DataFileError, match="unknown data file type"):
        write_data(tmp_path / "x.json", _table())
    assert list(tmp_path.iterdir()) == []


def test_default_required_is_a_complete_record(tmp_path: Path) -> None:
    path = tmp_path / "in.csv"
    write_data(path, DataTable(t=[0.0, 1.0], v_pitch=[1, 2], v_yaw=[0, 0]))
    with pytest.raises(DataFileError, match=r"\['pitch', 'yaw'\]"):
        read_data(path)
    assert DATA_COLUMNS == ("t", "v_pitch", "v_yaw", "pitch", "yaw")


def test_table_validates_on_construction() -> None:
    with pytest.raises(DataFileError, match="'v_pitch' has 2 values"):
        DataTable(t=[0.0, 1.0, 2.0], v_pitch=[1.0, 2.0])
    with pytest.raises(DataFileError, match="<memory>: column 'yaw', row 1"):
        DataTable(t=[0.0], yaw=[np.nan])
    with pytest.raises(DataFileError, match="'t' must be 1-D"):
        DataTable(t=np.zeros((2, 2)))
    with pytest.raises(DataFileError, match="missing column 'pitch_ref'"):
        _table().column("pitch_ref")
    table = _table()
    assert table.column("pitch") is table.pitch


def test_failed_write_leaves_existing_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "out.csv"
    path.write_text("old")

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("evoctl.datafile.os.replace", broken)
    with pytest.raises(DataFileError, match="disk full"):
        write_data(path, _table())
    assert path.read_text() == "old"
    assert list(tmp_path.iterdir()) == [path]
