"""``evoctl identify DATA``: output, JSON keys, the figure, and clear errors for bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.cli import main
from evoctl.cli.identify import _parse_bounds
from evoctl.datafile import DataTable, write_data
from evoctl.errors import ConfigError
from evoctl.ident import closed_loop_data

KEYS = ("k11", "k12", "k21", "k22", "a_p", "a_y", "criterion", "fit_percent", "T_M")


@pytest.fixture(scope="module")
def record():
    return closed_loop_data(rng=np.random.default_rng(0), noise_std=(1e-3, 1e-3))


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory, record):
    path = tmp_path_factory.mktemp("data") / "hover.csv"
    d = record
    write_data(
        path, DataTable(t=d.t, v_pitch=d.u[:, 0], v_yaw=d.u[:, 1], pitch=d.y[:, 0], yaw=d.y[:, 1])
    )
    return path


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_json_has_the_contract_keys(capsys, csv_file, record):
    out = _json(capsys, ["identify", str(csv_file), "--json", "--seed", "1"])
    for key in KEYS:
        assert key in out
    assert set(out["fit_percent"]) == {"pitch", "yaw"}
    assert out["structure"] == "paper" and out["population"] == 60
    assert abs(out["k11"] / record.true_model.k11 - 1) < 0.05
    assert out["T_M"] > 0


def test_extended_with_small_budget_and_plot(capsys, csv_file, tmp_path):
    png = tmp_path / "bode.png"
    out = _json(
        capsys,
        [
            "identify",
            str(csv_file),
            "--structure",
            "extended",
            "--json",
            "--population",
            "10",
            "--generations",
            "5",
            "--pure-ga",
            "--plot",
            str(png),
        ],
    )
    assert out["structure"] == "extended" and out["nfev"] == 10 + 5 * 9  # the elite kept
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_text_output_and_bounds(capsys, csv_file):
    assert main(["identify", str(csv_file), "--generations", "5", "--bound", "k11=1:3"]) == 0
    text = capsys.readouterr().out
    for word in ("k11", "criterion", "fit", "T_M"):
        assert word in text


def test_mat_file(capsys, tmp_path, record):
    path = tmp_path / "hover.mat"
    d = record
    scipy.io.savemat(
        path,
        {"t": d.t, "v_pitch": d.u[:, 0], "v_yaw": d.u[:, 1], "pitch": d.y[:, 0], "yaw": d.y[:, 1]},
    )
    out = _json(capsys, ["identify", str(path), "--json", "--generations", "20"])
    assert abs(out["k22"] / record.true_model.k22 - 1) < 0.1


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,v_pitch,v_yaw,pitch\n0,1,2,0\n0.01,1,2,0\n", "yaw"),
        ("t,v_pitch,v_yaw,pitch,yaw\n0,1,2,0,x\n0.01,1,2,0,0\n", "yaw"),
        (
            "".join(["t,v_pitch,v_yaw,pitch,yaw\n"] + [f"{k * 0.01},1,2,0,0\n" for k in range(20)]),
            "too short",
        ),
        (
            "".join(
                ["t,v_pitch,v_yaw,pitch,yaw\n"]
                + [f"{k * 0.01 + (0.003 if k > 200 else 0)},1,2,0,0\n" for k in range(500)]
            ),
            "uniformly sampled",
        ),
    ],
)
def test_bad_files_give_one_line_errors(capsys, tmp_path, content, message):
    path = _write(tmp_path / "bad.csv", content)
    assert main(["identify", path, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert message in captured.err
    assert "Traceback" not in captured.err


def test_missing_file_and_bad_options(capsys, tmp_path, csv_file):
    assert main(["identify", str(tmp_path / "nope.csv")]) == 2
    assert "no such data file" in capsys.readouterr().err
    assert main(["identify", str(csv_file), "--structure", "full"]) == 2
    assert "paper or extended" in capsys.readouterr().err
    assert main(["identify", str(csv_file), "--bound", "k11"]) == 2
    assert "NAME=LOW:HIGH" in capsys.readouterr().err
    assert main(["identify", str(csv_file), "--plot", str(tmp_path / "no" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


@settings(max_examples=50, deadline=None)
@given(
    name=st.sampled_from(["k11", "k12", "k21", "k22", "a_p", "a_y"]),
    lo=st.floats(-1e6, 1e6, allow_nan=False),
    hi=st.floats(-1e6, 1e6, allow_nan=False),
)
def test_bound_option_parser_round_trip(name, lo, hi):
    assert _parse_bounds([f"{name}={lo!r}:{hi!r}"]) == {name: (lo, hi)}


@given(st.text(max_size=20).filter(lambda s: "=" not in s or ":" not in s))
def test_bound_option_parser_rejects_malformed(spec):
    with pytest.raises(ConfigError, match="NAME=LOW:HIGH"):
        _parse_bounds([spec])


def test_json_is_a_model_file_and_out_writes_one(capsys, csv_file, tmp_path):
    from evoctl.models.modelfile import model_from_dict, read_model

    path = tmp_path / "model.json"
    out = _json(
        capsys,
        ["identify", str(csv_file), "--json", "--t0", "1", "--t1", "9", "--out", str(path)],
    )
    assert out["warnings"] == [] and out["excluded_s"] == []
    assert out["t0"] == pytest.approx(1.0) and out["t1"] == pytest.approx(9.0)
    assert out["n_samples"] == 801 and out["polished"] is True
    record = model_from_dict(out)  # the JSON output is a model file as it is
    written = read_model(path)
    assert written == record
    assert json.loads(path.read_text())["warnings"] == []


def test_pure_ga_is_the_papers_algorithm(capsys, csv_file):
    out = _json(capsys, ["identify", str(csv_file), "--json", "--pure-ga", "--generations", "5"])
    assert out["polished"] is False and out["nfev"] == 60 + 5 * 59


def test_constant_data_are_refused_and_nothing_is_written(capsys, tmp_path):
    t = np.arange(1000) * 0.01
    path = tmp_path / "zero.csv"
    zeros = np.zeros_like(t)
    write_data(path, DataTable(t=t, v_pitch=zeros, v_yaw=zeros, pitch=zeros, yaw=zeros))
    out = tmp_path / "model.json"
    assert main(["identify", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "too little excitation" in err and "Traceback" not in err
    assert not out.exists()


def test_bad_time_span_is_a_user_error(capsys, csv_file):
    assert main(["identify", str(csv_file), "--t0", "5", "--t1", "4"]) == 2
    assert main(["identify", str(csv_file), "--t0", "50"]) == 2
    capsys.readouterr()


def test_push_gives_warnings_in_json_and_text(capsys, tmp_path):
    from evoctl.ident.datagen import Push

    d = closed_loop_data(
        rng=np.random.default_rng(7), noise_std=(1e-3, 1e-3), pushes=[Push(5.0, -0.4, 0.0, 0.5)]
    )
    path = tmp_path / "push.csv"
    write_data(path, d.as_table())
    out = _json(capsys, ["identify", str(path), "--json"])
    assert any("transient" in w for w in out["warnings"])
    assert [s for s in out["excluded_s"] if s[0] <= 5.0 <= s[1]]
    assert main(["identify", str(path)]) == 0
    assert "transient not explained" in capsys.readouterr().out


def test_high_rad_s_and_the_deprecated_high_hz_give_the_same_model(capsys, csv_file):
    small = ["--generations", "3", "--population", "20", "--seed", "2", "--json", "--no-polish"]
    new = _json(capsys, ["identify", str(csv_file), "--high-rad-s", repr(2 * np.pi * 8.0), *small])
    assert main(["identify", str(csv_file), "--high-hz", "8", *small]) == 0
    captured = capsys.readouterr()
    assert "--high-hz is deprecated: use --high-rad-s 50.2655" in captured.err
    old = json.loads(captured.out)
    for key in ("k11", "k12", "k21", "k22", "criterion"):
        assert old[key] == pytest.approx(new[key], rel=1e-9), key
    default = _json(capsys, ["identify", str(csv_file), *small])
    assert default["criterion"] != new["criterion"]  # the option does change the band


def test_bad_high_rad_s_is_a_user_error(capsys, csv_file):
    assert main(["identify", str(csv_file), "--high-rad-s", "400"]) == 2
    assert "Nyquist frequency pi/Ts = 314.2 rad/s" in capsys.readouterr().err
    assert main(["identify", str(csv_file), "--high-rad-s", "1.0"]) == 2
    assert "lower edge 1.885 rad/s" in capsys.readouterr().err
    assert main(["identify", str(csv_file), "--high-rad-s", "30", "--high-hz", "5"]) == 2
    assert "not both" in capsys.readouterr().err
