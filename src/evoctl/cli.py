"""The ``evoctl`` command line: the only module that prints.

Each command parses its options, calls the library and renders the result, as text for people or
as one JSON object (``--json``) for scripts. Errors that a user can cause are
:class:`evoctl.errors.EvoctlError`: they end in a one-line message on stderr and exit code 2,
without a traceback and without writing any output file.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Annotated, Any, Literal

import typer
from rich.console import Console

from evoctl.errors import ConfigError, EvoctlError

app = typer.Typer(
    name="evoctl",
    help="Real-time genetic identification and adaptive control of a 2 DOF helicopter.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout, and nothing else there."""
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code (0 success, 2 user error)."""
    try:
        app(args=argv, prog_name="evoctl")
    except SystemExit as exc:  # typer's standalone mode ends every command this way
        return exc.code if isinstance(exc.code, int) else 0
    except EvoctlError as exc:
        # One line, verbatim: file names and messages may hold "[...]", which is not markup.
        err_console.print(f"error: {exc}", style="bold red", markup=False, soft_wrap=True)
        return 2
    return 0


# Commands are defined below, one function each, grouped by the library area they call.


def _print_version(value: bool) -> None:
    if value:
        from evoctl import __version__

        console.print(f"evoctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Real-time genetic identification and adaptive control of a 2 DOF helicopter."""


# --- plant: parameters, linearisation, hover voltages; simulate: open-loop replay -------------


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
    import math
    from pathlib import Path

    import numpy as np

    from evoctl.datafile import INPUT_COLUMNS, SUFFIXES, DataTable, read_data, write_data
    from evoctl.errors import ConfigError, DataFileError
    from evoctl.plants.heli2dof import get_params, simulate
    from evoctl.plants.sensors import IDEAL_SENSORS, SensorConfig, measure_angles

    out_path = Path(out)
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


def _parse_bounds(specs: list[str]) -> dict[str, tuple[float, float]]:
    """``NAME=LOW:HIGH`` options into a bounds mapping (names checked by the library)."""
    from evoctl.errors import ConfigError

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
        60, "--population", help="Population size (offline default 60; the paper's on-line 10)."
    ),
    generations: int = typer.Option(
        150, "--generations", help="Generations (offline default 150; the paper's on-line 5)."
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
    import math
    from pathlib import Path

    import numpy as np
    from rich.progress import Progress

    from evoctl.datafile import read_data
    from evoctl.errors import ConfigError
    from evoctl.ident.fit import empirical_frequency_response
    from evoctl.ident.identify import identify, uniform_sample_time
    from evoctl.ident.preprocess import BandPass
    from evoctl.models.linear import from_params
    from evoctl.plants.heli2dof import get_params

    if structure not in ("paper", "extended"):
        raise ConfigError(f"--structure must be paper or extended, got {structure!r}")
    if plot is not None:
        parent = Path(plot).parent
        if not (parent if str(parent) else Path(".")).is_dir():
            raise ConfigError(f"--plot {plot}: directory {str(parent)!r} does not exist")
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


# --- plant-server: the simulated plant as a real-time HIL server over UDP ----------------------


@app.command("plant-server")
def plant_server_command(
    port: int = typer.Option(5860, "--port", help="UDP port; 0 picks a free one."),
    params: str = typer.Option(
        "quanser-2006", "--params", help="Parameter preset: quanser-2006 or reidentified."
    ),
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Address to bind; default 127.0.0.1 (this machine only)."
    ),
    allow_remote: bool = typer.Option(
        False, "--allow-remote", help="Allow a --host other than a loopback address."
    ),
    duration: float | None = typer.Option(
        None, "--duration", help="Stop by itself after this many seconds; default: until Ctrl-C."
    ),
    ts: float = typer.Option(0.01, "--ts", help="Sample period of the plant (s)."),
    watchdog: float = typer.Option(
        0.1, "--watchdog", help="Watchdog time (s): no fresh command for this long -> 0 V, latched."
    ),
) -> None:
    """Serve the simulated helicopter over UDP in real time, with a watchdog (network HIL).

    Every period the server applies the newest command, advances the plant and sends a
    measurement to the client (the address that armed it). With no fresh command for the
    watchdog time the motors go to 0 V until the client resets. Connect with
    ``evoctl run --plant udp://127.0.0.1:PORT``; the wire format is in evoctl.io.protocol.
    """
    import ipaddress
    import math

    from evoctl.errors import ConfigError
    from evoctl.io.server import PlantServer
    from evoctl.plants.heli2dof import Heli2DOF, get_params

    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration must be a finite time > 0 (s), got {duration}")
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback and not allow_remote:
        raise ConfigError(
            f"--host {host}: the plant server binds loopback addresses only (e.g. 127.0.0.1); "
            "pass --allow-remote to serve another network (the protocol has no authentication)"
        )
    plant = Heli2DOF(get_params(params))
    with PlantServer(plant, host=host, port=port, ts=ts, watchdog=watchdog) as server:
        bound_host, bound_port = server.address
        console.print(
            f"plant server listening on udp://{bound_host}:{bound_port} (params {params}, "
            f"Ts {ts * 1e3:g} ms, watchdog {watchdog * 1e3:g} ms)",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
        sys.stdout.flush()
        t0 = server.clock.now()
        try:
            server.serve(duration=duration)
        except KeyboardInterrupt:
            pass
        elapsed = server.clock.now() - t0
        console.print(
            f"served {server.periods} periods in {elapsed:.3f} s: {server.commands} commands, "
            f"{server.rejected} rejected, {server.trips} watchdog trips, "
            f"{server.overruns} overruns",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )


# --- tune: genetic PID tuning on a linear model (paper 3.3), optional check on the plant -------


def _gain_bounds(specs: list[str]) -> list[tuple[float, float]]:
    """Default gain bounds with ``NAME=LOW:HIGH`` overrides (NAME like pitch.kp)."""
    from evoctl.control.closed_loop import GENE_NAMES
    from evoctl.control.tune import DEFAULT_BOUNDS
    from evoctl.errors import ConfigError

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
    return bounds  # type: ignore[return-value]


def _metrics_dict(m: Any) -> dict[str, float | None]:
    import math

    keys = ("overshoot", "rise_time", "settling_time", "peak", "peak_time")
    return {k: (None if not math.isfinite(v) else float(v)) for k, v in zip(keys, m, strict=False)}


@app.command("tune")
def tune_command(
    model: str = typer.Option(..., "--model", help="Linear model JSON file (CONTRACT format)."),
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
    out: str | None = typer.Option(None, "--out", help="Write the gains to this JSON file."),
) -> None:
    """Tune the decoupled PID gains on a linear model with the genetic algorithm (paper 3.3).

    Prints the pitch and yaw gains in the form of eq. 6, u = kp (e + ki z + kd de/dt), their
    ITAE (eq. 9) in the reference scenario (from hover, steps of 10 deg pitch and 30 deg yaw and
    a 1 V load disturbance at 5 s, 1000 samples; see docs/tuning.md), T_C (the wall time of the
    genetic loop), the step metrics on the model and the go-live validation. --validate also runs
    the same steps on the nonlinear simulated plant from a settled hover, beside Quanser's
    FF+LQR+I controller.
    """
    import numpy as np
    from rich.table import Table

    from evoctl.control.closed_loop import ReferenceScenario
    from evoctl.control.gainsfile import gains_to_dict, write_gains
    from evoctl.control.tune import tune
    from evoctl.models.modelfile import read_model

    record = read_model(model)
    scenario = ReferenceScenario(ts=record.Ts)
    if validate:  # check the preset before the work
        from evoctl.plants.heli2dof import get_params

        plant_params = get_params(params)
    res = tune(
        record.model,
        rng=np.random.default_rng(seed),
        population_size=population,
        generations=generations,
        bounds=_gain_bounds(bound or []),
        scenario=scenario,
    )
    plant: dict[str, Any] | None = None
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
    if out is not None:
        write_gains(out, res.gains)
    if as_json:
        obj: dict[str, Any] = {
            "gains": gains_to_dict(res.gains),
            "itae": res.itae,
            "T_C": res.T_C,
            "metrics": {"pitch": _metrics_dict(res.run.pitch), "yaw": _metrics_dict(res.run.yaw)},
            "validation": res.validation.as_dict(),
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
    if validate:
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
    verdict = "passed" if v.passed else "failed: " + "; ".join(v.reasons)
    console.print(
        f"validation {verdict} (max |pole| {v.max_pole_modulus:.4f})",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    if out is not None:
        console.print(f"wrote the gains to {out}", highlight=False, markup=False)


@app.command("bench")
def bench_command(
    repeat: int = typer.Option(30, "--repeat", min=1, help="Timed instances per loop."),
    peers: bool = typer.Option(
        True, "--peers/--no-peers", help="Also time DEAP and PyGAD where installed."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Time one identification and one tuning instance at the paper's settings (Table 1)."""
    from rich.table import Table

    from evoctl import bench

    steps = ["identification", "tuning"] + (["peers"] if peers else [])
    timings: list[bench.Timing] = []
    with console.status("timing", spinner="dots") if not as_json else _nullcontext():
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
            _format_seconds(t.median),
            _format_seconds(t.p90),
            str(t.repeat),
            f"{paper[t.loop] / t.median:,.0f}x faster",
        )
    console.print(table)
    console.print(
        f"paper: T_M = {bench.PAPER_T_M:g} s, T_C = {bench.PAPER_T_C:g} s per instance "
        "(MATLAB, Pentium III 933 MHz); DEAP and PyGAD call evoctl's kernels per individual"
    )


def _nullcontext() -> Any:
    import contextlib

    return contextlib.nullcontext()


def _format_seconds(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.3f} ms"
    return f"{seconds:.3f} s"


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

    from evoctl.runtime.learner import LearnerConfig
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    if fast and realtime:
        raise ConfigError("--fast and --realtime exclude each other")
    mode: Literal["fast", "realtime"] = (
        "realtime" if realtime or (not fast and plant != "sim") else "fast"
    )
    if not (math.isfinite(budget) and budget > 0):
        raise ConfigError(f"--budget must be a factor > 0, got {budget!r}")
    spec = load_scenario(scenario)
    if out is not None:
        run_dir = Path(out)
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


# --- report, export: figures, HTML page and file exports of a run directory --------------------


@app.command("report")
def report_command(
    run_dir: str = typer.Argument(..., help="The run directory (meta.json, samples.arrows, ...)."),
    out: str | None = typer.Option(
        None, "--out", help="Output directory; RUN_DIR/report by default."
    ),
) -> None:
    """Write the figures and a self-contained report.html of a run."""
    from evoctl.report import build_report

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

    from evoctl.record.export import export_run

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        files = export_run(run_dir, format, out)
    for w in caught:
        err_console.print(f"warning: {w.message}", style="yellow", markup=False, soft_wrap=True)
    for path in files:
        console.print(str(path), markup=False, soft_wrap=True)
