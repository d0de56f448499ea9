"""When an instance of the genetic loops runs and whether it tunes: the retune requests.

A retune is *pending* from its request until an instance takes it up, then *in flight* until the
instance's tuning result is reviewed (:meth:`TuningSchedule.tuning_done`). A request made while a
tuning is in flight does not queue a second one: that tuning runs on the newest model anyway (the
learner tunes on the model the supervisor keeps after the same instance's identification).
"""

from __future__ import annotations

from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision.decision import Decision, Trigger

__all__ = ["TuningSchedule"]


class TuningSchedule:
    """Instances at most every ``instance_interval`` s; the retune requests and their life.

    Parameters
    ----------
    instance_interval : float
        Least time between the starts of two instances (s).
    """

    def __init__(self, instance_interval: float) -> None:
        self._interval = instance_interval
        self.pending: Trigger | None = Trigger.START
        """Trigger of a retune not yet started."""
        self.in_flight: Trigger | None = None
        """Trigger of the retune the running instance tunes for."""
        self._instance_tunes = False
        self._last_instance: float | None = None
        self._announced = False

    @property
    def outstanding(self) -> bool:
        """Whether a retune is pending or in flight."""
        return self.pending is not None or self.in_flight is not None

    @property
    def announced(self) -> bool:
        """Whether the start's ``retune`` was returned (:meth:`announce_start`)."""
        return self._announced

    def announce_start(self) -> list[Decision]:
        """Return the start's ``retune`` the first time, then ``[]`` (pending from the start)."""
        if self._announced:
            return []
        self._announced = True
        return [Decision(EventKind.RETUNE, "start: first gains for the run", {"trigger": "start"})]

    def request(self, trigger: Trigger, why: str) -> Decision:
        """Ask for a retune (pending unless a tuning is in flight); return its ``retune``."""
        if self.in_flight is None:
            self.pending = trigger
        return Decision(EventKind.RETUNE, f"{trigger}: {why}", {"trigger": trigger.value})

    def start_instance(self, t: float, *, dwelling: bool) -> tuple[bool, bool]:
        """Return ``(run an instance now?, with tuning?)`` for a learner that is free at ``t``.

        A retune waits out the dwell time (``dwelling``): gains tuned now could not go live.
        A True answer commits: the pending retune, if tuned, is in flight from now on.
        """
        last = self._last_instance
        if last is not None and t - last < self._interval:
            return (False, False)
        self._last_instance = t
        tune = self.pending is not None and self.in_flight is None and not dwelling
        if tune:
            self.in_flight = self.pending
            self.pending = None
        self._instance_tunes = tune
        return (True, tune)

    def after_replacement(self) -> Decision:
        """Return the ``retune`` that goes with a model replacement.

        When the instance that replaced the model also tunes, it tuned on the new model: that
        tuning is the retune. Otherwise the next instance tunes.
        """
        if self._instance_tunes and self.in_flight is not None:
            self.in_flight = Trigger.MODEL_REPLACED
            return Decision(
                EventKind.RETUNE,
                "model replaced: tuned on the new model in this instance",
                {"trigger": Trigger.MODEL_REPLACED.value},
            )
        return self.request(Trigger.MODEL_REPLACED, "the next instance tunes")

    def tuning_done(self) -> Trigger | None:
        """End the tuning in flight; return its trigger."""
        trigger = self.in_flight
        self.in_flight = None
        self._instance_tunes = False
        return trigger

    def retry(self, trigger: Trigger | None) -> None:
        """Tune again later for ``trigger`` (a good candidate that came within the dwell)."""
        if trigger is not None and self.pending is None:
            self.pending = trigger
