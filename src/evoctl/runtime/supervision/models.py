"""Model replacement: which identified model the supervisor keeps (paper section 3.2).

The evolved model replaces the current one when its eq. 5 criterion on the *same* window is lower
by at least ``replace_improvement`` nat (:func:`should_replace`), it has no warnings and it stays
within :data:`MAX_MODEL_STEP` of the anchor model (the model at the start and at each halt).
:class:`ModelKeeper` holds the model, the anchor and whether the model is confirmed (rated and
fitting about as well as it ever did), which a halt needs. :class:`ModelChoice` is the rule
bound to the keeper's model, anchor and margin: the learner tunes, in the instance that
identified, on the model it keeps, and the keeper decides with the same rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from evoctl.ident.identify import IdentStep
from evoctl.models.linear import LinearModel, check_model
from evoctl.runtime.events import EventKind
from evoctl.runtime.supervision.decision import Decision

__all__ = [
    "DEFAULT_REPLACE_IMPROVEMENT",
    "MAX_MODEL_STEP",
    "ModelChoice",
    "ModelKeeper",
    "should_replace",
]

DEFAULT_REPLACE_IMPROVEMENT = 0.5
"""Default model-replacement margin (nat of eq. 5): the new model's prediction-error covariance
has a determinant at least ``1 - exp(-0.5)`` = 39 % smaller on the same window. Smaller margins
swap on the GA's noise (two models within 0.1-0.3 nat of each other predict alike); with 0.5 the
loop still follows a 30 % drop of K_pp within tens of instances (tests/runtime)."""


MAX_MODEL_STEP = 2.0
"""Largest factor by which the model's gains and rates may move away from the anchor model.

The anchor is the model at the start and at each halt
(:attr:`~evoctl.runtime.supervisor.Supervisor.anchor`). A genetic instance of the paper's size (10 x
5) on a window that straddles a change of the plant, or that holds the response to an unmeasured
disturbance torque, can find a model far off (k11 a quarter of its value, say) that fits that window
better than the running one, and a chain of such replacements would drift without bound; counting
the limit from the anchor keeps such outliers out while a real change (30 % on K_pp) is followed."""

_STEP_LIMITED = ("k11", "k22", "a_p", "a_y")


def should_replace(
    step: IdentStep,
    improvement: float = DEFAULT_REPLACE_IMPROVEMENT,
    current: LinearModel | None = None,
) -> bool:
    """Tell whether the evolved model is substantially better than the current one.

    True when ``step.criterion < step.current_criterion - improvement`` (both on the same
    window), or when no current model was rated (``current_criterion`` NaN) and the criterion is
    finite; never for a non-finite criterion, nor for a model with warnings (``step.warnings``:
    a transient left out, a poor fit, a parameter on its bound), nor, when ``current`` is given,
    for a model whose k11, k22, a_p or a_y differ from it by more than :data:`MAX_MODEL_STEP`
    times (the last guard).
    """
    c = float(step.criterion)
    if not math.isfinite(c) or step.warnings:
        return False
    if current is not None:
        for name in _STEP_LIMITED:
            new, old = getattr(step.model, name), getattr(current, name)
            if old > 0 and not (old / MAX_MODEL_STEP <= new <= old * MAX_MODEL_STEP):
                return False
    cur = float(step.current_criterion)
    if math.isnan(cur):
        return True
    return c < cur - improvement


@dataclass(frozen=True)
class ModelChoice:
    """The model-replacement rule bound to a model in use, its anchor and the margin.

    Attributes
    ----------
    model : LinearModel
        The model in use.
    anchor : LinearModel
        The model the step limit counts from (:attr:`ModelKeeper.anchor`).
    improvement : float
        The replacement margin on eq. 5 (nat).
    """

    model: LinearModel
    anchor: LinearModel
    improvement: float = DEFAULT_REPLACE_IMPROVEMENT

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", check_model(self.model))
        object.__setattr__(self, "anchor", check_model(self.anchor))
        object.__setattr__(self, "improvement", float(self.improvement))

    def replaces(self, step: IdentStep) -> bool:
        """Whether ``step``'s model replaces the model in use (:func:`should_replace`)."""
        return should_replace(step, self.improvement, self.anchor)

    def kept(self, step: IdentStep) -> LinearModel:
        """Return the model in use after ``step``: the evolved one if it replaces ``model``."""
        return step.model if self.replaces(step) else self.model


def model_dict(model: LinearModel) -> dict[str, float]:
    """Return the model as a ``model_replaced`` event's ``model`` (k11..a_y, floats)."""
    return {k: float(v) for k, v in model._asdict().items()}


class ModelKeeper:
    """The model in use, its anchor and whether identification confirms it.

    Parameters
    ----------
    model : LinearModel
        The model at the start (also the first anchor).
    replace_improvement : float
        Replacement margin on eq. 5 (nat).
    confirm_margin : float
        A rated model is confirmed while its criterion stays within this much (nat) of the best
        it reached (``SupervisorConfig.monitor_threshold``).
    """

    def __init__(self, model: LinearModel, replace_improvement: float, confirm_margin: float):
        self.model = check_model(model)
        self.anchor = self.model
        self._choice = ModelChoice(self.model, self.anchor, replace_improvement)
        self.confirmed = False
        self.best: float | None = None
        """The lowest criterion of the model in use so far (nat; None before a rating)."""
        self._improvement = replace_improvement
        self._margin = confirm_margin

    def choice(self) -> ModelChoice:
        """Return the replacement rule as it stands (the model in use, the anchor, the margin)."""
        return self._choice

    def anchor_here(self) -> None:
        """Count the step limit from the model in use from now on (at a halt)."""
        self.anchor = self.model
        self._choice = ModelChoice(self.model, self.anchor, self._improvement)

    def on_identification(self, step: IdentStep) -> Decision | None:
        """Replace the model if ``step``'s is substantially better; return ``model_replaced``.

        Otherwise the step rates the model in use: it is confirmed when it was rated and fits
        about as well as it ever did (a model that fits the newest windows markedly worse is not
        one to halt with).
        """
        prev = float(step.current_criterion)
        if not self._choice.replaces(step):
            best = self.best
            self.confirmed = math.isfinite(prev) and (best is None or prev <= best + self._margin)
            if math.isfinite(prev):
                self.best = prev if best is None else min(best, prev)
            return None
        self.model = check_model(step.model)
        self._choice = ModelChoice(self.model, self.anchor, self._improvement)
        self.confirmed = False
        self.best = float(step.criterion) if math.isfinite(step.criterion) else None
        reason = (
            f"criterion {step.criterion:.4g} < {prev:.4g} - {self._improvement:g}"
            if math.isfinite(prev)
            else f"criterion {step.criterion:.4g} (no rating of the previous model)"
        )
        return Decision(
            EventKind.MODEL_REPLACED,
            reason,
            {
                "model": model_dict(self.model),
                "criterion": float(step.criterion),
                "previous_criterion": prev if math.isfinite(prev) else None,
            },
        )
