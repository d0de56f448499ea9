"""``evoctl plant-server``: in-process option checks and a real server in a subprocess."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time

import pytest

from evoctl.cli import main
from evoctl.io.base import IOState
from evoctl.io.network import NetworkIO
from evoctl.plants.heli2dof import THETA_MIN

DEADLINE = 60.0  # generous wall-time bound for the subprocess (imports and compilation)


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, " ".join(err.split())


@pytest.mark.slow
def test_stops_by_itself_and_reports(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["plant-server", "--port", "0", "--duration", "0.05"], capsys)
    assert code == 0
    assert re.search(r"listening on udp://127\.0\.0\.1:\d+ \(params quanser-2006", out)
    assert re.search(r"served \d+ periods .* 0 commands, 0 rejected, 0 watchdog trips", out)


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["--host", "0.0.0.0"], "loopback addresses only"),
        (["--params", "nope"], "unknown plant parameter preset"),
        (["--duration", "-1"], "--duration"),
        (["--watchdog", "0"], "watchdog"),
        (["--port", "70000"], "port"),
    ],
)
def test_bad_options(argv: list[str], pattern: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(["plant-server", *argv], capsys)
    assert code == 2 and pattern in err and "served" not in out


@pytest.mark.slow
def test_subprocess_server_flies_and_stops_on_interrupt() -> None:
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
        m = re.search(r"udp://(127\.0\.0\.1):(\d+)", line)
        assert m, line
        io = NetworkIO(m.group(1), int(m.group(2)), ts=0.01, stale_periods=100, timeout=10.0)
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
