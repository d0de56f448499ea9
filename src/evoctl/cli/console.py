"""``evoctl console RUN_DIR``: open a finished run in the operator console's page."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import typer

from evoctl.cli._app import app
from evoctl.errors import ConfigError


@app.command("console")
def console_command(
    run_dir: str = typer.Argument(..., help="A run directory written by `evoctl run`."),
    port: int = typer.Option(8765, "--port", help="Port (0: a free one)."),
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Address; anything but loopback must be asked for."
    ),
    duration: float | None = typer.Option(
        None, "--duration", help="Serve this many seconds, then stop (default: until Ctrl-C)."
    ),
) -> None:
    """Open a finished run in the console's page (instruments only, no commands)."""
    from evoctl.console.process import loopback_note, start_console
    from evoctl.record.rundir import META_FILE

    path = Path(run_dir)
    if not (path / META_FILE).is_file():
        raise ConfigError(f"{run_dir!r} is not a run directory (no {META_FILE})")
    proc = start_console(run_dir=str(path), host=host, port=port, view_only=True)
    try:
        note = loopback_note(host)
        if note is not None:
            sys.stdout.write(f"warning: {note}\n")
        sys.stdout.write(f"console: {proc.url}\n")
        sys.stdout.flush()
        end = None if duration is None else time.monotonic() + duration
        while proc.process.is_alive() and (end is None or time.monotonic() < end):
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        proc.stop()
