"""How :class:`RunWriter` writes: the sample log's bytes against pyarrow's writer, meta.json.

The writer joins each record batch's body from the rows' bytes and takes the header pyarrow
wrote for the same shape (``evoctl.record.rundir._batch_message``). The oracle here is the
straightforward way: pyarrow arrays from numpy columns and a list of names, a record batch,
``pyarrow.ipc.new_stream``.
"""

import io
import json
import os

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.record import rundir
from evoctl.record.rundir import COLUMN_INDEX, SAMPLE_COLUMNS, RunWriter, read_run
from evoctl.schema import CONTROLLER_CODES, FLOAT_COLUMNS

INT_COLUMNS = ("gains_version", "overrun")


def _oracle_batch(rows: np.ndarray) -> pa.RecordBatch:
    """The rows as a record batch built by pyarrow's conversions."""
    arrays = [pa.array(np.array(rows[:, COLUMN_INDEX[c]])) for c in FLOAT_COLUMNS]
    with np.errstate(invalid="ignore"):  # NaN and inf cast to int64 as the writer casts them
        ints = {c: rows[:, COLUMN_INDEX[c]].astype(np.int64) for c in (*INT_COLUMNS, "controller")}
    names = [CONTROLLER_CODES[int(c)] for c in np.clip(ints["controller"], 0, 1)]
    arrays += [pa.array(ints["gains_version"]), pa.array(names, pa.string())]
    arrays.append(pa.array(ints["overrun"]))
    return pa.record_batch(arrays, schema=rundir._SCHEMA)


def _oracle_stream(batches: list[np.ndarray]) -> bytes:
    sink = io.BytesIO()
    with pa.ipc.new_stream(sink, rundir._SCHEMA) as writer:
        for rows in batches:
            writer.write_batch(_oracle_batch(rows))
    return sink.getvalue()


# Floats of every kind: NaN (also with other payloads), +-inf, -0.0, subnormals, huge values;
# the integer and controller columns as the loop writes them (whole numbers, codes 0 and 1) and
# beyond (fractions, negatives, codes out of range, non-finite values).
_ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64),
    st.sampled_from([0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308]),
    st.integers(-5, 5).map(float),
)


@st.composite
def _rows(draw: st.DrawFn) -> np.ndarray:
    """Sample rows: seeded random values, whole-number integer columns, then drawn values."""
    n = draw(st.integers(1, 260))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rows = rng.normal(size=(n, len(SAMPLE_COLUMNS))) * 10.0 ** rng.integers(-300, 300)
    rows[:, COLUMN_INDEX["gains_version"]] = rng.integers(0, 2**40, n)
    rows[:, COLUMN_INDEX["controller"]] = rng.integers(-2, 4, n)
    rows[:, COLUMN_INDEX["overrun"]] = rng.integers(0, 3, n)
    for i, j, value in draw(
        st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 11), _ANY_FLOAT), max_size=60)
    ):
        rows[i, j] = value
    bits = rows.view(np.uint64)  # NaNs of other bit patterns: the bytes are kept as they are
    for i, j, payload in draw(
        st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 11), st.integers(1, 2**51 - 1)))
    ):
        bits[i, j] = np.uint64(0xFFF8000000000000 | payload)
    return rows


@settings(max_examples=200)
@given(rows=_rows())
def test_a_batch_message_is_pyarrows_bytes(rows):
    expected = _oracle_batch(rows).serialize().to_pybytes()
    with np.errstate(invalid="ignore"):
        first = rundir._batch_message(rows)  # may take pyarrow's way and keep its header
        second = rundir._batch_message(rows)  # the header kept for this shape
    assert first == expected
    assert second == expected
    # and the second took the quick way: pyarrow's body for the shape was the one built here
    names = _oracle_batch(rows).column("controller")
    assert (len(rows), len(b"".join(s.encode() for s in names.to_pylist()))) in rundir._HEADERS


@settings(max_examples=100)
@given(
    n=st.integers(1, 120),
    controller=st.lists(st.sampled_from([0.0, 1.0]), min_size=1, max_size=120),
    gains=st.integers(-(2**53), 2**53),
    overrun=st.integers(0, 2**31),
)
def test_the_integer_and_controller_columns_as_the_loop_writes_them(n, controller, gains, overrun):
    rows = np.zeros((n, len(SAMPLE_COLUMNS)))
    rows[:, COLUMN_INDEX["controller"]] = (controller * n)[:n]
    rows[:, COLUMN_INDEX["gains_version"]] = float(gains)
    rows[::3, COLUMN_INDEX["overrun"]] = float(overrun)
    expected = _oracle_batch(rows)
    for _ in range(2):  # with and without a header kept for the shape
        assert rundir._batch_message(rows) == expected.serialize().to_pybytes()
    names = expected.column("controller").to_pylist()
    assert (n, sum(len(s) for s in names)) in rundir._HEADERS  # the quick way was taken


def test_a_header_is_kept_only_where_pyarrows_body_is_the_one_built_here(monkeypatch):
    # A pyarrow that laid the body out otherwise (here: validity bitmaps, as for nulls) must
    # not have its header used with this body: every batch of that shape is then pyarrow's.
    rows = np.zeros((7, len(SAMPLE_COLUMNS)))
    rows[:, 0] = np.arange(7)
    record_batch = rundir._record_batch

    def with_bitmaps(b):
        batch = record_batch(b)
        arrays = [
            pa.array(col.to_pylist(), col.type, mask=np.arange(7) == 3) for col in batch.columns
        ]
        return pa.record_batch(arrays, schema=rundir._SCHEMA)

    monkeypatch.setattr(rundir, "_HEADERS", {})
    monkeypatch.setattr(rundir, "_record_batch", with_bitmaps)
    message = rundir._batch_message(rows)
    assert message == with_bitmaps(rows).serialize().to_pybytes()
    assert rundir._HEADERS == {}
    assert rundir._batch_message(rows) == message


def test_a_full_header_cache_starts_again(monkeypatch):
    monkeypatch.setattr(rundir, "_HEADERS", {(-1, k): b"" for k in range(rundir._MAX_HEADERS)})
    rows = np.zeros((3, len(SAMPLE_COLUMNS)))
    assert rundir._batch_message(rows) == _oracle_batch(rows).serialize().to_pybytes()
    assert list(rundir._HEADERS) == [(3, 9)]


BACKENDS = {"thread": {}, "process": {"process": True}, "inline": {"inline": True}}


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_sample_log_is_pyarrows_stream_byte_for_byte(tmp_path, rng, backend):
    rows = rng.normal(size=(1000, len(SAMPLE_COLUMNS)))
    rows[:, COLUMN_INDEX["gains_version"]] = np.arange(1000) // 90
    rows[:, COLUMN_INDEX["controller"]] = (np.arange(1000) // 150) % 2  # uniform and mixed
    rows[:, COLUMN_INDEX["overrun"]] = np.arange(1000) % 4
    rows[5, :3] = [np.nan, -0.0, np.inf]
    with RunWriter(tmp_path / "r", config={}, Ts=0.01, flush_s=0.37, **BACKENDS[backend]) as w:
        w.append_rows(rows[:400])
        w.sync()  # a short batch (400 = 10 * 37 + 30)
        for r in rows[400:]:
            w.append(r)
    batches = [rows[i : i + 37] for i in range(0, 370, 37)] + [rows[370:400]]
    batches += [rows[i : min(i + 37, 1000)] for i in range(400, 1000, 37)]
    assert (tmp_path / "r" / "samples.arrows").read_bytes() == _oracle_stream(batches)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_log_without_samples_is_pyarrows_empty_stream(tmp_path, backend):
    RunWriter(tmp_path / "r", config={}, Ts=0.01, **BACKENDS[backend]).close()
    assert (tmp_path / "r" / "samples.arrows").read_bytes() == _oracle_stream([])


def _meta_without_created(path):
    lines = (path / "meta.json").read_text().splitlines(keepends=True)
    return "".join(line for line in lines if not line.lstrip().startswith('"created"'))


def test_meta_given_at_the_start_is_written_once_and_as_set_meta_writes_it(tmp_path, monkeypatch):
    written = []
    replace = rundir._replace_file
    monkeypatch.setattr(
        rundir, "_replace_file", lambda p, *a, **k: (written.append(p.name), replace(p, *a, **k))
    )
    rt = {"policy": "other", "priority": 0, "cpus": [0, 1], "memory_locked": False}
    with RunWriter(tmp_path / "given", config={"a": 1}, Ts=0.01, seed=2, meta={"rt": rt}) as w:
        w.set_meta("rt", dict(rt))  # the same: not rewritten
    assert written == ["meta.json"]
    with RunWriter(tmp_path / "set", config={"a": 1}, Ts=0.01, seed=2) as w:
        w.set_meta("rt", rt)
    assert written == ["meta.json"] * 3
    # the same file, key order included (the writer's keys, then the given ones)
    assert _meta_without_created(tmp_path / "given") == _meta_without_created(tmp_path / "set")
    assert list(json.loads((tmp_path / "given" / "meta.json").read_text()))[-1] == "rt"


def test_set_meta_rewrites_a_changed_value_also_when_the_caller_changed_it_in_place(tmp_path):
    rt = {"policy": "other", "refused": []}
    w = RunWriter(tmp_path / "r", config={}, Ts=0.01, meta={"rt": rt}, inline=True)
    rt["refused"].append("SCHED_FIFO: not permitted")
    w.set_meta("rt", rt)
    meta = json.loads((tmp_path / "r" / "meta.json").read_text())
    assert meta["rt"]["refused"] == ["SCHED_FIFO: not permitted"]
    w.set_meta("rt", {"policy": "fifo"})
    w.close({"ok": True})
    assert read_run(tmp_path / "r").meta["rt"] == {"policy": "fifo"}


@pytest.mark.parametrize("durable", [True, False])
def test_meta_and_summary_are_atomic_and_synced_only_when_durable(tmp_path, monkeypatch, durable):
    synced = []
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), fsync(fd)))
    w = RunWriter(tmp_path / "r", config={}, Ts=0.01, inline=True, durable=durable)
    w.append(np.zeros(len(SAMPLE_COLUMNS)))
    w.set_meta("rt", {"policy": "other"})
    w.close({"wall_time_s": 0.5})
    # file and directory, for each of the two meta.json writes and summary.json
    assert len(synced) == (6 if durable else 0)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [
        "events.jsonl",
        "meta.json",
        "samples.arrows",
        "summary.json",
    ]  # no temporary file left behind
    run = read_run(tmp_path / "r")
    assert run.complete and run.summary == {"wall_time_s": 0.5}
    assert run.meta["rt"] == {"policy": "other"}


def test_a_fast_run_writes_meta_once_and_waits_for_no_disk(tmp_path, monkeypatch):
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    written, synced = [], []
    replace = rundir._replace_file
    monkeypatch.setattr(
        rundir, "_replace_file", lambda p, *a, **k: (written.append(p.name), replace(p, *a, **k))
    )
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), fsync(fd)))
    options = RunOptions(
        scenario=load_scenario("takeoff"), mode="fast", seed=0, out=tmp_path / "r", duration=2.0
    )
    summary = run_experiment(options)
    assert written == ["meta.json", "summary.json"] and synced == []
    run = read_run(tmp_path / "r")
    assert run.complete and run.summary == json.loads(json.dumps(summary))
    assert run.meta["rt"]["policy"] == "other" and run.meta["rt"]["priority"] == 0


def test_inline_events_reach_the_file_with_the_next_batch_of_samples(tmp_path):
    events = tmp_path / "r" / "events.jsonl"
    w = RunWriter(tmp_path / "r", config={}, Ts=0.01, inline=True)  # 100 rows per batch
    row = np.zeros(len(SAMPLE_COLUMNS))
    for k in range(150):
        w.append(row)  # the 100th row writes the events before it, then the batch
        if k % 10 == 9:
            w.event(k * 0.01, "tick", "", {"k": k})
    assert [json.loads(line)["details"]["k"] for line in events.read_text().splitlines()] == [
        9, 19, 29, 39, 49, 59, 69, 79, 89,
    ]  # fmt: skip
    w.sync()  # every row and event so far
    assert len(events.read_text().splitlines()) == 15
    w.event(1.5, "end")
    w.close({"ok": True})
    w.event(1.6, "late")  # after close: nothing is written
    run = read_run(tmp_path / "r")
    assert run.complete and [e["kind"] for e in run.events] == ["tick"] * 15 + ["end"]
