"""Plant I/O: the one seam between the control loop and a helicopter, simulated or remote.

- :mod:`evoctl.io.base`: the :class:`PlantIO` protocol, :class:`Sample`, the shared state
  machine and command validation (:class:`PlantIOBase`), the :func:`check_plant_io` contract;
- :mod:`evoctl.io.simulated`: :class:`SimulatedIO`, the in-process simulator on a clock;
- :mod:`evoctl.io.protocol`: the authenticated UDP datagrams of the network HIL link (version 2);
- :mod:`evoctl.io.auth`: key files, HMAC tags, session keys and the replay guard;
- :mod:`evoctl.io.network`: :class:`NetworkIO`, the UDP client, and ``clear_watchdog``
  (``evoctl plant-rearm``);
- :mod:`evoctl.io.server`: :class:`PlantServer`, the simulated plant as a HIL server with a
  latched watchdog (``evoctl plant-server``);
- :mod:`evoctl.io.linkfaults`: link faults injected by a UDP proxy, the link rows of the fault
  matrix;
- :mod:`evoctl.io.replay`: :class:`ReplayIO`, a recorded data file played back.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evoctl.io.base import (
        VOLTAGE_LIMITS,
        IOState,
        PlantIO,
        PlantIOBase,
        PlantIOContractError,
        Sample,
        check_plant_io,
    )
    from evoctl.io.network import NetworkIO, parse_udp_url
    from evoctl.io.replay import ReplayIO
    from evoctl.io.server import PlantServer
    from evoctl.io.simulated import SimulatedIO

# Imported on first use (PEP 562): a run on the simulator needs neither the network link nor
# the plant server nor the replay.
_WHERE = {
    "VOLTAGE_LIMITS": "base",
    "IOState": "base",
    "PlantIO": "base",
    "PlantIOBase": "base",
    "PlantIOContractError": "base",
    "Sample": "base",
    "check_plant_io": "base",
    "NetworkIO": "network",
    "parse_udp_url": "network",
    "ReplayIO": "replay",
    "PlantServer": "server",
    "SimulatedIO": "simulated",
}

__all__ = [
    "VOLTAGE_LIMITS",
    "IOState",
    "NetworkIO",
    "PlantIO",
    "PlantIOBase",
    "PlantIOContractError",
    "PlantServer",
    "ReplayIO",
    "Sample",
    "SimulatedIO",
    "check_plant_io",
    "parse_udp_url",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'evoctl.io' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"evoctl.io.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
