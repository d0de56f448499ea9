import math

import pytest

from evoctl.clock import Clock, MonotonicClock, SimClock
from evoctl.errors import ConfigError


def test_simclock_sleep_and_advance():
    c = SimClock(1.0)
    assert isinstance(c, Clock)
    c.sleep_until(2.5)
    assert c.now() == 2.5
    c.sleep_until(1.0)  # the past: no move back
    assert c.now() == 2.5
    c.advance(0.25)
    assert c.now() == 2.75
    with pytest.raises(ConfigError, match="advance"):
        c.advance(-1.0)
    with pytest.raises(ConfigError, match="t0"):
        SimClock(math.nan)


def test_monotonic_clock_is_monotonic_and_reaches_deadline():
    c = MonotonicClock()
    assert isinstance(c, Clock)
    t = [c.now() for _ in range(1000)]
    assert all(b >= a for a, b in zip(t, t[1:], strict=False))
    target = c.now() + 0.002
    c.sleep_until(target)
    assert c.now() >= target
    c.sleep_until(c.now() - 1.0)  # past deadline returns at once
    c.sleep_until(math.nan)
    with pytest.raises(ConfigError, match="spin_s"):
        MonotonicClock(spin_s=1.0)
