"""A heartbeat: how a genetic loop shows a watcher that it is making progress.

Every generation loop of the engine (:meth:`evoctl.ga.GeneticAlgorithm.run`,
:meth:`evoctl.ga.compiled.CompiledGA.run`, and the on-line loops built on them) increments element
0 of an int64 array after each evaluated generation. The array may be a view on shared memory
read by another process: a loop that computes beats, one that is stopped or stuck outside its
generations does not. One writer and no lock: a lock held by a killed writer would block the
reader, and an aligned 8-byte store is not torn on the hosts evoctl runs on.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError

__all__ = ["check_heartbeat", "new_heartbeat"]


def new_heartbeat() -> npt.NDArray[np.int64]:
    """Return a fresh heartbeat: an int64 array (1,) at 0."""
    return np.zeros(1, dtype=np.int64)


def check_heartbeat(heartbeat: Any) -> npt.NDArray[np.int64]:
    """Return ``heartbeat`` if it is a writeable int64 array with at least one element.

    Element 0 counts evaluated generations; it may be a view on shared memory, which another
    process reads (one writer, no lock).
    """
    if (
        not isinstance(heartbeat, np.ndarray)
        or heartbeat.dtype != np.int64
        or heartbeat.ndim != 1
        or heartbeat.shape[0] < 1
        or not heartbeat.flags.writeable
    ):
        raise ConfigError(
            "heartbeat must be a writeable int64 array of shape (k,), k >= 1, "
            f"got {heartbeat!r:.80}"
        )
    return heartbeat
