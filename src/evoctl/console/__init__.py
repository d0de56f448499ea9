"""The operator console: live instruments and on-line adjustment of a run in the browser.

The run publishes its samples, events and status into a shared-memory channel
(:mod:`evoctl.console.channel`) without ever waiting; a web server in a process of its own
(:mod:`evoctl.console.process`, :mod:`evoctl.console.server`) reads it, decimates it for the
screen (:mod:`evoctl.console.hub`) and serves one page with uPlot charts, a WebSocket of frames
and a small REST API. Operator commands go back through the channel and are validated and
applied by :mod:`evoctl.runtime.operator`. docs/console.md describes the page and the API.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator

__all__ = ["live_console"]


@contextlib.contextmanager
def live_console(
    *,
    host: str = "127.0.0.1",
    port: int = 8765,
    view_only: bool = False,
    announce: Callable[[str], None] = print,
    linger_s: float = 0.5,
) -> Iterator[object]:
    """Start a console for one run; yield the run's hooks (:class:`ConsoleLink`).

    ``announce`` gets the line ``console: http://HOST:PORT/?token=...`` (and a warning line
    for a non-loopback address). On exit the console hears that the run ended, gets
    ``linger_s`` to send the last frames, and its process is stopped.
    """
    from evoctl.console.channel import Channel
    from evoctl.console.process import loopback_note, start_console
    from evoctl.runtime.operator import ConsoleLink

    channel = Channel.create()
    try:
        proc = start_console(channel_name=channel.name, host=host, port=port, view_only=view_only)
    except BaseException:
        channel.close()
        raise
    try:
        note = loopback_note(host)
        if note is not None:
            announce(f"warning: {note}")
        announce(f"console: {proc.url}")
        link = ConsoleLink(channel)
        try:
            yield link
        finally:
            channel.publish({"op": "end"})
            time.sleep(linger_s)
    finally:
        proc.stop()
        channel.close()
