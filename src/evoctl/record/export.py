"""Export a run directory's samples and events for pandas and MATLAB (csv, mat, parquet).

Files written into ``out`` (the run directory by default):

- ``csv``: ``samples.csv`` (a header, the CONTRACT data-file columns ``t, v_pitch, v_yaw, pitch,
  yaw, pitch_ref, yaw_ref`` first, then the other sample columns) and ``events.csv`` (``t, kind,
  reason, details`` with ``details`` as JSON text);
- ``mat``: ``run.mat`` (:func:`scipy.io.savemat`, MATLAB 5 format, opens in MATLAB and Octave):
  one column vector (n, 1) per sample column with the CONTRACT names, ``controller`` as a cell
  of strings, ``events`` as an (n_events, 1) struct array with fields ``t, kind, reason,
  details`` (JSON text);
- ``parquet``: ``samples.parquet`` and ``events.parquet`` (:mod:`pyarrow.parquet`).

Floats are written with 17 significant digits in csv, so reading back gives the same values.

References
----------
DESIGN.md, CONTRACT: files (data files, run directory); docs/run-directory.md.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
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


def _write_csv(run: Run, out: Path) -> list[Path]:
    samples = out / "samples.csv"
    events = out / "events.csv"
    cols = [run.samples[c] for c in SAMPLE_COLUMNS]
    with open(samples, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(SAMPLE_COLUMNS)
        for i in range(run.n_samples):
            w.writerow(
                [
                    repr(float(col[i]))
                    if name not in _INT_COLS and name != "controller"
                    else str(col[i])
                    for name, col in zip(SAMPLE_COLUMNS, cols, strict=True)
                ]
            )
    with open(events, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(_EVENT_FIELDS)
        for ev in run.events:
            w.writerow(
                [
                    repr(float(ev.get("t", float("nan")))),
                    str(ev.get("kind", "")),
                    str(ev.get("reason", "")),
                    _details_text(ev.get("details")),
                ]
            )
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
    arrays = []
    for name in SAMPLE_COLUMNS:
        col = run.samples[name]
        if name == "controller":
            arrays.append(pa.array([str(c) for c in col], type=pa.string()))
        elif name in _INT_COLS:
            arrays.append(pa.array(np.asarray(col, dtype=np.int64)))
        else:
            arrays.append(pa.array(np.asarray(col, dtype=np.float64)))
    pq.write_table(pa.Table.from_arrays(arrays, names=list(SAMPLE_COLUMNS)), samples)
    ev_table = pa.table(
        {
            "t": pa.array([float(e.get("t", float("nan"))) for e in run.events], pa.float64()),
            "kind": pa.array([str(e.get("kind", "")) for e in run.events], pa.string()),
            "reason": pa.array([str(e.get("reason", "")) for e in run.events], pa.string()),
            "details": pa.array([_details_text(e.get("details")) for e in run.events], pa.string()),
        }
    )
    pq.write_table(ev_table, events)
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
