import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError, DataFileError
from evoctl.models import (
    LinearModel,
    ModelRecord,
    from_params,
    model_from_dict,
    model_to_dict,
    read_model,
    write_model,
)
from evoctl.models.modelfile import TS_MAX, TS_MIN
from evoctl.plants.heli2dof import HeliParams

NOMINAL = from_params(HeliParams())
GOOD = {
    "structure": "paper",
    "k11": 2.3613,
    "k12": 0.07871,
    "k21": 0.24015,
    "k22": 0.78955,
    "a_p": 9.2602,
    "a_y": 3.4872,
    "Ts": 0.01,
}


def test_contract_example_reads(tmp_path):
    path = tmp_path / "model.json"
    path.write_text(json.dumps(GOOD))
    record = read_model(path)
    assert record == ModelRecord(
        "paper", LinearModel(2.3613, 0.07871, 0.24015, 0.78955, 9.2602, 3.4872), 0.01
    )


def test_written_file_has_the_contract_keys_in_order(tmp_path):
    path = tmp_path / "m.json"
    write_model(path, ModelRecord("extended", NOMINAL, 0.01))
    data = json.loads(path.read_text())
    assert list(data) == ["structure", "k11", "k12", "k21", "k22", "a_p", "a_y", "Ts"]
    assert data["structure"] == "extended" and data["Ts"] == 0.01
    assert read_model(path) == ModelRecord("extended", NOMINAL, 0.01)
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]  # no temporary file left


_finite = st.floats(allow_nan=False, allow_infinity=False)


@given(
    structure=st.sampled_from(["paper", "extended"]),
    values=st.lists(_finite, min_size=6, max_size=6),
    ts=st.floats(min_value=TS_MIN, max_value=TS_MAX),
)
def test_round_trip_is_exact(structure, values, ts):
    # Physical values (k11, k22, a_p, a_y > 0), which reading requires.
    k11, k12, k21, k22, a_p, a_y = values
    positive = [max(abs(v), 1e-300) for v in (k11, k22, a_p, a_y)]
    record = ModelRecord(
        structure, LinearModel(positive[0], k12, k21, positive[1], *positive[2:]), ts
    )
    text = json.dumps(model_to_dict(record))
    assert model_from_dict(json.loads(text)) == record


def test_extra_keys_are_ignored():
    assert model_from_dict(GOOD | {"fitness": 1e-3}).structure == "paper"


def test_integers_are_numbers():
    record = model_from_dict(GOOD | {"k11": 2, "Ts": 1})
    assert record.model.k11 == 2.0 and type(record.model.k11) is float and record.Ts == 1.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"structure": "Paper"}, r"'structure' must be one of \['extended', 'paper'\]"),
        ({"structure": 1}, "'structure' must be one of"),
        ({"k12": "0.1"}, "'k12' must be a finite number"),
        ({"a_y": None}, "'a_y' must be a finite number"),
        ({"k21": True}, "'k21' must be a finite number"),
        ({"a_p": math.nan}, "'a_p' must be a finite number"),
        ({"k11": 10**400}, "'k11' must be a finite number"),
        ({"Ts": 0.0}, "'Ts' must be in"),
        ({"Ts": -0.01}, "'Ts' must be in"),
        ({"Ts": 1e6}, "'Ts' must be in"),
        ({"k11": 0.0}, "'k11' must be > 0"),
        ({"k22": -0.5}, "'k22' must be > 0"),
        ({"a_p": 0.0}, "'a_p' must be > 0"),
        ({"a_y": -3.0}, "'a_y' must be > 0"),
    ],
)
def test_bad_fields_are_named(change, match):
    with pytest.raises(DataFileError, match=match):
        model_from_dict(GOOD | change)


@pytest.mark.parametrize("field", list(GOOD))
def test_missing_fields_are_named(field):
    data = {k: v for k, v in GOOD.items() if k != field}
    with pytest.raises(DataFileError, match=f"missing field '{field}'"):
        model_from_dict(data)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "not valid JSON"),
        ("{'structure': 'paper'}", "not valid JSON"),
        ("[1, 2]", "JSON object"),
        ('{"structure": "paper", "k11": NaN}', "'k11' must be a finite number"),
    ],
)
def test_bad_files_raise_data_file_errors(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(DataFileError, match=match) as info:
        read_model(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(DataFileError, match="cannot read"):
        read_model(tmp_path / "none.json")


def test_non_utf8_file(tmp_path):
    path = tmp_path / "bin.json"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(DataFileError, match="UTF-8"):
        read_model(path)


def test_invalid_record_writes_nothing(tmp_path):
    path = tmp_path / "m.json"
    with pytest.raises(ConfigError, match="structure"):
        write_model(path, ModelRecord("mine", NOMINAL, 0.01))
    with pytest.raises(ConfigError, match="a_y"):
        write_model(path, ModelRecord("paper", NOMINAL._replace(a_y=math.inf), 0.01))
    with pytest.raises(ConfigError, match="Ts"):
        write_model(path, ModelRecord("paper", NOMINAL, 0.0))
    assert list(tmp_path.iterdir()) == []


def test_unwritable_place(tmp_path):
    with pytest.raises(DataFileError, match="cannot write"):
        write_model(tmp_path / "no" / "such" / "m.json", ModelRecord("paper", NOMINAL, 0.01))


_POSITIVE = ("k11", "k22", "a_p", "a_y")


@settings(max_examples=60, deadline=None)
@given(
    field=st.sampled_from(_POSITIVE),
    value=st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
)
def test_non_physical_values_are_refused_with_the_field_named(field, value):
    with pytest.raises(DataFileError, match=f"'{field}' must be > 0"):
        model_from_dict(GOOD | {field: value})


@settings(max_examples=60, deadline=None)
@given(
    ts=st.floats(allow_nan=False, allow_infinity=False).filter(lambda v: not TS_MIN <= v <= TS_MAX)
)
def test_sample_times_outside_the_range_are_refused(ts):
    with pytest.raises(DataFileError, match="'Ts' must be in"):
        model_from_dict(GOOD | {"Ts": ts})


@settings(max_examples=30, deadline=None)
@given(
    k12=st.floats(-10.0, 10.0),
    k21=st.floats(-10.0, 10.0),
    ts=st.floats(TS_MIN, TS_MAX),
)
def test_cross_gains_of_either_sign_and_sane_sample_times_are_accepted(k12, k21, ts):
    record = model_from_dict(GOOD | {"k12": k12, "k21": k21, "Ts": ts})
    assert record.model.k12 == k12 and record.Ts == ts
