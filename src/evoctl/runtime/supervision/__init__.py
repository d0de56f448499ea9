"""The supervisor's state machines, each owning one kind of decision.

- :mod:`~evoctl.runtime.supervision.models` -- model replacement (``model_replaced``).
- :mod:`~evoctl.runtime.supervision.gains` -- gain gating (``gains_applied`` /
  ``gains_rejected``).
- :mod:`~evoctl.runtime.supervision.tracking` -- evolving or halted (``halt`` / ``resume``,
  ``retune`` on degraded tracking).
- :mod:`~evoctl.runtime.supervision.fallback` -- the fallback hand-over (``fallback_engaged`` /
  ``fallback_released``).
- :mod:`~evoctl.runtime.supervision.schedule` -- when an instance runs and tunes (the retunes).

The per-sample rules of the tracking monitor and the fallback are compiled, in one place,
:mod:`~evoctl.runtime.supervision.rules`, which keeps both machines' state; the two classes word
its outcomes and take the operator's commands.

:class:`evoctl.runtime.supervisor.Supervisor` composes them and carries each decision's effects
on the other machines.
"""

from evoctl.runtime.supervision.config import SupervisorConfig
from evoctl.runtime.supervision.decision import Decision, Trigger
from evoctl.runtime.supervision.fallback import Fallback
from evoctl.runtime.supervision.gains import GainGate
from evoctl.runtime.supervision.models import (
    DEFAULT_REPLACE_IMPROVEMENT,
    MAX_MODEL_STEP,
    ModelChoice,
    ModelKeeper,
    should_replace,
)
from evoctl.runtime.supervision.schedule import TuningSchedule
from evoctl.runtime.supervision.tracking import Tracking

__all__ = [
    "DEFAULT_REPLACE_IMPROVEMENT",
    "MAX_MODEL_STEP",
    "Decision",
    "Fallback",
    "GainGate",
    "ModelChoice",
    "ModelKeeper",
    "SupervisorConfig",
    "Tracking",
    "Trigger",
    "TuningSchedule",
    "should_replace",
]
