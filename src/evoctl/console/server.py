"""The console's web server: the page, a WebSocket of screen frames, and the REST API.

It runs in a process of its own (:func:`start_console`), reads the run through the shared
channel (:mod:`evoctl.console.channel`) and never writes to the run except operator commands
(a non-blocking ring the run polls once per sample).

Access (docs/console.md): every request, the page and its files included, needs the token made
at start, as the query parameter ``token`` or the header ``Authorization: Bearer TOKEN``; the
comparison takes constant time (:func:`secrets.compare_digest`). A WebSocket handshake also
needs an ``Origin`` that is this server itself (or none, for scripts): a page of another site
in the operator's browser cannot drive the plant (cross-site WebSocket hijacking). A POST with
an ``Origin`` of another site is refused too.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import os
import secrets
import signal
import socket
from collections.abc import Awaitable, Callable, MutableMapping
from importlib import resources
from pathlib import Path
from typing import Any, Literal
from urllib.parse import parse_qs, urlsplit

from fastapi import FastAPI, HTTPException, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from evoctl.console.hub import ClientQueue, Hub, _clean
from evoctl.errors import ConfigError

__all__ = ["create_app", "is_loopback", "make_token", "serve"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]

_STATIC = ("uPlot.iife.min.js", "uPlot.min.css", "console.js", "console.css", "uPlot.LICENSE")
_TYPES = {".js": "text/javascript", ".css": "text/css", ".LICENSE": "text/plain"}


def make_token() -> str:
    """Return a new access token: 48 hex digits (192 bits)."""
    return secrets.token_hex(24)


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _token_of(scope: Scope) -> str | None:
    for name, value in scope.get("headers", []):
        if name == b"authorization":
            v = value.decode("latin-1")
            if v[:7].lower() == "bearer ":
                return v[7:].strip()
    q = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    vals = q.get("token")
    return vals[0] if vals else None


def _header(scope: Scope, key: bytes) -> str | None:
    for name, value in scope.get("headers", []):
        if name == key:
            return str(value.decode("latin-1"))
    return None


def _same_origin(scope: Scope) -> bool:
    """No Origin (a script), or an Origin whose host:port is the Host this request went to."""
    origin = _header(scope, b"origin")
    if origin is None:
        return True
    host = _header(scope, b"host")
    try:
        netloc = urlsplit(origin).netloc
    except ValueError:
        return False
    return host is not None and netloc == host


class _Guard:
    """ASGI middleware: the token on every request, the Origin on WebSockets and POSTs."""

    def __init__(self, app: Any, token: str) -> None:
        self.app = app
        self.token = token.encode()

    def _ok(self, scope: Scope) -> bool:
        t = _token_of(scope)
        return t is not None and secrets.compare_digest(t.encode("latin-1", "replace"), self.token)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind == "websocket":
            if not (self._ok(scope) and _same_origin(scope)):
                await receive()  # the connect message
                await send({"type": "websocket.close", "code": 1008})  # a 403 to the handshake
                return
        elif kind == "http":
            if not self._ok(scope):
                await _plain(send, 401, b'{"detail":"missing or wrong token"}', "application/json")
                return
            if scope.get("method") == "POST" and not _same_origin(scope):
                await _plain(send, 403, b'{"detail":"cross-origin request"}', "application/json")
                return
        await self.app(scope, receive, send)


async def _plain(send: Send, status: int, body: bytes, ctype: str) -> None:
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(b"content-type", ctype.encode()), (b"cache-control", b"no-store")],
        }
    )
    await send({"type": "http.response.body", "body": body})


class Setpoint(BaseModel):
    """Set points (deg); either may be left out."""

    model_config = ConfigDict(extra="forbid")
    pitch_deg: float | None = Field(default=None, allow_inf_nan=False)
    yaw_deg: float | None = Field(default=None, allow_inf_nan=False)


class Command(BaseModel):
    """One operator command."""

    model_config = ConfigDict(extra="forbid")
    action: Literal["halt", "resume", "retune", "fallback", "pid", "estop", "arm"]


class Excitation(BaseModel):
    """Identification excitation: on/off and amplitude factor (of the scenario's)."""

    model_config = ConfigDict(extra="forbid")
    on: bool | None = None
    scale: float | None = Field(default=None, allow_inf_nan=False)


class GABudget(BaseModel):
    """The genetic budget: a factor of the run's generations per instance, or the counts."""

    model_config = ConfigDict(extra="forbid")
    scale: float | None = Field(default=None, allow_inf_nan=False)
    ident_generations: int | None = None
    tune_generations: int | None = None


class Reply(BaseModel):
    """The run's answer to a command."""

    ok: bool
    reason: str
    t: float | None = None
    applied: dict[str, Any] | None = None


def create_app(hub: Hub, token: str, *, pump_interval: float = 0.02) -> Any:
    """Build the ASGI application (FastAPI inside the token guard).

    Parameters
    ----------
    hub : Hub
        The run (live or finished).
    token : str
        The access token.
    pump_interval : float
        How often the hub reads the channel and sends frames (s).

    Returns
    -------
    ASGI application
        Its ``fastapi`` attribute is the FastAPI app (for tests that call it directly).
    """
    pumps: dict[Any, asyncio.Task[None]] = {}

    def ensure_pump() -> None:
        # Started by the lifespan; also on demand, for an ASGI host without one (tests).
        loop = asyncio.get_running_loop()
        task = pumps.get(loop)
        if task is None or task.done():
            pumps.clear()
            pumps[loop] = loop.create_task(_pump(hub, pump_interval))

    @contextlib.asynccontextmanager
    async def lifespan(app: Any) -> Any:
        ensure_pump()
        try:
            yield
        finally:
            for task in pumps.values():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    app = FastAPI(
        title="evoctl console",
        version="1",
        description="Live instruments and operator commands of an evoctl run (docs/console.md).",
        docs_url=None,  # the interactive docs load scripts from a CDN; the schema is enough
        redoc_url=None,
        lifespan=lifespan,
    )

    async def send(cmd: dict[str, Any]) -> Any:
        if hub.view_only:
            raise HTTPException(403, "view-only console: commands are off")
        if not hub.live or hub.ended:
            raise HTTPException(409, "the run has ended")
        ensure_pump()
        reply = await hub.command(cmd)
        if reply is None:
            raise HTTPException(503, "the run did not answer in time")
        body = {k: reply.get(k) for k in ("ok", "reason", "t", "applied")}
        if not reply["ok"]:
            return JSONResponse(body, status_code=409)
        return body

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    async def page() -> Any:
        html = resources.files("evoctl.console").joinpath("static", "index.html").read_text()
        return HTMLResponse(html, headers={"cache-control": "no-store"})

    @app.get("/static/{name}", include_in_schema=False)
    async def static(name: str) -> Any:
        if name not in _STATIC:
            raise HTTPException(404, "no such file")
        data = resources.files("evoctl.console").joinpath("static", name).read_bytes()
        return Response(data, media_type=_TYPES.get(Path(name).suffix, "application/octet-stream"))

    @app.get("/api/status")
    async def status() -> dict[str, Any]:
        """Return the newest sample and the run's state: angles in degrees, voltages in V."""
        return hub.status_json()

    @app.get("/api/events")
    async def events(since: int = -1) -> list[dict[str, Any]]:
        """Events with a sequence number above ``since`` (the last 2000 at most)."""
        return [e for e in hub.events if e["seq"] > since]

    @app.get("/api/samples")
    async def samples(since: int = 0) -> dict[str, Any]:
        """Return the samples from index ``since`` on, full rate, SI (run directory columns).

        Answers ``first`` (the index of the first row; above ``since`` if older rows are no
        longer kept), ``next`` (the index to ask for next), ``columns`` and ``rows``.
        """
        from evoctl.record.rundir import SAMPLE_COLUMNS

        first, rows = hub.rows_since(max(since, 0))
        rows = rows[:20_000]
        return {
            "first": first,
            "next": first + rows.shape[0],
            "columns": [*SAMPLE_COLUMNS, "wall"],
            "rows": _clean(rows.tolist()),
        }

    @app.post("/api/setpoint", response_model=Reply, responses={409: {"model": Reply}})
    async def setpoint(body: Setpoint) -> Any:
        """Set points (deg); refused (409, with the reason) beyond the limits or too often."""
        return await send({"action": "setpoint", **body.model_dump(exclude_none=True)})

    @app.post("/api/command", response_model=Reply, responses={409: {"model": Reply}})
    async def command(body: Command) -> Any:
        """halt, resume, retune, fallback, pid, estop or arm; refused (409) with the reason."""
        return await send({"action": body.action})

    @app.post("/api/excitation", response_model=Reply, responses={409: {"model": Reply}})
    async def excitation(body: Excitation) -> Any:
        """Excitation on/off and its amplitude factor (0..3 of the scenario's)."""
        return await send({"action": "excitation", **body.model_dump(exclude_none=True)})

    @app.post("/api/budget", response_model=Reply, responses={409: {"model": Reply}})
    async def budget(body: GABudget) -> Any:
        """Set the generations per instance of the genetic loops, from the next instance on.

        ``scale`` (0.1..10 times the run's) or ``ident_generations`` and/or
        ``tune_generations`` (1..10 times the run's); refused (409) with the reason.
        """
        return await send({"action": "budget", **body.model_dump(exclude_none=True)})

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        ensure_pump()
        await websocket.accept()
        client = ClientQueue()
        hub.clients.add(client)
        client.put(hub.init_frame())
        sender = asyncio.create_task(_sender(websocket, client))
        try:
            while True:  # the page sends nothing that matters; this notices the close
                await websocket.receive_text()
        except WebSocketDisconnect:
            pass
        finally:
            hub.clients.discard(client)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender

    guarded = _Guard(app, token)
    guarded.fastapi = app  # type: ignore[attr-defined]
    return guarded


async def _sender(websocket: Any, client: ClientQueue) -> None:
    """Send one browser its frames; a send that takes over 2 s ends the connection."""
    try:
        while True:
            frame = await client.q.get()
            if client.dropped:
                frame = frame[:-1] + f',"dropped":{client.dropped}}}'
            await asyncio.wait_for(websocket.send_text(frame), timeout=2.0)
    except (TimeoutError, RuntimeError, OSError):
        with contextlib.suppress(Exception):
            await websocket.close(code=1013)


async def _pump(hub: Hub, interval: float) -> None:
    parent = os.getppid()
    while True:
        if os.getppid() != parent:  # the run's process died: nobody stops us otherwise
            os.kill(os.getpid(), signal.SIGTERM)  # uvicorn's orderly shutdown
            return
        try:
            hub.pump()
        except Exception as exc:  # noqa: BLE001 - keep serving; say so once
            hub.events.append(
                {"seq": -1, "t": 0.0, "kind": "console", "reason": f"console error: {exc}"}
            )
        await asyncio.sleep(interval)


def serve(
    *,
    token: str,
    host: str,
    port: int,
    channel_name: str | None = None,
    run_dir: str | None = None,
    view_only: bool = False,
    ready: Any = None,
) -> None:
    """Serve the console until stopped (the console process's main function).

    Parameters
    ----------
    token : str
        The access token.
    host, port : str, int
        Where to listen (port 0: a free port).
    channel_name : str, optional
        The live run's channel (:meth:`evoctl.console.channel.Channel.attach`).
    run_dir : str, optional
        A finished run to show instead.
    view_only : bool
        No commands.
    ready : multiprocessing.connection.Connection, optional
        Gets ``("ready", port)`` once listening, or ``("error", message)``.
    """
    import uvicorn

    from evoctl.console.channel import Channel

    try:
        if channel_name is not None:
            hub = Hub(Channel.attach(channel_name), view_only=view_only)
        elif run_dir is not None:
            hub = Hub.from_run_dir(Path(run_dir))
        else:
            raise ConfigError("serve needs a channel or a run directory")
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(64)
    except (OSError, ConfigError) as exc:
        if ready is not None:
            ready.send(("error", f"console cannot listen on {host}:{port}: {exc}"))
        raise SystemExit(2) from None
    if ready is not None:
        ready.send(("ready", sock.getsockname()[1]))
    app = create_app(hub, token)
    config = uvicorn.Config(
        app,
        log_level="warning",
        ws="websockets-sansio",
        ws_per_message_deflate=False,  # JSON frames of a few kB: compression costs more CPU
        lifespan="on",
    )
    uvicorn.Server(config).run(sockets=[sock])
