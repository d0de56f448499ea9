"""Imported by the local workers' server only (:mod:`evoctl.campaign.forkserver`).

Imports what a worker runs and flies the workers' warm-up run (:func:`evoctl.campaign.driver.
warm_up`) in the server, so that every worker forked from it starts with the run machinery
imported and the compiled kernels loaded. With the kernel cache empty the warm-up compiles
them, with the identification's compiled beside it where a CPU is free
(:mod:`evoctl.compile_helper`). Nothing here may raise: the server would die with it, and
every worker with it; a warm-up that fails leaves each worker to load its kernels on its first
cell, and the driver's check of the workers still runs.
"""

from __future__ import annotations

import logging

try:
    from evoctl import compile_helper
    from evoctl._jit import kernels_cached
    from evoctl.campaign.driver import warm_up

    helper = None
    if not kernels_cached() and compile_helper.idle_cpu():
        helper = compile_helper.start_compile_helper(1.0)
    try:
        warm_up()
    finally:
        if helper is not None:  # the warm-up has every kernel now
            helper.kill()
            helper.wait()
except Exception:  # pragma: no cover - a broken installation is reported by the driver's check
    logging.getLogger(__name__).exception("the workers' warm-up failed in their server")
