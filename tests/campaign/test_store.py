"""The result store: the journal, what counts as finished, compaction without duplicates."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.campaign.spec import parse_spec
from evoctl.campaign.store import ResultStore, campaign_meta, results_schema
from evoctl.errors import ConfigError, DataFileError


def _spec():
    return parse_spec({"scenario": "takeoff", "seeds": [0, 1, 2], "grid": {"B_y_scale": [1.1]}})


def _row(cell, status="ok", itae=1.0):
    return {
        "cell_id": cell.cell_id,
        "cell_index": cell.index,
        "seed": cell.seed,
        "B_y_scale": 1.1,
        "status": status,
        "itae_pitch": itae,
    }


def test_journal_finished_and_compaction(tmp_path):
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path / "c", results_schema(spec))
    store.open(campaign_meta(spec))
    assert store.finished() == set()
    store.append([_row(cells[0]), _row(cells[1], "crashed")])
    store.append([_row(cells[2], "error", None)])
    assert not list((tmp_path / "c").glob(".*"))  # no temporary file is left behind
    assert store.finished() == {cells[0].cell_id, cells[2].cell_id}  # crashed runs again
    store.append([_row(cells[1], "ok", 2.0), _row(cells[0], "ok", 3.0)])  # re-run, later
    table = store.compact([c.cell_id for c in cells])
    assert table.schema.equals(results_schema(spec))
    rows = table.to_pylist()
    assert [r["cell_index"] for r in rows] == [0, 1, 2]
    assert [(r["status"], r["itae_pitch"]) for r in rows] == [
        ("ok", 3.0),
        ("ok", 2.0),
        ("error", None),
    ]
    assert not store.journal.exists()
    assert pq.read_table(tmp_path / "c" / "results.parquet").to_pylist() == rows
    # a crashed row never replaces a result
    store.append([_row(cells[0], "crashed")])
    assert store.compact().to_pylist()[0]["status"] == "ok"


def test_a_line_cut_short_by_a_kill_is_dropped(tmp_path):
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path, results_schema(spec))
    store.append([_row(cells[0], "ok", 1.5)])
    whole = store.journal.read_bytes()
    with open(store.journal, "ab") as fh:  # the driver killed during its next write
        fh.write(whole[: len(whole) // 2])
    assert store.finished() == {cells[0].cell_id}
    store.append([_row(cells[1], "ok", 2.5)])
    lines = store.journal.read_bytes().split(b"\n")
    assert len(lines) == 3 and lines[0] + b"\n" == whole and lines[2] == b""
    assert [r["itae_pitch"] for r in store.compact().to_pylist()] == [1.5, 2.5]
    # a journal that is only a cut line
    store.journal.write_bytes(b'{"cell_id": "x", "sta')
    assert store.finished() == {cells[0].cell_id, cells[1].cell_id}
    store.append([_row(cells[2])])
    assert [r["cell_index"] for r in store.journal_rows()] == [2]


def test_a_damaged_line_is_an_error(tmp_path):
    spec = _spec()
    store = ResultStore(tmp_path, results_schema(spec))
    store.journal.write_bytes(b"[1, 2]\n")
    with pytest.raises(DataFileError, match="line 1"):
        store.finished()


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    value=st.floats(allow_nan=True, allow_infinity=True) | st.none(),
    error=st.text(max_size=40) | st.none(),
    samples=st.integers(-(2**63), 2**63 - 1),
    numpy_scalar=st.booleans(),
)
def test_rows_read_back_as_written(tmp_path_factory, value, error, samples, numpy_scalar):
    # every float bit for bit (NaN, infinities, -0.0, subnormals), strings with any character
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path_factory.mktemp("c"), results_schema(spec))
    row = {
        **_row(cells[0], "fault", value),
        "error": error,
        "samples": samples,
        "B_y_scale": np.float64(1.1) if numpy_scalar else 1.1,
    }
    store.append([row])
    expected = pa.Table.from_pylist([row], schema=store.schema)
    got = store.compact()
    assert got.schema.equals(expected.schema)
    for name in ("itae_pitch", "error", "samples", "B_y_scale"):
        a, b = got.column(name).to_pylist()[0], expected.column(name).to_pylist()[0]
        assert repr(a) == repr(b)  # NaN as NaN, -0.0 as -0.0
        if isinstance(a, float):
            assert math.copysign(1.0, a) == math.copysign(1.0, b)


def test_an_earlier_releases_parts_are_read_and_compacted(tmp_path):
    # earlier releases kept pending rows as part-*.parquet files instead of a journal
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path, results_schema(spec))
    part = tmp_path / "part-00000000000000000001-1-000000.parquet"
    pq.write_table(pa.Table.from_pylist([_row(cells[0], "ok", 0.5)], schema=store.schema), part)
    store.append([_row(cells[1], "ok", float("nan"))])
    assert store.finished() == {cells[0].cell_id, cells[1].cell_id}
    store.append([_row(cells[0], "ok", 4.0)])  # newer than the part
    rows = store.compact().to_pylist()
    assert [(r["cell_index"], r["itae_pitch"]) for r in rows][0] == (0, 4.0)
    assert math.isnan(rows[1]["itae_pitch"])
    assert not part.exists() and not store.journal.exists()


def test_compaction_keeps_only_the_spec_cells(tmp_path):
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path, results_schema(spec))
    store.append([_row(c) for c in cells])
    assert store.compact([cells[1].cell_id]).num_rows == 1


def test_open_refuses_other_directories(tmp_path):
    spec = _spec()
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "file").write_text("")
    with pytest.raises(ConfigError, match="not empty"):
        ResultStore(tmp_path / "x", results_schema(spec)).open(campaign_meta(spec))
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match="is a file"):
        ResultStore(tmp_path / "f", results_schema(spec)).open(campaign_meta(spec))
