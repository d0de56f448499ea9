import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.clock import SimClock
from evoctl.control.pid import DecoupledPID
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import Heli2DOF, HeliParams
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.scenario import (
    BUILTIN_SCENARIOS,
    DisturbanceEvent,
    PlantEvent,
    SetEvent,
    load_scenario,
    parse_scenario,
)
from tests.runtime.fakes import HeliIO

DOC = """
duration = 30.0
[plant]
params = "quanser-2006"
K_pp = 0.21
[[events]]
t = 12.0
plant = { K_pp_scale = 0.5 }
[[events]]
t = 0.0
set = { pitch_ref_deg = 5.0, yaw_ref_deg = -10.0 }
[[events]]
t = 5.0
set = { yaw_ref_deg = 20.0 }
[[events]]
t = 8.0
disturbance = { axis = "yaw", torque = -0.3, duration = 0.5 }
[excitation]
kind = "multisine"
amplitude_pitch = 0.2
amplitude_yaw = 0.1
"""


def test_parse_document_and_queries():
    sc = parse_scenario(tomllib.loads(DOC), "x")
    assert sc.duration == 30.0
    assert [type(e) for e in sc.events] == [SetEvent, SetEvent, DisturbanceEvent, PlantEvent]
    assert sc.params().K_pp == 0.21
    assert sc.reference_at(-1.0) == (0.0, 0.0)
    assert sc.reference_at(1.0) == pytest.approx((math.radians(5), math.radians(-10)))
    assert sc.reference_at(6.0) == pytest.approx((math.radians(5), math.radians(20)))
    assert sc.disturbance_at(8.2) == (0.0, -0.3)
    assert sc.disturbance_at(8.5) == (0.0, 0.0)
    assert sc.params_at(11.0).K_pp == 0.21
    assert sc.params_at(12.0).K_pp == pytest.approx(0.105)
    assert [e.t for e in sc.events_between(5.0, 12.0)] == [5.0, 8.0]
    exc = sc.excitation.signal(1000, 0.01, np.random.default_rng(0))
    assert exc.shape == (1000, 2)
    assert np.abs(exc[:, 0]).max() == pytest.approx(0.2)
    assert np.abs(exc[:, 1]).max() == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ("", "duration"),
        ("duration = -1.0", "duration"),
        ("duration = 10.0\nfoo = 1", "unknown key 'foo'.*allowed: duration"),
        ("duration = 10.0\n[plant]\nparams = 'nope'", "plant.params.*quanser-2006"),
        ("duration = 10.0\n[plant]\nK_xx = 1.0", "unknown key 'K_xx'"),
        ("duration = 10.0\n[plant]\nK_pp = -1.0", "K_pp"),
        ("duration = 10.0\n[[events]]\nset = {pitch_ref_deg = 1.0}", "missing key 't'"),
        ("duration = 10.0\n[[events]]\nt = 11.0\nset = {pitch_ref_deg = 1.0}", "events\\[0\\].t"),
        ("duration = 10.0\n[[events]]\nt = 1.0", "exactly one of set, disturbance, plant"),
        ("duration = 10.0\n[[events]]\nt = 1.0\nset = {pitch_ref_deg = 80.0}", "pitch_ref_deg"),
        ("duration = 10.0\n[[events]]\nt = 1.0\nset = {roll = 1.0}", "unknown key 'roll'"),
        (
            "duration = 10.0\n[[events]]\nt = 1.0\n"
            "disturbance = {axis = 'roll', torque = 0.1, duration = 1.0}",
            "axis.*pitch, yaw",
        ),
        (
            "duration = 10.0\n[[events]]\nt = 1.0\ndisturbance = {axis = 'yaw', torque = 0.1}",
            "missing key 'duration'",
        ),
        ("duration = 10.0\n[[events]]\nt = 1.0\nplant = {K_xx_scale = 0.5}", "K_pp_scale"),
        ("duration = 10.0\n[[events]]\nt = 1.0\nplant = {K_pp_scale = 0.0}", "K_pp_scale"),
        ("duration = 10.0\n[excitation]\nkind = 'chirp'", "prbs, multisine, none"),
        ("duration = 10.0\n[excitation]\namplitude_yaw = 9.0", "amplitude_yaw"),
    ],
)
def test_invalid_documents_name_the_key(doc, match):
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(doc))


def test_load_builtins_and_files(tmp_path):
    for name in BUILTIN_SCENARIOS:
        sc = load_scenario(name)
        assert sc.name == name and sc.duration > 0 and sc.events
        for e in sc.events:
            if isinstance(e, SetEvent):
                assert e.pitch_ref is None or abs(e.pitch_ref) <= math.radians(20)
                assert e.yaw_ref is None or abs(e.yaw_ref) <= math.radians(60)
    assert load_scenario("paper").duration == 120.0
    pc = load_scenario("plant-change")
    base = pc.params()
    after = pc.params_at(pc.duration)
    assert after.K_pp == pytest.approx(0.7 * base.K_pp)
    assert after.B_y == pytest.approx(1.5 * base.B_y)
    f = tmp_path / "mine.toml"
    f.write_text(DOC)
    assert load_scenario(f).name == "mine"
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="unknown scenario 'nope'.*takeoff"):
        load_scenario("nope")


finite = st.floats(-1e3, 1e3, allow_nan=False)
set_tables = st.fixed_dictionaries(
    {},
    optional={"pitch_ref_deg": st.floats(-38, 38), "yaw_ref_deg": st.floats(-300, 300)},
).filter(bool)
dist_tables = st.fixed_dictionaries(
    {
        "axis": st.sampled_from(["pitch", "yaw"]),
        "torque": st.floats(-5, 5),
        "duration": st.floats(0.01, 10),
    }
)
plant_tables = st.dictionaries(
    st.sampled_from([f"{n}_scale" for n in HeliParams._fields]), st.floats(0.1, 10), min_size=1
)


@st.composite
def valid_docs(draw):
    duration = draw(st.floats(1.0, 500.0))
    events = []
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["set", "disturbance", "plant"]))
        table = {"set": set_tables, "disturbance": dist_tables, "plant": plant_tables}[kind]
        events.append({"t": draw(st.floats(0.0, duration)), kind: draw(table)})
    doc = {"duration": duration, "events": events}
    if draw(st.booleans()):
        doc["excitation"] = {
            "kind": draw(st.sampled_from(["prbs", "multisine", "none"])),
            "amplitude_pitch": draw(st.floats(0, 3)),
        }
    return doc


@settings(max_examples=150, deadline=None)
@given(valid_docs())
def test_valid_documents_parse(doc):
    sc = parse_scenario(doc)
    assert len(sc.events) == len(doc["events"])
    ts = [e.t for e in sc.events]
    assert ts == sorted(ts)
    for t in (0.0, sc.duration / 2, sc.duration):
        p, y = sc.reference_at(t)
        assert math.isfinite(p) and math.isfinite(y)
        assert all(math.isfinite(v) for v in sc.disturbance_at(t))
        sc.params_at(t)


junk = st.one_of(finite, st.text(max_size=5), st.booleans(), st.none().map(lambda _: [1]))


@settings(max_examples=200, deadline=None)
@given(valid_docs(), st.data())
def test_mutated_documents_parse_or_raise_config_error(doc, data):
    # Replace one value anywhere (or add a stray key) and parse: a Scenario or a ConfigError,
    # never another exception.
    target = data.draw(st.sampled_from(["top", "event", "stray"]))
    if target == "top":
        doc["duration"] = data.draw(junk)
    elif target == "event" and doc["events"]:
        ev = data.draw(st.sampled_from(doc["events"]))
        key = data.draw(st.sampled_from(sorted(ev)))
        ev[key] = data.draw(st.one_of(junk, st.dictionaries(st.text(max_size=4), junk)))
    else:
        doc[data.draw(st.text(min_size=1, max_size=6))] = data.draw(junk)
    try:
        sc = parse_scenario(doc)
    except ConfigError:
        return
    assert sc.duration > 0


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtins_are_handled_by_a_pid_on_the_nominal_plant(name):
    sc = load_scenario(name)
    ts = 0.01
    clock = SimClock()
    plant = Heli2DOF(sc.params())
    rows = []
    loop = ControlLoop(
        HeliIO(plant, clock, ts),
        DecoupledPID(FALLBACK_GAINS, ts),
        clock,
        Ts=ts,
        reference=sc.reference_at,
        excitation=sc.excitation.signal(1000, ts, np.random.default_rng(3)),
        hook=lambda row: rows.append(row.copy()),
    )
    params = sc.params()
    n = round(sc.duration / ts)
    for k in range(n):
        t = k * ts
        tau = sc.disturbance_at(t)
        plant.apply_disturbance(*tau)
        p = sc.params_at(t)
        if p != params:
            plant.set_params(p)
            params = p
        assert loop.step()
    r = np.array(rows)
    t = r[:, 0]
    e = np.degrees(np.abs(r[:, 5:7] - r[:, 3:5]))
    # hover reached after the take-off, and back within 3 deg 9 s after every event (or just
    # before the next one)
    times = sorted({ev.t for ev in sc.events} | {sc.duration})
    checkpoints = [min(10.0, times[1] - ts)]
    checkpoints += [min(a + 9.0, b - ts) for a, b in zip(times[1:], times[2:], strict=False)]
    for tc in checkpoints:
        k = np.searchsorted(t, min(tc, sc.duration - ts))
        assert np.all(e[k] < 3.0), (tc, e[k])


# -- faults, physical ranges and the to_doc round trip ----------------------------------------

fault_tables = st.one_of(
    st.fixed_dictionaries(
        {
            "target": st.sampled_from(["pitch_sensor", "yaw_sensor"]),
            "kind": st.sampled_from(["off", "stuck", "nan", "garbage"]),
            "duration": st.floats(0.001, 100),
        }
    ),
    st.fixed_dictionaries(
        {"target": st.sampled_from(["pitch_sensor", "yaw_sensor"]), "kind": st.just("jump")},
        optional={"duration": st.floats(0.001, 10), "offset_deg": st.floats(-3600, 3600)},
    )
    .filter(lambda d: math.radians(d.get("offset_deg", 1.0)) != 0.0)
    .map(lambda d: {"duration": 1.0, **d}),
    st.fixed_dictionaries(
        {
            "target": st.just("yaw_sensor"),
            "kind": st.just("delayed"),
            "duration": st.floats(0.01, 10),
            "delay": st.floats(1e-3, 1.0),
        }
    ),
    st.fixed_dictionaries(
        {
            "target": st.just("pitch_sensor"),
            "kind": st.just("intermittent"),
            "duration": st.floats(0.01, 10),
            "every": st.integers(2, 1000),
        }
    ),
    st.fixed_dictionaries(
        {
            "target": st.sampled_from(["pitch_motor", "yaw_motor"]),
            "kind": st.just("loss"),
            "duration": st.floats(0.01, 10),
            "scale": st.floats(0.0, 1.0),
        }
    ),
    st.fixed_dictionaries(
        {
            "target": st.sampled_from(["pitch_motor", "yaw_motor"]),
            "kind": st.just("stuck"),
            "duration": st.floats(0.01, 10),
        },
        optional={"voltage": st.floats(-24, 24)},
    ),
)


@st.composite
def full_docs(draw):
    doc = draw(valid_docs())
    for _ in range(draw(st.integers(0, 3))):
        doc["events"].append(
            {"t": draw(st.floats(0.0, doc["duration"])), "fault": draw(fault_tables)}
        )
    if draw(st.booleans()):
        doc["description"] = draw(st.text(max_size=20))
    if draw(st.booleans()):
        doc["plant"] = {
            "params": draw(st.sampled_from(["quanser-2006", "reidentified"])),
            "K_pp": draw(st.floats(0.03, 0.5)),
        }
    return doc


@settings(max_examples=150, deadline=None)
@given(full_docs())
def test_to_doc_round_trips(doc):
    s = parse_scenario(doc)
    assert parse_scenario(s.to_doc()) == s


def test_fault_events_parse_with_defaults_and_si_units():
    sc = parse_scenario(
        tomllib.loads(
            """
duration = 10.0
[[events]]
t = 3.0
fault = { target = "pitch_sensor", kind = "jump", duration = 0.5 }
[[events]]
t = 4.0
fault = { target = "yaw_motor", kind = "loss", duration = 1.0, scale = 0.3 }
[[events]]
t = 5.0
fault = { target = "pitch_sensor", kind = "intermittent", duration = 1.0 }
"""
        )
    )
    jump, loss, inter = sc.faults
    assert jump.value == pytest.approx(2 * math.pi) and jump.active(3.2) and not jump.active(3.5)
    assert loss.value == 0.3 and inter.value == 2.0


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        ('{ target = "nose", kind = "nan", duration = 1.0 }', "target"),
        ('{ target = "pitch_motor", kind = "nan", duration = 1.0 }', "kind"),
        ('{ target = "pitch_sensor", kind = "nan" }', "duration"),
        ('{ target = "pitch_sensor", kind = "nan", duration = 0.0 }', "duration"),
        ('{ target = "pitch_sensor", kind = "nan", duration = 1.0, scale = 2 }', "scale"),
        ('{ target = "pitch_motor", kind = "loss", duration = 1.0, scale = 2.0 }', "scale"),
        ('{ target = "pitch_motor", kind = "stuck", duration = 1.0, voltage = 30 }', "voltage"),
        ('{ target = "pitch_sensor", kind = "intermittent", duration = 1, every = 1 }', "every"),
        ('{ target = "pitch_sensor", kind = "jump", duration = 1.0, offset_deg = 0 }', "offset"),
        ('{ target = "pitch_sensor", kind = "jump", duration = 1, offset_deg = 5e-324 }', "offset"),
        ('{ target = ["x"], kind = "nan", duration = 1.0 }', "target"),
    ],
)
def test_invalid_faults_name_the_key(fault, match):
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(f"duration = 10.0\n[[events]]\nt = 1.0\nfault = {fault}\n"))


@pytest.mark.parametrize(
    ("plant", "match"),
    [
        ("m_heli = 1e-300", "m_heli.*physical range"),
        ("K_pp = 5.0", "K_pp.*physical range"),
        ("K_py = -1.0", "K_py"),
        ('params = ["x"]', "plant.params"),
    ],
)
def test_physical_parameters_outside_their_range_are_refused(plant, match):
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(f"duration = 10.0\n[plant]\n{plant}\n"))


def test_pitch_set_points_keep_clear_of_the_stop_margin():
    with pytest.raises(ConfigError, match="pitch_ref_deg.*-38"):
        parse_scenario(
            tomllib.loads("duration = 5.0\n[[events]]\nt = 0\nset = {pitch_ref_deg = -40}")
        )
    parse_scenario(tomllib.loads("duration = 5.0\n[[events]]\nt = 0\nset = {pitch_ref_deg = -38}"))


# -- the multisine band: rad/s, with the Hz keys of earlier versions still read -----------------

# (two Hz edges a rounding apart may become one rad/s value: the band must stay a band)
band_hz = st.tuples(st.floats(0.01, 40.0), st.floats(0.01, 40.0)).filter(
    lambda b: 2 * math.pi * b[0] < 2 * math.pi * b[1]
)


@settings(max_examples=100, deadline=None)
@given(doc=valid_docs(), band=band_hz, kind=st.sampled_from(["prbs", "multisine", "none"]))
def test_hz_and_rad_s_band_keys_parse_to_the_same_scenario(doc, band, kind):
    old = {**doc, "excitation": {"kind": kind, "f_low": band[0], "f_high": band[1]}}
    new = {
        **doc,
        "excitation": {
            "kind": kind,
            "w_low": 2 * math.pi * band[0],
            "w_high": 2 * math.pi * band[1],
        },
    }
    with pytest.warns(DeprecationWarning) as caught:
        from_hz = parse_scenario(old)
    assert sorted(str(w.message).split("'")[1] for w in caught) == [
        "excitation.f_high",
        "excitation.f_low",
    ]
    assert from_hz == parse_scenario(new)
    assert from_hz.excitation.w_low == 2 * math.pi * band[0]
    # written back in the new keys only
    assert {"w_low", "w_high"} <= set(from_hz.to_doc()["excitation"])
    assert not {"f_low", "f_high"} & set(from_hz.to_doc()["excitation"])


def test_default_band_is_unchanged_by_the_unit():
    exc = parse_scenario({"duration": 1.0}).excitation
    assert (exc.w_low, exc.w_high) == (2 * math.pi * 0.3, 2 * math.pi * 3.0)


@pytest.mark.parametrize(
    ("excitation", "match"),
    [
        ({"f_low": 0.3, "w_low": 1.9}, "same band edge"),
        ({"w_low": 20.0, "w_high": 10.0}, "0 < w_low < w_high"),
        ({"f_low": 5.0, "f_high": 3.0}, "0 < w_low < w_high"),
        ({"w_high": -1.0}, "w_high"),
        ({"f_hi": 3.0}, "unknown key"),
    ],
)
def test_bad_band_keys_name_the_problem(excitation, match):
    import warnings

    with warnings.catch_warnings(), pytest.raises(ConfigError, match=match):
        warnings.simplefilter("ignore", DeprecationWarning)
        parse_scenario({"duration": 1.0, "excitation": excitation})


def test_builtin_scenarios_use_no_deprecated_key():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for name in BUILTIN_SCENARIOS:
            load_scenario(name)


def test_a_run_with_the_hz_band_equals_the_run_with_the_rad_s_band(tmp_path):
    from evoctl.record.rundir import read_run
    from evoctl.runtime.run import RunOptions, run_experiment

    base = (
        "duration = 4.0\n[[events]]\nt = 0.0\nset = { pitch_ref_deg = 0.0 }\n"
        '[excitation]\nkind = "multisine"\n'
    )
    old = tmp_path / "old.toml"
    old.write_text(base + "f_low = 0.3\nf_high = 5.0\n")
    new = tmp_path / "new.toml"
    new.write_text(base + f"w_low = {2 * math.pi * 0.3!r}\nw_high = {2 * math.pi * 5.0!r}\n")
    with pytest.warns(DeprecationWarning):
        old_scenario = load_scenario(old)
    new_scenario = load_scenario(new)
    signals = [
        sc.excitation.signal(400, 0.01, np.random.default_rng(0))
        for sc in (old_scenario, new_scenario)
    ]
    np.testing.assert_array_equal(signals[0], signals[1])
    assert np.ptp(signals[0]) > 0.0
    runs = []
    for name, scenario in (("old", old_scenario), ("new", new_scenario)):
        run_experiment(RunOptions(scenario=scenario, out=tmp_path / name, seed=3))
        runs.append(read_run(tmp_path / name).samples)
    assert runs[0].keys() == runs[1].keys()
    for column in runs[0]:
        np.testing.assert_array_equal(runs[0][column], runs[1][column], err_msg=column)
    assert np.ptp(runs[0]["v_pitch"]) > 0.0
