"""``evoctl run``: the real-time genetic identification and control experiment."""

from __future__ import annotations

import math
from typing import Any, Literal

import typer

from evoctl.cli._app import app, console, err_console, print_json
from evoctl.errors import ConfigError

MAX_RUN_DURATION = 3600.0
"""Longest run (s): the recorder and the excitation hold every sample (the paper's runs: 120 s)."""
MAX_BUDGET = 10.0
"""Largest --budget: ten times Table 1's populations and generations."""


def _status_table(status: Any, realtime: bool = False) -> Any:
    from rich.table import Table

    deg = math.degrees
    model = status.model
    gains = status.gains
    table = Table.grid(padding=(0, 2))
    table.add_column(justify="right", style="bold")
    table.add_column()
    if realtime:
        table.add_row("time", f"{status.t:6.1f} / {status.duration:.0f} s")
    else:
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
        None, "--out", help="Run directory (default: runs/NAME-N, the first free number N)."
    ),
    plant: str = typer.Option("sim", "--plant", help="sim or udp://HOST:PORT."),
    key_file: str | None = typer.Option(
        None, "--key-file", help="Key file of a udp:// plant server (default ~/.config/evoctl)."
    ),
    budget: float = typer.Option(
        1.0, "--budget", help="Scale of the GA budgets of Table 1 (populations, generations)."
    ),
    ts: float = typer.Option(
        0.01, "--ts", help="Control period (s): 0.01 (the paper) or 0.001 (1 kHz)."
    ),
    compute_latency: float | None = typer.Option(
        None,
        "--compute-latency",
        help="Fast mode: simulated time (s) from a learner request to its outcome, the modelled "
        "T_M + T_C (default: one period).",
    ),
    rt_priority: int = typer.Option(
        0,
        "--rt-priority",
        help="Real time: SCHED_FIFO priority of the loop (1-99, pinned, memory locked); 0 = off.",
    ),
    max_overruns: int | None = typer.Option(
        None,
        "--max-overruns",
        help="Stop (exit 4) after N overrunning steps in a row; 0 = no limit "
        "(default: 10 with a network plant, no limit with the simulator).",
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a run already in --out."),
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
    """Run the real-time genetic identification and control experiment.

    Exit codes: 0 complete, 2 bad options, 3 plant fault or lost link (also: plant not
    reachable at start; nothing is written then), 4 overrun limit, 5 recorder failure
    (disk full, file-size limit), 130 SIGINT, 143 SIGTERM.
    """
    from evoctl import compile_helper
    from evoctl._jit import kernels_cached

    first_run = not kernels_cached()
    if first_run:  # said before the imports and the compilation it announces
        err_console.print(compile_helper.FIRST_RUN_NOTICE, highlight=False, markup=False)

    import shutil
    import warnings
    from pathlib import Path

    from rich.live import Live

    from evoctl.cli._validate import check_number, check_output_dir, check_seed
    from evoctl.errors import PlantIOError
    from evoctl.record.rundir import META_FILE
    from evoctl.runtime.learner import LearnerConfig
    from evoctl.runtime.run import EXIT_PLANT, RunOptions, run_experiment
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
    if compute_latency is not None:
        check_number(compute_latency, "--compute-latency", 0.0, 60.0, unit="s")
    check_number(rt_priority, "--rt-priority", 0, 99)
    if rt_priority and fast:
        raise ConfigError("--rt-priority applies to real-time runs (--realtime), not to --fast")
    if max_overruns is not None:
        check_number(max_overruns, "--max-overruns", 0, 10**9)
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
    with warnings.catch_warnings(record=True) as caught:  # a CLI hides DeprecationWarning
        warnings.simplefilter("always", DeprecationWarning)
        spec = load_scenario(scenario)
    for w in caught:
        err_console.print(f"warning: {w.message}", style="yellow", markup=False, soft_wrap=True)
    if duration is None and spec.duration > MAX_RUN_DURATION:
        raise ConfigError(
            f"scenario {spec.name!r} lasts {spec.duration:g} s; a run lasts at most "
            f"{MAX_RUN_DURATION:g} s (--duration)"
        )
    replace_run = False
    if out is not None:
        run_dir = check_output_dir(out, "--out", empty=False)  # not a file, parent exists
        if run_dir.exists() and any(run_dir.iterdir()):
            if not overwrite:
                raise ConfigError(
                    f"run directory {str(run_dir)!r} exists and is not empty: choose another "
                    "--out, or add --overwrite to replace it"
                )
            if not (run_dir / META_FILE).is_file():
                raise ConfigError(
                    f"{str(run_dir)!r} does not hold a run: --overwrite replaces run "
                    "directories only"
                )
            replace_run = True
    else:  # the first free name, so that running the same command again just works
        # NAME-0, NAME-1, ...: the first number not taken (the seed is in meta.json).
        n = 0
        while (run_dir := Path("runs") / f"{spec.name}-{n}").exists():
            n += 1
    options = RunOptions(
        scenario=spec,
        out=run_dir,
        mode=mode,
        plant=plant,
        seed=seed,
        duration=duration,
        Ts=ts,
        learner=LearnerConfig(budget_scale=budget),
        compute_latency=compute_latency,
        rt_priority=rt_priority,
        max_overruns=max_overruns,
        key_file=None if key_file is None else Path(key_file),
    )
    if replace_run:  # every option checked: only now does the old run go
        shutil.rmtree(run_dir)
    helper = None
    if first_run and mode == "fast" and compile_helper.idle_cpu():
        helper = compile_helper.start_compile_helper(budget)
    try:
        with _console_session(console_on, host, port, view_only, as_json) as link:
            summary = _run(options, as_json, run_experiment, Live, link)
    except PlantIOError as exc:
        err_console.print(f"error: {exc}", style="bold red", markup=False, soft_wrap=True)
        raise typer.Exit(EXIT_PLANT) from None
    finally:
        if helper is not None:  # what it has not saved yet, the run compiled for itself
            helper.kill()
            helper.wait()
    end = summary.get("end", {"exit_code": 0, "reason": "run complete"})
    code = int(end["exit_code"])
    if as_json:
        print_json({"run_dir": str(run_dir), **summary})
    else:
        loop = summary["loop"]
        rt = summary.get("rt") or {}
        rt_text = ""
        if options.mode == "realtime":
            rt_text = f"; loop {rt.get('policy', 'other')}" + (
                f" {rt['priority']} on CPU {rt['cpus']}" if rt.get("policy") == "fifo" else ""
            )
        console.print(
            f"{len(summary['instances'])} instances, "
            f"{summary['model_replacements']} model replacements, {summary['retunes']} retunes, "
            f"{loop['overruns']} overruns{rt_text}; adaptation latency "
            f"{', '.join(f'{x:.1f} s' for x in summary['adaptation_latency_s']) or 'n/a'}; "
            f"wall time {summary['wall_time_s']:.2f} s",
            markup=False,
            soft_wrap=True,
        )
        if code != 0:
            err_console.print(
                f"run ended early: {end['reason']} (exit {code})", style="bold red", markup=False
            )
        console.print(f"wrote {run_dir}", markup=False, soft_wrap=True)
        console.print(f"next: evoctl report {run_dir}", markup=False, soft_wrap=True)
    if code != 0:
        raise typer.Exit(code)


def _run(options: Any, as_json: bool, run_experiment: Any, live_cls: Any, link: Any) -> Any:
    """Run with a live panel on a terminal, plain progress lines when piped, nothing for JSON.

    ``link`` is the operator console's end of the run (None without ``--console``).
    """
    if as_json:
        return run_experiment(options, console=link)
    realtime = options.mode == "realtime"
    if not console.is_terminal:
        last = [-1e9]

        def plain(s: Any) -> None:
            if s.wall - last[0] >= 10.0 or s.t >= s.duration - 1e-9:
                last[0] = s.wall
                console.print(
                    f"t {s.t:6.1f} / {s.duration:.0f} s: {s.instances} instances, "
                    f"{s.model_replacements} model replacements, {s.overruns} overruns",
                    markup=False,
                    soft_wrap=True,
                )

        return run_experiment(options, on_status=plain, console=link)
    # Rendered only when the run hands over a status (in the loop's slack), never by a thread
    # of its own that would compete with the loop for the interpreter.
    with live_cls(console=console, auto_refresh=False, transient=False) as live:
        return run_experiment(
            options,
            on_status=lambda s: live.update(_status_table(s, realtime), refresh=True),
            console=link,
        )
