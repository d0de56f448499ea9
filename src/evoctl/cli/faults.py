"""``evoctl faults``: fly every injected fault and check its documented response."""

from __future__ import annotations

import typer

from evoctl.cli._app import app, console, err_console, print_json


@app.command("faults")
def faults_command(
    seed: int = typer.Option(0, "--seed", help="Seed of the noise and the faults."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Inject each sensor, actuator (and link) fault in a short fast run from hover.

    One row per fault: detected, detection time, action, largest pitch after the onset, whether
    a stop was hit, samples lost, the expected response and whether it was met. Exits with 1 when
    any row misses its expected response (docs/safety.md).
    """
    from rich.table import Table

    from evoctl.cli._validate import check_seed
    from evoctl.faults import ROW_KEYS, fault_matrix

    check_seed(seed)

    rows, note = fault_matrix(seed=seed)
    failed = [r["fault"] for r in rows if not r["passed"]]
    if as_json:
        print_json({"rows": rows, "note": note, "passed": not failed, "failed": failed})
    else:
        table = Table(title="fault-injection matrix (fast mode, from hover, fault at t = 2 s)")
        columns = [k for k in ROW_KEYS if k != "expected"]
        for key in columns:
            table.add_column(key.replace("_", " "), justify="left" if key == "fault" else "right")
        for r in rows:
            cells = []
            for k in columns:
                v = r[k]
                cells.append(
                    "-"
                    if v is None
                    else ("yes" if v else "no")
                    if isinstance(v, bool)
                    else f"{v:g}"
                    if isinstance(v, float)
                    else str(v)
                )
            table.add_row(*cells, style=None if r["passed"] else "bold red")
        console.print(table)
        for r in rows:
            if not r["passed"]:
                console.print(f"{r['fault']}: expected {r['expected']}", markup=False)
        if note:
            console.print(note, markup=False, highlight=False)
        console.print(
            f"{len(rows) - len(failed)} of {len(rows)} faults met their expected response",
            highlight=False,
        )
    if failed:
        err_console.print(f"expected response missed: {', '.join(failed)}", markup=False)
        raise typer.Exit(1)
