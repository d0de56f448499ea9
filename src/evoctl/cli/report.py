"""``evoctl report`` and ``evoctl export`` of a run directory."""

from __future__ import annotations

import typer

from evoctl.cli._app import app, console, err_console


@app.command("report")
def report_command(
    run_dir: str = typer.Argument(..., help="The run directory (meta.json, samples.arrows, ...)."),
    out: str | None = typer.Option(
        None, "--out", help="Output directory; RUN_DIR/report by default."
    ),
) -> None:
    """Write the figures and a self-contained report.html of a run."""
    from evoctl.cli._validate import check_output_dir
    from evoctl.report import build_report

    if out is not None:
        check_output_dir(out, "--out", empty=False)
    result = build_report(run_dir, out)
    for w in result.warnings:
        err_console.print(f"warning: {w}", style="yellow", markup=False, soft_wrap=True)
    for path in result.files:
        console.print(str(path), markup=False, soft_wrap=True)


@app.command("export")
def export_command(
    run_dir: str = typer.Argument(..., help="The run directory (meta.json, samples.arrows, ...)."),
    format: str = typer.Option(..., "--format", help="File format: csv, mat or parquet."),
    out: str | None = typer.Option(None, "--out", help="Output directory; RUN_DIR by default."),
) -> None:
    """Write the samples and events of a run as csv, mat (MATLAB/Octave) or parquet files."""
    import warnings

    from evoctl.cli._validate import check_output_dir
    from evoctl.record.export import export_run

    if out is not None:
        check_output_dir(out, "--out", empty=False)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        files = export_run(run_dir, format, out)
    for w in caught:
        err_console.print(f"warning: {w.message}", style="yellow", markup=False, soft_wrap=True)
    for path in files:
        console.print(str(path), markup=False, soft_wrap=True)
