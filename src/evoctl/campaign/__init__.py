"""Campaigns: seeded sweeps and Monte Carlo studies of whole experiments, run on Dask.

A campaign spec (:mod:`evoctl.campaign.spec`) names a scenario, run seeds, a grid of plant
factors and learner/supervisor settings and optional random draws; each combination is a cell,
one fast-mode run (:mod:`evoctl.campaign.task`). The driver (:mod:`evoctl.campaign.driver`)
runs the cells on a Dask cluster and appends their rows to a resumable journal
(:mod:`evoctl.campaign.store`); :mod:`evoctl.campaign.report` turns ``results.parquet`` into
figures, statistics with confidence intervals and an HTML page. docs/campaigns.md has the
formats.

The names here are imported on first use (PEP 562): ``evoctl sweep`` starts the local workers'
server (:mod:`evoctl.campaign.forkserver`) before it imports Dask and the run machinery.
"""

from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = {
    "CampaignProgress": "evoctl.campaign.driver",
    "CampaignResult": "evoctl.campaign.driver",
    "run_campaign": "evoctl.campaign.driver",
    "CampaignSpec": "evoctl.campaign.spec",
    "Cell": "evoctl.campaign.spec",
    "load_spec": "evoctl.campaign.spec",
    "parse_spec": "evoctl.campaign.spec",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use."""
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
