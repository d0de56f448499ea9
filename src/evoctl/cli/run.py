"""``evoctl run``: the real-time genetic identification and control experiment."""

from __future__ import annotations

import math
from typing import Any, Literal

import typer

from evoctl.cli._app import app, console, print_json
from evoctl.errors import ConfigError

MAX_RUN_DURATION = 3600.0
"""Longest run (s): the recorder and the excitation hold every sample (the paper's runs: 120 s)."""
MAX_BUDGET = 10.0
"""Largest --budget: ten times Table 1's populations and generations."""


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
) -> None:
    """Run the real-time genetic identification and control experiment."""
    from pathlib import Path

    from rich.live import Live

    from evoctl.cli._validate import check_number, check_output_dir, check_seed
    from evoctl.runtime.learner import LearnerConfig
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    if fast and realtime:
        raise ConfigError("--fast and --realtime exclude each other")
    check_seed(seed)
    check_number(ts, "--ts", 1e-4, 0.01, unit="s")
    if not math.isclose(round(0.01 / ts) * ts, 0.01, rel_tol=1e-9):
        raise ConfigError(f"--ts must divide the learner's 0.01 s period (e.g. 0.001), got {ts!r}")
    if duration is not None:
        check_number(duration, "--duration", 0.0, MAX_RUN_DURATION, lo_open=True, unit="s")
    check_number(budget, "--budget", 0.0, MAX_BUDGET, lo_open=True)
    if plant != "sim":
        from evoctl.io.network import parse_udp_url

        parse_udp_url(plant)
        if fast:
            raise ConfigError(
                f"--fast needs --plant sim: a network plant ({plant}) runs on the wall clock"
            )
    mode: Literal["fast", "realtime"] = (
        "realtime" if realtime or (not fast and plant != "sim") else "fast"
    )
    spec = load_scenario(scenario)
    if duration is None and spec.duration > MAX_RUN_DURATION:
        raise ConfigError(
            f"scenario {spec.name!r} lasts {spec.duration:g} s; a run lasts at most "
            f"{MAX_RUN_DURATION:g} s (--duration)"
        )
    if out is not None:
        run_dir = check_output_dir(out, "--out", empty=False)  # a non-empty one: refused below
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
    if as_json:
        summary = run_experiment(options)
        print_json(summary)
        return
    # Rendered only when the run hands over a status (in the loop's slack), never by a thread
    # of its own that would compete with the loop for the interpreter.
    with Live(console=console, auto_refresh=False, transient=False) as live:
        summary = run_experiment(
            options, on_status=lambda s: live.update(_status_table(s), refresh=True)
        )
    loop = summary["loop"]
    console.print(
        f"wrote {run_dir}: {len(summary['instances'])} instances, "
        f"{summary['model_replacements']} model replacements, {summary['retunes']} retunes, "
        f"{loop['overruns']} overruns; adaptation latency "
        f"{', '.join(f'{x:.1f} s' for x in summary['adaptation_latency_s']) or 'n/a'}; "
        f"wall time {summary['wall_time_s']:.2f} s"
    )
