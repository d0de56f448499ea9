"""The kinds of the events a run records in ``events.jsonl`` (docs/run-directory.md).

:class:`EventKind` is a :class:`~enum.StrEnum`: a member *is* its string (``EventKind.HALT ==
"halt"``), so the file keeps the plain strings its readers rely on while the code names each
kind once.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["DECISION_KINDS", "EventKind"]


class EventKind(StrEnum):
    """Every ``kind`` of an ``events.jsonl`` line (the table in docs/run-directory.md)."""

    START = "start"
    """The loop starts."""
    SCENARIO = "scenario"
    """A scenario event acts (set point, disturbance, plant change)."""
    INSTANCE = "instance"
    """One optimisation instance of the two genetic loops ends."""
    MODEL_REPLACED = "model_replaced"
    """The supervisor takes a new model."""
    RETUNE = "retune"
    """A tuning run is triggered."""
    GAINS_APPLIED = "gains_applied"
    """A validated gain set goes live."""
    GAINS_REJECTED = "gains_rejected"
    """A tuned gain set is refused, with every reason."""
    HALT = "halt"
    """The genetic loops stop: tracking is satisfactory."""
    RESUME = "resume"
    """The genetic loops restart: tracking or the model deteriorated."""
    FALLBACK_ENGAGED = "fallback_engaged"
    """The fallback controller takes over (envelope breached, stops near, operator)."""
    FALLBACK_RELEASED = "fallback_released"
    """The PID drives the plant again."""
    LEARNER_RESTARTED = "learner_restarted"
    """The learner process crashed or hung and is restarted."""
    LEARNER_GIVEN_UP = "learner_given_up"
    """The learner's restart limit was reached; the last good gains stay live."""
    OPERATOR = "operator"
    """An operator command was applied or refused."""
    FAULT = "fault"
    """The loop latched a fault."""
    END = "end"
    """The run ends."""


DECISION_KINDS = frozenset(
    {
        EventKind.MODEL_REPLACED,
        EventKind.RETUNE,
        EventKind.GAINS_APPLIED,
        EventKind.GAINS_REJECTED,
        EventKind.HALT,
        EventKind.RESUME,
        EventKind.FALLBACK_ENGAGED,
        EventKind.FALLBACK_RELEASED,
    }
)
"""The kinds the supervisor decides (:class:`evoctl.runtime.supervision.Decision`)."""
