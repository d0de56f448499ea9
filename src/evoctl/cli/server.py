"""``evoctl plant-server``: the simulated plant as a real-time HIL server over UDP."""

from __future__ import annotations

import sys

import typer

from evoctl.cli._app import app, console
from evoctl.errors import ConfigError


@app.command("plant-server")
def plant_server_command(
    port: int = typer.Option(
        5860, "--port", min=0, max=65535, help="UDP port; 0 picks a free one."
    ),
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

    from evoctl.cli._validate import MAX_DURATION, check_number
    from evoctl.io.server import PlantServer
    from evoctl.plants.heli2dof import Heli2DOF, get_params

    if duration is not None:
        check_number(duration, "--duration", 0.0, MAX_DURATION, lo_open=True, unit="s")
    check_number(ts, "--ts", 1e-4, 1.0, unit="s")
    check_number(watchdog, "--watchdog", 0.0, 10.0, lo_open=True, unit="s")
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
