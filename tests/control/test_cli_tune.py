"""``evoctl tune --model MODEL.json``: text and JSON output, --validate, clear errors."""

from __future__ import annotations

import json

import pytest

from evoctl.cli import main
from evoctl.cli.tune import _gain_bounds
from evoctl.control.gainsfile import read_gains
from evoctl.control.tune import DEFAULT_BOUNDS
from evoctl.errors import ConfigError
from evoctl.models.linear import from_params
from evoctl.models.modelfile import ModelRecord, write_model
from evoctl.plants.heli2dof import HeliParams


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.json"
    write_model(path, ModelRecord("paper", from_params(HeliParams()), 0.01))
    return path


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)


def test_json_output_has_the_contract_keys(capsys, model_file):
    obj = _json(capsys, ["tune", "--model", str(model_file), "--json", "--seed", "3"])
    assert obj["gains"]["form"] == "ideal"
    for axis in ("pitch", "yaw"):
        assert set(obj["gains"][axis]) == {"kp", "ki", "kd"}
        assert set(obj["metrics"][axis]) >= {"overshoot", "rise_time", "settling_time"}
    assert obj["itae"] > 0.0 and obj["T_C"] > 0.0
    assert obj["validation"]["passed"] is True and obj["validation"]["reasons"] == []
    assert obj["itae"] < obj["fallback_itae"]
    assert "plant" not in obj
    # Deterministic for a seed.
    again = _json(capsys, ["tune", "--model", str(model_file), "--json", "--seed", "3"])
    assert again["gains"] == obj["gains"] and again["itae"] == obj["itae"]


def test_validate_runs_the_plant_beside_the_baseline(capsys, model_file, tmp_path):
    out = tmp_path / "gains.json"
    obj = _json(
        capsys, ["tune", "--model", str(model_file), "--json", "--validate", "--out", str(out)]
    )
    plant = obj["plant"]
    assert plant["params"] == "quanser-2006"
    assert plant["pid"]["stable"] and plant["lqr"]["stable"]
    assert plant["pid"]["itae"] < plant["lqr"]["itae"]
    assert plant["pid"]["pitch"]["overshoot"] < 25.0
    g = read_gains(out)
    assert g.pitch.kp == obj["gains"]["pitch"]["kp"]


def test_text_output(capsys, model_file):
    assert main(["tune", "--model", str(model_file), "--validate", "--generations", "3"]) == 0
    text = capsys.readouterr().out
    for word in ("pitch", "yaw", "ITAE", "T_C", "LQR+I", "validation"):
        assert word in text


def test_bounds_option(capsys, model_file):
    obj = _json(
        capsys,
        ["tune", "--model", str(model_file), "--json", "--generations", "3",
         "--bound", "pitch.kp=0:40", "--bound", "yaw.kp=0:40"],
    )  # fmt: skip
    assert obj["gains"]["pitch"]["kp"] <= 40.0 and obj["gains"]["yaw"]["kp"] <= 40.0
    b = _gain_bounds(["yaw.kd=0:0.5"])
    assert b[5] == (0.0, 0.5) and b[0] == DEFAULT_BOUNDS[0]
    with pytest.raises(ConfigError, match="pitch.kp"):
        _gain_bounds(["kp=0:1"])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ('{"structure": "paper", "k11": 1}', "k12"),
        (
            '{"structure": "paper", "k11": 2.36, "k12": 0.08, "k21": 0.24, "k22": 0.79, '
            '"a_p": 9.3, "a_y": 3.5, "Ts": -1}',
            "Ts",
        ),
    ],
)
def test_bad_model_files(capsys, tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content, encoding="utf-8")
    assert main(["tune", "--model", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and message in captured.err


def test_missing_model_file(capsys, tmp_path):
    assert main(["tune", "--model", str(tmp_path / "none.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_bad_options(capsys, model_file):
    assert main(["tune", "--model", str(model_file), "--population", "1"]) == 2
    assert "population_size" in capsys.readouterr().err
    assert main(["tune", "--model", str(model_file), "--params", "nope", "--validate"]) == 2
    assert "preset" in capsys.readouterr().err
