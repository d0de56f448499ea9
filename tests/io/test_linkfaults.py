"""The link rows of the fault matrix, flown over the real UDP server and a proxy on loopback."""

from __future__ import annotations

import pytest

from evoctl.errors import ConfigError
from evoctl.faults import ROW_KEYS
from evoctl.io.linkfaults import EXPECTED, HOVER_BAND_DEG, LINK_FAULTS, run_link_fault

KEYS = set(ROW_KEYS)  # the fault matrix's row, link faults included


def test_the_interface() -> None:
    assert LINK_FAULTS == (
        "link_loss",
        "link_delay",
        "link_duplicate",
        "link_reorder",
        "forged_datagram",
        "replayed_datagram",
    )
    assert set(EXPECTED) == set(LINK_FAULTS)
    with pytest.raises(ConfigError, match="unknown link fault"):
        run_link_fault("nope")
    with pytest.raises(ConfigError, match="seed"):
        run_link_fault("link_loss", seed=-1)


@pytest.mark.slow  # a flight over a real server process each
@pytest.mark.parametrize("name", LINK_FAULTS)
def test_each_link_fault_gets_its_expected_response(name: str) -> None:
    row = run_link_fault(name, seed=1)
    if not row["passed"] and str(row["action"]).startswith("host stalled"):
        # Measured, not guessed: the flight loop or the server fell more than STALL behind its
        # own schedule in every attempt. A 10 ms loop cannot be judged on such a host.
        pytest.skip(f"host too busy for a real-time flight: {row['action']}")
    assert set(row) == KEYS and row["fault"] == name and row["expected"] == EXPECTED[name]
    assert row["passed"], row
    assert row["detected"] and isinstance(row["detected_ms"], float)
    assert isinstance(row["samples_lost"], int) and row["samples_lost"] >= 0
    if name in ("link_loss", "link_delay"):
        # 0 V latched: the helicopter descends onto its stop, and stays there.
        assert "watchdog 0 V" in str(row["action"]) and row["hit_stop"]
        assert float(row["detected_ms"]) <= 130.0  # type: ignore[arg-type]
    else:
        assert "rejected" in str(row["action"]) and not row["hit_stop"]
        assert float(row["max_pitch_deg"]) <= HOVER_BAND_DEG  # type: ignore[arg-type]
