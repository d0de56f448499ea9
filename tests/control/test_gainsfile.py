"""Tests of the PID gains JSON file (evoctl.control.gainsfile)."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from evoctl.control.gainsfile import gains_from_dict, gains_to_dict, read_gains, write_gains
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.errors import ConfigError, DataFileError

finite = st.floats(allow_nan=False, allow_infinity=False)
pid_gains = st.builds(PIDGains, finite, finite, finite)


def test_contract_layout(tmp_path):
    gains = DecoupledGains(PIDGains(20.0, 1.0, 0.2), PIDGains(8.0, 0.5, 0.4))
    path = tmp_path / "gains.json"
    write_gains(path, gains)
    obj = json.loads(path.read_text())
    assert obj == {
        "form": "ideal",
        "pitch": {"kp": 20.0, "ki": 1.0, "kd": 0.2},
        "yaw": {"kp": 8.0, "ki": 0.5, "kd": 0.4},
        "validated": True,
    }
    assert read_gains(path) == gains
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


@given(pitch=pid_gains, yaw=pid_gains)
def test_round_trip_is_exact(pitch, yaw):
    gains = DecoupledGains(pitch, yaw)
    assert gains_from_dict(json.loads(json.dumps(gains_to_dict(gains)))) == gains


def test_integers_and_extra_keys_are_accepted():
    obj = {
        "form": "ideal",
        "pitch": {"kp": 20, "ki": 1, "kd": 0, "note": "x"},
        "yaw": {"kp": 8, "ki": 0.5, "kd": 0.4},
        "fitness": 1.23,
    }
    gains = gains_from_dict(obj)
    assert gains.pitch == PIDGains(20.0, 1.0, 0.0)
    assert isinstance(gains.pitch.kp, float)


def _good():
    return {
        "form": "ideal",
        "pitch": {"kp": 1, "ki": 1, "kd": 1},
        "yaw": {"kp": 1, "ki": 1, "kd": 1},
    }


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda o: o.pop("form"), "'form'"),
        (lambda o: o.update(form="parallel"), "'form'"),
        (lambda o: o.pop("yaw"), "'yaw'"),
        (lambda o: o.update(pitch=[1, 2, 3]), "'pitch'"),
        (lambda o: o["pitch"].pop("kd"), "'pitch.kd'"),
        (lambda o: o["yaw"].update(ki="1.0"), "'yaw.ki'"),
        (lambda o: o["yaw"].update(kp=True), "'yaw.kp'"),
        (lambda o: o["pitch"].update(kp=math.nan), "'pitch.kp'"),
        (lambda o: o["pitch"].update(ki=math.inf), "'pitch.ki'"),
    ],
)
def test_bad_fields_are_named(mutate, field):
    obj = _good()
    mutate(obj)
    with pytest.raises(DataFileError, match=field):
        gains_from_dict(obj)


def test_bad_files(tmp_path):
    with pytest.raises(DataFileError, match="cannot read"):
        read_gains(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataFileError, match="not valid JSON"):
        read_gains(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(DataFileError, match="JSON object"):
        read_gains(bad)
    bad.write_text('{"form": "ideal", "pitch": {"kp": NaN, "ki": 1, "kd": 1}, "yaw": {}}')
    with pytest.raises(DataFileError, match="pitch.kp"):
        read_gains(bad)


def test_write_rejects_non_finite_gains_and_changes_nothing(tmp_path):
    path = tmp_path / "gains.json"
    good = DecoupledGains(PIDGains(1.0, 1.0, 1.0), PIDGains(2.0, 2.0, 2.0))
    write_gains(path, good)
    with pytest.raises(ConfigError, match="yaw.kd"):
        write_gains(path, DecoupledGains(PIDGains(1.0, 1.0, 1.0), PIDGains(1.0, 1.0, math.nan)))
    assert read_gains(path) == good
