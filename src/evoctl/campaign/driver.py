"""Run a campaign on Dask: cells handed out in tasks, results written as they arrive, resumable.

Without a scheduler address the driver starts a :class:`distributed.LocalCluster` on loopback
with one single-threaded worker process per core (the runs are Python-bound and hold the GIL;
numba is kept to one thread per worker with ``NUMBA_NUM_THREADS=1``). With an address it joins
an existing cluster (``dask scheduler`` / ``dask worker``) after checking that the client, the
scheduler and the workers run the same package versions and the same evoctl.

A task runs one or more cells: a fast-mode ``paper`` run takes a fifth of a second, and Dask
costs a few milliseconds of CPU per task, so short cells go several to a task
(:func:`cells_per_task`). The number of tasks handed to Dask at a time is bounded (twice the
worker threads) and topped up as tasks finish; the rows of finished tasks are appended to the
campaign's journal before the next ones are handed out, so a driver killed at any moment loses
only the cells in flight (:mod:`evoctl.campaign.store`).

The local cluster's workers are forked from one server that imported the run machinery and
flew a warm-up run once (:mod:`evoctl.campaign.forkserver`); the workers of an existing cluster
fly the warm-up themselves before they get cells.
"""

from __future__ import annotations

import contextlib
import logging
import os
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from evoctl import __version__
from evoctl.campaign import forkserver
from evoctl.campaign.spec import CampaignSpec, Cell
from evoctl.campaign.store import ResultStore, campaign_meta, results_schema
from evoctl.campaign.task import run_cells, worker_info
from evoctl.errors import ConfigError

__all__ = [
    "CampaignProgress",
    "CampaignResult",
    "cells_per_task",
    "connect",
    "run_campaign",
    "warm_up",
]

FAILED_STATUSES = ("error", "crashed")
"""Statuses counted as failed: the cell produced no run (``fault`` is a run that ended early)."""


@dataclass(frozen=True)
class CampaignProgress:
    """A snapshot for a progress display (counts of this invocation)."""

    total: int
    """Cells to run in this invocation (the spec's cells less the skipped ones)."""
    done: int
    """Cells finished with a run (status ok or fault)."""
    failed: int
    """Cells that raised or whose worker died."""
    elapsed_s: float
    """Wall time since the first task was handed out (s)."""


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` did."""

    cells: int
    """Cells of the spec."""
    done: int
    """Cells run to a result in this invocation (ok or fault)."""
    skipped: int
    """Cells found finished in the directory."""
    failed: int
    """Cells that failed in this invocation (error or crashed)."""
    wall_time_s: float
    """Wall time of the invocation (s), cluster start included."""
    workers: int
    """Worker threads used."""
    results: Path
    """The results file."""

    def as_dict(self) -> dict[str, Any]:
        """Return the ``--json`` output."""
        return {
            "cells": self.cells,
            "done": self.done,
            "skipped": self.skipped,
            "failed": self.failed,
            "wall_time_s": self.wall_time_s,
        }


WARM_UP_S = 120.0
"""Simulated seconds of the ``paper`` run a worker flies before it gets cells (s): the whole
run, so that every kernel and cache a cell uses is loaded (the first 3 s left 0.15 to 0.3 s of
loading to each worker's first cell)."""


def warm_up(seconds: float = WARM_UP_S) -> dict[str, Any]:
    """Ready a worker for cells; return :func:`worker_info` and the time it took.

    Imports the run machinery and flies a fast-mode ``paper`` run into a temporary
    directory: a worker's first run otherwise loads the compiled kernels of the plant, the
    chunked loop and the genetic loops on the way, which cost its first cell 0.3 to 1.0 s more
    than the others (200-unit campaign, 2 workers), and a campaign's scaling with it. Each cell
    is its own seeded run, so this changes no result.
    """
    import tempfile

    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    t0 = time.perf_counter()
    if seconds > 0:
        with tempfile.TemporaryDirectory(prefix="evoctl-warm-") as tmp:
            options = RunOptions(
                scenario=load_scenario("paper"),
                out=Path(tmp) / "run",
                mode="fast",
                seed=0,
                duration=seconds,
            )
            run_experiment(options)
    return {
        **worker_info(),
        "numba_threads": os.environ.get("NUMBA_NUM_THREADS"),
        "warm_up_s": time.perf_counter() - t0,
    }


def _check_workers(client: Any, warm_up_s: float = WARM_UP_S) -> None:
    """Warm every worker (one pinned :func:`warm_up` task each) and check its evoctl version."""
    workers = list(client.scheduler_info()["workers"])
    futures = [
        client.submit(warm_up, warm_up_s, workers=[w], allow_other_workers=False, pure=False)
        for w in workers
    ]
    try:
        infos = client.gather(futures)
    except Exception as exc:
        raise ConfigError(
            f"the Dask workers cannot run evoctl: {type(exc).__name__}: {exc}"
        ) from None
    bad = sorted({i["evoctl"] for i in infos if i["evoctl"] != __version__})
    if bad:
        raise ConfigError(
            f"Dask workers run evoctl {', '.join(bad)}, this driver {__version__}: install the same"
        )


@contextlib.contextmanager
def connect(
    scheduler: str | None = None,
    workers: int | None = None,
    *,
    processes: bool = True,
    warm_up_s: float = WARM_UP_S,
) -> Iterator[Any]:
    """Yield a :class:`distributed.Client` on a new LocalCluster or on an existing scheduler.

    Parameters
    ----------
    scheduler : str, optional
        ``tcp://HOST:PORT``, or the path of a scheduler file (``dask scheduler
        --scheduler-file``). Without it, a LocalCluster on 127.0.0.1.
    workers : int, optional
        LocalCluster worker processes (one thread each); the usable cores by default.
    processes : bool
        LocalCluster workers as processes (True) or as threads of this process (tests).
    warm_up_s : float
        Simulated seconds of the run each worker flies first (:func:`warm_up`; 0: imports only).
        Local worker processes forked from the warmed server (:mod:`.forkserver`) fly none:
        the server flew :data:`WARM_UP_S` for all of them.

    Raises
    ------
    ConfigError
        If the scheduler cannot be reached, has no workers within 60 s, or runs other versions.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            if Path(scheduler).is_file():
                client = Client(scheduler_file=scheduler, timeout=30)
            else:
                client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(
                f"cannot connect to the Dask scheduler {scheduler!r}: {exc}"
            ) from None
        try:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise ConfigError(f"the Dask scheduler {scheduler!r} has no workers") from None
            try:
                client.get_versions(check=True)
            except ValueError as exc:
                raise ConfigError(f"Dask cluster versions differ: {exc}") from None
            _check_workers(client, warm_up_s)
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else _usable_cores()
    if n < 1:
        raise ConfigError(f"--workers must be >= 1, got {n}")
    local: dict[str, Any] = dict(_QUIET_WORKERS)
    if processes and forkserver.AVAILABLE:
        # forked from one warmed server: they start with the kernels loaded, no warm-up
        forkserver.start_worker_server()
        _skip_dask_forkserver_preload()
        local["distributed.worker.multiprocessing-method"] = forkserver.METHOD
        warm_up_s = 0.0
    else:  # spawned (or threads of this process): set before numba is imported
        environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
        local["distributed.nanny.pre-spawn-environ"] = {**environ, **forkserver.WORKER_ENVIRON}
    with (
        dask.config.set(local),
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=processes,
            # in-process workers talk over inproc://, which takes no host
            **({"host": "127.0.0.1"} if processes else {}),
            dashboard_address="127.0.0.1:0",  # any free port on loopback, never 8787
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        _check_workers(client, warm_up_s)
        yield client


_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of the LocalCluster: less work beside the cells.

By default each worker samples its task thread's stack every 10 ms (for the dashboard's profile
page), polls its process's resources every 0.5 s and its memory every 0.1 s, and every server
(scheduler, nannies, workers) ticks its event loop every 20 ms to notice a blocked loop. Beside
a busy task, this cost the worker's other threads 22 to 47 ms of CPU per wall second and the
driver's process (scheduler, nannies) 20 to 37 ms; with these settings 3 to 6 and 5 to 8 ms (a
one-worker cluster running tasks that spin 2 s, 6 tasks a round, 4 rounds alternating with
the defaults on a shared 2-core host). A blocked event loop is still reported
(after ``distributed.admin.tick.limit``, 3 s), and the memory limit acts within a second. An
existing cluster (``--scheduler``) keeps its own settings.
"""


def _skip_dask_forkserver_preload() -> None:
    """Keep Dask from importing its optional packages (pandas among them) into this process.

    Dask's ``get_mp_context`` sets the forkserver's preload on its first use, importing each
    package it names here first; the server is running already (:mod:`.forkserver`), so that
    preload could never take effect and the imports would only cost the driver some 0.3 s.
    """
    import distributed.utils

    if hasattr(distributed.utils, "_forkserver_preload_set"):
        distributed.utils._forkserver_preload_set = True


def _usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


TASK_S = 1.0
"""Wall time (s) a task aims at: cells shorter than this go several to a task."""

MAX_CELLS_PER_TASK = 8
"""Most cells in one task (a driver killed mid-way loses the cells of the tasks in flight)."""

_RECENT = 64
"""Finished cells whose median wall time sizes the next task."""


def cells_per_task(cell_s: float | None, remaining: int, threads: int) -> int:
    """Return how many cells the next task gets.

    Dask costs a few milliseconds of CPU per task in the driver and as much in the worker
    (scheduling, transfers, the worker's thread hand-over), some 5 % of a 0.2 s ``paper`` cell
    on a shared 2-core machine. A task therefore gets about :data:`TASK_S` of cells once their
    time is known (one cell before), at most :data:`MAX_CELLS_PER_TASK`, and never so many
    that fewer than two tasks per worker thread remain: the last tasks are single cells, so the
    workers finish together.

    Parameters
    ----------
    cell_s : float or None
        Typical wall time of a cell so far (s); None before the first has finished.
    remaining : int
        Cells not yet handed out.
    threads : int
        Worker threads of the cluster.
    """
    if cell_s is None or not cell_s > 0.0:
        return 1
    n = min(TASK_S / cell_s, MAX_CELLS_PER_TASK, remaining / (2 * max(threads, 1)))
    return max(1, int(n))


def _crashed_row(cell: Cell, exc: BaseException) -> dict[str, Any]:
    return {
        "cell_id": cell.cell_id,
        "cell_index": cell.index,
        "seed": cell.seed,
        **{k: (list(v) if isinstance(v, tuple) else v) for k, v in cell.values.items()},
        "status": "crashed",
        "error": f"{type(exc).__name__}: {exc}"[:2000],
        "evoctl": __version__,
    }


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    keep_runs: bool = False,
    processes: bool = True,
    on_progress: Callable[[CampaignProgress], None] | None = None,
    client: Any | None = None,
) -> CampaignResult:
    """Run the cells of ``spec`` that ``out`` does not hold yet; compact the results.

    Parameters
    ----------
    spec : CampaignSpec
    out : str or Path
        Campaign directory (created; an existing one of the same campaign is resumed).
    scheduler, workers, processes
        As for :func:`connect`.
    keep_runs : bool
        Keep each cell's run directory in ``out/runs/<cell_id>`` (the workers must see ``out``).
    on_progress : callable, optional
        Called with a :class:`CampaignProgress` at the start and after each batch of results.
    client : distributed.Client, optional
        A client whose workers :func:`connect` already checked and warmed; ``scheduler``,
        ``workers`` and ``processes`` are then unused (benchmarks time the cluster apart).

    Returns
    -------
    CampaignResult

    Raises
    ------
    ConfigError
        For a directory of another campaign or an unusable cluster (nothing is run).
    """
    from distributed import as_completed

    t_start = time.perf_counter()
    out = Path(out)
    cells = spec.cells()
    store = ResultStore(out, results_schema(spec))
    store.open(campaign_meta(spec))
    finished = store.finished()
    todo = [c for c in cells if c.cell_id not in finished]
    skipped = len(cells) - len(todo)
    runs_dir = None
    if keep_runs:
        (out / "runs").mkdir(exist_ok=True)
        runs_dir = str((out / "runs").resolve())
    done = failed = 0
    n_threads = 0
    if todo:
        # pyarrow imports pandas for its first table (0.2-0.3 s): while the cluster starts,
        # not after the last cell, when the compaction would wait for it
        threading.Thread(target=pa.array, args=([0.0],), daemon=True).start()
        with (
            contextlib.nullcontext(client)
            if client is not None
            else connect(scheduler, workers, processes=processes)
        ) as client:
            n_threads = sum(client.nthreads().values())
            pending = list(reversed(todo))  # popped from the end: spec order
            by_key: dict[str, list[Cell]] = {}
            cell_times: deque[float] = deque(maxlen=_RECENT)
            t0 = time.perf_counter()

            def submit() -> Any:
                typical = statistics.median(cell_times) if cell_times else None
                n = cells_per_task(typical, len(pending), n_threads)
                batch = [pending.pop() for _ in range(min(n, len(pending)))]
                key = f"cells-{batch[0].cell_id}-{len(batch)}"
                by_key[key] = batch
                return client.submit(run_cells, batch, runs_dir, key=key, pure=False)

            def report() -> None:
                if on_progress is not None:
                    elapsed = time.perf_counter() - t0
                    on_progress(CampaignProgress(len(todo), done, failed, elapsed))

            report()
            in_flight = max(2 * n_threads, n_threads + 2)
            queue = as_completed([submit() for _ in range(min(in_flight, len(pending)))])
            try:
                for finished_tasks in queue.batches():
                    rows = []
                    for fut in finished_tasks:
                        batch = by_key.pop(fut.key)
                        try:
                            task_rows = fut.result()
                        except Exception as exc:  # the worker died or the cluster went away
                            task_rows = [_crashed_row(cell, exc) for cell in batch]
                        fut.release()
                        rows += task_rows
                    for row in rows:
                        if row["status"] in FAILED_STATUSES:
                            failed += 1
                        else:
                            done += 1
                            cell_times.append(float(row["wall_time_s"]))
                    store.append(rows)
                    for _ in finished_tasks:
                        if pending:
                            queue.add(submit())
                    report()
            except BaseException:  # Ctrl-C: what is on disk stays; the rest runs on resume
                client.cancel(list(getattr(queue, "futures", ())))
                raise
    store.compact([c.cell_id for c in cells])
    return CampaignResult(
        cells=len(cells),
        done=done,
        skipped=skipped,
        failed=failed,
        wall_time_s=time.perf_counter() - t_start,
        workers=n_threads,
        results=out / "results.parquet",
    )
