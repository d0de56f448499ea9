import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from evoctl.clock import Clock, MonotonicClock, PeriodicSchedule, SimClock, missed_periods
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


@given(
    exponent=st.integers(-10, 0),
    t0=st.integers(-1000, 1000),
    work=st.lists(st.integers(0, 40), min_size=1, max_size=60),
)
def test_a_periodic_task_releases_on_its_grid_and_counts_what_it_missed(exponent, t0, work):
    # Periods and work times in quarters of a power-of-two period: exact in binary, so the
    # oracle's whole-number arithmetic is the schedule's.
    period = 2.0**exponent
    clock = SimClock(t0 * period)
    schedule = PeriodicSchedule(period)
    schedule.start(t0 * period)
    releases, missed = [], []
    for quarters in work:  # one period of the task: catch up, wait, work, done
        missed.append(schedule.catch_up(clock.now()))
        clock.sleep_until(schedule.next_release())
        releases.append(clock.now())
        clock.advance(quarters * period / 4)
        schedule.advance()
    # the oracle: the next release is the first grid point after the last at or after the
    # end of the work
    j, end, expect, skipped = 0, 0, [], []
    for quarters in work:
        nxt = max(j, -(-end // 4))
        skipped.append(nxt - j)
        expect.append((t0 + nxt) * period)
        j = nxt + 1
        end = nxt * 4 + quarters
    assert releases == expect
    assert missed == skipped
    assert schedule.overruns == sum(skipped)
    assert schedule.k == j
    trailing = 0
    for m in reversed(skipped):
        if not m:
            break
        trailing += 1
    assert schedule.consecutive == trailing


def test_a_schedule_refuses_a_bad_period_and_restarts():
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigError, match="period"):
            PeriodicSchedule(bad)
    s = PeriodicSchedule(0.01, t0=1.0)
    assert s.next_release() == 1.0
    assert s.catch_up(1.035) == 4  # 3.5 periods late: the next deadline ahead is 1.04
    assert (s.k, s.overruns, s.consecutive) == (4, 4, 1)
    s.on_time(3)
    assert (s.k, s.consecutive) == (7, 0)
    s.start(5.0, k=1)
    assert s.next_release() == 5.01 and s.overruns == 4
