"""``evoctl plant`` (parameters, linearisation, hover voltages) and ``evoctl simulate``."""

from __future__ import annotations

import math

import typer

from evoctl.cli._app import app, console, print_json
from evoctl.errors import ConfigError


@app.command("plant")
def plant_command(
    params: str = typer.Option(
        "quanser-2006", "--params", help="Parameter preset: quanser-2006 or reidentified."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Show the plant parameters, the linearisation k11 k12 k21 k22 a_p a_y and hover voltages.

    The linearisation is Quanser's, at pitch 0 with gravity cancelled; the hover voltages hold the
    helicopter still at pitch 0 (both torque balances, cross terms included).
    """
    from rich.table import Table

    from evoctl.models import from_params
    from evoctl.plants.heli2dof import PARAM_INFO, get_params, hover_voltages

    p = get_params(params)
    values = p._asdict()
    coefficients = from_params(p)._asdict()
    hover = hover_voltages(p)._asdict()
    if as_json:
        print_json({"preset": params, "params": values, "linear": coefficients, "hover": hover})
        return
    table = Table(title=f"plant parameters: {params}")
    for column in ("parameter", "value", "unit", "meaning"):
        table.add_column(column)
    for name, value in values.items():
        unit, meaning = PARAM_INFO[name]
        table.add_row(name, f"{value:.6g}", unit, meaning)
    console.print(table)
    linear = Table(title="linear model at pitch 0 (Quanser HELI_2D_ABCD_eqns)")
    for column in ("coefficient", "value", "unit"):
        linear.add_column(column)
    for name, value in coefficients.items():
        linear.add_row(name, f"{value:.5g}", "1/s" if name.startswith("a_") else "rad/s^2/V")
    console.print(linear)
    console.print(
        f"hover at pitch 0: V_p = {hover['v_pitch']:.4g} V, V_y = {hover['v_yaw']:.4g} V",
        highlight=False,
    )


@app.command("simulate")
def simulate_command(
    inputs: str = typer.Option(
        ..., "--inputs", help="Voltage file (.csv or .mat) with columns t, v_pitch, v_yaw."
    ),
    out: str = typer.Option(..., "--out", help="Output data file (.csv or .mat)."),
    params: str = typer.Option(
        "quanser-2006", "--params", help="Parameter preset: quanser-2006 or reidentified."
    ),
    ideal: bool = typer.Option(
        False, "--ideal", help="Ideal sensors: exact angles, no quantisation, no noise."
    ),
    noise_deg: float = typer.Option(
        0.0, "--noise-deg", help="Std of Gaussian noise on both angle readings (deg); default 0."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the sensor noise."),
    dt: float = typer.Option(1e-3, "--dt", help="Internal RK4 step (s)."),
    motor_lag: float | None = typer.Option(
        None, "--motor-lag", help="Time constant of a first-order motor lag (s); default none."
    ),
) -> None:
    """Replay the voltages of a file open loop through the nonlinear plant, from rest on the stop.

    The voltages of each row are held until the next time stamp (zero-order hold); the run
    starts at rest on the lower pitch stop (-40.5 deg). The output has the columns t, v_pitch,
    v_yaw, pitch, yaw at the input's time stamps (plus pitch_ref, yaw_ref when the input has
    them): v_pitch and v_yaw are the voltages the amplifiers applied (the inputs saturated at
    24 V and 15 V), pitch and yaw the measured angles (rad) at each time stamp before that row's
    voltages act. Default sensors: encoder quantisation (4096 and 8192 counts/rev, counted from
    the rest angle), no noise unless --noise-deg; --ideal gives the exact angles. The run is
    deterministic for a seed. Nothing is written unless the input is valid and the run completes.
    """
    from pathlib import Path

    import numpy as np

    from evoctl.cli._validate import check_number, check_output_file, check_seed
    from evoctl.datafile import INPUT_COLUMNS, SUFFIXES, DataTable, read_data, write_data
    from evoctl.errors import DataFileError
    from evoctl.plants.heli2dof import get_params, simulate
    from evoctl.plants.sensors import IDEAL_SENSORS, SensorConfig, measure_angles

    check_seed(seed)
    check_number(dt, "--dt", 1e-6, 0.1, unit="s")
    if motor_lag is not None:
        check_number(motor_lag, "--motor-lag", 0.0, 10.0, lo_open=True, unit="s")
    out_path = check_output_file(out, "--out")
    if out_path.suffix.lower() not in SUFFIXES:
        raise DataFileError(f"--out {out}: unknown file type; allowed suffixes: {list(SUFFIXES)}")
    if not (out_path.parent if str(out_path.parent) else Path(".")).is_dir():
        raise DataFileError(f"--out {out}: directory {str(out_path.parent)!r} does not exist")
    if not (math.isfinite(noise_deg) and noise_deg >= 0.0):
        raise ConfigError(f"--noise-deg must be a finite standard deviation >= 0, got {noise_deg}")
    if ideal and noise_deg > 0.0:
        raise ConfigError("--ideal means no noise: drop --noise-deg or --ideal")
    p = get_params(params)
    if ideal:
        sensors = IDEAL_SENSORS
    else:
        noise = math.radians(noise_deg)
        sensors = SensorConfig(noise_std=(noise, noise))
    data = read_data(inputs, required=INPUT_COLUMNS)
    u = np.column_stack([data.column("v_pitch"), data.column("v_yaw")])
    result = simulate(p, data.t, u, dt=dt, motor_lag_tau=motor_lag)
    angles = measure_angles(result.states, sensors, rng=np.random.default_rng(seed))
    table = DataTable(
        t=data.t,
        v_pitch=result.applied[:, 0],
        v_yaw=result.applied[:, 1],
        pitch=angles[:, 0],
        yaw=angles[:, 1],
        pitch_ref=data.pitch_ref,
        yaw_ref=data.yaw_ref,
        source=str(out_path),
    )
    write_data(out_path, table)
    saturated = int(np.count_nonzero(np.any(result.applied != u, axis=1)))
    console.print(
        f"wrote {table.n} samples over {data.t[-1] - data.t[0]:.6g} s to {out_path}: pitch "
        f"{math.degrees(angles[0, 0]):.2f} -> {math.degrees(angles[-1, 0]):.2f} deg, yaw "
        f"{math.degrees(angles[0, 1]):.2f} -> {math.degrees(angles[-1, 1]):.2f} deg, "
        f"{saturated} samples saturated",
        highlight=False,
        markup=False,
    )
