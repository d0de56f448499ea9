"""The ``evoctl`` command line: the only module that prints.

Each command parses its options, calls the library and renders the result, as text for people or
as one JSON object (``--json``) for scripts. Errors that a user can cause are
:class:`evoctl.errors.EvoctlError`: they end in a one-line message on stderr and exit code 2,
without a traceback and without writing any output file.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import typer
from rich.console import Console

from evoctl.errors import EvoctlError

app = typer.Typer(
    name="evoctl",
    help="Real-time genetic identification and adaptive control of a 2 DOF helicopter.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout, and nothing else there."""
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code (0 success, 2 user error)."""
    try:
        app(args=argv, prog_name="evoctl")
    except SystemExit as exc:  # typer's standalone mode ends every command this way
        return exc.code if isinstance(exc.code, int) else 0
    except EvoctlError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False)
        return 2
    return 0


# Commands are defined below, one function each, grouped by the library area they call.


def _print_version(value: bool) -> None:
    if value:
        from evoctl import __version__

        console.print(f"evoctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Real-time genetic identification and adaptive control of a 2 DOF helicopter."""
