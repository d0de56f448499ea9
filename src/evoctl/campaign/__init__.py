"""Campaigns: seeded sweeps and Monte Carlo studies of whole experiments, run on Dask.

A campaign spec (:mod:`evoctl.campaign.spec`) names a scenario, run seeds, a grid of plant
factors and learner/supervisor settings and optional random draws; each combination is a cell,
one fast-mode run (:mod:`evoctl.campaign.task`). The driver (:mod:`evoctl.campaign.driver`)
runs the cells on a Dask cluster and writes their rows to resumable Parquet parts
(:mod:`evoctl.campaign.store`); :mod:`evoctl.campaign.report` turns ``results.parquet`` into
figures, statistics with confidence intervals and an HTML page. docs/campaigns.md has the
formats.
"""

from evoctl.campaign.driver import CampaignProgress, CampaignResult, run_campaign
from evoctl.campaign.spec import CampaignSpec, Cell, load_spec, parse_spec

__all__ = [
    "CampaignProgress",
    "CampaignResult",
    "CampaignSpec",
    "Cell",
    "load_spec",
    "parse_spec",
    "run_campaign",
]
