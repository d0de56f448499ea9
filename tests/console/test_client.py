"""evoctl.client and evoctl console against a console server process (loopback only)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import pytest

from evoctl.cli import main
from evoctl.client import Client, CommandRefused
from evoctl.console.channel import Channel
from evoctl.console.process import start_console
from evoctl.errors import ConfigError
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario
from tests.console.conftest import FakeRun


@pytest.fixture
def served():
    channel = Channel.create()
    run = FakeRun(channel)
    run.thread.start()
    proc = start_console(channel_name=channel.name, port=0)
    try:
        yield proc, run
    finally:
        proc.stop()
        run.stop.set()
        run.thread.join(5)
        channel.close()


def _until(pred, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError("condition not met in time")


def test_the_client_reads_commands_and_captures(served):
    proc, run = served
    assert proc.host == "127.0.0.1" and proc.url.startswith("http://127.0.0.1:")
    with Client(proc.url) as c:
        _until(lambda: (c.status().get("t") or 0) > 0.2)
        reply = c.setpoint(pitch_deg=3.0, yaw_deg=-5.0)
        assert reply["ok"] and reply["applied"]["pitch_ref_deg"] == pytest.approx(3.0)
        _until(lambda: abs(c.status()["pitch_ref_deg"] - 3.0) < 1e-9)
        with pytest.raises(CommandRefused, match="stops"):
            c.setpoint(pitch_deg=-38.5)
        with pytest.raises(CommandRefused, match="already evolving"):
            c.command("resume")
        df = c.capture(0.5)
        assert len(df) >= 40 and df["t"].iloc[-1] - df["t"].iloc[0] < 0.5
        assert (df["t"].diff().dropna() > 0).all()  # in order, no sample twice
        assert math.degrees(df["pitch_ref"].iloc[-1]) == pytest.approx(3.0)
        reply = c.budget(0.4)
        assert reply["applied"] == {"ident_generations": 2, "tune_generations": 8, "scale": 0.4}
        _until(lambda: c.status()["budget"]["tune_generations"] == 8)
        assert c.budget(ident_generations=7)["applied"]["ident_generations"] == 7
        with pytest.raises(CommandRefused, match="already 7 identification"):
            c.budget(ident_generations=7)
        events = c.events()
        assert [e["kind"] for e in events if e.get("source") == "operator"].count("operator") == 6


def test_the_client_needs_the_token(served):
    proc, _ = served
    with pytest.raises(ConfigError, match="token"):
        Client(proc.base_url)
    with pytest.raises(ConfigError, match="refused the token"):
        Client(proc.base_url, token="0" * 48).status()


@pytest.mark.slow  # an evoctl console subprocess (view-only: also tests/console/test_server.py)
def test_evoctl_console_serves_a_finished_run_view_only(tmp_path):
    out = tmp_path / "run"
    run_experiment(RunOptions(scenario=load_scenario("takeoff"), out=out, seed=2, duration=6.0))
    cmd = [sys.executable, "-m", "evoctl", "console", str(out), "--port", "0", "--duration", "60"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("console: http://127.0.0.1:"), line + p.stderr.read()
        with Client(line.split()[1]) as c:
            s = c.status()
            assert s["samples"] == 600 and not s["live"] and s["view_only"]
            assert s["t"] == pytest.approx(5.99)
            with pytest.raises(CommandRefused, match="view-only"):
                c.command("estop")
            assert any(e["kind"] == "end" for e in c.events())
    finally:
        p.terminate()
        p.wait(20)


def test_console_options_need_console_and_a_run_directory(tmp_path, capsys):
    assert main(["run", "--port", "9999", "--out", str(tmp_path / "x")]) == 2
    assert "need --console" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["console", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


@pytest.mark.slow  # an evoctl run subprocess that starts a console process
def test_a_fast_run_with_the_console_prints_its_url_and_completes(tmp_path):
    out = tmp_path / "fast"
    cmd = [sys.executable, "-m", "evoctl", "run", "--fast", "--scenario", "takeoff"]
    cmd += ["--duration", "5", "--out", str(out), "--console", "--port", "0", "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.startswith("console: ")]
    assert len(lines) == 1
    url = lines[0].split()[1]
    assert url.startswith("http://127.0.0.1:") and len(url.split("token=")[1]) == 48
    summary = json.loads(r.stdout)  # stdout stays one JSON object
    assert summary["loop"]["steps"] == 500
