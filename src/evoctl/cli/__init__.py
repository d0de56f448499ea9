"""The ``evoctl`` command line: the only package that prints.

Each command parses its options, calls the library and renders the result, as text for people or
as one JSON object (``--json``) for scripts. Errors that a user can cause are
:class:`evoctl.errors.EvoctlError`: they end in a one-line message on stderr and exit code 2,
without a traceback and without writing any output file.

One module per command (or pair of related commands); each registers itself on
:data:`evoctl.cli._app.app` when imported below.
"""

from __future__ import annotations

import functools
import importlib
from typing import Any

import typer

from evoctl.cli import _app
from evoctl.cli._app import app, err_console
from evoctl.errors import EvoctlError

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code (0 success, 2 user error)."""
    try:
        _command()(args=argv, prog_name="evoctl")
    except SystemExit as exc:  # typer's standalone mode ends every command this way
        return exc.code if isinstance(exc.code, int) else 0
    except EvoctlError as exc:
        # One line, verbatim: file names and messages may hold "[...]", which is not markup.
        err_console.print(f"error: {exc}", style="bold red", markup=False, soft_wrap=True)
        return 2
    return 0


@functools.cache
def _command() -> Any:
    """Return the click command of :data:`app`, built once a process (typer builds it per call).

    What ``app(...)`` does besides, typer's exception hook, only matters with
    ``pretty_exceptions_enable``, which :data:`app` turns off.
    """
    return typer.main.get_command(app)


def _print_version(value: bool) -> None:
    if value:
        from evoctl import __version__

        _app.console.print(f"evoctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Real-time genetic identification and adaptive control of a 2 DOF helicopter."""


# The commands, in the order of `evoctl --help`: each module registers its own on `app`.
_COMMANDS = (
    "plant",
    "identify",
    "server",
    "tune",
    "bench",
    "run",
    "console",
    "report",
    "doctor",
    "faults",
    "sweep",
)
for _module in _COMMANDS:
    importlib.import_module(f"evoctl.cli.{_module}")
