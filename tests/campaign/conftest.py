"""Fixtures of the campaign tests: a short scenario and spec files."""

from __future__ import annotations

from pathlib import Path

import pytest

# Take-off, then a plant change at 6 s: a run takes about a second in fast mode.
SHORT_SCENARIO = """
duration = 12.0
description = "short campaign test"

[[events]]
t = 0.0
set = { pitch_ref_deg = 0.0, yaw_ref_deg = 0.0 }

[[events]]
t = 6.0
plant = { K_pp_scale = 0.8 }
"""


@pytest.fixture
def short_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT_SCENARIO)
    return path


@pytest.fixture
def write_spec(tmp_path: Path, short_scenario: Path):
    def write(body: str, name: str = "spec.toml") -> Path:
        path = tmp_path / name
        path.write_text(f'scenario = "{short_scenario.name}"\n' + body)
        return path

    return write
