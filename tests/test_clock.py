import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from evoctl.clock import Clock, MonotonicClock, SimClock, missed_periods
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


@given(
    late=st.floats(-1.0, 50.0, allow_nan=False),
    period=st.floats(1e-4, 1.0),
    deadline=st.floats(-1e3, 1e3),
)
def test_missed_periods_skips_to_the_first_deadline_ahead(late, period, deadline):
    now = deadline + late * period
    m = missed_periods(now, deadline, period)
    assert m >= 0
    if now <= deadline:
        assert m == 0
    else:  # the new deadline is ahead (up to rounding), the one before it was past
        assert deadline + m * period >= now - 1e-9 * period - 1e-12 * abs(now)
        assert m == 0 or deadline + (m - 1) * period < now


def test_missed_periods_counts_whole_periods_of_lateness_exactly():
    assert missed_periods(1.0, 1.0, 0.01) == 0
    assert missed_periods(1.005, 1.0, 0.01) == 1
    assert missed_periods(1.03, 1.0, 0.01) == 3  # 3 periods late, up to rounding: 3 missed
    assert missed_periods(1.0301, 1.0, 0.01) == 4
