"""``evoctl bench``: timings of the two genetic loops against the paper and peers."""

from __future__ import annotations

import typer

from evoctl.cli._app import app, console, format_seconds, nullcontext, print_json


@app.command("bench")
def bench_command(
    repeat: int = typer.Option(
        30, "--repeat", min=1, max=10_000, help="Timed instances per loop (1 to 10000)."
    ),
    peers: bool = typer.Option(
        True, "--peers/--no-peers", help="Also time DEAP and PyGAD where installed."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Time one identification and one tuning instance at the paper's settings (Table 1)."""
    from rich.table import Table

    from evoctl import bench
    from evoctl import peers as peer_libraries

    missing = [name for name, ok in peer_libraries.available().items() if not ok] if peers else []
    steps = ["identification", "tuning"] + (["peers"] if peers else [])
    timings: list[bench.Timing] = []
    with console.status("timing", spinner="dots") if not as_json else nullcontext():
        for step in steps:
            if not as_json:
                console.log(f"timing {step} ...")
            if step == "identification":
                timings.append(bench.time_identification(repeat=repeat))
            elif step == "tuning":
                timings.append(bench.time_tuning(repeat=repeat))
            else:
                timings.extend(bench.time_peers(repeat=max(3, repeat // 3)))
    own = {t.loop: t for t in timings if t.case == "evoctl"}
    paper = {"identification": bench.PAPER_T_M, "tuning": bench.PAPER_T_C}
    if as_json:
        print_json(
            {
                "T_M": own["identification"].median,
                "T_C": own["tuning"].median,
                "paper": {"T_M": bench.PAPER_T_M, "T_C": bench.PAPER_T_C},
                "timings": [t.__dict__ for t in timings],
                "peers_missing": missing,
            }
        )
        return
    table = Table(title="one optimisation instance per loop (median of repeated runs)")
    for column in ("engine", "loop", "median", "p90", "runs", "vs paper"):
        table.add_column(
            column, justify="left" if column in ("engine", "loop") else "right", no_wrap=True
        )
    for t in timings:
        table.add_row(
            t.case,
            t.loop,
            format_seconds(t.median),
            format_seconds(t.p90),
            str(t.repeat),
            f"{paper[t.loop] / t.median:,.0f}x faster",
        )
    console.print(table)
    console.print(
        f"paper: T_M = {bench.PAPER_T_M:g} s, T_C = {bench.PAPER_T_C:g} s per instance "
        "(MATLAB, Pentium III 933 MHz); DEAP and PyGAD call evoctl's kernels per individual"
    )
    if missing:
        console.print(
            f"not timed (not installed): {', '.join(missing)}; "
            'install them with: pip install "evoctl[bench]"',
            highlight=False,
            markup=False,
        )
