"""Export a run directory's samples and events for pandas and MATLAB (csv, mat, parquet).

Files written into ``out`` (the run directory by default):

- ``csv``: ``samples.csv`` (a header, the data-file columns ``t, v_pitch, v_yaw, pitch,
  yaw, pitch_ref, yaw_ref`` first, then the other sample columns) and ``events.csv`` (``t, kind,
  reason, details`` with ``details`` as JSON text);
- ``mat``: ``run.mat`` (:func:`scipy.io.savemat`, MATLAB 5 format, opens in MATLAB and Octave):
  one column vector (n, 1) per sample column with the data-file names, ``controller`` as a cell
  of strings, ``events`` as an (n_events, 1) struct array with fields ``t, kind, reason,
  details`` (JSON text);
- ``parquet``: ``samples.parquet`` and ``events.parquet`` (:mod:`pyarrow.parquet`).

In csv, each float is written as the shortest text that reads back to the same double (``0``,
``0.01``, ``1e-05`` is ``0.00001``), ``nan`` for NaN; a header line names the columns; lines
end in LF.

References
----------
docs/file-formats.md (data files); docs/run-directory.md.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from evoctl.errors import ConfigError, DataFileError
from evoctl.record.rundir import SAMPLE_COLUMNS, Run, read_run

__all__ = ["EXPORT_FORMATS", "export_run", "write_export"]

EXPORT_FORMATS = ("csv", "mat", "parquet")
"""Formats :func:`export_run` writes."""

ExportFormat = Literal["csv", "mat", "parquet"]

_INT_COLS = ("gains_version", "overrun")
_EVENT_FIELDS = ("t", "kind", "reason", "details")


def _details_text(details: Any) -> str:
    return json.dumps(details if details is not None else {}, sort_keys=False)


def _samples_table(run: Run) -> pa.Table:
    arrays = []
    for name in SAMPLE_COLUMNS:
        col = run.samples[name]
        if name == "controller":
            arrays.append(pa.array([str(c) for c in col], type=pa.string()))
        elif name in _INT_COLS:
            arrays.append(pa.array(np.asarray(col, dtype=np.int64)))
        else:
            arrays.append(pa.array(np.asarray(col, dtype=np.float64)))
    return pa.Table.from_arrays(arrays, names=list(SAMPLE_COLUMNS))


def _events_table(run: Run) -> pa.Table:
    return pa.table(
        {
            "t": pa.array([float(e.get("t", float("nan"))) for e in run.events], pa.float64()),
            "kind": pa.array([str(e.get("kind", "")) for e in run.events], pa.string()),
            "reason": pa.array([str(e.get("reason", "")) for e in run.events], pa.string()),
            "details": pa.array([_details_text(e.get("details")) for e in run.events], pa.string()),
        }
    )


def _write_csv(run: Run, out: Path) -> list[Path]:
    samples = out / "samples.csv"
    events = out / "events.csv"
    # Arrow's writer formats each float by the shortest text that reads back to the same
    # double, like repr(), at about 20x the speed of a Python loop. The sample columns need no
    # quotes (numbers and the names pid/fallback); the events' JSON details do.
    pcsv.write_csv(_samples_table(run), samples, pcsv.WriteOptions(quoting_style="none"))
    pcsv.write_csv(_events_table(run), events, pcsv.WriteOptions(quoting_style="needed"))
    return [samples, events]


def _events_struct(run: Run) -> np.ndarray:
    dtype = [(name, object) for name in _EVENT_FIELDS]
    arr = np.empty((len(run.events), 1), dtype=dtype)
    for i, ev in enumerate(run.events):
        arr[i, 0] = (
            float(ev.get("t", float("nan"))),
            str(ev.get("kind", "")),
            str(ev.get("reason", "")),
            _details_text(ev.get("details")),
        )
    return arr


def _write_mat(run: Run, out: Path) -> list[Path]:
    import scipy.io

    path = out / "run.mat"
    data: dict[str, Any] = {}
    for name in SAMPLE_COLUMNS:
        col = run.samples[name]
        if name == "controller":
            cell = np.empty((col.shape[0], 1), dtype=object)
            cell[:, 0] = [str(c) for c in col]
            data[name] = cell
        else:
            data[name] = np.asarray(col, dtype=np.float64).reshape(-1, 1)
    data["events"] = _events_struct(run)
    data["Ts"] = float(run.meta.get("Ts", float("nan")))
    data["seed"] = float(run.meta["seed"]) if run.meta.get("seed") is not None else float("nan")
    data["meta_json"] = json.dumps(run.meta)
    scipy.io.savemat(str(path), data, do_compression=True, oned_as="column")
    return [path]


def _write_parquet(run: Run, out: Path) -> list[Path]:
    samples = out / "samples.parquet"
    events = out / "events.parquet"
    pq.write_table(_samples_table(run), samples)
    pq.write_table(_events_table(run), events)
    return [samples, events]


def write_export(run: Run, format: str, out: str | os.PathLike[str]) -> list[Path]:
    """Write the samples and events of a run already read (see :func:`export_run`).

    Parameters
    ----------
    run : Run
        A run read by :func:`~evoctl.record.read_run`.
    format : {"csv", "mat", "parquet"}
        File format.
    out : str or Path
        Output directory (created).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ConfigError
        For an unknown format.
    DataFileError
        When the output directory cannot be written.
    """
    if format not in EXPORT_FORMATS:
        raise ConfigError(
            f"export format must be one of {', '.join(EXPORT_FORMATS)}, got {format!r}"
        )
    target = Path(out)
    try:
        target.mkdir(parents=True, exist_ok=True)
        if format == "csv":
            return _write_csv(run, target)
        if format == "mat":
            return _write_mat(run, target)
        return _write_parquet(run, target)
    except OSError as exc:
        raise DataFileError(f"cannot write the export to {str(target)!r}: {exc}") from None


def export_run(
    run_dir: str | os.PathLike[str],
    format: str,
    out: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Export the samples and events of a run directory.

    Parameters
    ----------
    run_dir : str or Path
        The run directory (also one cut short; :func:`~evoctl.record.read_run` then warns).
    format : {"csv", "mat", "parquet"}
        ``csv``: ``samples.csv`` + ``events.csv``; ``mat``: ``run.mat``; ``parquet``:
        ``samples.parquet`` + ``events.parquet`` (module docstring).
    out : str or Path, optional
        Output directory; the run directory by default.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ConfigError
        For an unknown format.
    DataFileError
        When ``run_dir`` is not a run directory or the output cannot be written.
    """
    if format not in EXPORT_FORMATS:
        raise ConfigError(
            f"export format must be one of {', '.join(EXPORT_FORMATS)}, got {format!r}"
        )
    run = read_run(run_dir)
    return write_export(run, format, run.path if out is None else out)
