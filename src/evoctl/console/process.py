"""Start the console's web server in a process of its own, and stop it.

The server process is started with ``spawn`` (a fresh interpreter: nothing of the run's
process, numba's threads or the loop's state, is inherited), gets the token through the
process pipe (never on a command line), binds its socket and reports the port back before the
run starts, so that the printed URL works from the first sample on.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass
from typing import Any

from evoctl.console.server import is_loopback, make_token, serve
from evoctl.errors import ConfigError

__all__ = ["ConsoleProcess", "start_console"]

DEFAULT_PORT = 8765
"""Port of ``--console`` unless ``--port`` says otherwise (0 picks a free one)."""


@dataclass
class ConsoleProcess:
    """A running console server.

    Attributes
    ----------
    url : str
        ``http://HOST:PORT/?token=TOKEN``: open it in a browser.
    token : str
    host : str
    port : int
    process : multiprocessing.Process
    """

    url: str
    token: str
    host: str
    port: int
    process: Any

    @property
    def base_url(self) -> str:
        """``http://HOST:PORT`` without the token."""
        return self.url.split("/?", 1)[0]

    def stop(self, timeout: float = 3.0) -> None:
        """End the server process (terminate, then kill if it lingers). Idempotent."""
        p = self.process
        if p.is_alive():
            p.terminate()
            p.join(timeout)
        if p.is_alive():
            p.kill()
            p.join(timeout)


def start_console(
    *,
    channel_name: str | None = None,
    run_dir: str | None = None,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    view_only: bool = False,
    token: str | None = None,
    timeout: float = 60.0,
) -> ConsoleProcess:
    """Start the console server process and wait until it listens.

    Parameters
    ----------
    channel_name : str, optional
        A live run's channel (:class:`evoctl.console.channel.Channel`).
    run_dir : str, optional
        A finished run to show instead.
    host : str
        Address to bind (loopback by default; another one only when asked for).
    port : int
        Port (0: a free one).
    view_only : bool
        Instruments only, no commands.
    token : str, optional
        Access token (a new random one by default).
    timeout : float
        Longest wait for the server to listen (s).

    Raises
    ------
    ConfigError
        If the server cannot listen (port taken, bad address) or does not start in time.
    """
    if not (isinstance(port, int) and 0 <= port <= 65535):
        raise ConfigError(f"--port must be in 0..65535, got {port!r}")
    token = token or make_token()
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(
        target=serve,
        kwargs={
            "token": token,
            "host": host,
            "port": port,
            "channel_name": channel_name,
            "run_dir": run_dir,
            "view_only": view_only,
            "ready": send,
        },
        name="evoctl-console",
        daemon=True,
    )
    proc.start()
    send.close()
    if not recv.poll(timeout):
        proc.terminate()
        raise ConfigError(f"the console did not start within {timeout:g} s")
    try:
        kind, value = recv.recv()
    except EOFError:
        proc.join(1.0)
        raise ConfigError("the console process ended before it listened") from None
    if kind != "ready":
        proc.join(1.0)
        raise ConfigError(str(value))
    shown = host if ":" not in host else f"[{host}]"
    url = f"http://{shown}:{value}/?token={token}"
    return ConsoleProcess(url=url, token=token, host=host, port=int(value), process=proc)


def loopback_note(host: str) -> str | None:
    """Return a warning for a console bound beyond this machine, or None."""
    if is_loopback(host):
        return None
    return (
        f"the console listens on {host}, reachable from other machines: anyone with the token "
        "can command the plant (use --view-only to serve the instruments only)"
    )
