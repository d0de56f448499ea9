"""How many cells a task gets (Dask's overhead per task against the load balance at the end)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.campaign.driver import MAX_CELLS_PER_TASK, TASK_S, cells_per_task


def test_one_cell_until_a_cell_time_is_known():
    assert cells_per_task(None, 1000, 2) == 1
    assert cells_per_task(0.0, 1000, 2) == 1
    assert cells_per_task(float("nan"), 1000, 2) == 1


def test_short_cells_fill_a_task_and_the_last_tasks_are_single_cells():
    assert cells_per_task(0.2, 200, 2) == 5  # a paper cell: about TASK_S of work
    assert cells_per_task(0.01, 10_000, 2) == MAX_CELLS_PER_TASK
    assert cells_per_task(30.0, 200, 2) == 1  # long cells: one a task
    assert [cells_per_task(0.2, r, 2) for r in (12, 8, 7, 4, 1)] == [3, 2, 1, 1, 1]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    cell_s=st.floats(1e-6, 1e4),
    remaining=st.integers(1, 10**6),
    threads=st.integers(1, 512),
)
def test_bounds(cell_s, remaining, threads):
    n = cells_per_task(cell_s, remaining, threads)
    assert 1 <= n <= MAX_CELLS_PER_TASK
    if n > 1:  # more than one cell only where the task stays within its time ...
        assert n * cell_s <= TASK_S * (1 + 1e-12)
        # ... and at least two tasks per worker thread remain to balance the end
        assert remaining >= 2 * threads * n
