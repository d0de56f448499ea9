"""Script a running experiment from Python: read live values, send commands, capture samples.

The role of dSPACE's MLIB/MTRACE in the paper's set-up, over the console's REST API
(docs/console.md)::

    from evoctl.client import Client

    c = Client("http://127.0.0.1:8765/?token=...")   # the URL `evoctl run --console` prints
    c.status()["pitch_deg"]
    c.setpoint(pitch_deg=5.0)                          # raises CommandRefused with the reason
    df = c.capture(2.0)                                # the next 2 s of samples, full rate
    c.budget(scale=0.5)                                # half the generations per instance
    c.command("estop"); c.command("arm")

Every command is validated by the run and applied at a sample boundary; a refusal raises
:class:`CommandRefused` with the run's reason.
"""

from __future__ import annotations

import time
from typing import Any
from urllib.parse import parse_qs, urlsplit

from evoctl.errors import ConfigError, EvoctlError

__all__ = ["Client", "CommandRefused"]


class CommandRefused(EvoctlError):
    """The run (or the console) refused a command; the message is the reason."""


class Client:
    """A connection to a console (:mod:`evoctl.console`).

    Parameters
    ----------
    url : str
        ``http://HOST:PORT/?token=TOKEN`` as printed by ``evoctl run --console``, or
        ``http://HOST:PORT`` with ``token``.
    token : str, optional
        The access token, if not in ``url``.
    timeout : float
        Per-request timeout (s).
    """

    def __init__(self, url: str, token: str | None = None, *, timeout: float = 10.0) -> None:
        import httpx

        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ConfigError(f"not a console URL: {url!r}")
        if token is None:
            token = next(iter(parse_qs(parts.query).get("token", [])), None)
        if not token:
            raise ConfigError("the console needs its token (in the URL's ?token= or as token=)")
        self.base = f"{parts.scheme}://{parts.netloc}"
        self._http = httpx.Client(
            base_url=self.base,
            headers={"Authorization": f"Bearer {token}"},
            timeout=timeout,
        )

    def close(self) -> None:
        """Close the connection."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _get(self, path: str, **params: Any) -> Any:
        r = self._http.get(path, params=params)
        if r.status_code == 401:
            raise ConfigError("the console refused the token")
        r.raise_for_status()
        return r.json()

    def _post(self, path: str, body: dict[str, Any]) -> dict[str, Any]:
        r = self._http.post(path, json=body)
        if r.status_code == 401:
            raise ConfigError("the console refused the token")
        data = r.json()
        if r.status_code == 200 and data.get("ok"):
            return dict(data)
        reason = data.get("reason") or data.get("detail") or f"HTTP {r.status_code}"
        raise CommandRefused(str(reason))

    # -- reading -----------------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        """Return the newest sample and state (``GET /api/status``; angles in degrees)."""
        return dict(self._get("/api/status"))

    def events(self, since: int = -1) -> list[dict[str, Any]]:
        """Return the run's events after sequence number ``since``."""
        return list(self._get("/api/events", since=since))

    def samples(self, since: int = 0) -> tuple[int, Any]:
        """Return ``(next index, DataFrame)`` of the samples from index ``since`` on.

        The frame has the run directory's columns (SI units: rad, V, N m) plus ``wall`` (the
        time the run published the sample, s since the epoch).
        """
        import pandas as pd

        d = self._get("/api/samples", since=since)
        return int(d["next"]), pd.DataFrame(d["rows"], columns=d["columns"])

    def capture(self, duration: float, *, timeout: float | None = None) -> Any:
        """Capture the next ``duration`` seconds of samples (run time) to a DataFrame.

        Like an MTRACE capture without trigger: starts at the newest sample, polls until the
        span is covered (or the run ends, or ``timeout`` wall seconds pass: default twice the
        span plus 10 s), full rate, no sample missed unless the console's history overflowed.
        """
        import pandas as pd

        if not duration > 0:
            raise ConfigError(f"duration must be > 0 s, got {duration!r}")
        deadline = time.monotonic() + (2 * duration + 10 if timeout is None else timeout)
        start = int(self.status().get("samples") or 0)
        parts = []
        nxt = start
        t0: float | None = None
        while time.monotonic() < deadline:
            nxt, df = self.samples(nxt)
            if len(df):
                parts.append(df)
                t0 = float(parts[0]["t"].iloc[0]) if t0 is None else t0
                if float(df["t"].iloc[-1]) - t0 >= duration:
                    break
            elif self.status().get("ended"):
                break
            time.sleep(0.05)
        if not parts:
            return pd.DataFrame(columns=self.samples(0)[1].columns)
        out = pd.concat(parts, ignore_index=True)
        assert t0 is not None
        return out[out["t"] < t0 + duration].reset_index(drop=True)

    # -- commands ----------------------------------------------------------------------------

    def setpoint(self, pitch_deg: float | None = None, yaw_deg: float | None = None) -> dict:
        """Set the set points (deg); either may be left out. Returns the run's answer."""
        body = {k: v for k, v in (("pitch_deg", pitch_deg), ("yaw_deg", yaw_deg)) if v is not None}
        return self._post("/api/setpoint", body)

    def command(self, action: str) -> dict[str, Any]:
        """``halt``, ``resume``, ``retune``, ``fallback``, ``pid``, ``estop`` or ``arm``."""
        return self._post("/api/command", {"action": action})

    def excitation(self, on: bool | None = None, scale: float | None = None) -> dict[str, Any]:
        """Switch the identification excitation and/or set its amplitude factor (0..3)."""
        body = {k: v for k, v in (("on", on), ("scale", scale)) if v is not None}
        return self._post("/api/excitation", body)

    def budget(
        self,
        scale: float | None = None,
        *,
        ident_generations: int | None = None,
        tune_generations: int | None = None,
    ) -> dict[str, Any]:
        """Set the genetic budget from the next instance on: generations per instance.

        Either ``scale`` (a factor of the run's generations, 0.1..10) or the counts of the
        identification and/or tuning loop (1..10 times the run's). The current budget is
        ``status()["budget"]``.
        """
        pairs = (
            ("scale", scale),
            ("ident_generations", ident_generations),
            ("tune_generations", tune_generations),
        )
        return self._post("/api/budget", {k: v for k, v in pairs if v is not None})
