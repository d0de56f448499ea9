"""The run directory (docs/run-directory.md): write it during a run, read it back afterwards.

Layout::

    RUN_DIR/
      meta.json       config, seed, Ts, columns, versions (evoctl, numpy, numba, pyarrow, python)
      samples.arrows  append-only sample log: Arrow IPC *stream* format, one record batch per
                      <= 1 s of samples (``flush_s``), each written straight to the OS
      events.jsonl    one JSON object per line {"t", "kind", "reason", "details"}, flushed per
                      line (inline: with the next batch of samples)
      summary.json    written at the end of the run (absent if the run was cut short)

Why an Arrow IPC stream: it has no footer, so a log whose writer died (SIGKILL, power cut of the
process) is readable up to its last complete record batch, i.e. up to at most ``flush_s``
before the crash; tests/record kill a writer with SIGKILL and read the log back. Each batch
is handed to the OS with one unbuffered write, so a crash of the process loses only the batch
being filled; an OS crash or power loss may lose more (no fsync per batch, which would stall
the loop). Parquet, whose footer is written at close, is for export only.

Sample columns: :data:`evoctl.schema.SAMPLE_COLUMNS` (re-exported here), stored as float64
but for ``gains_version`` and ``overrun`` (int64) and ``controller`` (``"pid"`` or
``"fallback"``).

References
----------
docs/safety.md, G15 (ULog, MCAP, Parquet footer, Arrow IPC).
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing
import os
import platform
import queue
import signal
import threading
import warnings
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import ArrayLike, NDArray

from evoctl._atomic import write_text_atomic
from evoctl.errors import ConfigError, DataFileError
from evoctl.schema import (
    COLUMN_INDEX,
    CONTROLLER_CODES,
    CONTROLLER_FALLBACK,
    CONTROLLER_PID,
    FLOAT_COLUMNS,
    SAMPLE_COLUMNS,
)

__all__ = [
    "COLUMN_INDEX",
    "CONTROLLER_CODES",
    "CONTROLLER_FALLBACK",
    "CONTROLLER_PID",
    "EVENTS_FILE",
    "META_FILE",
    "Run",
    "RunWriter",
    "SAMPLES_FILE",
    "SAMPLE_COLUMNS",
    "SUMMARY_FILE",
    "read_events",
    "read_run",
    "read_samples",
]

META_FILE = "meta.json"
SAMPLES_FILE = "samples.arrows"
EVENTS_FILE = "events.jsonl"
SUMMARY_FILE = "summary.json"

_SCHEMA = pa.schema(
    [pa.field(c, pa.float64()) for c in FLOAT_COLUMNS]
    + [
        pa.field("gains_version", pa.int64()),
        pa.field("controller", pa.string()),
        pa.field("overrun", pa.int64()),
    ]
)


def _versions() -> dict[str, str]:
    import numba

    import evoctl

    return {
        "evoctl": evoctl.__version__,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "pyarrow": pa.__version__,
        "python": platform.python_version(),
    }


def _json_text(obj: Any) -> str:
    """Return the text of ``meta.json`` or ``summary.json`` holding ``obj``."""
    return json.dumps(obj, indent=2, sort_keys=False, allow_nan=True, default=_json_default) + "\n"


def _replace_file(path: Path, text: str, *, durable: bool) -> None:
    """Write ``text`` to a temporary file and rename it over ``path`` (atomic).

    ``durable``: fsync the file before the rename and the directory after it, so that the new
    file survives an OS crash or a power cut (a few milliseconds each on a loaded disk).
    """
    write_text_atomic(path, text, fsync=durable)
    if not durable:
        return
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "_asdict"):
        return obj._asdict()
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


_EVENT_ENCODER = json.JSONEncoder(default=_json_default, check_circular=False)
"""``json.dumps(obj, default=_json_default)``'s text, without building an encoder per event and
without the cycle check (events hold no reference cycles): about 10 % of an event's
encoding time."""

_ARROW_TYPES = {np.dtype(np.float64): pa.float64(), np.dtype(np.int64): pa.int64()}


def _numeric(values: NDArray[np.float64] | NDArray[np.int64]) -> pa.Array:
    """Return a float64 or int64 vector as an Arrow array, from a copy of its buffer.

    Not ``pa.array``: that asks pandas whether the input is one of its types, which imports
    pandas (half a second) into every run.
    """
    data = np.array(values, order="C", copy=True)
    kind = _ARROW_TYPES[data.dtype]
    return pa.Array.from_buffers(kind, len(data), [None, pa.py_buffer(data)])


_CONTROLLER_BYTES = [name.encode() for name in CONTROLLER_CODES]
_CONTROLLER_LENGTHS = np.array([len(b) for b in _CONTROLLER_BYTES], dtype=np.int32)


def _controller_names(codes: NDArray[np.int64]) -> pa.Array:
    """Return controller codes as an Arrow string array (buffers built here, as _numeric)."""
    offsets = np.zeros(len(codes) + 1, dtype=np.int32)
    np.cumsum(_CONTROLLER_LENGTHS[codes], out=offsets[1:])
    data = b"".join([_CONTROLLER_BYTES[c] for c in codes.tolist()])
    return pa.Array.from_buffers(
        pa.string(), len(codes), [None, pa.py_buffer(offsets), pa.py_buffer(data)]
    )


def _controller_codes(b: NDArray[np.float64]) -> NDArray[np.int64]:
    """Return the ``controller`` codes of sample rows (n, len(SAMPLE_COLUMNS)), 0 or 1 each.

    The column cast to int64 and clipped to [0, 1] (``np.clip`` costs twice as long).
    """
    codes = b[:, COLUMN_INDEX["controller"]].astype(np.int64)
    np.maximum(codes, 0, out=codes)
    return np.minimum(codes, 1, out=codes)


def _record_batch(b: NDArray[np.float64]) -> pa.RecordBatch:
    """Sample rows (n, len(SAMPLE_COLUMNS)) as one Arrow record batch of :data:`_SCHEMA`."""
    arrays = [_numeric(b[:, i]) for i in range(len(FLOAT_COLUMNS))]
    arrays.append(_numeric(b[:, COLUMN_INDEX["gains_version"]].astype(np.int64)))
    arrays.append(_controller_names(_controller_codes(b)))
    arrays.append(_numeric(b[:, COLUMN_INDEX["overrun"]].astype(np.int64)))
    return pa.RecordBatch.from_arrays(arrays, schema=_SCHEMA)


# -- the sample log's bytes ----------------------------------------------------------------------
#
# An Arrow IPC stream (https://arrow.apache.org/docs/format/Columnar.html#ipc-streaming-format)
# is the schema message, one message per record batch and an end-of-stream marker. A record
# batch's message is a header (continuation marker, length, the flatbuffer metadata: row count,
# null counts, buffer offsets and lengths) and a body: the batch's buffers one after another,
# each padded to 8 bytes. For this schema and no nulls the header depends only on the row count
# and on the length of the ``controller`` strings, and the body holds the columns' values as
# they are. Building a batch through pyarrow (an Arrow array per column, a record batch, the
# writer's one write() per buffer: 80-100 us for 100 rows) takes five to ten times as long as
# joining the body's bytes here and prepending the header pyarrow wrote for the same shape.

_EOS = b"\xff\xff\xff\xff\x00\x00\x00\x00"
"""End of an Arrow IPC stream (continuation marker, then a message of length 0)."""

_SCHEMA_MESSAGE = _SCHEMA.serialize().to_pybytes()
"""The stream's first message, as pyarrow's stream writer writes it."""

_HEADERS: dict[tuple[int, int], bytes] = {}
"""(rows, bytes of controller names) -> the header pyarrow writes for a batch of that shape."""

_MAX_HEADERS = 4096  # a run writes a few shapes: its full batches and its last one


def _controller_buffers(b: NDArray[np.float64]) -> tuple[bytes, bytes]:
    """Return the ``controller`` column's buffers: offsets (int32, n + 1) and UTF-8 names."""
    if not b[:, COLUMN_INDEX["controller"]].any():  # code 0 throughout, as in most batches
        name = _CONTROLLER_BYTES[0]
        n = len(b)
        return np.arange(0, len(name) * n + 1, len(name), dtype=np.int32).tobytes(), name * n
    codes = _controller_codes(b)
    offsets = np.zeros(len(codes) + 1, dtype=np.int32)
    np.cumsum(_CONTROLLER_LENGTHS[codes], out=offsets[1:])
    return offsets.tobytes(), b"".join([_CONTROLLER_BYTES[c] for c in codes.tolist()])


def _padded(data: bytes) -> list[bytes]:
    """Return ``data`` and the zeros that pad it to a multiple of 8 bytes (IPC alignment)."""
    return [data, bytes(-len(data) % 8)]


def _batch_message(b: NDArray[np.float64]) -> bytes:
    """Sample rows (n, len(SAMPLE_COLUMNS)) as one record batch message of the IPC stream.

    The same bytes as ``_record_batch(b).serialize()`` (what pyarrow's stream writer writes):
    the header is pyarrow's, kept per shape once pyarrow's body for that shape was seen to equal
    the one built here; the body is built here.
    """
    offsets, names = _controller_buffers(b)
    body = b"".join(
        [
            b[:, : len(FLOAT_COLUMNS)].T.tobytes(),  # column after column (lengths 8 n)
            b[:, COLUMN_INDEX["gains_version"]].astype(np.int64).tobytes(),
            *_padded(offsets),
            *_padded(names),
            b[:, COLUMN_INDEX["overrun"]].astype(np.int64).tobytes(),
        ]
    )
    shape = (len(b), len(names))
    header = _HEADERS.get(shape)
    if header is not None:
        return header + body
    message: bytes = _record_batch(b).serialize().to_pybytes()
    end = 8 + int.from_bytes(message[4:8], "little")  # marker, length, metadata; then the body
    if message[end:] == body:  # pyarrow lays out the body as above: keep its header
        if len(_HEADERS) >= _MAX_HEADERS:
            _HEADERS.clear()
        _HEADERS[shape] = message[:end]
    return message


class _SampleStream:
    """The sample log's Arrow IPC stream: each record batch handed to ``sink`` in one write.

    The bytes pyarrow's ``ipc.new_stream(sink, _SCHEMA)`` writes for the same batches: the
    schema with the first batch (or at :meth:`close`), the end-of-stream marker at close.
    """

    def __init__(self, sink: pa.NativeFile) -> None:
        self._sink = sink
        self._head = _SCHEMA_MESSAGE

    def write_batch(self, rows: NDArray[np.float64]) -> None:
        """Write sample rows (n, len(SAMPLE_COLUMNS)) as one record batch."""
        head, self._head = self._head, b""
        self._sink.write(head + _batch_message(rows))

    def close(self) -> None:
        """End the stream (the sink stays open)."""
        head, self._head = self._head, b""
        self._sink.write(head + _EOS)


class RunWriter:
    """Write a run directory while the run goes on.

    Parameters
    ----------
    path : str or Path or None
        The run directory; created (with parents). It must not hold a run already. None: no
        directory and no files (``inline`` only): the writer keeps its ``keep`` columns, counts
        the rows as written and drops the events, for a run whose directory nobody would read
        (a campaign cell without ``--keep-runs``).
    config : dict
        The run's configuration (JSON-serialisable), stored in ``meta.json``.
    Ts : float
        Sample period (s), > 0; sets how many rows make one flushed batch.
    seed : int, optional
        Seed of the run, stored in ``meta.json``.
    flush_s : float, optional
        Samples per record batch, in seconds of samples (0 < flush_s <= 1 by default 1 s).
    process : bool, optional
        Write the files in a process of its own (:func:`_recorder_main`, for real-time runs):
        the thread in this process only hands each batch's bytes and each event line to it
        through a pipe, so the Arrow conversion and the writes never hold this process's
        interpreter lock. By default a thread of this process writes (no start-up cost).
    inline : bool, optional
        Write in the calling thread, no recorder thread (for fast-mode runs, which wait on no
        clock): the same files, byte for byte, and the same :attr:`failure`, without handing
        each batch to a thread that competes for the interpreter lock with the run. The events
        are written with the next batch of samples (:meth:`event`), so a crash of the process
        loses at most the last ``flush_s`` of samples and events. Not together with
        ``process``.
    keep : tuple of str, optional
        Sample columns to keep in memory as they are written (:meth:`kept`), for a summary
        computed at the end without reading the log back. Not together with ``process``.
    meta : dict, optional
        More top-level keys of ``meta.json`` (JSON-serialisable), after the writer's own: what
        is known at the start, written with the first ``meta.json`` instead of rewriting it
        with :meth:`set_meta`.
    durable : bool, optional
        Flush ``meta.json`` and ``summary.json`` to the disk (fsync of the file and of the
        directory) each time they are written, so that they survive an OS crash or a power
        cut; both are replaced atomically either way. True by default; a fast-mode run, which
        its seed reproduces exactly, passes False.

    Notes
    -----
    :meth:`append` copies a row into a preallocated batch and, once per ``flush_s`` of samples,
    writes one record batch (about 10 us to build at 100 rows, then one write). Use as a
    context manager or call :meth:`close`; a writer that is never closed leaves a readable log
    without ``summary.json``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None,
        *,
        config: dict[str, Any],
        Ts: float,
        seed: int | None = None,
        flush_s: float = 1.0,
        process: bool = False,
        inline: bool = False,
        keep: tuple[str, ...] = (),
        meta: dict[str, Any] | None = None,
        durable: bool = True,
    ) -> None:
        if process and inline:
            raise ConfigError("a RunWriter writes inline or in a process, not both")
        if process and keep:
            raise ConfigError("a RunWriter in a process keeps no columns")
        if path is None and not inline:
            raise ConfigError("a RunWriter without a directory writes inline")
        unknown = set(keep) - set(SAMPLE_COLUMNS)
        if unknown:
            raise ConfigError(f"no sample columns {sorted(unknown)}")
        if not (isinstance(Ts, int | float) and math.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"Ts must be a period > 0 s, got {Ts!r}")
        if not (isinstance(flush_s, int | float) and 0 < flush_s <= 1.0):
            raise ConfigError(f"flush_s must be in (0, 1] s, got {flush_s!r}")
        self.path = None if path is None else Path(path)
        if self.path is not None:
            self.path.mkdir(parents=True, exist_ok=True)
            if (self.path / META_FILE).exists() or (self.path / SAMPLES_FILE).exists():
                raise ConfigError(f"run directory {str(self.path)!r} already holds a run")
        self._rows = max(1, int(math.floor(flush_s / Ts + 1e-9)))
        self._buf = np.zeros((self._rows, len(SAMPLE_COLUMNS)))
        self._n = 0
        self._total = 0
        self._meta: dict[str, Any] = {
            "format": "evoctl-run/1",
            "created": datetime.now(UTC).isoformat(),
            "config": config,
            "seed": seed,
            "Ts": float(Ts),
            "flush_s": float(flush_s),
            "columns": list(SAMPLE_COLUMNS),
            "samples_file": SAMPLES_FILE,
            "versions": _versions(),
            **(meta or {}),
        }
        self._meta_text: str | None = None  # meta.json as last written
        self._durable = durable
        self._closed = False
        self._proc: Any = None
        self._conn: Any = None
        self._writer: Any = None  # the Arrow stream (None without files, or in a process)
        if self.path is not None:
            self._write_meta()
            if process:
                self._start_process()
            else:
                self._sink = pa.OSFile(str(self.path / SAMPLES_FILE), "wb")
                self._writer = _SampleStream(self._sink)
                self._events = open(self.path / EVENTS_FILE, "a", encoding="utf-8")  # noqa: SIM115
        # File writes can stall for tens of milliseconds: unless inline, a thread does them, in
        # order, so that the control loop only copies rows into a queue (pyarrow releases the
        # interpreter lock while it writes).
        self._queue: queue.SimpleQueue[tuple[str, Any] | None] = queue.SimpleQueue()
        self._on_disk = 0
        self.failure: str | None = None
        """Why writing failed (disk full, file-size limit, ...), or None. Set by the recorder
        (thread); the run checks it and ends. Rows and events after a failure are dropped."""
        self._inline = inline
        # Inline, the event lines wait for the next batch of samples: one write and flush per
        # batch instead of one per event (a fast run writes some 200 events in 0.2 s).
        self._lines: list[str] = []
        self._keep = tuple(keep)
        self._keep_index = [COLUMN_INDEX[c] for c in keep]
        self._kept: list[NDArray[np.float64]] = []  # per batch written, (n, len(keep))
        self._thread: threading.Thread | None = None
        if not inline:
            drain = self._drain if self._proc is None else self._hand_over
            self._thread = threading.Thread(target=drain, name="evoctl-recorder", daemon=True)
            self._thread.start()
        # pyarrow's first conversions load its kernels (about 0.15 s): do it here, not at the
        # first flush inside a running control loop, with the header of a full batch.
        if self.path is not None:
            _batch_message(self._buf)

    def _start_process(self) -> None:
        """Spawn the recorder process; return once it has created the files."""
        ctx = multiprocessing.get_context("spawn")
        ours, theirs = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_recorder_main,
            args=(theirs, str(self.path), len(SAMPLE_COLUMNS)),
            name="evoctl-recorder",
            daemon=True,
        )
        self._proc.start()
        theirs.close()
        self._conn = ours
        reply = ours.recv() if ours.poll(120.0) else ("failure", "recorder process did not start")
        if reply[0] != "ready":
            self._proc.kill()
            raise DataFileError(f"cannot write {str(self.path)!r}: {reply[1]}")

    @property
    def recorder_pid(self) -> int | None:
        """Process id of the recorder process, or None when a thread writes."""
        return None if self._proc is None else int(self._proc.pid)

    @property
    def thread_id(self) -> int | None:
        """Native id of the recorder thread (for its scheduling class), or None when inline."""
        return None if self._thread is None else self._thread.native_id

    def set_meta(self, key: str, value: Any) -> None:
        """Add or replace a top-level key of ``meta.json`` (rewritten atomically if it changes)."""
        self._meta[key] = value
        if self.path is not None:
            self._write_meta()

    def _write_meta(self) -> None:
        """Write ``meta.json`` atomically, unless it holds this text already."""
        assert self.path is not None
        text = _json_text(self._meta)
        if text != self._meta_text:
            _replace_file(self.path / META_FILE, text, durable=self._durable)
            self._meta_text = text

    @property
    def rows_on_disk(self) -> int:
        """Rows handed to the operating system so far (what a crash of this process keeps)."""
        return self._on_disk

    def kept(self) -> dict[str, NDArray[np.float64]]:
        """Return the columns named in ``keep``, over the rows written to the log so far.

        The same numbers as :func:`read_samples` reads back for these columns (``controller``
        as its code, a float, and the integer columns as floats): the rows of every batch
        handed to the operating system, none buffered or dropped after a failure. Call
        :meth:`sync` first for every row appended.
        """
        rows = (
            np.concatenate(self._kept)
            if self._kept
            else np.zeros((0, len(self._keep)), dtype=np.float64)
        )
        return {c: np.ascontiguousarray(rows[:, i]) for i, c in enumerate(self._keep)}

    @property
    def rows_written(self) -> int:
        """Rows appended so far (flushed or buffered)."""
        return self._total + self._n

    def append(self, row: ArrayLike) -> None:
        """Append one sample row (float64, in :data:`SAMPLE_COLUMNS` order).

        Usable directly as the control loop's ``hook``.
        """
        self._buf[self._n] = row
        self._n += 1
        if self._n == self._rows:
            self.flush()

    def append_rows(self, rows: ArrayLike) -> None:
        """Append sample rows, shape (n, len(SAMPLE_COLUMNS)): as ``n`` calls of :meth:`append`.

        The record batches come out the same as with one row at a time.
        """
        rows = np.asarray(rows, dtype=np.float64)
        n = rows.shape[0]
        at = self._n
        if at + n < self._rows:  # most calls (a piece of a chunk): within the batch
            self._buf[at : at + n] = rows
            self._n = at + n
            return
        i = 0
        while i < n:
            k = min(n - i, self._rows - self._n)
            self._buf[self._n : self._n + k] = rows[i : i + k]
            self._n += k
            i += k
            if self._n == self._rows:
                self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one record batch (inline: the waiting events first)."""
        if self._closed:
            return
        if self._lines:  # (inline) the events that came before these rows, in one write
            self._write("event", "".join(self._lines))
            self._lines.clear()
        n = self._n
        if n == 0:
            return
        if self._inline:  # written before the buffer is reused: no copy
            self._write("samples", self._buf[:n])
        else:
            self._queue.put(("samples", self._buf[:n].copy()))
        self._total += n
        self._n = 0

    def sync(self) -> None:
        """Flush, then wait until every row and event so far is written to the files."""
        self.flush()
        if self._closed or self._inline:  # inline: every write is done when its call returns
            return
        done = threading.Event()
        self._queue.put(("sync", done))
        done.wait()

    def _drain(self) -> None:
        # A failed write (ENOSPC, EFBIG) is recorded in `failure`, never raised: the thread
        # keeps consuming the queue, so that sync() and close() always return.
        while (task := self._queue.get()) is not None:
            kind, payload = task
            if kind == "sync":
                payload.set()
            else:
                self._write(kind, payload)

    def _write(self, kind: str, payload: Any) -> None:
        """Write one batch of rows (``"samples"``) or one event line; record a failure."""
        if self.failure is not None:
            return
        try:
            if kind == "samples":
                if self.path is not None:
                    self._writer.write_batch(payload)
                self._on_disk += payload.shape[0]
                if self._keep_index:
                    self._kept.append(payload[:, self._keep_index])  # (a copy)
            else:
                self._events.write(payload)
                self._events.flush()
        except (OSError, pa.ArrowException) as exc:
            self.failure = f"writing {'samples' if kind == 'samples' else 'events'}: {exc}"

    def _hand_over(self) -> None:
        # The process backend's thread: the bytes go through the pipe (the interpreter lock is
        # released while they are written); the answers say what is on disk or what failed.
        conn = self._conn
        while True:
            try:
                task = self._queue.get(timeout=0.1)
            except queue.Empty:  # nothing to hand over: take the answers (rows on disk, failure)
                try:
                    self._answers()
                except (OSError, EOFError) as exc:
                    self.failure = self.failure or f"recorder process: {exc!r}"
                continue
            if task is None:
                break
            kind, payload = task
            try:
                if kind == "sync":
                    conn.send_bytes(b"S")
                    self._answers(until="synced")
                    payload.set()
                    continue
                if self.failure is None:
                    if kind == "samples":
                        conn.send_bytes(b"R" + payload.tobytes())
                    else:
                        conn.send_bytes(b"E" + payload.encode("utf-8"))
                self._answers()
            except (OSError, EOFError) as exc:  # the process died (killed, out of memory)
                self.failure = self.failure or f"recorder process: {exc!r}"
                if kind == "sync":
                    payload.set()
        try:
            conn.send_bytes(b"Q")
            self._answers(until="closed")
        except (OSError, EOFError) as exc:
            self.failure = self.failure or f"recorder process: {exc!r}"

    def _answers(self, until: str | None = None) -> None:
        """Take the recorder process's answers: all waiting, or up to ``until``."""
        conn = self._conn
        while until is not None or conn.poll():
            what, value = conn.recv()
            if what == "written":
                self._on_disk = int(value)
            elif what == "failure":
                self.failure = self.failure or str(value)
            if what == until:
                return

    def event(
        self, t: float, kind: str, reason: str = "", details: dict[str, Any] | None = None
    ) -> None:
        """Append one event line to ``events.jsonl``.

        Written and flushed at once, but by an ``inline`` writer: there the lines wait for the
        next :meth:`flush` of the samples (at most ``flush_s`` of samples later), :meth:`sync`
        or :meth:`close`, and are written together, before that batch.

        Parameters
        ----------
        t : float
            Time of the event (s, the samples' time scale).
        kind : str
            What happened, e.g. ``"gain_swap"``, ``"model_replacement"``, ``"fault"``.
        reason : str, optional
            Why, in words.
        details : dict, optional
            JSON-serialisable extra data.
        """
        if self.path is None:  # no files: nothing reads the events
            return
        obj = {"t": float(t), "kind": str(kind), "reason": str(reason), "details": details or {}}
        line = _EVENT_ENCODER.encode(obj) + "\n"
        if self._inline:
            if not self._closed:  # as with a thread: nothing is written after close
                self._lines.append(line)
        else:
            self._queue.put(("event", line))

    def close(self, summary: dict[str, Any] | None = None) -> None:
        """Flush the samples, end the stream and write ``summary.json`` (when given). Idempotent."""
        if self._closed:
            return
        self.flush()
        self._closed = True
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
        if self._proc is not None:
            self._proc.join(timeout=60)
            if self._proc.is_alive():
                self._proc.kill()
            self._conn.close()
        elif self.path is not None:
            for closing in (self._writer.close, self._sink.close, self._events.close):
                try:
                    closing()
                except (OSError, pa.ArrowException) as exc:
                    self.failure = self.failure or f"closing the files: {exc}"
        if summary is not None and self.path is not None:
            _replace_file(self.path / SUMMARY_FILE, _json_text(summary), durable=self._durable)

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _recorder_main(conn: Any, path: str, n_columns: int) -> None:
    """Write a run directory's samples and events for :class:`RunWriter` (``process=True``).

    Messages in (bytes): ``R`` + rows (float64, ``n_columns`` each) for one record batch,
    ``E`` + one event line, ``S`` (answer ``("synced", rows)``), ``Q`` (close the files,
    answer ``("closed", rows)``, end). Answers ``("written", rows on disk)`` after each batch
    and ``("failure", why)`` once when a write fails; later rows and events are dropped, but
    every message is still read, so that the run never waits on a full pipe. When the run's
    process dies the pipe ends: what came through is written and the stream closed.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run ends on Ctrl-C and closes us
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file-size limit fails the write (EFBIG)
    folder = Path(path)
    try:
        sink = pa.OSFile(str(folder / SAMPLES_FILE), "wb")
        writer = _SampleStream(sink)
        events = open(folder / EVENTS_FILE, "a", encoding="utf-8")  # noqa: SIM115
    except (OSError, pa.ArrowException) as exc:
        conn.send(("failure", str(exc)))
        return
    _batch_message(np.zeros((1, n_columns)))  # load pyarrow's kernels before the first batch
    conn.send(("ready", None))
    rows = 0
    failure: str | None = None
    while True:
        try:
            msg = conn.recv_bytes()
        except (EOFError, OSError):  # the run's process is gone
            break
        kind, body = msg[:1], msg[1:]
        if kind == b"Q":
            break
        if kind == b"S":
            conn.send(("synced", rows))
            continue
        if failure is not None:
            continue
        try:
            if kind == b"R":
                batch = np.frombuffer(body, dtype=np.float64).reshape(-1, n_columns)
                writer.write_batch(batch)
                rows += batch.shape[0]
                conn.send(("written", rows))
            else:
                events.write(body.decode("utf-8"))
                events.flush()
        except (OSError, pa.ArrowException) as exc:
            failure = f"writing {'samples' if kind == b'R' else 'events'}: {exc}"
            conn.send(("failure", failure))
    for closing in (writer.close, sink.close, events.close):
        try:
            closing()
        except (OSError, pa.ArrowException) as exc:
            failure = failure or f"closing the files: {exc}"
            with contextlib.suppress(OSError):  # the run's process has gone
                conn.send(("failure", failure))
    with contextlib.suppress(OSError):
        conn.send(("closed", rows))


@dataclass(frozen=True)
class Run:
    """A run directory read back."""

    path: Path
    """The directory."""
    meta: dict[str, Any]
    """Contents of ``meta.json``."""
    samples: dict[str, NDArray[Any]]
    """Column name -> array of shape (n_samples,); ``controller`` holds str objects."""
    events: list[dict[str, Any]] = field(default_factory=list)
    """Events in file order."""
    summary: dict[str, Any] | None = None
    """Contents of ``summary.json``, or ``None`` if the run did not finish."""
    complete: bool = True
    """False when the run was cut short (no summary, truncated log or events)."""

    @property
    def n_samples(self) -> int:
        """Number of samples read."""
        return int(self.samples["t"].shape[0])


def _read_samples(
    path: Path, columns: tuple[str, ...] = SAMPLE_COLUMNS
) -> tuple[dict[str, NDArray[Any]], bool]:
    batches: list[pa.RecordBatch] = []
    intact = True
    try:
        with pa.memory_map(str(path), "r") as src:
            try:
                reader = pa.ipc.open_stream(src)
            except (pa.ArrowInvalid, OSError):
                reader = None
                intact = False
            if reader is not None:
                while True:
                    try:
                        batches.append(reader.read_next_batch())
                    except StopIteration:
                        break
                    except (pa.ArrowInvalid, OSError):
                        intact = False
                        break
    except FileNotFoundError:
        intact = False
    if batches:
        table = pa.Table.from_batches(batches, schema=_SCHEMA)
    else:
        table = _SCHEMA.empty_table()
    out: dict[str, NDArray[Any]] = {}
    for name in columns:
        col = table.column(name)
        if name == "controller":
            out[name] = np.array(col.to_pylist(), dtype=object)
        else:
            out[name] = _column_numpy(col)
    return out, intact


def read_samples(
    path: str | os.PathLike[str], columns: tuple[str, ...] = SAMPLE_COLUMNS
) -> dict[str, NDArray[Any]]:
    """Read some sample columns of a finished run directory: what :func:`read_run` reads.

    Parameters
    ----------
    path : str or Path
        The run directory.
    columns : tuple of str, optional
        Names from :data:`SAMPLE_COLUMNS`; all by default.

    Returns
    -------
    dict
        Column name -> array of shape (n_samples,), as :attr:`Run.samples`. A truncated log
        gives its complete batches, without a warning (:func:`read_run` says what is missing).
    """
    unknown = set(columns) - set(SAMPLE_COLUMNS)
    if unknown:
        raise ConfigError(f"no sample columns {sorted(unknown)}")
    return _read_samples(Path(path) / SAMPLES_FILE, tuple(columns))[0]


def read_events(path: str | os.PathLike[str], kinds: tuple[str, ...]) -> list[dict[str, Any]]:
    """Read the events of some kinds from a run directory, in file order.

    Only the lines that hold one of the kinds' JSON strings are parsed: a run's events carry
    the identification instances (hundreds of kilobytes) that most readers do not need.
    Incomplete lines are skipped, as by :func:`read_run`.

    Parameters
    ----------
    path : str or Path
        The run directory.
    kinds : tuple of str
        Event kinds to return, e.g. ``("fault",)``.

    Returns
    -------
    list of dict
        The events ``{"t", "kind", "reason", "details"}`` whose kind is in ``kinds``.
    """
    ev_path = Path(path) / EVENTS_FILE
    if not ev_path.is_file():
        return []
    marks = [json.dumps(k) for k in kinds]
    out: list[dict[str, Any]] = []
    for line in ev_path.read_text(encoding="utf-8", errors="replace").splitlines():
        if not any(m in line for m in marks):  # a line of kind k holds json.dumps(k)
            continue
        try:
            event = json.loads(line)
        except (ValueError, RecursionError):
            continue
        if isinstance(event, dict) and event.get("kind") in kinds:
            out.append(event)
    return out


def _column_numpy(col: pa.ChunkedArray) -> NDArray[Any]:
    """Return a float64 or int64 column as one numpy array, from its buffers.

    Not ``to_numpy``: that imports pandas (half a second) into the run, which reads its log back
    for the summary. A column with nulls (not written by :class:`RunWriter`) takes pyarrow's way.
    """
    dtype = next(d for d, kind in _ARROW_TYPES.items() if kind == col.type)
    parts = []
    for chunk in col.chunks:
        if chunk.null_count:
            parts.append(chunk.to_numpy(zero_copy_only=False))
        else:
            data = chunk.buffers()[1]
            parts.append(
                np.frombuffer(
                    data, dtype=dtype, count=len(chunk), offset=chunk.offset * dtype.itemsize
                )
                if data is not None
                else np.empty(0, dtype)
            )
    return np.concatenate(parts) if parts else np.empty(0, dtype)


def _check_meta(meta: dict[str, Any], where: str) -> None:
    """Refuse a meta.json whose known keys have the wrong types (readers rely on them)."""
    for key in ("config", "versions"):
        if key in meta and not isinstance(meta[key], dict):
            raise DataFileError(f"{where!r}: {key!r} must be a JSON object")
    config = meta.get("config", {})
    for key in ("plant", "budget", "supervisor"):
        if key in config and not isinstance(config[key], dict | type(None)):
            raise DataFileError(f"{where!r}: 'config.{key}' must be a JSON object")
    ts = meta.get("Ts", 0.01)
    if isinstance(ts, bool) or not isinstance(ts, int | float) or not 0 < ts < math.inf:
        raise DataFileError(f"{where!r}: 'Ts' must be a sample period > 0 (s), got {ts!r}")
    seed = meta.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise DataFileError(f"{where!r}: 'seed' must be an integer, got {seed!r}")


def read_run(path: str | os.PathLike[str]) -> Run:
    """Read a run directory, also one whose writer died.

    Parameters
    ----------
    path : str or Path
        The run directory.

    Returns
    -------
    Run

    Raises
    ------
    DataFileError
        If the directory or its ``meta.json`` is missing or unreadable.

    Warns
    -----
    UserWarning
        When the run was cut short: no ``summary.json``, a truncated sample log or a partial
        last event line. What the files hold is returned.
    """
    p = Path(path)
    meta_path = p / META_FILE
    if not meta_path.is_file():
        raise DataFileError(f"{str(p)!r} is not a run directory: {META_FILE} is missing")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or not UTF-8
        raise DataFileError(f"cannot read {str(meta_path)!r}: {exc}") from None
    except RecursionError:
        raise DataFileError(f"cannot read {str(meta_path)!r}: JSON nested too deeply") from None
    if not isinstance(meta, dict):
        raise DataFileError(
            f"{str(meta_path)!r} must hold a JSON object, got {type(meta).__name__}"
        )
    _check_meta(meta, str(meta_path))
    samples_file = meta.get("samples_file", SAMPLES_FILE)
    if not isinstance(samples_file, str) or Path(samples_file).name != samples_file:
        raise DataFileError(f"{str(meta_path)!r}: samples_file must be a file name in the run")
    samples, intact = _read_samples(p / samples_file)
    problems: list[str] = []
    if not intact:
        problems.append(
            f"the sample log ends in a partial record ({samples['t'].shape[0]} samples read)"
        )
    events: list[dict[str, Any]] = []
    ev_path = p / EVENTS_FILE
    if ev_path.is_file():
        ev_text = ev_path.read_text(encoding="utf-8", errors="replace")
        for i, line in enumerate(ev_text.splitlines()):
            if not line.strip():
                continue
            try:
                events.append(json.loads(line))
            except (ValueError, RecursionError):
                problems.append(f"events.jsonl line {i + 1} is incomplete and was skipped")
    summary = None
    sum_path = p / SUMMARY_FILE
    if sum_path.is_file():
        try:
            summary = json.loads(sum_path.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):
            problems.append("summary.json is unreadable")
    else:
        problems.append("summary.json is missing")
    if problems:
        warnings.warn(
            f"run {str(p)!r} was cut short: " + "; ".join(problems) + ". Returning what it holds.",
            UserWarning,
            stacklevel=2,
        )
    return Run(
        path=p,
        meta=meta,
        samples=samples,
        events=events,
        summary=summary,
        complete=not problems,
    )
