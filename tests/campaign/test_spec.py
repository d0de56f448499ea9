"""Campaign specs: validation, cell expansion, ids, Monte Carlo draws, the unit's scenario."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.campaign import spec as spec_mod
from evoctl.campaign.spec import PLANT_KEYS, load_spec, parse_spec, unit_scenario
from evoctl.errors import ConfigError
from evoctl.runtime.scenario import PlantEvent, load_scenario


def doc(**kw):
    d = {"scenario": "takeoff", "seeds": [0]}
    d.update(kw)
    return d


def test_grid_times_seeds_times_draws():
    spec = parse_spec(
        doc(
            seeds=[0, 1],
            grid={"K_pp_scale": [0.8, 1.0, 1.2], "ident_population": [10, 20]},
            random={"count": 5, "seed": 3, "B_y_scale": [0.7, 1.3]},
        )
    )
    cells = spec.cells()
    assert spec.n_cells == len(cells) == 2 * 3 * 2 * 5
    assert [c.index for c in cells] == list(range(len(cells)))
    assert len({c.cell_id for c in cells}) == len(cells)
    assert spec.keys == ("K_pp_scale", "ident_population", "B_y_scale")
    assert cells[0].learner().ident_population == 10
    assert cells[0].plant_scales()["K_pp"] == 0.8
    for c in cells:
        assert 0.7 <= c.values["B_y_scale"] <= 1.3


def test_ids_are_stable_and_cover_the_whole_configuration(monkeypatch):
    a = [c.cell_id for c in parse_spec(doc(grid={"K_pp_scale": [0.8, 1.2]})).cells()]
    b = [c.cell_id for c in parse_spec(doc(grid={"K_pp_scale": [0.8, 1.2]})).cells()]
    assert a == b
    assert all(len(x) == 64 and int(x, 16) >= 0 for x in a)
    # a cell's id does not depend on the other cells of the campaign
    c = [c.cell_id for c in parse_spec(doc(grid={"K_pp_scale": [1.2, 0.8, 1.0]})).cells()]
    assert c[0] == a[1] and c[1] == a[0]
    # but on its settings, the duration, the scenario and the code version
    assert parse_spec(doc(duration=10.0)).cells()[0].cell_id != parse_spec(doc()).cells()[0].cell_id
    other = parse_spec(doc(scenario="paper")).cells()[0].cell_id
    assert other != parse_spec(doc()).cells()[0].cell_id
    monkeypatch.setattr(spec_mod, "__version__", "999.0")
    assert parse_spec(doc(grid={"K_pp_scale": [0.8, 1.2]})).cells()[0].cell_id != a[0]


def test_draws_are_seeded_and_do_not_depend_on_the_count():
    def draws(count, seed=0):
        d = doc(
            random={"count": count, "seed": seed, "K_pp_scale": [0.7, 1.3], "window": [500, 800]}
        )
        return parse_spec(d).draws()

    assert draws(4) == draws(4)
    assert draws(8)[:4] == draws(4)
    assert draws(4, seed=1) != draws(4)
    for d in draws(50):
        assert 0.7 <= d["K_pp_scale"] <= 1.3
        assert isinstance(d["window"], int) and 500 <= d["window"] <= 800
    # independent streams: the first key's draws are spread over the range
    x = np.array([d["K_pp_scale"] for d in draws(200)])
    assert 0.9 < x.mean() < 1.1 and x.std() > 0.1


@pytest.mark.parametrize(
    ("d", "needle"),
    [
        ({"seeds": [0]}, "'scenario'"),
        (doc(seeds=[]), "'seeds'"),
        (doc(seeds=[1, 1]), "'seeds'"),
        (doc(seeds=[-1]), "'seeds'"),
        (doc(extra=1), "'extra'"),
        (doc(scenario="nope"), "'scenario'"),
        (doc(duration=0.0), "'duration'"),
        (doc(duration=1e9), "'duration'"),
        (doc(baseline="yes"), "'baseline'"),
        (doc(grid={"K_pp_scale": []}), "'grid.K_pp_scale'"),
        (doc(grid={"K_pp_scale": 1.0}), "'grid.K_pp_scale'"),
        (doc(grid={"K_pp_scale": [0.0]}), "'grid.K_pp_scale'"),
        (doc(grid={"K_pp_scale": [1.0, 1.0]}), "'grid.K_pp_scale'"),
        (doc(grid={"K_pp_scale": ["a"]}), "'grid.K_pp_scale'"),
        (doc(grid={"K_pp": [1.0]}), "'grid.K_pp'"),
        (doc(grid={"ident_population": [1]}), "'grid.ident_population'"),
        (doc(grid={"ident_population": [10.5]}), "'grid.ident_population'"),
        (doc(grid={"envelope_deg": [[15.0]]}), "'grid.envelope_deg'"),
        (doc(grid={"structure": ["cubic"]}), "'grid.structure'"),
        (doc(grid={"Ts": [-0.01]}), "'grid.Ts'"),
        (doc(grid=[1]), "'grid'"),
        (doc(random={"K_pp_scale": [0.7, 1.3]}), "'random.count'"),
        (doc(random={"count": 0, "K_pp_scale": [0.7, 1.3]}), "'random.count'"),
        (doc(random={"count": 2}), "[random]"),
        (doc(random={"count": 2, "K_pp_scale": [1.3, 0.7]}), "'random.K_pp_scale'"),
        (doc(random={"count": 2, "K_pp_scale": [0.7]}), "'random.K_pp_scale'"),
        (doc(random={"count": 2, "structure": ["a", "b"]}), "'random.structure'"),
        (
            doc(grid={"K_pp_scale": [1.0]}, random={"count": 2, "K_pp_scale": [0.7, 1.3]}),
            "'random.K_pp_scale'",
        ),
    ],
)
def test_invalid_specs_name_the_field(d, needle):
    with pytest.raises(ConfigError) as info:
        parse_spec(d)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_pairs_and_strings_are_settings():
    spec = parse_spec(
        doc(grid={"envelope_deg": [[15, 45], [10, 30]], "structure": ["paper", "extended"]})
    )
    cells = spec.cells()
    assert cells[0].supervisor().envelope_deg == (15.0, 45.0)
    assert {c.learner().structure for c in cells} == {"paper", "extended"}


def test_scenario_file_is_relative_to_the_spec(write_spec, short_scenario):
    spec = load_spec(write_spec("seeds = [0]\n"))
    assert spec.scenario.name == short_scenario.stem
    assert spec.duration == 12.0


def test_invalid_toml_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("scenario = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_spec(p)
    with pytest.raises(ConfigError, match="cannot read"):
        load_spec(tmp_path / "missing.toml")


@settings(max_examples=60, deadline=None)
@given(
    grid=st.dictionaries(
        st.sampled_from(PLANT_KEYS),
        st.lists(st.floats(0.05, 5.0), min_size=1, max_size=3, unique=True),
        max_size=3,
    ),
    seeds=st.lists(st.integers(0, 1000), min_size=1, max_size=3, unique=True),
)
def test_any_valid_grid_expands_to_its_product(grid, seeds):
    spec = parse_spec(doc(seeds=seeds, grid=grid))
    cells = spec.cells()
    assert len(cells) == len(seeds) * math.prod(len(v) for v in grid.values())
    assert len({c.cell_id for c in cells}) == len(cells)
    combos = {tuple(sorted(c.values.items())) + (("seed", c.seed),) for c in cells}
    assert len(combos) == len(cells)


_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=200, deadline=None)
@given(
    key=st.sampled_from(["K_pp_scale", "ident_population", "envelope_deg", "structure", "Ts", "x"]),
    values=_values,
    table=st.sampled_from(["grid", "random"]),
)
def test_arbitrary_documents_parse_or_raise_config_error(key, values, table):
    d = doc(**{table: {key: values, **({"count": 2} if table == "random" else {})}})
    try:
        parse_spec(d)
    except ConfigError as exc:
        assert "sweep spec" in str(exc)


def test_unit_scenario_scales_the_unit_and_the_scenarios_own_changes():
    paper = load_scenario("paper")
    p0 = paper.params()
    unit = unit_scenario(paper, {"K_pp": 1.2, "J_eq_y": 0.9})
    # the initial model and the fallback are designed for the nominal plant
    assert unit.params() == p0
    at0 = unit.params_at(0.0)
    assert math.isclose(at0.K_pp, 1.2 * p0.K_pp) and math.isclose(at0.J_eq_y, 0.9 * p0.J_eq_y)
    assert at0.B_y == p0.B_y
    late = unit.params_at(70.0)  # paper: K_pp x0.7, B_y x1.5 at 65 s, relative to the unit
    assert math.isclose(late.K_pp, 0.7 * 1.2 * p0.K_pp)
    assert math.isclose(late.B_y, 1.5 * p0.B_y)
    assert math.isclose(late.J_eq_y, 0.9 * p0.J_eq_y)
    plant_events = [e for e in unit.events if isinstance(e, PlantEvent)]
    assert [e.t for e in plant_events] == [0.0, 65.0]
    assert unit_scenario(paper, {}) is paper


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_cli_rejects_an_invalid_spec_without_writing(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "takeoff"\nseeds = [0]\n[grid]\nK_pp_scale = [-1.0]\n')
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "evoctl", "sweep", str(spec), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "grid.K_pp_scale" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert tomllib.loads(spec.read_text())["seeds"] == [0]


def test_cli_lists_the_commands_and_refuses_a_directory_without_campaign(tmp_path, capsys):
    from evoctl.cli import main

    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "sweep" in out and "sweep-report" in out
    assert main(["sweep-report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "campaign.json" in err and "Traceback" not in err
    assert not (tmp_path / "report").exists()
