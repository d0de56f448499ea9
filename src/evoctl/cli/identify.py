"""``evoctl identify``: genetic identification from a data file."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from evoctl.cli._app import app, console, err_console, print_json
from evoctl.errors import ConfigError


def _parse_bounds(specs: list[str]) -> dict[str, tuple[float, float]]:
    """``NAME=LOW:HIGH`` options into a bounds mapping (names checked by the library)."""
    out: dict[str, tuple[float, float]] = {}
    for spec in specs:
        name, sep, rng_text = spec.partition("=")
        low, sep2, high = rng_text.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name.strip()] = (float(low), float(high))
        except ValueError:
            raise ConfigError(
                f"--bound {spec!r}: expected NAME=LOW:HIGH, e.g. k11=0.05:20, with NAME one of "
                "k11 k12 k21 k22 a_p a_y"
            ) from None
    return out


@app.command("identify")
def identify_command(
    data: str = typer.Argument(
        ..., help="Data file (.csv or .mat) with t, v_pitch, v_yaw, pitch, yaw."
    ),
    structure: str = typer.Option(
        "paper", "--structure", help="paper (evolve k11..k22) or extended (also a_p, a_y)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the genetic algorithm."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    plot: str | None = typer.Option(
        None, "--plot", help="Write a Bode figure (model vs. data) to this image file."
    ),
    population: int = typer.Option(
        60,
        "--population",
        min=2,
        max=10_000,
        help="Population size, 2 to 10000 (offline default 60; the paper's on-line 10).",
    ),
    generations: int = typer.Option(
        150,
        "--generations",
        min=1,
        max=100_000,
        help="Generations, 1 to 100000 (offline default 150; the paper's on-line 5).",
    ),
    bound: Annotated[
        list[str] | None,
        typer.Option(
            "--bound", help="Search bound NAME=LOW:HIGH (repeatable), e.g. --bound k11=0.1:10."
        ),
    ] = None,
    params: str = typer.Option(
        "quanser-2006", "--params", help="Preset whose a_p, a_y the paper structure keeps fixed."
    ),
    a_p: float | None = typer.Option(None, "--a-p", help="Fixed pitch damping rate a_p (1/s)."),
    a_y: float | None = typer.Option(None, "--a-y", help="Fixed yaw damping rate a_y (1/s)."),
    high_hz: float = typer.Option(5.0, "--high-hz", help="Upper edge of the band-pass (Hz)."),
    polish: bool = typer.Option(
        False, "--polish", help="Refine the GA's best by a Nelder-Mead search (off by default)."
    ),
) -> None:
    """Identify the linear model from a data file with the genetic algorithm (paper 3.2).

    Prints k11 k12 k21 k22 (and a_p a_y), the criterion of eq. 5 (log det of the prediction-error
    covariance), the NRMSE fit per output (as MATLAB's compare, on the band-passed data) and T_M,
    the wall time of the genetic loop. Example: make data with
    ``python -c "from evoctl.ident import closed_loop_data; ..."`` (see docs/identification.md),
    then ``evoctl identify data.csv --structure extended --plot bode.png``.
    """
    import numpy as np
    from rich.progress import Progress

    from evoctl.cli._validate import check_number, check_output_file, check_seed
    from evoctl.datafile import read_data
    from evoctl.errors import ConfigError
    from evoctl.ident.fit import empirical_frequency_response
    from evoctl.ident.identify import identify, uniform_sample_time
    from evoctl.ident.preprocess import BandPass
    from evoctl.models.linear import from_params
    from evoctl.plants.heli2dof import get_params

    if structure not in ("paper", "extended"):
        raise ConfigError(f"--structure must be paper or extended, got {structure!r}")
    check_seed(seed)
    check_number(high_hz, "--high-hz", 0.0, 1e4, lo_open=True, unit="Hz")
    if plot is not None:
        check_output_file(plot, "--plot")
    bounds = _parse_bounds(bound or [])
    fixed = from_params(get_params(params))
    for name, value in (("a_p", a_p), ("a_y", a_y)):
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"--{name.replace('_', '-')} must be a finite rate > 0 (1/s)")
            fixed = fixed._replace(**{name: value})
    table = read_data(data)
    ts = uniform_sample_time(table.t, source=table.source)
    u = np.column_stack([table.column("v_pitch"), table.column("v_yaw")])
    y = np.column_stack([table.column("pitch"), table.column("yaw")])
    band = BandPass(high_hz=high_hz, Ts=ts)
    with Progress(
        console=err_console, transient=True, disable=as_json or not err_console.is_terminal
    ) as progress:
        task = progress.add_task("evolving", total=generations + 1)
        result = identify(
            u,
            y,
            ts,
            rng=np.random.default_rng(seed),
            structure=structure,
            population_size=population,
            generations=generations,
            bounds=bounds or None,
            fixed=fixed,
            band=band,
            polish=polish,
            callback=lambda gen, best: progress.update(task, completed=gen + 1),
        )
    m = result.model
    if plot is not None:
        from evoctl.ident.plot import plot_bode

        plot_bode(plot, m, empirical_frequency_response(u, y, ts), ts=ts, band=band)
    if as_json:
        print_json(
            {
                **{k: float(v) for k, v in m._asdict().items()},
                "criterion": result.criterion,
                "fit_percent": {"pitch": result.fit_percent.pitch, "yaw": result.fit_percent.yaw},
                "T_M": result.T_M,
                "structure": result.structure,
                "seed": seed,
                "population": population,
                "generations": generations,
                "nfev": result.nfev,
                "polished": result.polished,
                "n_samples": result.n_samples,
                "Ts": result.ts,
                "plot": plot,
            }
        )
        return
    from rich.table import Table

    out = Table(title=f"identified model ({result.structure} structure) from {table.source}")
    for column in ("parameter", "value", "unit", ""):
        out.add_column(column)
    evolved = ("k11", "k12", "k21", "k22") if structure == "paper" else m._fields
    for name, value in m._asdict().items():
        unit = "1/s" if name.startswith("a_") else "rad/s^2/V"
        out.add_row(name, f"{value:.5g}", unit, "evolved" if name in evolved else "fixed")
    console.print(out)
    lines = [
        f"criterion (eq. 5, log det): {result.criterion:.6g}",
        f"fit (NRMSE, band-passed data): pitch {result.fit_percent.pitch:.2f} %, "
        f"yaw {result.fit_percent.yaw:.2f} %",
        f"T_M (genetic loop wall time): {result.T_M * 1e3:.3f} ms for {result.nfev} evaluations "
        f"(population {population}, {generations} generations"
        f"{', polished' if result.polished else ''})",
    ]
    if plot:
        lines.append(f"Bode figure: {plot}")
    console.print("\n".join(lines), highlight=False, markup=False)
