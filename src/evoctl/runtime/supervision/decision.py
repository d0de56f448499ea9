"""The supervisor's decision record and the triggers of a retune."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from evoctl.errors import ConfigError
from evoctl.runtime.events import DECISION_KINDS, EventKind

__all__ = ["Decision", "Trigger"]


class Trigger(StrEnum):
    """Why a retune was asked for (the ``trigger`` of a ``retune`` event)."""

    START = "start"
    MODEL_REPLACED = "model replaced"
    TRACKING_DEGRADED = "tracking degraded"
    MODEL_DETERIORATED = "model deteriorated"
    OPERATOR = "operator"


@dataclass(frozen=True)
class Decision:
    """One decision of the supervisor: an event of docs/run-directory.md without its time.

    Attributes
    ----------
    kind : EventKind
        One of :data:`~evoctl.runtime.events.DECISION_KINDS` (a plain string such as
        ``"halt"`` is accepted and converted).
    reason : str
        For people, with the numbers.
    details : dict
        The event's details (JSON-ready).
    """

    kind: EventKind
    reason: str
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            kind = EventKind(self.kind)
        except ValueError:
            kind = None
        if kind not in DECISION_KINDS:
            raise ConfigError(
                f"not a decision kind: {self.kind!r} (one of {sorted(DECISION_KINDS)})"
            )
        object.__setattr__(self, "kind", kind)

    def as_dict(self) -> dict[str, Any]:
        """Return ``{"kind", "reason", "details"}``: an ``events.jsonl`` line without ``t``."""
        return {"kind": self.kind.value, "reason": self.reason, "details": dict(self.details)}

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Decision:
        """Inverse of :meth:`as_dict` (a ``t`` key, as in an events.jsonl line, is ignored).

        Raises
        ------
        ConfigError
            If ``kind`` is missing or not a decision kind, or ``details`` is not a mapping.
        """
        if "kind" not in doc:
            raise ConfigError("a decision needs a 'kind'")
        details = doc.get("details", {})
        if not isinstance(details, Mapping):
            raise ConfigError(f"decision details must be a mapping, got {details!r}")
        return cls(doc["kind"], str(doc.get("reason", "")), dict(details))
