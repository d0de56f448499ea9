"""The random streams of a run: one seed, one independent generator for each user of it.

A run's seed is split by numpy's seed-sequence spawning (:meth:`numpy.random.Generator.spawn`):
the children are statistically independent, and a user added at the end leaves the earlier
streams as they were, so that old seeds keep their runs. Whatever must repeat a run's draws
(the LQR+I baseline's sensor noise, common random numbers with the run's simulated plant; a
benchmark that rebuilds the excitation) takes its stream from :func:`run_streams`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["RunStreams", "run_streams"]


class RunStreams(NamedTuple):
    """The generators of one run, in the order they were split off the seed."""

    noise: np.random.Generator
    """The simulated plant's sensor noise."""
    excitation: np.random.Generator
    """The identification excitation (PRBS or multisine)."""
    learner: np.random.Generator
    """The genetic loops of the learner."""
    start_tuning: np.random.Generator
    """The tuning on the prior model before the first sample."""


def run_streams(seed: int | None) -> RunStreams:
    """Return the generators of a run with this seed (fresh ones at every call).

    Parameters
    ----------
    seed : int or None
        The run's seed; None draws fresh entropy (the streams then repeat nothing).
    """
    rng = np.random.default_rng(seed)
    noise, excitation, learner = rng.spawn(3)
    (start_tuning,) = rng.spawn(1)  # the fourth child: added after the three above
    return RunStreams(noise, excitation, learner, start_tuning)
