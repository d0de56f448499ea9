"""The real-time runtime: control loop, latest-value mailboxes, sample window, scenarios.

- :mod:`evoctl.runtime.loop`: :class:`ControlLoop` (absolute deadlines, overruns, guard, stats).
- :mod:`evoctl.runtime.mailbox`: :class:`LatestValueMailbox`, :class:`GainSet` (gains to the loop,
  never blocking).
- :mod:`evoctl.runtime.window`: :class:`SharedWindow` (the last N samples for a learner process).
- :mod:`evoctl.runtime.scenario`: :class:`Scenario`, :func:`load_scenario` (docs/file-formats.md).
"""

from evoctl.runtime.loop import ControlLoop, LoopStats
from evoctl.runtime.mailbox import GainSet, LatestValueMailbox
from evoctl.runtime.scenario import BUILTIN_SCENARIOS, Scenario, load_scenario, parse_scenario
from evoctl.runtime.window import SharedWindow, WindowSnapshot

__all__ = [
    "BUILTIN_SCENARIOS",
    "ControlLoop",
    "GainSet",
    "LatestValueMailbox",
    "LoopStats",
    "Scenario",
    "SharedWindow",
    "WindowSnapshot",
    "load_scenario",
    "parse_scenario",
]
