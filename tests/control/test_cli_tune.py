"""``evoctl tune --model MODEL.json``: text and JSON output, --validate, clear errors."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evoctl.cli import main
from evoctl.cli.tune import _gain_bounds
from evoctl.control.gainsfile import gains_validated, read_gains
from evoctl.control.tune import DEFAULT_BOUNDS, GAIN_LIMITS
from evoctl.errors import ConfigError
from evoctl.models.linear import from_params
from evoctl.models.modelfile import TS_MAX, TS_MIN, ModelRecord, write_model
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
    assert plant["pid"]["pitch"]["overshoot"] < 60.0  # noise-aware: less damping (docs)
    g = read_gains(out)
    assert g.pitch.kp == obj["gains"]["pitch"]["kp"]


def test_text_output(capsys, model_file):
    assert main(["tune", "--model", str(model_file), "--validate"]) == 0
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


_GOOD_MODEL = {
    "structure": "paper", "k11": 2.36, "k12": 0.08, "k21": 0.24, "k22": 0.79,
    "a_p": 9.3, "a_y": 3.5, "Ts": 0.01,
}  # fmt: skip
_HYP = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@_HYP
@given(
    change=st.one_of(
        st.tuples(
            st.sampled_from(["k11", "k22", "a_p", "a_y"]),
            st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
        ),
        st.tuples(
            st.just("Ts"),
            st.floats(allow_nan=False, allow_infinity=False).filter(
                lambda v: not TS_MIN <= v <= TS_MAX
            ),
        ),
    )
)
def test_non_physical_models_exit_2_naming_the_field_and_write_nothing(capsys, tmp_path, change):
    field, value = change
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_GOOD_MODEL | {field: value}), encoding="utf-8")
    out = tmp_path / "gains.json"
    out.unlink(missing_ok=True)
    assert main(["tune", "--model", str(path), "--json", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and f"'{field}'" in captured.err
    assert not out.exists()


_GENES = ["pitch.kp", "pitch.ki", "pitch.kd", "yaw.kp", "yaw.ki", "yaw.kd"]


def _bad_bounds():
    gene = st.sampled_from(range(6))
    finite = st.floats(-1e300, 1e300)
    negative_low = st.tuples(gene, st.floats(max_value=-1e-9, min_value=-1e300), st.just(1.0))
    inverted = st.tuples(gene, st.just(0.5), st.floats(-1e300, 0.5))
    too_high = st.tuples(gene, st.just(0.0), st.floats(min_value=2001.0, max_value=1e308))
    special = st.tuples(
        gene, st.sampled_from([0.0, float("nan")]), st.sampled_from([float("inf"), float("nan")])
    )
    del finite
    return st.one_of(negative_low, inverted, too_high, special)


@_HYP
@given(bad=_bad_bounds())
def test_bad_bounds_exit_2_naming_the_gain_before_any_compute(capsys, model_file, tmp_path, bad):
    index, low, high = bad
    out = tmp_path / "gains.json"
    out.unlink(missing_ok=True)
    argv = ["tune", "--model", str(model_file), "--out", str(out)]
    assert main([*argv, "--bound", f"{_GENES[index]}={low!r}:{high!r}"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and _GENES[index] in captured.err
    assert not out.exists()


def test_the_gain_limits_are_documented_bounds():
    assert _gain_bounds([f"pitch.kp=0:{GAIN_LIMITS[0]}"])[0] == (0.0, GAIN_LIMITS[0])
    with pytest.raises(ConfigError, match="pitch.kd"):
        _gain_bounds([f"pitch.kd=0:{GAIN_LIMITS[2] * 2}"])


# Bounds so low that no gain set holds the loop with a margin: validation must fail.
_HOPELESS = ["--bound", "pitch.kp=0:0.01", "--bound", "yaw.kp=0:0.01", "--generations", "2"]


def test_gains_that_fail_validation_are_refused(capsys, model_file, tmp_path):
    out = tmp_path / "gains.json"
    argv = ["tune", "--model", str(model_file), "--json", "--out", str(out), *_HOPELESS]
    assert main(argv) == 2
    captured = capsys.readouterr()
    obj = json.loads(captured.out)
    assert obj["validated"] is False and obj["failures"]
    assert "failed validation" in captured.err and "nothing written" in captured.err
    assert not out.exists()
    # Without --out the verdict is the same.
    assert main(["tune", "--model", str(model_file), *_HOPELESS]) == 2
    assert "failed validation" in capsys.readouterr().err


def test_force_writes_failed_gains_marked_unvalidated(capsys, model_file, tmp_path):
    out = tmp_path / "gains.json"
    argv = ["tune", "--model", str(model_file), "--out", str(out), "--force", *_HOPELESS]
    assert main(argv) == 0
    assert "validated" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["validated"] is False and gains_validated(data) is False
    assert read_gains(out).pitch.kp <= 0.01  # still a readable gains file
    # --force means nothing without a file to write, and is refused before any compute.
    assert main(["tune", "--model", str(model_file), "--force"]) == 2
    assert "--out" in capsys.readouterr().err


def test_validated_gains_are_marked_and_old_files_still_read(capsys, model_file, tmp_path):
    out = tmp_path / "gains.json"
    assert main(["tune", "--model", str(model_file), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["validated"] is True
    del data["validated"]  # a file written before the key existed
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data))
    assert gains_validated(json.loads(old.read_text())) is True
    assert read_gains(old) == read_gains(out)


def test_an_unwritable_out_is_refused_before_any_compute(capsys, model_file, tmp_path):
    out = tmp_path / "no" / "such" / "gains.json"
    assert main(["tune", "--model", str(model_file), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "does not exist" in captured.err
