import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import warnings

import numpy as np
import pytest

from evoctl.errors import ConfigError, DataFileError
from evoctl.record.rundir import (
    COLUMN_INDEX,
    CONTROLLER_FALLBACK,
    SAMPLE_COLUMNS,
    RunWriter,
    read_run,
)


def _rows(n: int, rng: np.random.Generator) -> np.ndarray:
    r = rng.normal(size=(n, len(SAMPLE_COLUMNS)))
    r[:, COLUMN_INDEX["t"]] = np.arange(n) * 0.01
    r[:, COLUMN_INDEX["gains_version"]] = np.arange(n) // 50
    r[:, COLUMN_INDEX["controller"]] = (np.arange(n) % 7 == 0) * CONTROLLER_FALLBACK
    r[:, COLUMN_INDEX["overrun"]] = np.arange(n) % 3
    return r


BACKENDS = {"thread": {}, "process": {"process": True}, "inline": {"inline": True}}


@pytest.mark.parametrize("backend", BACKENDS)
def test_round_trip(tmp_path, rng, backend):
    rows = _rows(537, rng)
    d = tmp_path / "run"
    config = {"scenario": "paper", "Ts": 0.01}
    with RunWriter(d, config=config, Ts=0.01, seed=5, **BACKENDS[backend]) as w:
        for r in rows:
            w.append(r)
        w.event(1.5, "gain_swap", "better ITAE", {"version": 2})
        w.event(2.0, "fault", "")
        assert w.rows_written == 537
    w.close({"loop": {"overruns": 0}})  # idempotent: the summary is not written twice
    # closed by the context manager without a summary (the second close() does nothing)
    with pytest.warns(UserWarning, match="summary.json is missing"):
        run = read_run(d)
    assert run.summary is None and run.n_samples == 537 and len(run.events) == 2
    d2 = tmp_path / "run2"
    w2 = RunWriter(d2, config={}, Ts=0.01, **BACKENDS[backend])
    for r in rows:
        w2.append(r)
    w2.event(0.5, "model_replacement", "det improved", {"k11": 1.0})
    w2.close({"loop": {"overruns": 0}, "wall_time_s": 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = read_run(d2)
    assert run.complete and run.summary == {"loop": {"overruns": 0}, "wall_time_s": 1.0}
    assert run.n_samples == 537
    for name in SAMPLE_COLUMNS[:9]:
        np.testing.assert_array_equal(run.samples[name], rows[:, COLUMN_INDEX[name]])
    np.testing.assert_array_equal(run.samples["gains_version"], np.arange(537) // 50)
    assert set(run.samples["controller"]) == {"pid", "fallback"}
    assert run.samples["controller"][0] == "fallback"
    np.testing.assert_array_equal(run.samples["overrun"], np.arange(537) % 3)
    assert run.events == [
        {"t": 0.5, "kind": "model_replacement", "reason": "det improved", "details": {"k11": 1.0}}
    ]
    meta = json.loads((d2 / "meta.json").read_text())
    assert meta["Ts"] == 0.01 and meta["columns"] == list(SAMPLE_COLUMNS)
    assert {"evoctl", "numpy", "numba", "python"} <= set(meta["versions"])
    assert run.meta["seed"] is None
    with pytest.warns(UserWarning):
        assert read_run(d).meta["seed"] == 5


def _write_the_same(path, rows, **backend):
    """Rows in pieces of every size (append, append_rows, syncs) and events between them."""
    config = {"scenario": "paper", "Ts": 0.01, "plant": {"K_pp": 0.2}}
    with RunWriter(path, config=config, Ts=0.01, seed=3, flush_s=0.37, **backend) as w:
        i = 0
        for k, size in enumerate([1, 5, 36, 1, 100, 250, 3, 77, 1000]):
            if k % 2:
                w.append_rows(rows[i : i + size])
            else:
                for r in rows[i : i + size]:
                    w.append(r)
            i += size
            w.event(rows[i - 1, 0], "tick", f"piece {k}", {"size": size, "v": [1.5, np.nan]})
            if k % 3 == 2:
                w.sync()
        w.set_meta("rt", {"policy": "none"})
        w.close({"loop": {"steps": i}, "x": np.float64(1.25)})
    return i


def test_inline_writer_writes_the_threaded_writers_files_byte_for_byte(tmp_path, rng):
    rows = _rows(1473, rng)
    n = _write_the_same(tmp_path / "thread", rows)
    assert _write_the_same(tmp_path / "inline", rows, inline=True) == n
    for name in ("samples.arrows", "events.jsonl", "summary.json"):
        assert (tmp_path / "inline" / name).read_bytes() == (
            tmp_path / "thread" / name
        ).read_bytes(), name
    metas = [json.loads((tmp_path / b / "meta.json").read_text()) for b in ("thread", "inline")]
    for meta in metas:
        del meta["created"]  # the wall-clock time of the writer's start
    assert metas[0] == metas[1]
    run = read_run(tmp_path / "inline")
    assert run.complete and run.n_samples == n
    np.testing.assert_array_equal(run.samples["v_pitch"], rows[:n, COLUMN_INDEX["v_pitch"]])


@pytest.mark.parametrize("backend", ["thread", "inline"])
def test_kept_columns_are_what_the_log_reads_back(tmp_path, rng, backend):
    from evoctl.record.rundir import read_samples

    rows = _rows(1473, rng)
    keep = ("t", "v_yaw", "controller", "gains_version")
    w = RunWriter(tmp_path / "r", config={}, Ts=0.01, flush_s=0.37, keep=keep, **BACKENDS[backend])
    w.append_rows(rows[:100])
    w.sync()
    assert w.kept()["t"].shape == (100,)
    w.append_rows(rows[100:1000])
    for r in rows[1000:]:
        w.append(r)
    w.sync()
    kept = w.kept()
    w.close()
    back = read_samples(tmp_path / "r", keep)
    for name in ("t", "v_yaw", "gains_version"):
        np.testing.assert_array_equal(kept[name], back[name])
        assert kept[name].flags.c_contiguous
    codes = np.where(back["controller"] == "fallback", CONTROLLER_FALLBACK, 0)
    np.testing.assert_array_equal(kept["controller"], codes)
    with pytest.raises(ConfigError, match="no sample columns"):
        RunWriter(tmp_path / "b", config={}, Ts=0.01, keep=("nope",))
    with pytest.raises(ConfigError, match="keeps no columns"):
        RunWriter(tmp_path / "c", config={}, Ts=0.01, keep=("t",), process=True)


def test_a_writer_without_a_directory_keeps_the_columns_and_writes_nothing(tmp_path, rng):
    rows = _rows(1473, rng)
    keep = ("t", "v_pitch", "controller")
    files = RunWriter(tmp_path / "r", config={}, Ts=0.01, inline=True, keep=keep)
    bare = RunWriter(None, config={}, Ts=0.01, inline=True, keep=keep)
    for w in (files, bare):
        w.append_rows(rows[:700])
        w.event(1.0, "tick", "x", {"v": 1})
        for r in rows[700:]:
            w.append(r)
        w.set_meta("rt", {"policy": "other"})
        w.sync()
        assert w.rows_on_disk == 1473 and w.failure is None and w.thread_id is None
    for name in keep:
        np.testing.assert_array_equal(bare.kept()[name], files.kept()[name])
    files.close({"x": 1})
    bare.close({"x": 1})
    assert bare.path is None and sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    with pytest.raises(ConfigError, match="inline"):
        RunWriter(None, config={}, Ts=0.01)


def test_inline_writer_has_no_thread_and_refuses_a_process_too(tmp_path):
    w = RunWriter(tmp_path / "a", config={}, Ts=0.01, inline=True)
    assert w.thread_id is None and w.recorder_pid is None
    w.append(np.zeros(len(SAMPLE_COLUMNS)))
    w.sync()
    assert w.rows_on_disk == 1  # written when sync returns
    w.close()
    w.event(1.0, "late")  # after close: dropped, as with a thread
    assert (tmp_path / "a" / "events.jsonl").read_text() == ""
    with pytest.raises(ConfigError, match="not both"):
        RunWriter(tmp_path / "b", config={}, Ts=0.01, inline=True, process=True)


def test_refuses_existing_run_and_bad_args(tmp_path):
    RunWriter(tmp_path / "a", config={}, Ts=0.01).close()
    with pytest.raises(ConfigError, match="already holds a run"):
        RunWriter(tmp_path / "a", config={}, Ts=0.01)
    with pytest.raises(ConfigError, match="flush_s"):
        RunWriter(tmp_path / "b", config={}, Ts=0.01, flush_s=2.0)
    with pytest.raises(DataFileError, match="meta.json"):
        read_run(tmp_path / "nothing")


def test_unclosed_writer_warns_and_returns_flushed_batches(tmp_path, rng):
    d = tmp_path / "r"
    w = RunWriter(d, config={}, Ts=0.01)
    for r in _rows(250, rng):  # 2 full batches of 100 rows flushed, 50 rows buffered
        w.append(r)
    done = threading.Event()  # wait for the recorder thread, not for the buffered rows
    w._queue.put(("sync", done))
    done.wait()
    with pytest.warns(UserWarning, match="cut short.*summary.json is missing"):
        run = read_run(d)
    assert run.n_samples == 200 and not run.complete
    w.close()


def test_truncated_log_and_partial_event_line(tmp_path, rng):
    d = tmp_path / "r"
    w = RunWriter(d, config={}, Ts=0.01)
    for r in _rows(300, rng):
        w.append(r)
    w.event(1.0, "x")
    w.close({"ok": True})
    log = d / "samples.arrows"
    data = log.read_bytes()
    log.write_bytes(data[: len(data) - 500])  # cut into the last batch
    with (d / "events.jsonl").open("a") as f:
        f.write('{"t": 2.0, "ki')
    with pytest.warns(UserWarning, match="partial record.*events.jsonl line 2"):
        run = read_run(d)
    assert run.n_samples == 200 and len(run.events) == 1


WRITER = textwrap.dedent(
    """
    import sys, numpy as np
    from evoctl.record.rundir import RunWriter, SAMPLE_COLUMNS
    backend = {"process": {"process": True}, "inline": {"inline": True}}.get(sys.argv[2], {})
    w = RunWriter(sys.argv[1], config={}, Ts=0.01, **backend)
    row = np.zeros(len(SAMPLE_COLUMNS))
    k = 0
    while True:
        row[0] = k * 0.01
        row[1] = k
        w.append(row)
        if k % 100 == 99:
            w.event(row[0], "tick", "", {"k": k})
        k += 1
        if k == 1234:
            while w.rows_on_disk < 1200:  # the recorder thread writes what was flushed
                pass
            print("ready", flush=True)
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_sigkilled_writer_leaves_a_readable_log(tmp_path, backend):
    d = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(d), backend], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"  # >= 1200 rows on disk
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    with pytest.warns(UserWarning, match="cut short"):
        run = read_run(d)
    n = run.n_samples
    # everything but at most the one batch (1 s of samples) being filled is there, in order
    assert n >= 1200 and n % 100 == 0
    np.testing.assert_array_equal(run.samples["v_pitch"], np.arange(n))
    np.testing.assert_allclose(run.samples["t"], np.arange(n) * 0.01)
    # every event before the last batch on disk (inline: they are written with the next batch;
    # the thread and the process write each one as it comes)
    assert len(run.events) >= n // 100 - 1
    assert len(run.events) >= (11 if backend == "inline" else 12)
    assert [e["details"]["k"] for e in run.events] == list(range(99, 100 * len(run.events), 100))


def test_log_reads_the_same_through_pyarrow(tmp_path, rng):
    # the writer and the reader build and read Arrow buffers themselves (to keep pandas out of a
    # run): pyarrow's own conversions are the oracle
    import pyarrow as pa
    import pyarrow.ipc

    rows = _rows(250, rng)
    with RunWriter(tmp_path / "run", config={}, Ts=0.01, flush_s=0.3) as w:
        for r in rows:
            w.append(r)
    with pyarrow.ipc.open_stream(str(tmp_path / "run" / "samples.arrows")) as reader:
        table = reader.read_all()
    assert table.num_rows == 250 and len(table.column("t").chunks) > 1
    for name in SAMPLE_COLUMNS:
        expected = rows[:, COLUMN_INDEX[name]]
        if name == "controller":
            codes = expected.astype(int)
            expected = np.array(["fallback" if c == CONTROLLER_FALLBACK else "pid" for c in codes])
            assert table.column(name).to_pylist() == list(expected)
        else:
            as_arrow = pa.array(expected.astype(table.schema.field(name).type.to_pandas_dtype()))
            assert table.column(name).combine_chunks().equals(as_arrow)
    with pytest.warns(UserWarning, match="summary.json"):
        samples = read_run(tmp_path / "run").samples
    for name in SAMPLE_COLUMNS:
        if name != "controller":
            np.testing.assert_array_equal(samples[name], table.column(name).to_numpy())


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_writing_and_reading_a_run_does_not_import_pandas(tmp_path):
    code = textwrap.dedent(
        f"""
        import sys, warnings
        import numpy as np
        from evoctl.record.rundir import SAMPLE_COLUMNS, RunWriter, read_run
        with RunWriter({str(tmp_path / "r")!r}, config={{}}, Ts=0.01) as w:
            for _ in range(150):
                w.append(np.zeros(len(SAMPLE_COLUMNS)))
        warnings.simplefilter("ignore")
        assert read_run({str(tmp_path / "r")!r}).n_samples == 150
        print("pandas" in sys.modules)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_dead_recorder_process_is_a_failure_and_never_a_hang(tmp_path, rng):
    w = RunWriter(tmp_path / "r", config={}, Ts=0.01, process=True)
    for r in _rows(150, rng):
        w.append(r)
    w.sync()
    assert w.rows_on_disk == 150 and w.failure is None  # sync flushes the partial batch
    os.kill(w.recorder_pid, signal.SIGKILL)
    for r in _rows(300, rng):  # the loop goes on appending: nothing blocks
        w.append(r)
    w.sync()
    assert w.failure is not None and "recorder process" in w.failure
    w.close({"x": 1})  # returns; what reached the disk stays readable
    assert read_run(tmp_path / "r").n_samples == 150


FULL_DISK = textwrap.dedent(
    """
    import resource, signal, sys, numpy as np
    from evoctl.record.rundir import RunWriter, SAMPLE_COLUMNS
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    w = RunWriter(sys.argv[1], config={}, Ts=0.01, process=True)
    # the recorder process exists already: limit its file sizes (a disk that fills up)
    resource.prlimit(w.recorder_pid, resource.RLIMIT_FSIZE, (20_000, 20_000))
    row = np.zeros(len(SAMPLE_COLUMNS))
    for k in range(2000):
        w.append(row)
    w.sync()
    w.close()
    print(w.failure)
    """
)


FULL_DISK_HERE = textwrap.dedent(
    """
    import resource, signal, sys, numpy as np
    from evoctl.record.rundir import RunWriter, SAMPLE_COLUMNS
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    backend = {"inline": {"inline": True}}.get(sys.argv[2], {})
    w = RunWriter(sys.argv[1], config={}, Ts=0.01, **backend)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))  # a disk that fills up
    row = np.zeros(len(SAMPLE_COLUMNS))
    for k in range(2000):
        w.append(row)
        if k % 100 == 0:
            w.event(k * 0.01, "tick")
    w.sync()
    w.close()
    print(w.failure)
    print(w.rows_on_disk)
    """
)


@pytest.mark.parametrize("backend", ["thread", "inline"])
def test_a_full_disk_in_this_process_is_a_failure_not_an_exception(tmp_path, backend):
    out = subprocess.run(
        [sys.executable, "-c", FULL_DISK_HERE, str(tmp_path / "full"), backend],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    failure, on_disk = out.stdout.splitlines()
    assert failure.startswith("writing samples:"), failure
    assert 0 < int(on_disk) < 2000  # the rows after the failure are dropped


def test_a_full_disk_in_the_recorder_process_is_reported(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", FULL_DISK, str(tmp_path / "full")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("writing samples:"), out.stdout
