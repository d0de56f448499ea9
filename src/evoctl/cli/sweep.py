"""``evoctl sweep`` (run a campaign on Dask) and ``evoctl sweep-report`` (its figures and page)."""

from __future__ import annotations

import typer

from evoctl.cli._app import app, console, err_console, print_json


@app.command("sweep")
def sweep_command(
    spec_file: str = typer.Argument(..., help="The campaign spec (TOML, docs/campaigns.md)."),
    out: str = typer.Option(..., "--out", help="Campaign directory; an existing one is resumed."),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        help="Dask scheduler tcp://HOST:PORT or scheduler file; a local cluster by default.",
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="Local cluster worker processes; one per core by default."
    ),
    keep_runs: bool = typer.Option(
        False, "--keep-runs", help="Keep each cell's run directory in OUT/runs/."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the counts as one JSON object."),
) -> None:
    """Run every cell of a campaign (one fast-mode run each) and write OUT/results.parquet."""
    from evoctl.errors import ConfigError

    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    compiles = False  # whether the local workers' server compiles the kernels
    if scheduler is None:
        # Started before the spec is read, so that the server's imports and warm-up run beside
        # this process's own (a spec found invalid ends this process, and the server with it
        # once its warm-up is done).
        from evoctl._jit import kernels_cached
        from evoctl.campaign.forkserver import start_worker_server

        compiles = not kernels_cached()
        start_worker_server()
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from evoctl.campaign import CampaignProgress, load_spec, run_campaign

    spec = load_spec(spec_file)
    if compiles:
        from evoctl.compile_helper import FIRST_RUN_NOTICE

        err_console.print(FIRST_RUN_NOTICE, highlight=False, markup=False)
    progress = Progress(
        TextColumn("cells"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]}"),
        TextColumn("{task.fields[rate]:.2f} cells/s"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=not err_console.is_terminal,
    )
    task = progress.add_task("sweep", total=None, failed=0, rate=0.0)

    def show(p: CampaignProgress) -> None:
        finished = p.done + p.failed
        rate = finished / p.elapsed_s if p.elapsed_s > 0 else 0.0
        progress.update(task, total=p.total, completed=finished, failed=p.failed, rate=rate)

    try:
        with progress:
            result = run_campaign(
                spec,
                out,
                scheduler=scheduler,
                workers=workers,
                keep_runs=keep_runs,
                on_progress=show,
            )
    except KeyboardInterrupt:
        err_console.print(
            f"interrupted: finished cells are in {out}; run the same command to resume",
            style="yellow",
            markup=False,
        )
        raise typer.Exit(130) from None
    if json_out:
        print_json(result.as_dict())
        return
    console.print(
        f"{result.cells} cells: {result.done} run, {result.skipped} already done, "
        f"{result.failed} failed, in {result.wall_time_s:.1f} s on {result.workers} workers",
        markup=False,
    )
    console.print(str(result.results), markup=False, soft_wrap=True)


@app.command("sweep-report")
def sweep_report_command(
    campaign_dir: str = typer.Argument(..., help="The campaign directory (results.parquet)."),
    out: str | None = typer.Option(None, "--out", help="Output directory; DIR/report by default."),
    json_out: bool = typer.Option(False, "--json", help="Print the statistics as JSON."),
) -> None:
    """Write the figures, statistics with confidence intervals and index.html of a campaign."""
    from evoctl.campaign.report import build_sweep_report

    result = build_sweep_report(campaign_dir, out)
    if json_out:
        print_json(result.stats)
        return
    for w in result.warnings:
        err_console.print(f"warning: {w}", style="yellow", markup=False, soft_wrap=True)
    for path in result.files:
        console.print(str(path), markup=False, soft_wrap=True)
