"""What the console process knows of a run, and the frames it sends to each browser.

A :class:`Hub` reads the run's channel a few tens of times per second (:meth:`Hub.pump`), keeps
a history of the samples (full rate, the last ``history_rows``), the events, the model over
time and the newest status, and builds one screen frame per pump: the new samples, reduced to
at most two points (min and max) per ``bucket`` samples per signal so that spikes survive,
angles in degrees. Every browser gets the frame in a bounded queue of its own that drops the
oldest frame when full (:class:`ClientQueue`): a slow or stalled browser loses only its own
stale frames and never slows the pump, the other browsers or the run.

A finished run (``evoctl console RUN_DIR``) fills the same structures from the run directory.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from evoctl.console.channel import ROW_WIDTH, Channel
from evoctl.record.rundir import COLUMN_INDEX, SAMPLE_COLUMNS

__all__ = ["ClientQueue", "Hub", "envelope"]

FloatArray = NDArray[np.float64]

_C = COLUMN_INDEX
_WALL = ROW_WIDTH - 1
SCREEN_SIGNALS = ("pitch", "yaw", "pitch_ref", "yaw_ref", "v_pitch", "v_yaw", "e_pitch", "e_yaw")
"""Signals of a screen frame; angles and errors in degrees, voltages in V."""
_DEG = {"pitch", "yaw", "pitch_ref", "yaw_ref", "e_pitch", "e_yaw"}


def _signals(rows: FloatArray) -> dict[str, FloatArray]:
    return {
        "pitch": rows[:, _C["pitch"]],
        "yaw": rows[:, _C["yaw"]],
        "pitch_ref": rows[:, _C["pitch_ref"]],
        "yaw_ref": rows[:, _C["yaw_ref"]],
        "v_pitch": rows[:, _C["v_pitch"]],
        "v_yaw": rows[:, _C["v_yaw"]],
        "e_pitch": rows[:, _C["pitch_ref"]] - rows[:, _C["pitch"]],
        "e_yaw": rows[:, _C["yaw_ref"]] - rows[:, _C["yaw"]],
    }


def envelope(t: FloatArray, y: FloatArray, bucket: int) -> tuple[FloatArray, FloatArray]:
    """Reduce ``bucket`` samples to two, their minimum and maximum, in time order.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Times (s); ``n`` a multiple of ``bucket`` (the caller keeps the rest for later).
    y : numpy.ndarray, shape (n, m)
        Signals.
    bucket : int
        Samples per bucket (1: returned as they are).

    Returns
    -------
    t2 : numpy.ndarray, shape (2 n / bucket,)
        Each bucket's first time and middle time.
    y2 : numpy.ndarray, shape (2 n / bucket, m)
        Each bucket's minimum then maximum, per signal (M4 without the first/last points;
        one-sample spikes are kept, unlike LTTB or striding).
    """
    if bucket <= 1:
        return t, y
    n = (t.shape[0] // bucket) * bucket
    tb = t[:n].reshape(-1, bucket)
    yb = y[:n].reshape(-1, bucket, y.shape[1])
    t2 = np.empty(2 * tb.shape[0])
    t2[0::2] = tb[:, 0]
    t2[1::2] = tb[:, bucket // 2]
    y2 = np.empty((2 * tb.shape[0], y.shape[1]))
    y2[0::2] = yb.min(axis=1)
    y2[1::2] = yb.max(axis=1)
    return t2, y2


def _clean(x: Any) -> Any:
    """JSON for a browser: NaN and infinities become null (JSON.parse refuses them)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def dumps(obj: Any) -> str:
    """Serialise a message for a browser."""
    return json.dumps(_clean(obj), allow_nan=False, separators=(",", ":"))


class ClientQueue:
    """A bounded queue of frames for one browser that drops the oldest frame when full."""

    def __init__(self, maxsize: int = 32) -> None:
        self.q: asyncio.Queue[str] = asyncio.Queue(maxsize=maxsize)
        self.dropped = 0

    def put(self, frame: str) -> None:
        """Add a frame; never waits."""
        if self.q.full():
            self.q.get_nowait()
            self.dropped += 1
        self.q.put_nowait(frame)


class Hub:
    """The console's picture of one run (module docstring).

    Parameters
    ----------
    channel : Channel or None
        The live run's channel; ``None`` for a finished run (:meth:`from_run_dir`).
    view_only : bool
        Serve the instruments without commands.
    history_rows : int
        Samples kept at full rate (for a browser that connects, and for captures).
    window_s : float
        Seconds of samples a connecting browser gets.
    """

    def __init__(
        self,
        channel: Channel | None,
        *,
        view_only: bool = False,
        history_rows: int = 120_000,
        window_s: float = 30.0,
    ) -> None:
        self.channel = channel
        self.view_only = view_only
        self.live = channel is not None
        self.ended = channel is None
        self.window_s = window_s
        self._hist = np.zeros((history_rows, ROW_WIDTH))
        self._n = 0  # rows ever stored (the index of the next)
        self._pending = np.zeros((0, ROW_WIDTH))  # rows not yet in a full screen bucket
        self.Ts = 0.01
        self.bucket = 1
        self.limits: dict[str, float] = {}
        self.events: deque[dict[str, Any]] = deque(maxlen=2000)
        self._event_seq = itertools.count()
        self.models: list[dict[str, Any]] = []
        self.replacements: list[float] = []
        """Times of the model replacements (s)."""
        self.status: dict[str, Any] = {}
        self.ga: dict[str, Any] | None = None
        self.clients: set[ClientQueue] = set()
        self.replies: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._ids = itertools.count(1)
        self.frames = 0

    # -- data --------------------------------------------------------------------------------

    def _store(self, rows: FloatArray) -> None:
        cap = self._hist.shape[0]
        for chunk in (rows[i : i + cap] for i in range(0, rows.shape[0], cap)):
            idx = np.arange(self._n, self._n + chunk.shape[0]) % cap
            self._hist[idx] = chunk
            self._n += chunk.shape[0]

    def rows_since(self, index: int) -> tuple[int, FloatArray]:
        """Return ``(first index, rows)`` of the stored samples with index >= ``index``."""
        cap = self._hist.shape[0]
        first = max(int(index), self._n - cap, 0)
        if first >= self._n:
            return first, np.zeros((0, ROW_WIDTH))
        return first, self._hist[np.arange(first, self._n) % cap]

    @property
    def n_rows(self) -> int:
        """Samples received so far."""
        return self._n

    def latest_row(self) -> FloatArray | None:
        """Return the newest sample row, or None."""
        if self._n == 0:
            return None
        return self._hist[(self._n - 1) % self._hist.shape[0]]

    def _on_message(self, m: dict[str, Any]) -> list[dict[str, Any]]:
        """Take one message of the run; return what the browsers must hear of it."""
        op = m.get("op")
        if op == "hello":
            self.Ts = float(m.get("Ts", 0.01))
            # about 200 points per second per signal on the screen
            self.bucket = max(1, round(0.005 / self.Ts))
            self.limits = m.get("limits", {})
            return []
        if op == "status":
            self.status = m
            model = m["model"]
            if not self.models or self.models[-1]["model"] != model:
                self.models.append({"t": m["t"], "model": model})
            return []
        if op == "reply":
            fut = self.replies.pop(int(m.get("id") or 0), None)
            if fut is not None and not fut.done():
                fut.set_result(m)
            return []
        if op == "event":
            e = {"seq": next(self._event_seq), **{k: m[k] for k in ("t", "kind", "reason")}}
            d = m.get("details") or {}
            if "source" in d:
                e["source"] = d["source"]
            if m["kind"] == "instance":
                self.ga = {
                    "t": m["t"],
                    "index": d.get("index"),
                    "ident": d.get("ident_history"),
                    "tune": d.get("tune_history"),
                }
                e["reason"] = f"#{d.get('index')}: {m['reason']}"
            elif m["kind"] == "model_replaced":
                e["model"] = d.get("model")
                self.replacements.append(float(m["t"]))
            self.events.append(e)
            return [e]
        if op == "end":
            self.ended = True
            return [
                {
                    "seq": next(self._event_seq),
                    "t": m.get("t", 0.0),
                    "kind": "console",
                    "reason": "the run has ended",
                }
            ]
        return []

    def pump(self) -> None:
        """Read the channel once and send a frame to every browser (never waits on them)."""
        if self.channel is None:
            return
        rows = self.channel.read_samples()
        new_events: list[dict[str, Any]] = []
        for m in self.channel.messages():
            new_events.extend(self._on_message(m))
        if rows.shape[0]:
            self._store(rows)
        pend = np.concatenate([self._pending, rows]) if self._pending.shape[0] else rows
        n_full = (pend.shape[0] // self.bucket) * self.bucket
        screen, self._pending = pend[:n_full], pend[n_full:].copy()
        if not (screen.shape[0] or new_events):
            return
        frame: dict[str, Any] = {"op": "frame", "n": self._n}
        if screen.shape[0]:
            frame["samples"] = self.screen(screen, self.bucket)
        if new_events:
            frame["events"] = new_events
        frame["state"] = self.state()
        text = dumps(frame)
        self.frames += 1
        for c in list(self.clients):
            c.put(text)

    def screen(self, rows: FloatArray, bucket: int) -> dict[str, Any]:
        """Rows as screen series: ``t`` (s), the signals (deg, V), ``wall`` of the newest."""
        sig = _signals(rows)
        y = np.column_stack([sig[k] for k in SCREEN_SIGNALS])
        t, y = envelope(rows[:, _C["t"]], y, bucket)
        out: dict[str, Any] = {"t": np.round(t, 4).tolist()}
        for j, k in enumerate(SCREEN_SIGNALS):
            col = np.degrees(y[:, j]) if k in _DEG else y[:, j]
            out[k] = np.round(col, 4).tolist()
        out["wall"] = float(rows[-1, _WALL])
        return out

    def state(self) -> dict[str, Any]:
        """Return the newest status, GA state and model history, for the panels."""
        return {
            "status": self.status,
            "ga": self.ga,
            "models": self.models[-200:],
            "ended": self.ended,
        }

    def init_frame(self) -> str:
        """Return what a browser gets when it connects: recent history, everything known."""
        first, rows = self.rows_since(self._n - round(self.window_s / self.Ts))
        if not self.live:
            first, rows = self.rows_since(0)  # a finished run: all of it
        bucket = max(self.bucket, -(-rows.shape[0] // 3000))
        n = (rows.shape[0] // bucket) * bucket
        return dumps(
            {
                "op": "init",
                "live": self.live,
                "view_only": self.view_only,
                "limits": self.limits,
                "Ts": self.Ts,
                "n": self._n,
                "samples": self.screen(rows[:n], bucket) if n else None,
                "events": list(self.events)[-300:],
                "replacements": self.replacements,
                "state": self.state(),
            }
        )

    def status_json(self) -> dict[str, Any]:
        """``GET /api/status``: the newest sample and state (angles in degrees)."""
        row = self.latest_row()
        s = self.status
        out: dict[str, Any] = {
            "live": self.live,
            "ended": self.ended,
            "view_only": self.view_only,
            "samples": self._n,
        }
        if row is not None:
            out.update(
                t=float(row[_C["t"]]),
                pitch_deg=math.degrees(row[_C["pitch"]]),
                yaw_deg=math.degrees(row[_C["yaw"]]),
                pitch_ref_deg=math.degrees(row[_C["pitch_ref"]]),
                yaw_ref_deg=math.degrees(row[_C["yaw_ref"]]),
                v_pitch=float(row[_C["v_pitch"]]),
                v_yaw=float(row[_C["v_yaw"]]),
            )
        else:
            out.update(t=None, pitch_deg=None, yaw_deg=None, pitch_ref_deg=None, yaw_ref_deg=None)
        for k in ("model", "gains", "gains_version", "evolving", "fallback", "estop"):
            out[k] = s.get(k)
        out["excitation"] = s.get("excitation")
        out["budget"] = s.get("budget")
        out["loop"] = s.get("loop")
        out["retune_pending"] = s.get("retune_pending")
        return _clean(out)

    # -- commands ----------------------------------------------------------------------------

    async def command(self, cmd: dict[str, Any], timeout: float = 3.0) -> dict[str, Any] | None:
        """Send a command to the run and wait for its answer; None if none came in time."""
        assert self.channel is not None
        cid = next(self._ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self.replies[cid] = fut
        if not self.channel.send_command({"id": cid, **cmd}):
            self.replies.pop(cid, None)
            return {"ok": False, "reason": "too many commands waiting; try again"}
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            return None
        finally:
            self.replies.pop(cid, None)

    # -- a finished run ----------------------------------------------------------------------

    @classmethod
    def from_run_dir(cls, path: Path) -> Hub:
        """Make a hub that holds a recorded run (view only)."""
        from evoctl.record.rundir import read_run

        run = read_run(path)
        s = run.samples
        n = len(s["t"])
        rows = np.zeros((n, ROW_WIDTH))
        for c in SAMPLE_COLUMNS:
            if c == "controller":
                rows[:, _C[c]] = np.asarray([v == "fallback" for v in s[c]], dtype=float)
            else:
                rows[:, _C[c]] = np.asarray(s[c], dtype=float)
        hub = cls(None, view_only=True, history_rows=max(n, 16))
        hub._store(rows)
        meta = run.meta
        hub.Ts = float(meta.get("Ts", 0.01))
        hub.bucket = max(1, round(0.005 / hub.Ts))
        cfg = meta.get("config", {})
        model = cfg.get("initial_model")
        if model:
            hub.models.append({"t": 0.0, "model": model})
        for ev in run.events:
            hub._on_message({"op": "event", **ev})
            if ev["kind"] == "model_replaced":
                hub.models.append({"t": ev["t"], "model": ev["details"]["model"]})
        summ = run.summary or {}
        hub.status = {
            "t": float(rows[-1, _C["t"]]) if n else 0.0,
            "model": summ.get("final_model") or model,
            "gains": summ.get("final_gains"),
            "loop": {k: v for k, v in (summ.get("loop") or {}).items() if k != "details"},
        }
        hub.ended = True
        return hub
