"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator, so that every test is deterministic."""
    return np.random.default_rng(20260101)


def _hypothesis_without_deadlines() -> None:
    # A wall-clock deadline per example fails a correct test on a loaded machine (the first call
    # may also compile a kernel); the tests bound their work by max_examples instead.
    from hypothesis import settings

    settings.register_profile("evoctl", deadline=None)
    settings.load_profile("evoctl")


_hypothesis_without_deadlines()
