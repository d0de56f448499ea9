"""The results of a campaign on disk: an append-only journal, resume, compaction.

Layout of a campaign directory (docs/campaigns.md)::

    DIR/
      campaign.json        the spec, the cells' keys and segments, the schema version
      results.parquet      one row per cell (written by compaction)
      journal.jsonl        rows not yet compacted, one JSON object a line, oldest first
      runs/<cell_id>/      run directories (only with --keep-runs)

The driver is the only writer. Each batch of finished cells is appended to the journal in one
``write`` (about 50 us a row, against 3 to 5 ms for a Parquet file a batch, the first of which
imported pandas into the driver). A driver killed mid-way leaves at most one line cut short at
the end, which the reader and the next append drop: a killed campaign loses only the cells in
flight. Floats are written as Python's shortest repr (they read back bit for bit; NaN and the
infinities as ``NaN`` and ``Infinity``). Compaction writes ``results.parquet`` atomically and
then removes the journal; a row that appears twice (a kill between the two steps, a cell re-run
after its worker crashed) is kept once, the last written. ``results.parquet`` holds the cells of
the spec last run into the directory. Directories of earlier releases may hold ``part-*.parquet``
files instead of a journal: they are read and compacted the same way.
"""

from __future__ import annotations

import json
import os
import typing
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from evoctl._atomic import atomic_path, write_text_atomic
from evoctl.campaign.spec import _TYPES, CampaignSpec
from evoctl.campaign.task import MODEL_FIELDS
from evoctl.errors import ConfigError, DataFileError
from evoctl.runtime.metrics import segments

__all__ = [
    "CAMPAIGN_FILE",
    "CAMPAIGN_FORMAT",
    "JOURNAL_FILE",
    "RESULTS_FILE",
    "ResultStore",
    "campaign_meta",
    "read_campaign",
    "results_schema",
]

CAMPAIGN_FORMAT = "evoctl-campaign/1"
CAMPAIGN_FILE = "campaign.json"
RESULTS_FILE = "results.parquet"
JOURNAL_FILE = "journal.jsonl"
_PART_GLOB = "part-*.parquet"  # earlier releases' pending rows

_STR = ("status", "error", "traceback", "fault", "worker", "evoctl")
_INT = (
    "samples",
    "instances",
    "model_replacements",
    "retunes",
    "overruns",
    "fallback_engagements",
    "segments_beating_lqri",
)
_FLOAT = (
    "wall_time_s",
    "cpu_time_s",
    "run_wall_time_s",
    "fallback_time_s",
    "mean_abs_du_pitch",
    "mean_abs_du_yaw",
    "adaptation_latency_s",
    "itae_pitch",
    "itae_yaw",
    "lqri_itae_pitch",
    "lqri_itae_yaw",
    "lqri_mean_abs_du_pitch",
    "lqri_mean_abs_du_yaw",
    "itae_ratio",
    "max_abs_error_pitch_deg",
    "max_abs_error_yaw_deg",
    *(f"final_{k}" for k in MODEL_FIELDS),
    *(f"true_{k}" for k in MODEL_FIELDS),
    "model_error",
)


def _key_type(key: str) -> pa.DataType:
    tp = _TYPES[key]
    if tp is float:
        return pa.float64()
    if tp is int:
        return pa.int64()
    if tp is str:
        return pa.string()
    assert typing.get_origin(tp) is tuple
    return pa.list_(pa.float64())


def results_schema(spec: CampaignSpec) -> pa.Schema:
    """Return the columns of ``results.parquet`` for a spec (docs/campaigns.md lists them)."""
    fields = [
        pa.field("cell_id", pa.string(), nullable=False),
        pa.field("cell_index", pa.int64(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
    ]
    fields += [pa.field(k, _key_type(k)) for k in spec.keys]
    fields += [pa.field(k, pa.string()) for k in _STR]
    fields += [pa.field(k, pa.int64()) for k in _INT]
    fields += [pa.field(k, pa.float64()) for k in _FLOAT]
    n_seg = len(segments(spec.scenario, spec.duration))
    for i in range(n_seg):
        fields += [pa.field(f"seg{i}_itae_{a}", pa.float64()) for a in ("pitch", "yaw")]
        if spec.baseline:
            fields += [pa.field(f"seg{i}_lqri_itae_{a}", pa.float64()) for a in ("pitch", "yaw")]
    return pa.schema(fields)


def campaign_meta(spec: CampaignSpec) -> dict[str, Any]:
    """Return what ``campaign.json`` holds for a spec."""
    from evoctl import __version__

    return {
        "format": CAMPAIGN_FORMAT,
        "evoctl": __version__,
        "scenario": spec.scenario.name,
        "duration": spec.duration,
        "baseline": spec.baseline,
        "keys": list(spec.keys),
        "grid_keys": [k for k, _ in spec.grid],
        "random_keys": [k for k, _ in spec.random],
        "segments": [
            {"name": s.name, "t0": s.t0, "t1": s.t1} for s in segments(spec.scenario, spec.duration)
        ],
        "cells": spec.n_cells,
        "spec": spec.doc,
    }


def read_campaign(directory: str | Path) -> dict[str, Any]:
    """Read ``campaign.json`` of a campaign directory.

    Raises
    ------
    DataFileError
        If it is missing, unreadable or of another format.
    """
    path = Path(directory) / CAMPAIGN_FILE
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(
            f"{str(directory)!r} is not a campaign directory: no {CAMPAIGN_FILE}"
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise DataFileError(f"cannot read {str(path)!r}: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != CAMPAIGN_FORMAT:
        raise DataFileError(f"{str(path)!r} is not an {CAMPAIGN_FORMAT} file")
    return meta


class ResultStore:
    """Rows of one campaign directory.

    Parameters
    ----------
    directory : Path
        The campaign directory (created if missing).
    schema : pyarrow.Schema
        From :func:`results_schema`.
    """

    def __init__(self, directory: Path, schema: pa.Schema):
        self.directory = Path(directory)
        self.schema = schema

    @property
    def journal(self) -> Path:
        """The journal of rows not yet compacted."""
        return self.directory / JOURNAL_FILE

    def open(self, meta: dict[str, Any]) -> None:
        """Create the directory or check that it holds the same kind of campaign; write meta.

        Raises
        ------
        ConfigError
            When the directory holds a campaign with other keys, scenario or segments (its
            rows could not share one table), or is a non-empty directory of something else.
        """
        d = self.directory
        if d.exists() and not d.is_dir():
            raise ConfigError(f"campaign directory {str(d)!r} is a file")
        path = d / CAMPAIGN_FILE
        if path.exists():
            old = read_campaign(d)
            for key in ("scenario", "keys", "segments", "baseline"):
                if old.get(key) != meta[key]:
                    raise ConfigError(
                        f"campaign directory {str(d)!r} holds another campaign ({key} "
                        f"{old.get(key)!r}, this spec {meta[key]!r}); use a new --out"
                    )
        elif d.exists() and any(d.iterdir()):
            raise ConfigError(f"{str(d)!r} is not empty and holds no {CAMPAIGN_FILE}")
        d.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(meta, indent=2) + "\n")

    def parts(self) -> list[Path]:
        """Return an earlier release's part files, oldest first."""
        return sorted(self.directory.glob(_PART_GLOB))

    def _read(self, path: Path, columns: list[str] | None = None) -> pa.Table:
        try:
            table = pq.read_table(path, columns=columns)
        except (OSError, pa.ArrowException) as exc:
            raise DataFileError(f"cannot read {str(path)!r}: {exc}") from None
        if columns is None:
            table = table.select(self.schema.names).cast(self.schema)
        return table

    def _parquet_files(self) -> list[Path]:
        results = self.directory / RESULTS_FILE
        return ([results] if results.exists() else []) + self.parts()

    def journal_rows(self) -> list[dict[str, Any]]:
        """Return the journal's rows, oldest first (a last line cut short is not a row).

        Raises
        ------
        DataFileError
            If a complete line is not a JSON object.
        """
        try:
            data = self.journal.read_bytes()
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise DataFileError(f"cannot read {str(self.journal)!r}: {exc}") from None
        lines = data.split(b"\n")[:-1]  # after the last newline: a write cut short, or nothing
        rows = []
        for i, line in enumerate(lines, 1):
            try:
                row = json.loads(line)
            except ValueError:
                row = None
            if not isinstance(row, dict):
                raise DataFileError(f"{str(self.journal)!r} line {i} is not a result row")
            rows.append(row)
        return rows

    def finished(self) -> set[str]:
        """Ids of the cells with a result (a crashed worker's cells are not finished)."""
        statuses: list[tuple[str, str]] = []
        for path in self._parquet_files():
            t = self._read(path, ["cell_id", "status"]).to_pydict()
            statuses += zip(t["cell_id"], t["status"], strict=True)
        statuses += ((r["cell_id"], r["status"]) for r in self.journal_rows())
        done: set[str] = set()
        for cid, status in statuses:
            if status == "crashed":
                done.discard(cid)
            else:
                done.add(cid)
        return done

    def append(self, rows: list[dict[str, Any]]) -> None:
        """Append finished rows to the journal in one write.

        A line cut short by a kill during the previous append is removed first, so that every
        line of the journal stays a whole row.
        """
        if not rows:
            return
        text = "".join(
            json.dumps({k: r.get(k) for k in self.schema.names}, default=_plain) + "\n"
            for r in rows
        )
        fd = os.open(self.journal, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                _drop_cut_line(fd, size)
            os.write(fd, text.encode())
        finally:
            os.close(fd)

    def compact(self, cell_ids: list[str] | None = None) -> pa.Table:
        """Merge results.parquet and the journal into results.parquet; remove the journal.

        Parameters
        ----------
        cell_ids : list of str, optional
            Keep only these cells (the current spec's); all by default.

        Returns
        -------
        pyarrow.Table
            The rows written, one per cell, sorted by ``cell_index``.
        """
        parts = self.parts()
        tables = [self._read(p) for p in self._parquet_files()]
        rows: dict[str, dict[str, Any]] = {}
        older = pa.concat_tables(tables).to_pylist() if tables else []
        for r in older + self.journal_rows():  # later rows win: the journal is the newest
            old = rows.get(r["cell_id"])
            if old is None or r["status"] != "crashed" or old["status"] == "crashed":
                rows[r["cell_id"]] = r
        if cell_ids is not None:
            keep = set(cell_ids)
            rows = {k: v for k, v in rows.items() if k in keep}
        ordered = sorted(rows.values(), key=lambda r: r["cell_index"])
        out = pa.Table.from_pylist(ordered, schema=self.schema)
        with atomic_path(self.directory / RESULTS_FILE) as tmp:
            pq.write_table(out, tmp)
        for p in parts:
            p.unlink(missing_ok=True)
        self.journal.unlink(missing_ok=True)
        return out


def _plain(value: Any) -> Any:
    """JSON for the numpy scalars a row may hold (a spec's values drawn by numpy)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"a result row holds {type(value).__name__} {value!r}")


def _drop_cut_line(fd: int, size: int) -> None:
    """Truncate the file behind ``fd`` (``size`` bytes) after its last newline."""
    tail = min(size, 1 << 16)
    while True:
        chunk = os.pread(fd, tail, size - tail)
        cut = chunk.rfind(b"\n")
        if cut >= 0:
            os.ftruncate(fd, size - tail + cut + 1)
            return
        if tail == size:
            os.ftruncate(fd, 0)
            return
        tail = min(size, 2 * tail)
