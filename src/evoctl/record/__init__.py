"""Recording of runs: the append-only run directory (:mod:`evoctl.record.rundir`)."""

from evoctl.record.rundir import (
    COLUMN_INDEX,
    CONTROLLER_CODES,
    CONTROLLER_FALLBACK,
    CONTROLLER_PID,
    SAMPLE_COLUMNS,
    Run,
    RunWriter,
    read_run,
)

__all__ = [
    "COLUMN_INDEX",
    "CONTROLLER_CODES",
    "CONTROLLER_FALLBACK",
    "CONTROLLER_PID",
    "SAMPLE_COLUMNS",
    "Run",
    "RunWriter",
    "read_run",
]
