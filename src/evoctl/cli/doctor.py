"""``evoctl doctor``: what this host allows for real time, and the loop jitter it gives."""

from __future__ import annotations

import typer

from evoctl.cli._app import app, console, format_seconds, print_json
from evoctl.errors import ConfigError


@app.command("doctor")
def doctor_command(
    ts: float = typer.Option(0.01, "--ts", help="Period of the measured bare loop (s)."),
    seconds: float = typer.Option(3.0, "--seconds", help="Length of each jitter measurement (s)."),
    priority: int = typer.Option(80, "--priority", help="SCHED_FIFO priority to try (1-99)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Check the host for real-time runs: scheduling, CPUs, memory locking, clock, jitter.

    The jitter is that of a bare loop (no plant, no controller) at normal priority and under
    SCHED_FIFO, pinned, with locked memory: the floor a real-time run can reach on this host
    under its present load. Every gap comes with its fix.
    """
    from rich.table import Table

    from evoctl.runtime.realtime import host_checks, measure_jitter

    if not (0.0001 <= ts <= 1.0):
        raise ConfigError(f"--ts must be a period in [0.0001, 1] s, got {ts!r}")
    if not (0.1 <= seconds <= 600.0):
        raise ConfigError(f"--seconds must be in [0.1, 600], got {seconds!r}")
    if not (1 <= priority <= 99):
        raise ConfigError(f"--priority must be in [1, 99], got {priority!r}")
    checks = host_checks()
    n = max(10, round(seconds / ts))
    jitter = [measure_jitter(ts, n), measure_jitter(ts, n, priority=priority)]
    try:
        load = open("/proc/loadavg", encoding="utf-8").read().split()[:3]
    except OSError:
        load = []
    if as_json:
        print_json(
            {
                "checks": [c.as_dict() for c in checks],
                "jitter": [j.as_dict() for j in jitter],
                "loadavg": [float(x) for x in load],
                "ok": all(c.ok for c in checks),
            }
        )
        return
    table = Table(title="real-time readiness of this host")
    for column in ("check", "found", "", "fix"):
        table.add_column(column, overflow="fold")
    for c in checks:
        table.add_row(
            c.name, c.value, "ok" if c.ok else "GAP", c.fix, style=None if c.ok else "yellow"
        )
    console.print(table)
    jt = Table(title=f"bare loop, {n} periods of {ts * 1e3:g} ms (load {' '.join(load)})")
    for column in ("scheduling", "p50", "p99", "max", "missed periods"):
        jt.add_column(column, justify="left" if column == "scheduling" else "right")
    for j in jitter:
        name = f"SCHED_FIFO {j.priority}" if j.policy == "fifo" else "normal"
        if j.policy != "fifo" and j is jitter[1]:
            name = "SCHED_FIFO refused: normal"
        jt.add_row(name, format_seconds(j.p50), format_seconds(j.p99), format_seconds(j.max),
                   str(j.late))  # fmt: skip
    console.print(jt)
    gaps = [c for c in checks if not c.ok]
    console.print(
        f"{len(gaps)} gap(s); run with --rt-priority {priority} to use SCHED_FIFO"
        if gaps
        else f"no gaps; run with --rt-priority {priority} to use SCHED_FIFO",
        markup=False,
    )
