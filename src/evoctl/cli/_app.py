"""The typer application, the consoles and the output helpers shared by every command."""

from __future__ import annotations

import contextlib
import json
import sys
from typing import Any

import typer
from rich.console import Console

__all__ = ["app", "console", "err_console", "format_seconds", "nullcontext", "print_json"]

app = typer.Typer(
    name="evoctl",
    help="Real-time genetic identification and adaptive control of a 2 DOF helicopter.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain help: rich panels print "<bool>" after every flag, which reads as if it took a value.
    rich_markup_mode=None,
)
console = Console()
err_console = Console(stderr=True)


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout, and nothing else there."""
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def nullcontext() -> Any:
    """Return a context manager that does nothing (for an optional spinner)."""
    return contextlib.nullcontext()


def format_seconds(seconds: float) -> str:
    """``seconds`` in us, ms or s, for tables."""
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.3f} ms"
    return f"{seconds:.3f} s"
