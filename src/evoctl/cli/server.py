"""``evoctl plant-server`` and ``evoctl plant-rearm``: the HIL server and its re-arm.

``plant-server`` serves the simulated plant in real time over the authenticated UDP link;
``plant-rearm`` is the operator's explicit clear of a latched watchdog trip.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from evoctl.cli._app import app, console
from evoctl.errors import ConfigError


def _say(text: str) -> None:
    console.print(text, highlight=False, markup=False, soft_wrap=True)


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
        False, "--allow-remote", help="Allow a --host other than a loopback (needs --key-file)."
    ),
    key_file: str | None = typer.Option(
        None,
        "--key-file",
        help="Key file (made, mode 0600, if missing); default ~/.config/evoctl/plant.key.",
    ),
    duration: float | None = typer.Option(
        None, "--duration", help="Stop by itself after this many seconds; default: until Ctrl-C."
    ),
    ts: float = typer.Option(0.01, "--ts", help="Sample period of the plant (s)."),
    watchdog: float = typer.Option(
        0.1, "--watchdog", help="Watchdog time (s): no fresh command for this long -> 0 V, latched."
    ),
) -> None:
    """Serve the simulated helicopter over an authenticated UDP link, with a watchdog.

    Every datagram is signed with the key in the key file (HMAC-SHA256, per-session replay
    check). Every period the server applies the newest command, advances the plant and sends
    a measurement to its client. With no fresh command for the watchdog time the motors go to
    0 V and stay there until an operator runs ``evoctl plant-rearm``. Connect with
    ``evoctl run --plant udp://127.0.0.1:PORT --key-file PATH``; the wire format is in
    docs/protocol.md.
    """
    import ipaddress

    from evoctl.cli._validate import MAX_DURATION, check_number
    from evoctl.io.auth import load_or_create_key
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
            "pass --allow-remote --key-file PATH to serve another network"
        )
    if not loopback and key_file is None:
        raise ConfigError(
            "--allow-remote needs --key-file PATH: the key file that clients on other hosts "
            "must hold (copy it to them over a secure channel)"
        )
    plant = Heli2DOF(get_params(params))
    key, path, created = load_or_create_key(None if key_file is None else Path(key_file))
    try:
        server = PlantServer(plant, key=key, host=host, port=port, ts=ts, watchdog=watchdog)
    except BaseException:
        if created:  # nothing written on error: a key made a moment ago has no holder yet
            path.unlink(missing_ok=True)
        raise
    with server:
        bound_host, bound_port = server.address
        if created:
            _say(f"made a new key file {path} (mode 0600); clients need a copy of it")
        _say(
            f"plant server listening on udp://{bound_host}:{bound_port} (params {params}, "
            f"Ts {ts * 1e3:g} ms, watchdog {watchdog * 1e3:g} ms, key file {path})"
        )
        sys.stdout.flush()
        t0 = server.clock.now()
        try:
            server.serve(duration=duration)
        except KeyboardInterrupt:
            pass
        elapsed = server.clock.now() - t0
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(server.rejections.items()))
        _say(
            f"served {server.periods} periods in {elapsed:.3f} s: {server.commands} commands, "
            f"{server.rejected} rejected{f' ({reasons})' if reasons else ''}, "
            f"{server.trips} watchdog trips, {server.overruns} overruns"
        )


@app.command("plant-rearm")
def plant_rearm_command(
    plant: str = typer.Argument(..., help="The plant server, udp://HOST:PORT."),
    key_file: str | None = typer.Option(
        None, "--key-file", help="The server's key file; default ~/.config/evoctl/plant.key."
    ),
) -> None:
    """Clear a plant server's latched watchdog trip (the operator's explicit re-arm).

    The server stays disarmed at 0 V; the next ``evoctl run`` arms it.
    """
    from evoctl.io.auth import load_key
    from evoctl.io.network import clear_watchdog, parse_udp_url

    host, port = parse_udp_url(plant)
    key = load_key(None if key_file is None else Path(key_file))
    was_tripped, _ = clear_watchdog(host, port, key=key)
    if was_tripped:
        _say(f"cleared the watchdog trip of {plant}: disarmed at 0 V, the next run arms it")
    else:
        _say(f"{plant} had not tripped: disarmed at 0 V, the next run arms it")
