"""Imported by the local workers' server only (:mod:`evoctl.campaign.forkserver`).

Imports what a worker runs and flies the workers' warm-up run (:func:`evoctl.campaign.driver.
warm_up`) in the server, so that every worker forked from it starts with the run machinery
imported and the compiled kernels loaded. Nothing here may raise: the server would die with
it, and every worker with it; a warm-up that fails leaves each worker to load its kernels on
its first cell, and the driver's check of the workers still runs.
"""

from __future__ import annotations

import logging

try:
    from evoctl.campaign.driver import warm_up

    warm_up()
except Exception:  # pragma: no cover - a broken installation is reported by the driver's check
    logging.getLogger(__name__).exception("the workers' warm-up failed in their server")
