"""Local workers forked from one warmed server: imports and compiled kernels paid once.

A :class:`distributed.LocalCluster` starts each worker as a new Python process
(multiprocessing's ``spawn``): every worker imports Dask and the run machinery and loads the
compiled kernels on its first run, some 2 to 2.5 s of CPU each on a 2-core machine, paid again
by every worker of every campaign. With multiprocessing's ``forkserver`` method, one server
process does this once, flying a warm-up run (:mod:`evoctl.campaign._server_warm_up`),
and each worker is a fork of it: it starts with the modules imported and the kernels loaded
(copy-on-write memory, shared with its siblings).

The server is started as early as the campaign is known to use a local cluster (the command
line starts it before it reads the spec), so that its imports run beside the driver's own on
another core. It lives until the process that started it exits, and serves later local
clusters of the same process (the test suite's, a notebook's) without starting again.

Forking is safe here because the server is single-threaded when it forks: it is started by
``exec`` of a new interpreter, imports, flies a run on the main thread (numba's parallel
threads are off: ``NUMBA_NUM_THREADS=1``, which the server is started with) and then only
forks. The driver itself is never forked (it runs Dask's threads).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.forkserver
import os
from collections.abc import Iterator

__all__ = ["AVAILABLE", "METHOD", "WORKER_ENVIRON", "start_worker_server"]

METHOD = "forkserver"
"""The multiprocessing start method of the local workers (Dask's
``distributed.worker.multiprocessing-method``)."""

AVAILABLE = METHOD in multiprocessing.get_all_start_methods()
"""Whether this platform has the method (POSIX; not Windows, where workers are spawned and
each flies the warm-up itself)."""

WORKER_ENVIRON = {"NUMBA_NUM_THREADS": "1"}
"""Environment of the server, and so of every worker forked from it: one numba thread (each
worker is one single-threaded process per core)."""

PRELOAD = ("distributed", "evoctl.campaign._server_warm_up")
"""Modules the server imports before it forks its first worker."""


@contextlib.contextmanager
def _environ(values: dict[str, str]) -> Iterator[None]:
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def start_worker_server() -> None:
    """Start the forkserver with the campaign's preload, unless it runs already (returns at once).

    The server imports and warms up in the background; the first worker's start waits for it.
    Does nothing where the platform has no forkserver (:data:`AVAILABLE`).
    """
    if not AVAILABLE:
        return
    # A server already running (started by this function or by another user of the method,
    # without this preload: its workers then load their kernels themselves, with the same
    # results) is kept: ensure_running only starts one where none runs.
    multiprocessing.get_context(METHOD).set_forkserver_preload(list(PRELOAD))
    with _environ(WORKER_ENVIRON):
        multiprocessing.forkserver.ensure_running()
