"""``evoctl tune``: genetic PID tuning on a linear model (paper 3.3)."""

from __future__ import annotations

import math
from typing import Annotated, Any

import typer

from evoctl.cli._app import app, console, print_json
from evoctl.errors import ConfigError


def _gain_bounds(specs: list[str]) -> list[tuple[float, float]]:
    """Default gain bounds with ``NAME=LOW:HIGH`` overrides (NAME like pitch.kp), checked.

    Raises
    ------
    ConfigError
        For a malformed spec, or bounds that :func:`evoctl.control.tune.check_bounds` refuses
        (negative, not finite, low >= high, beyond :data:`~evoctl.control.tune.GAIN_LIMITS`);
        the message names the gain.
    """
    from evoctl.control.closed_loop import GENE_NAMES
    from evoctl.control.tune import DEFAULT_BOUNDS, check_bounds

    bounds = [tuple(b) for b in DEFAULT_BOUNDS]
    for spec in specs:
        name, sep, text = spec.partition("=")
        low, sep2, high = text.partition(":")
        name = name.strip()
        try:
            if not (sep and sep2) or name not in GENE_NAMES:
                raise ValueError
            bounds[GENE_NAMES.index(name)] = (float(low), float(high))
        except ValueError:
            raise ConfigError(
                f"--bound {spec!r}: expected NAME=LOW:HIGH, e.g. pitch.kp=0:200, with NAME one "
                f"of {' '.join(GENE_NAMES)}"
            ) from None
    try:
        check_bounds(bounds)
    except ConfigError as exc:
        raise ConfigError(f"--bound: {exc}") from None
    return bounds  # type: ignore[return-value]


def _metrics_dict(m: Any) -> dict[str, float | None]:

    keys = ("overshoot", "rise_time", "settling_time", "peak", "peak_time")
    return {k: (None if not math.isfinite(v) else float(v)) for k, v in zip(keys, m, strict=False)}


@app.command("tune")
def tune_command(
    model: str = typer.Option(..., "--model", help="Linear model JSON file."),
    seed: int = typer.Option(0, "--seed", help="Seed of the genetic algorithm."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    validate: bool = typer.Option(
        False,
        "--validate",
        help="Also run the gains on the nonlinear plant, beside Quanser's LQR+I baseline.",
    ),
    params: str = typer.Option(
        "quanser-2006", "--params", help="Plant preset of --validate: quanser-2006 or reidentified."
    ),
    population: int = typer.Option(30, "--population", help="Population size (Table 1: 30)."),
    generations: int = typer.Option(20, "--generations", help="Generations (Table 1: 20)."),
    bound: Annotated[
        list[str] | None,
        typer.Option(
            "--bound",
            help="Gain bound NAME=LOW:HIGH (repeatable), e.g. --bound pitch.kp=0:200.",
        ),
    ] = None,
    out: str | None = typer.Option(
        None,
        "--out",
        help="Write the gains to this JSON file (CONTRACT gains format), only if they pass "
        "validation.",
    ),
    force: bool = typer.Option(
        False,
        "--force",
        help='With --out: write gains that failed validation too, marked "validated": false.',
    ),
) -> None:
    """Tune the decoupled PID gains on a linear model with the genetic algorithm (paper 3.3).

    Prints the pitch and yaw gains in the form of eq. 6, u = kp (e + ki z + kd de/dt), their
    ITAE (eq. 9) in the reference scenario (from hover, steps of 10 deg pitch and 30 deg yaw and
    a 1 V load disturbance at 5 s, 1000 samples; see docs/tuning.md), T_C (the wall time of the
    genetic loop), the step metrics on the model and the go-live validation. --validate also runs
    the same steps on the nonlinear simulated plant from a settled hover, beside Quanser's
    FF+LQR+I controller.

    The model file is checked for physical values first (positive input gains and damping
    rates, a sample time in [1e-4, 1] s) and the bounds too (0 <= low < high, finite, within
    the documented limits). Gains that fail validation (on the model; with --validate also
    on the plant) are not written: the command prints the result and exits 2. --force writes
    them nonetheless, marked "validated": false in the file.
    """
    import numpy as np

    from evoctl.cli._validate import check_output_file, check_seed
    from evoctl.control.closed_loop import ReferenceScenario
    from evoctl.control.gainsfile import write_gains
    from evoctl.control.tune import tune
    from evoctl.models.modelfile import read_model

    # Everything the user gave is checked before any compute.
    check_seed(seed)
    if out is not None:
        check_output_file(out, "--out")
    record = read_model(model)
    bounds = _gain_bounds(bound or [])
    if force and out is None:
        raise ConfigError("--force only applies to --out: give --out GAINS.json")
    scenario = ReferenceScenario(ts=record.Ts)
    if validate:  # check the preset before the work
        from evoctl.plants.heli2dof import get_params

        plant_params = get_params(params)
    res = tune(
        record.model,
        rng=np.random.default_rng(seed),
        population_size=population,
        generations=generations,
        bounds=bounds,
        scenario=scenario,
    )
    plant: dict[str, Any] | None = None
    runs: dict[str, Any] | None = None
    if validate:
        from evoctl.control.experiment import StepExperiment, run_step_experiment
        from evoctl.control.lqr import quanser_lqri
        from evoctl.control.pid import DecoupledPID

        p = plant_params
        ex = StepExperiment(ts=record.Ts)
        runs = {
            "pid": run_step_experiment(DecoupledPID(res.gains, record.Ts), params=p, experiment=ex),
            "lqr": run_step_experiment(quanser_lqri(p, record.Ts), params=p, experiment=ex),
        }
        plant = {
            "params": params,
            **{
                name: {
                    "itae": r.itae,
                    "stable": r.stable,
                    "pitch": _metrics_dict(r.pitch),
                    "yaw": _metrics_dict(r.yaw),
                }
                for name, r in runs.items()
            },
        }
    failures = list(res.validation.reasons)
    if runs is not None and not runs["pid"].stable:
        failures.append("the gains do not hold the nonlinear plant (unstable or diverged)")
    passed = not failures
    if out is not None and (passed or force):
        write_gains(out, res.gains, validated=passed)
    _report(res, runs, plant, params, seed, as_json, passed, failures)
    if out is not None:
        if passed:
            if not as_json:
                console.print(f"wrote the gains to {out}", highlight=False, markup=False)
        elif force:
            if not as_json:
                console.print(
                    f'wrote the gains to {out}, marked "validated": false (--force)',
                    highlight=False,
                    markup=False,
                )
    if not passed and not force:
        where = f"; nothing written to {out}" if out is not None else ""
        raise ConfigError(
            f"the tuned gains failed validation ({'; '.join(failures)}){where}; "
            "--force writes them marked unvalidated"
        )


def _report(
    res: Any,
    runs: dict[str, Any] | None,
    plant: dict[str, Any] | None,
    params: str,
    seed: int,
    as_json: bool,
    passed: bool,
    failures: list[str],
) -> None:
    """Print the tuning result as JSON or as tables."""
    from rich.table import Table

    from evoctl.control.gainsfile import gains_to_dict

    validate = runs is not None
    if as_json:
        obj: dict[str, Any] = {
            "gains": gains_to_dict(res.gains),
            "itae": res.itae,
            "T_C": res.T_C,
            "metrics": {"pitch": _metrics_dict(res.run.pitch), "yaw": _metrics_dict(res.run.yaw)},
            "validation": res.validation.as_dict(),
            "validated": passed,
            "failures": failures,
            "fallback_itae": res.fallback_itae,
            "nfev": res.nfev,
            "seed": seed,
        }
        if plant is not None:
            obj["plant"] = plant
        print_json(obj)
        return
    g = res.gains
    table = Table(title="PID gains, u = kp (e + ki z + kd de/dt)  (eq. 6)")
    for column in ("axis", "kp (V/rad)", "ki (1/s)", "kd (s)"):
        table.add_column(column)
    for axis, pg in (("pitch", g.pitch), ("yaw", g.yaw)):
        table.add_row(axis, f"{pg.kp:.5g}", f"{pg.ki:.5g}", f"{pg.kd:.5g}")
    console.print(table)
    fb = f" (fallback gains: {res.fallback_itae:.4g})" if res.fallback_itae is not None else ""
    console.print(
        f"ITAE {res.itae:.5g}{fb}; T_C {res.T_C * 1e3:.3f} ms ({res.nfev} gain sets simulated)",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    rows: list[tuple[str, Any, Any, float]] = [("model", res.run.pitch, res.run.yaw, res.itae)]
    if runs is not None:
        rows += [
            ("plant, PID", runs["pid"].pitch, runs["pid"].yaw, runs["pid"].itae),
            ("plant, LQR+I", runs["lqr"].pitch, runs["lqr"].yaw, runs["lqr"].itae),
        ]
    title = "steps: pitch 10 deg, yaw 30 deg (OS overshoot %, times in s, 2 % settling)"
    if validate:
        title += f"; plant preset {params}"
    steps = Table(title=title)
    for column in ("on", "ITAE", "pitch OS", "rise", "settle", "yaw OS", "rise", "settle"):
        steps.add_column(column)
    for name, mp, my, value in rows:
        steps.add_row(
            name,
            f"{value:.4g}",
            *(f"{v:.3g}" for v in (mp.overshoot, mp.rise_time, mp.settling_time)),
            *(f"{v:.3g}" for v in (my.overshoot, my.rise_time, my.settling_time)),
        )
    console.print(steps)
    v = res.validation
    verdict = "passed" if passed else "failed: " + "; ".join(failures)
    console.print(
        f"validation {verdict} (max |pole| {v.max_pole_modulus:.4f})",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
