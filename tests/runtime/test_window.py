import multiprocessing as mp

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.record.rundir import COLUMN_INDEX, SAMPLE_COLUMNS
from evoctl.runtime.window import WINDOW_COLUMNS, OutOfRangeCount, SharedWindow


def _row(i: int) -> np.ndarray:
    return i + np.arange(len(WINDOW_COLUMNS)) * 0.125


def test_ring_buffer_order_and_wrap():
    w = SharedWindow.create(5)
    try:
        s = w.snapshot()
        assert s.first == 0 and s.data.shape == (0, 7)
        for i in range(3):
            w.push(_row(i))
        s = w.snapshot()
        assert s.first == 0
        np.testing.assert_array_equal(s.data, [_row(i) for i in range(3)])
        for i in range(3, 12):
            w.push(_row(i))
        s = w.snapshot()
        assert s.first == 7 and w.count == 12
        np.testing.assert_array_equal(s.data, [_row(i) for i in range(7, 12)])
        s = w.snapshot(max_rows=2)
        assert s.first == 10 and s.data.shape == (2, 7)
        reader = SharedWindow.attach(w.name)
        assert reader.capacity == 5
        np.testing.assert_array_equal(reader.snapshot().data, w.snapshot().data)
        reader.close()
    finally:
        w.close()
        w.unlink()
    with pytest.raises(ConfigError, match="capacity"):
        SharedWindow.create(0)


def test_push_sample_row_takes_the_window_columns():
    w = SharedWindow.create(4)
    try:
        row = np.arange(len(SAMPLE_COLUMNS), dtype=float)
        w.push_sample_row(row)
        got = w.snapshot().data[0]
        np.testing.assert_array_equal(got, [COLUMN_INDEX[c] for c in WINDOW_COLUMNS])
    finally:
        w.close()
        w.unlink()


N_ROWS = 300_000
CAP = 1000


def _window_writer(name: str) -> None:
    w = SharedWindow.attach(name)
    offsets = np.arange(len(WINDOW_COLUMNS)) * 0.125
    for i in range(N_ROWS):
        w.push(i + offsets)
    w.close()


@pytest.mark.slow
def test_consistent_copies_under_a_concurrent_writer_process():
    w = SharedWindow.create(CAP)
    ctx = mp.get_context("fork")
    proc = ctx.Process(target=_window_writer, args=(w.name,))
    offsets = np.arange(len(WINDOW_COLUMNS)) * 0.125
    try:
        proc.start()
        n_snap = 0
        n_during = 0
        for _ in range(20000):  # bounded
            running = w.count < N_ROWS
            s = w.snapshot()
            n = s.data.shape[0]
            if n:
                expected = (s.first + np.arange(n))[:, None] + offsets
                np.testing.assert_array_equal(s.data, expected)  # contiguous and untorn
                assert n <= CAP
                n_snap += 1
                n_during += running
            if not running and not proc.is_alive():
                break
        proc.join(timeout=60)
        assert proc.exitcode == 0
        s = w.snapshot()
        assert s.first == N_ROWS - CAP and s.data.shape == (CAP, 7)
        assert n_during > 0  # copies were taken while the writer was writing
    finally:
        if proc.is_alive():
            proc.kill()
        w.close()
        w.unlink()


def test_decimate_rows_averages_blocks_and_keeps_their_start_time():
    from evoctl.runtime.window import decimate_rows

    rows = np.column_stack([np.arange(25) * 0.001] + [np.arange(25.0)] * 6)
    out = decimate_rows(rows, 10)
    assert out.shape == (2, 7)  # the partial oldest block (5 rows) is dropped
    np.testing.assert_allclose(out[:, 0], [0.005, 0.015])
    np.testing.assert_allclose(out[:, 1], [9.5, 19.5])
    assert decimate_rows(rows, 1) is rows


@settings(max_examples=200, deadline=None)
@given(
    capacity=st.integers(1, 40),
    bound=st.floats(0.0, 2.0),
    pushes=st.lists(
        st.tuples(
            st.integers(1, 90),  # rows in this push
            st.booleans(),  # one row at a time (push) or as a block (push_sample_rows)
            st.booleans(),  # count after this push
        ),
        max_size=25,
    ),
    seed=st.integers(0, 2**32 - 1),
)
def test_out_of_range_count_equals_the_plain_test_on_a_copy(capacity, bound, pushes, seed):
    """The running count of rows out of range against the test on a snapshot of the ring."""
    rng = np.random.default_rng(seed)
    w = SharedWindow.create(capacity)
    col = WINDOW_COLUMNS.index("pitch")
    watch = OutOfRangeCount(w, col, bound)
    try:
        for n, one_by_one, look in pushes:
            rows = rng.normal(scale=bound + 0.5, size=(n, len(SAMPLE_COLUMNS)))
            rows[rng.random(n) < 0.1, COLUMN_INDEX["pitch"]] = bound  # on the bound: within
            rows[rng.random(n) < 0.05, COLUMN_INDEX["pitch"]] = np.nan  # as the plain test
            if one_by_one:
                for row in rows:
                    w.push_sample_row(row)
            else:
                w.push_sample_rows(rows)
            if look:
                data = w.snapshot(capacity).data
                assert watch.count() == np.count_nonzero(np.abs(data[:, col]) > bound)
        data = w.snapshot(capacity).data
        assert watch.count() == np.count_nonzero(np.abs(data[:, col]) > bound)
    finally:
        w.close()
        w.unlink()
