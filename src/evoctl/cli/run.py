"""``evoctl run``: the real-time genetic identification and control experiment."""

from __future__ import annotations

import math
from typing import Any, Literal

import typer

from evoctl.cli._app import app, console, print_json
from evoctl.errors import ConfigError


def _status_table(status: Any) -> Any:
    from rich.table import Table

    deg = math.degrees
    model = status.model
    gains = status.gains
    table = Table.grid(padding=(0, 2))
    table.add_column(justify="right", style="bold")
    table.add_column()
    table.add_row(
        "time",
        f"{status.t:6.1f} / {status.duration:.0f} s simulated, {status.wall:6.1f} s wall",
    )
    table.add_row(
        "pitch",
        f"{deg(status.pitch):+7.2f} deg (ref {deg(status.pitch_ref):+6.1f})",
    )
    table.add_row("yaw", f"{deg(status.yaw):+7.2f} deg (ref {deg(status.yaw_ref):+6.1f})")
    table.add_row(
        "model",
        f"k11 {model.k11:.4g}  k12 {model.k12:.3g}  k21 {model.k21:.4g}  k22 {model.k22:.4g}  "
        f"a_p {model.a_p:.4g}  a_y {model.a_y:.4g}",
    )
    table.add_row(
        f"gains v{status.gains_version}",
        f"pitch kp {gains.pitch.kp:.3g} ki {gains.pitch.ki:.3g} kd {gains.pitch.kd:.3g}  "
        f"yaw kp {gains.yaw.kp:.3g} ki {gains.yaw.ki:.3g} kd {gains.yaw.kd:.3g}",
    )
    state = "fallback (LQR+I)" if status.fallback else "PID"
    state += ", evolving" if status.evolving else ", halted"
    table.add_row(
        "learning",
        f"{status.instances} instances, {status.model_replacements} model replacements, "
        f"{status.retunes} retunes; {state}",
    )
    table.add_row(
        "loop", f"{status.overruns} overruns, jitter p99 {status.jitter_p99 * 1e6:.0f} us"
    )
    return table


def _console_session(on: bool, host: str, port: int, view_only: bool, as_json: bool) -> Any:
    """Return the operator console for ``--console`` (URL on a line of its own), or nothing."""
    import contextlib
    import sys

    if not on:
        if (host, port, view_only) != ("127.0.0.1", 8765, False):
            raise ConfigError("--host, --port and --view-only need --console")
        return contextlib.nullcontext(None)
    from evoctl.console import live_console

    out = sys.stderr if as_json else sys.stdout  # --json keeps stdout for the summary

    def announce(line: str) -> None:
        out.write(line + "\n")
        out.flush()

    return live_console(host=host, port=port, view_only=view_only, announce=announce)


@app.command("run")
def run_command(
    scenario: str = typer.Option(
        "paper", "--scenario", help="Built-in scenario name or a scenario TOML file."
    ),
    fast: bool = typer.Option(False, "--fast", help="Simulated clock (default with --plant sim)."),
    realtime: bool = typer.Option(
        False, "--realtime", help="Wall clock (default with a network plant)."
    ),
    duration: float | None = typer.Option(None, "--duration", help="Run length (s)."),
    seed: int = typer.Option(0, "--seed", help="Seed of noise, excitation and the GAs."),
    out: str | None = typer.Option(
        None, "--out", help="Run directory (default: runs/NAME-SEED, or the next free name)."
    ),
    plant: str = typer.Option("sim", "--plant", help="sim or udp://HOST:PORT."),
    budget: float = typer.Option(
        1.0, "--budget", help="Scale of the GA budgets of Table 1 (populations, generations)."
    ),
    ts: float = typer.Option(
        0.01, "--ts", help="Control period (s): 0.01 (the paper) or 0.001 (1 kHz)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    console_on: bool = typer.Option(
        False, "--console", help="Serve the operator console in the browser (docs/console.md)."
    ),
    port: int = typer.Option(8765, "--port", help="Console port (0: a free one)."),
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Console address; anything but loopback must be asked for."
    ),
    view_only: bool = typer.Option(
        False, "--view-only", help="Console with the instruments only, no commands."
    ),
) -> None:
    """Run the real-time genetic identification and control experiment."""
    from pathlib import Path

    from rich.live import Live

    from evoctl.runtime.learner import LearnerConfig
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    if fast and realtime:
        raise ConfigError("--fast and --realtime exclude each other")
    mode: Literal["fast", "realtime"] = (
        "realtime" if realtime or (not fast and plant != "sim") else "fast"
    )
    if not (math.isfinite(budget) and budget > 0):
        raise ConfigError(f"--budget must be a factor > 0, got {budget!r}")
    spec = load_scenario(scenario)
    if out is not None:
        run_dir = Path(out)
    else:  # the first free name, so that running the same command again just works
        base = Path("runs") / f"{spec.name}-{seed}"
        run_dir = base
        n = 1
        while run_dir.exists():
            n += 1
            run_dir = base.with_name(f"{base.name}.{n}")
    options = RunOptions(
        scenario=spec,
        out=run_dir,
        mode=mode,
        plant=plant,
        seed=seed,
        duration=duration,
        Ts=ts,
        learner=LearnerConfig(budget_scale=budget),
    )
    with _console_session(console_on, host, port, view_only, as_json) as link:
        if as_json:
            summary = run_experiment(options, console=link)
            print_json(summary)
            return
        # Rendered only when the run hands over a status (in the loop's slack), never by a
        # thread of its own that would compete with the loop for the interpreter.
        with Live(console=console, auto_refresh=False, transient=False) as live:
            summary = run_experiment(
                options,
                on_status=lambda s: live.update(_status_table(s), refresh=True),
                console=link,
            )
    loop = summary["loop"]
    console.print(
        f"wrote {run_dir}: {len(summary['instances'])} instances, "
        f"{summary['model_replacements']} model replacements, {summary['retunes']} retunes, "
        f"{loop['overruns']} overruns; adaptation latency "
        f"{', '.join(f'{x:.1f} s' for x in summary['adaptation_latency_s']) or 'n/a'}; "
        f"wall time {summary['wall_time_s']:.2f} s"
    )
