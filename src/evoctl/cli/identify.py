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
    high_rad_s: float | None = typer.Option(
        None,
        "--high-rad-s",
        help="Upper edge of the band-pass (rad/s); 31.4 rad/s (5 Hz) by default.",
    ),
    high_hz: float | None = typer.Option(
        None, "--high-hz", help="Deprecated: the upper edge in Hz; use --high-rad-s."
    ),
    polish: bool = typer.Option(
        True,
        "--polish/--no-polish",
        help="Refine the GA's best by a Nelder-Mead search (on by default: every seed reaches "
        "the same optimum).",
    ),
    pure_ga: bool = typer.Option(
        False,
        "--pure-ga",
        help="The paper's genetic algorithm alone: no polish, no transients left out.",
    ),
    t0: float | None = typer.Option(None, "--t0", help="Use the data from this time on (s)."),
    t1: float | None = typer.Option(None, "--t1", help="Use the data up to this time (s)."),
    out_path: str | None = typer.Option(
        None,
        "--out",
        help="Write the model file (the one tune --model reads) here, with the warnings.",
    ),
) -> None:
    """Identify the linear model from a data file with the genetic algorithm (paper 3.2).

    Prints k11 k12 k21 k22 (and a_p a_y), the criterion of eq. 5 (log det of the prediction-error
    covariance), the NRMSE fit per output (as MATLAB's compare, on the band-passed data), T_M,
    the wall time of the genetic loop, and the warnings: a parameter on its search bound, a poor
    fit, too little excitation, transients the model does not explain (left out of the fit).
    Constant data are refused (exit 2). The --json output is itself a model file for
    ``tune --model``. Example: make data with
    ``python -c "from evoctl.ident import closed_loop_data; ..."`` (see docs/identification.md),
    then ``evoctl identify data.csv --structure extended --plot bode.png``.
    """
    from pathlib import Path

    import numpy as np
    from rich.progress import Progress

    from evoctl.cli._validate import check_output_file, check_seed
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
    band_high_hz = _band_high_hz(high_rad_s, high_hz)
    if plot is not None:
        check_output_file(plot, "--plot")
    for name, value in (("--t0", t0), ("--t1", t1)):
        if value is not None and not math.isfinite(value):
            raise ConfigError(f"{name} must be a finite time (s), got {value!r}")
    if t0 is not None and t1 is not None and not t0 < t1:
        raise ConfigError(f"--t0 ({t0!r} s) must be before --t1 ({t1!r} s)")
    if out_path is not None:
        check_output_file(out_path, "--out")
    bounds = _parse_bounds(bound or [])
    fixed = from_params(get_params(params))
    for name, value in (("a_p", a_p), ("a_y", a_y)):
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"--{name.replace('_', '-')} must be a finite rate > 0 (1/s)")
            fixed = fixed._replace(**{name: value})
    table = read_data(data)
    t_all = np.asarray(table.t, dtype=np.float64)
    keep = np.ones(t_all.shape[0], dtype=np.bool_)
    if t0 is not None:
        keep &= t_all >= t0 - 1e-9
    if t1 is not None:
        keep &= t_all <= t1 + 1e-9
    if np.count_nonzero(keep) < 2:
        raise ConfigError(
            f"--t0/--t1 select {np.count_nonzero(keep)} samples; the data span "
            f"{t_all[0]:g}-{t_all[-1]:g} s"
        )
    ts = uniform_sample_time(t_all[keep], source=table.source)
    u = np.column_stack([table.column("v_pitch"), table.column("v_yaw")])[keep]
    y = np.column_stack([table.column("pitch"), table.column("yaw")])[keep]
    t_start = float(t_all[keep][0])
    if high_rad_s is not None:  # BandPass speaks Hz: say what is wrong in the option's unit
        lo, nyq = 2.0 * math.pi * BandPass().low_hz, math.pi / ts
        if not lo < high_rad_s < nyq:
            raise ConfigError(
                f"--high-rad-s must lie above the lower edge {lo:.4g} rad/s and below the Nyquist "
                f"frequency pi/Ts = {nyq:.4g} rad/s of the data, got {high_rad_s!r}"
            )
    band = BandPass(Ts=ts) if band_high_hz is None else BandPass(high_hz=band_high_hz, Ts=ts)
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
            polish=polish and not pure_ga,
            exclude_transients=not pure_ga,
            callback=lambda gen, best: progress.update(task, completed=gen + 1),
            t_start=t_start,
        )
    m = result.model
    model_json = {
        "structure": result.structure,
        **{k: float(v) for k, v in m._asdict().items()},
        "Ts": result.ts,
        "warnings": list(result.warnings),
    }
    if out_path is not None:
        import json

        from evoctl._atomic import write_text_atomic
        from evoctl.models.modelfile import ModelRecord, model_to_dict

        text = {**model_to_dict(ModelRecord(result.structure, m, result.ts)), **model_json}
        try:
            write_text_atomic(Path(out_path), json.dumps(text, indent=2, allow_nan=False) + "\n")
        except OSError as exc:
            raise ConfigError(f"--out {out_path}: cannot write: {exc.strerror}") from None
    if plot is not None:
        from evoctl.ident.plot import plot_bode

        plot_bode(plot, m, empirical_frequency_response(u, y, ts), ts=ts, band=band)
    if as_json:
        print_json(
            {
                **model_json,
                "criterion": result.criterion,
                "fit_percent": {"pitch": result.fit_percent.pitch, "yaw": result.fit_percent.yaw},
                "T_M": result.T_M,
                "structure": result.structure,
                "seed": seed,
                "population": population,
                "generations": generations,
                "nfev": result.nfev,
                "polished": result.polished,
                "excluded_s": [list(span) for span in result.excluded],
                "t0": t_start,
                "t1": t_start + (result.n_samples - 1) * result.ts,
                "n_samples": result.n_samples,
                "plot": plot,
                "out": out_path,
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
    if out_path:
        lines.append(f"model file: {out_path}")
    lines.append(
        "warnings: none"
        if not result.warnings
        else "warnings:\n" + "\n".join(f"  - {w}" for w in result.warnings)
    )
    console.print("\n".join(lines), highlight=False, markup=False)


def _band_high_hz(high_rad_s: float | None, high_hz: float | None) -> float | None:
    """Return the band-pass's upper edge in Hz (BandPass's unit) from the options.

    None keeps BandPass's default (5 Hz) exactly. ``--high-hz`` still works, with a warning.
    """
    from evoctl.cli._validate import check_number

    if high_rad_s is not None and high_hz is not None:
        raise ConfigError("give --high-rad-s or the deprecated --high-hz, not both")
    if high_hz is not None:
        check_number(high_hz, "--high-hz", 0.0, 1e4, lo_open=True, unit="Hz")
        err_console.print(
            f"warning: --high-hz is deprecated: use --high-rad-s {2.0 * math.pi * high_hz:.6g}",
            style="yellow",
            markup=False,
            highlight=False,
        )
        return float(high_hz)
    if high_rad_s is not None:
        check_number(
            high_rad_s, "--high-rad-s", 0.0, 2.0 * math.pi * 1e4, lo_open=True, unit="rad/s"
        )
        return float(high_rad_s) / (2.0 * math.pi)
    return None
