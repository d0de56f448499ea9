"""An event line is json.dumps's text, byte for byte, with float vectors written by orjson."""

import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.record import _eventjson
from evoctl.record._eventjson import event_line
from evoctl.record.rundir import _json_default

# magnitudes on both sides of the range orjson writes as repr does, and the special values
_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-6, 1e-3).map(lambda x: x * 0.999),
    st.sampled_from(
        [
            0.0,
            -0.0,
            1e-4,
            math.nextafter(1e-4, 0.0),
            1e16,
            math.nextafter(1e16, 0.0),
            -1e16,
            5e-324,
            1.0,
            0.1,
        ]
    ),  # fmt: skip
    st.floats(-1e20, 1e20),
)
_TEXT = st.one_of(
    st.text(max_size=12),
    st.sampled_from(["\x000\x00", "\x001\x00", '"\\u0000', "nan, inf"]),  # placeholder-like
)


@st.composite
def _events(draw):
    vectors = draw(st.lists(st.lists(_FLOATS, max_size=25), max_size=4))
    details = {f"v{i}": np.array(v, dtype=np.float64) for i, v in enumerate(vectors)}
    details["reason"] = draw(_TEXT)
    details["x"] = draw(_FLOATS)
    details["nested"] = {"h": np.array(draw(st.lists(_FLOATS, max_size=5))), "n": None}
    details["ints"] = np.arange(draw(st.integers(0, 3)))  # not float64: the plain way
    return {"t": draw(_FLOATS), "kind": "instance", "reason": draw(_TEXT), "details": details}


@settings(max_examples=400, deadline=None)
@given(event=_events())
def test_event_line_is_json_dumps_text(event):
    assert event_line(event, _json_default) == json.dumps(event, default=_json_default) + "\n"


def test_histories_in_range_take_the_fast_encoder():
    assert _eventjson._FAST  # orjson installed and writing the probes as json does
    calls = []
    real = _eventjson._vector_text

    def spy(values):
        calls.append(len(values))
        return real(values)

    _eventjson._vector_text = spy
    try:
        event = {"details": {"best": np.array([-37.1, -37.1, -36.0]), "mean": np.zeros(2)}}
        line = event_line(event, _json_default)
    finally:
        _eventjson._vector_text = real
    assert calls == [3, 2]
    assert line == '{"details": {"best": [-37.1, -37.1, -36.0], "mean": [0.0, 0.0]}}\n'
