"""The result store: atomic parts, what counts as finished, compaction without duplicates."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from evoctl.campaign.spec import parse_spec
from evoctl.campaign.store import ResultStore, campaign_meta, results_schema
from evoctl.errors import ConfigError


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


def test_parts_finished_and_compaction(tmp_path):
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path / "c", results_schema(spec))
    store.open(campaign_meta(spec))
    assert store.finished() == set()
    store.write_part([_row(cells[0]), _row(cells[1], "crashed")])
    store.write_part([_row(cells[2], "error", None)])
    assert not list((tmp_path / "c").glob(".*"))  # no temporary file is left behind
    assert store.finished() == {cells[0].cell_id, cells[2].cell_id}  # crashed runs again
    store.write_part([_row(cells[1], "ok", 2.0), _row(cells[0], "ok", 3.0)])  # re-run, later
    table = store.compact([c.cell_id for c in cells])
    assert table.schema.equals(results_schema(spec))
    rows = table.to_pylist()
    assert [r["cell_index"] for r in rows] == [0, 1, 2]
    assert [(r["status"], r["itae_pitch"]) for r in rows] == [
        ("ok", 3.0),
        ("ok", 2.0),
        ("error", None),
    ]
    assert store.parts() == []
    assert pq.read_table(tmp_path / "c" / "results.parquet").to_pylist() == rows
    # a crashed row never replaces a result
    store.write_part([_row(cells[0], "crashed")])
    assert store.compact().to_pylist()[0]["status"] == "ok"


def test_compaction_reads_back_only_the_parts_of_other_invocations(tmp_path, monkeypatch):
    # the rows a store wrote itself are compacted from memory: the same tables as from disk
    spec = _spec()
    cells = spec.cells()
    earlier = ResultStore(tmp_path, results_schema(spec))
    earlier.write_part([_row(cells[0], "ok", 0.5)])  # a killed invocation's part
    store = ResultStore(tmp_path, results_schema(spec))
    store.write_part([_row(cells[1], "ok", float("nan")), _row(cells[0], "ok", 4.0)])
    store.write_part([_row(cells[2], "error", None)])
    fresh = ResultStore(tmp_path, results_schema(spec))  # knows no part: reads them all
    from_disk = pa.concat_tables([fresh._table(p) for p in fresh.parts()])
    read = []
    read_file = ResultStore._read

    def counted(self, path, columns=None):
        read.append(path)
        return read_file(self, path, columns)

    monkeypatch.setattr(ResultStore, "_read", counted)
    from_memory = pa.concat_tables([store._table(p) for p in store.parts()])
    assert from_memory.schema.equals(from_disk.schema)
    assert repr(from_memory.to_pylist()) == repr(from_disk.to_pylist())  # (NaN as NaN)
    assert read == store.parts()[:1]  # the earlier invocation's part only
    rows = store.compact().to_pylist()
    assert [(r["cell_index"], r["itae_pitch"]) for r in rows][0] == (0, 4.0)


def test_compaction_keeps_only_the_spec_cells(tmp_path):
    spec = _spec()
    cells = spec.cells()
    store = ResultStore(tmp_path, results_schema(spec))
    store.write_part([_row(c) for c in cells])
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
