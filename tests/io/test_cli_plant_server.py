"""``evoctl plant-server``: in-process option checks and a real server in a subprocess."""

from __future__ import annotations

import os
import re
import select
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evoctl.cli import main
from evoctl.io.auth import load_key
from evoctl.io.base import IOState
from evoctl.io.network import NetworkIO
from evoctl.plants.heli2dof import THETA_MIN

DEADLINE = 60.0  # generous wall-time bound for the subprocess (imports and compilation)


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, " ".join(err.split())


@pytest.fixture(autouse=True)
def _config_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The default key file lives under the test's own directory."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))


@pytest.mark.slow
def test_stops_by_itself_and_reports(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    key_file = tmp_path / "k" / "plant.key"
    argv = ["plant-server", "--port", "0", "--duration", "0.05", "--key-file", str(key_file)]
    code, out, _ = _run(argv, capsys)
    assert code == 0
    assert f"made a new key file {key_file} (mode 0600)" in out
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    key = load_key(key_file)
    assert key.hex() not in out  # the key itself is never shown
    assert re.search(r"listening on udp://127\.0\.0\.1:\d+ \(params quanser-2006", out)
    assert re.search(r"served \d+ periods .* 0 commands, 0 rejected, 0 watchdog trips", out)
    code, out, _ = _run(argv, capsys)  # an existing key file is used, not remade
    assert code == 0 and "made a new key" not in out and load_key(key_file) == key


def test_allow_remote_needs_an_explicit_key_file(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["plant-server", "--host", "0.0.0.0", "--allow-remote"], capsys)
    assert code == 2 and "--allow-remote needs --key-file" in err


def test_default_key_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, _ = _run(["plant-server", "--port", "0", "--duration", "0.02"], capsys)
    assert code == 0 and str(tmp_path / "config" / "evoctl" / "plant.key") in out


def test_key_file_readable_by_others_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    key_file = tmp_path / "plant.key"
    key_file.write_text("ab" * 32)
    key_file.chmod(0o644)
    code, out, err = _run(
        ["plant-server", "--port", "0", "--duration", "0.02", "--key-file", str(key_file)], capsys
    )
    assert code == 2 and f"chmod 600 {key_file}" in err and "listening" not in out
    code, out, err = _run(
        ["plant-rearm", "udp://127.0.0.1:5860", "--key-file", str(key_file)], capsys
    )
    assert code == 2 and "chmod 600" in err


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["--host", "0.0.0.0"], "loopback addresses only"),
        (["--host", "0.0.0.0", "--allow-remote", "--port", "70000"], "port"),
        (["--params", "nope"], "unknown plant parameter preset"),
        (["--duration", "-1"], "--duration"),
        (["--watchdog", "0"], "watchdog"),
        (["--port", "70000"], "port"),
    ],
)
def test_bad_options(
    argv: list[str], pattern: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    key_file = tmp_path / "plant.key"
    code, out, err = _run(["plant-server", *argv, "--key-file", str(key_file)], capsys)
    assert code == 2 and pattern in err and "served" not in out
    assert not key_file.exists()  # nothing written on error


def test_rearm_without_a_server_fails_cleanly(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    key_file = tmp_path / "plant.key"
    _run(["plant-server", "--port", "0", "--duration", "0.01", "--key-file", str(key_file)], capsys)
    code, _, err = _run(["plant-rearm", "udp://127.0.0.1:9", "--key-file", str(key_file)], capsys)
    assert code == 2 and "plant server at udp://127.0.0.1:9" in err
    code, _, err = _run(["plant-rearm", "tcp://x", "--key-file", str(key_file)], capsys)
    assert code == 2 and "udp://HOST:PORT" in err


@pytest.mark.slow
def test_subprocess_server_flies_and_stops_on_interrupt(tmp_path: Path) -> None:
    key_file = tmp_path / "plant.key"
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "200"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "evoctl",
            "plant-server",
            "--port",
            "0",
            "--duration",
            "120",
            "--watchdog",
            "5",
            "--key-file",
            str(key_file),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], DEADLINE)
        assert ready, "the server did not announce its address"
        line = proc.stdout.readline()
        if "made a new key file" in line:
            line = proc.stdout.readline()
        m = re.search(r"udp://(127\.0\.0\.1):(\d+)", line)
        assert m, line
        io = NetworkIO(
            m.group(1),
            int(m.group(2)),
            key=load_key(key_file),
            ts=0.01,
            stale_periods=100,
            timeout=10.0,
        )
        first = io.open()
        assert first.pitch == THETA_MIN
        s = first
        end = time.monotonic() + DEADLINE
        for _ in range(1_000_000):
            io.write((20.0, 0.0))
            s = io.read()
            if s.pitch > THETA_MIN + 0.05 or time.monotonic() > end:
                break
        assert s.pitch > THETA_MIN + 0.05 and io.state is IOState.OPEN
        io.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 0, err
    assert re.search(r"served \d+ periods", out) and "0 watchdog trips" in out


def test_run_refuses_a_bad_key_file_before_writing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    key_file = tmp_path / "plant.key"
    key_file.write_text("ab" * 32)
    key_file.chmod(0o640)
    out_dir = tmp_path / "run"
    argv = ["run", "--plant", "udp://127.0.0.1:9", "--duration", "1", "--out", str(out_dir)]
    code, _, err = _run([*argv, "--key-file", str(key_file)], capsys)
    assert code == 2 and f"chmod 600 {key_file}" in err and not out_dir.exists()
    code, _, err = _run([*argv, "--key-file", str(tmp_path / "missing.key")], capsys)
    assert code == 2 and "no key file" in err and not out_dir.exists()
