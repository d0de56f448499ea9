"""End to end: ``evoctl plant`` and ``evoctl simulate`` through ``evoctl.cli.main``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import evoctl
from evoctl.cli import main
from evoctl.datafile import DataTable, read_data, write_data
from evoctl.models import from_params
from evoctl.plants.heli2dof import (
    THETA_MIN,
    get_params,
    hover_voltages,
    simulate,
)
from evoctl.plants.sensors import ENCODER_SENSORS

TAKEOFF = Path(evoctl.__file__).parent / "data" / "takeoff_inputs.csv"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, " ".join(err.split())  # rich may wrap long messages


def _inputs(tmp_path: Path, n: int = 300, v_pitch: float = 15.0) -> Path:
    t = np.arange(n) * 0.01
    path = tmp_path / "in.csv"
    write_data(path, DataTable(t=t, v_pitch=np.full(n, v_pitch), v_yaw=np.full(n, -2.0)))
    return path


# --- evoctl plant ------------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["quanser-2006", "reidentified"])
def test_plant_json(preset: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["plant", "--params", preset, "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    p = get_params(preset)
    assert info["preset"] == preset
    assert info["params"] == p._asdict()
    assert info["linear"] == pytest.approx(from_params(p)._asdict(), rel=1e-15)
    assert info["hover"] == pytest.approx(hover_voltages(p)._asdict(), rel=1e-15)
    assert set(info["linear"]) == {"k11", "k12", "k21", "k22", "a_p", "a_y"}


def test_plant_default_json_has_the_reference_values(capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = _run(["plant", "--json"], capsys)
    info = json.loads(out)
    assert info["preset"] == "quanser-2006"
    assert round(info["linear"]["k11"], 4) == 2.3613
    assert round(info["hover"]["v_pitch"], 2) == 12.53
    assert round(info["hover"]["v_yaw"], 2) == -3.81


def test_plant_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["plant"], capsys)
    assert code == 0
    for text in ("K_pp", "0.204", "N m/V", "k11", "2.3613", "a_y", "12.53 V", "-3.813 V"):
        assert text in out


def test_plant_unknown_preset(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(["plant", "--params", "nope"], capsys)
    assert code == 2 and out == ""
    assert "nope" in err and "quanser-2006" in err


# --- evoctl simulate ---------------------------------------------------------------------------


def test_simulate_takeoff_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_path = tmp_path / "takeoff.csv"
    code, out, err = _run(["simulate", "--inputs", str(TAKEOFF), "--out", str(out_path)], capsys)
    assert code == 0, err
    assert "wrote 2001 samples" in out
    inputs = read_data(TAKEOFF, required=("v_pitch", "v_yaw"))
    assert inputs.t[-1] == pytest.approx(20.0) and np.all(np.diff(inputs.t) == pytest.approx(0.01))
    assert inputs.v_pitch.max() == 24.0 and inputs.v_pitch[0] == 0.0
    assert np.all(inputs.v_yaw <= 0.0)
    result = read_data(out_path)
    assert out_path.read_text().splitlines()[0] == "t,v_pitch,v_yaw,pitch,yaw"
    assert np.array_equal(result.t, inputs.t)
    assert np.array_equal(result.v_pitch, inputs.v_pitch)
    pitch = np.degrees(result.pitch)
    assert pitch[0] == pytest.approx(-40.5) and pitch[-1] > 30.0  # the nose came up clearly
    assert np.all(np.diff(pitch) >= -0.1)
    # the yaw motor only partly cancels the reaction torque: yaw turns positive
    assert result.yaw[-1] > 0.0
    # quantised readings: whole pitch encoder counts from the rest angle
    counts = (result.pitch - THETA_MIN) / ENCODER_SENSORS.resolutions[0]
    assert np.allclose(counts, np.round(counts), atol=1e-6)


def test_simulate_ideal_matches_the_library(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out_path = tmp_path / "out.csv"
    code, _, err = _run(
        ["simulate", "--inputs", str(inputs), "--out", str(out_path), "--ideal"], capsys
    )
    assert code == 0, err
    table = read_data(inputs, required=("v_pitch", "v_yaw"))
    sim = simulate(get_params(), table.t, np.column_stack([table.v_pitch, table.v_yaw]))
    result = read_data(out_path)
    assert np.array_equal(result.pitch, sim.states[:, 0])
    assert np.array_equal(result.yaw, sim.states[:, 1])
    assert result.pitch[0] == THETA_MIN  # before the first voltages act


def test_simulate_writes_applied_voltages_and_mat(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path, v_pitch=30.0)
    out_path = tmp_path / "out.mat"
    code, out, _ = _run(["simulate", "--inputs", str(inputs), "--out", str(out_path)], capsys)
    assert code == 0 and "300 samples saturated" in out
    result = read_data(out_path)
    assert np.all(result.v_pitch == 24.0) and np.all(result.v_yaw == -2.0)


def test_simulate_is_deterministic_and_seeded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    paths = [tmp_path / f"out{i}.csv" for i in range(4)]
    options = [[], [], ["--noise-deg", "0.1", "--seed", "1"], ["--noise-deg", "0.1", "--seed", "2"]]
    for path, extra in zip(paths, options, strict=True):
        assert (
            _run(["simulate", "--inputs", str(inputs), "--out", str(path), *extra], capsys)[0] == 0
        )
    texts = [p.read_text() for p in paths]
    assert texts[0] == texts[1]
    assert texts[2] != texts[3] and texts[2] != texts[0]
    noisy = read_data(paths[2]).pitch - read_data(paths[0]).pitch
    assert np.std(noisy) == pytest.approx(math.radians(0.1), rel=0.25)


def test_simulate_params_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    inputs = _inputs(tmp_path, v_pitch=11.0)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    _run(["simulate", "--inputs", str(inputs), "--out", str(a), "--ideal"], capsys)
    _run(
        [
            "simulate",
            "--inputs",
            str(inputs),
            "--out",
            str(b),
            "--ideal",
            "--params",
            "reidentified",
        ],
        capsys,
    )
    assert read_data(a).pitch[-1] != read_data(b).pitch[-1]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("t,v_pitch\n0,1\n0.01,1\n", "missing column(s) ['v_yaw']"),
        ("t,v_pitch,v_yaw\n0,1,1\n0.02,1,1\n0.01,1,1\n", "column 't', row 3"),
        ("t,v_pitch,v_yaw\n0,1,1\n0.01,nan,1\n", "column 'v_pitch', row 2"),
        ("t,v_pitch,v_yaw\n0,1,1\n0.01,1,1e6\n", "column 'v_yaw', row 2"),
        ("t,v_pitch,v_yaw\n0,1,1\n0.01,1,\n", "not a number"),
    ],
)
def test_simulate_bad_inputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    inputs = tmp_path / "in.csv"
    inputs.write_text(text)
    out_path = tmp_path / "out.csv"
    code, out, err = _run(["simulate", "--inputs", str(inputs), "--out", str(out_path)], capsys)
    assert code != 0 and code == 2
    assert expected in err and "in.csv" in err
    assert not out_path.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--out", "{tmp}/out.txt"], "allowed suffixes"),
        (["--out", "{tmp}/nodir/out.csv"], "does not exist"),
        (["--ideal", "--noise-deg", "0.5"], "--ideal"),
        (["--noise-deg", "-1"], "--noise-deg"),
        (["--params", "nope"], "unknown plant parameter preset"),
        (["--dt", "0"], "dt"),
        (["--motor-lag", "-0.1"], "--motor-lag"),
    ],
)
def test_simulate_bad_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    inputs = _inputs(tmp_path)
    argv = ["simulate", "--inputs", str(inputs), "--out", str(tmp_path / "out.csv")]
    argv += [a.format(tmp=tmp_path) for a in args]
    code, _, err = _run(argv, capsys)
    assert code == 2 and expected in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv"]


def test_simulate_missing_input_file_keeps_existing_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_path = tmp_path / "out.csv"
    out_path.write_text("keep me")
    code, _, err = _run(
        ["simulate", "--inputs", str(tmp_path / "none.csv"), "--out", str(out_path)], capsys
    )
    assert code == 2 and "no such data file" in err
    assert out_path.read_text() == "keep me"


@pytest.mark.slow
def test_simulate_through_a_subprocess(tmp_path: Path) -> None:
    out_path = tmp_path / "takeoff.csv"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "evoctl",
            "simulate",
            "--inputs",
            str(TAKEOFF),
            "--out",
            str(out_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert read_data(out_path).n == 2001
    bad = tmp_path / "bad.csv"
    bad.write_text("t,v_pitch,v_yaw\n0,1,1\n0,1,1\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "evoctl",
            "simulate",
            "--inputs",
            str(bad),
            "--out",
            str(tmp_path / "o.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and "does not increase" in " ".join(proc.stderr.split())
    assert not (tmp_path / "o.csv").exists()
