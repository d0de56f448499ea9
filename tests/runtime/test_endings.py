"""How runs end and whether they keep their word: determinism, signals, failures, exit codes."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from evoctl.record import read_run
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

SRC = str(Path(__file__).resolve().parents[2] / "src")
# Measured on the host, hence different in every run: everything else must be identical.
WALL_FIELDS = {"T_M", "T_C", "T"}


def _hog(stop) -> None:  # a CPU hog beside the run (no numpy: keeps the spawn cheap)
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x = (x * 31 + 7) % 1_000_003


def _events_without_wall_time(path: Path) -> list[dict]:
    out = []
    for e in read_run(path).events:
        details = {k: v for k, v in e["details"].items() if k not in WALL_FIELDS}
        out.append({**e, "details": details})
    return out


@pytest.mark.slow  # two CPU hog processes beside a run (fast set: test_run.py's determinism)
def test_fast_mode_is_deterministic_beside_a_cpu_hog(tmp_path):
    def run(name: str) -> Path:
        out = tmp_path / name
        run_experiment(
            RunOptions(scenario=load_scenario("takeoff"), out=out, seed=11, duration=25.0)
        )
        return out

    quiet = run("quiet")
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    hogs = [ctx.Process(target=_hog, args=(stop,), daemon=True) for _ in range(2)]
    for h in hogs:
        h.start()
    try:
        loaded = run("loaded")
    finally:
        stop.set()
        for h in hogs:
            h.join(timeout=10)
    a, b = read_run(quiet), read_run(loaded)
    assert a.samples.keys() == b.samples.keys()
    for column in a.samples:
        np.testing.assert_array_equal(a.samples[column], b.samples[column], err_msg=column)
    ea, eb = _events_without_wall_time(quiet), _events_without_wall_time(loaded)
    assert ea == eb
    assert any(e["kind"] == "instance" for e in ea), "the learner never ran"
    # The modelled latency is charged, not the measured one: T_M + T_C are still recorded.
    inst = [e for e in a.events if e["kind"] == "instance"]
    assert all(e["details"]["T_M"] > 0 for e in inst)
    assert a.meta["config"]["compute_latency"] == pytest.approx(0.01)


def test_a_longer_modelled_latency_delays_each_outcome(tmp_path):
    out = tmp_path / "slow"
    run_experiment(
        RunOptions(
            scenario=load_scenario("takeoff"), out=out, seed=11, duration=25.0, compute_latency=0.5
        )
    )
    for e in read_run(out).events:
        if e["kind"] == "instance":  # requested at the window's end, delivered 0.5 s later
            assert e["t"] == pytest.approx(e["details"]["window"][1] + 0.5, abs=0.011)


def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.Popen(
        [sys.executable, "-m", "evoctl", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _recorded_samples(path: Path) -> int:
    """Return how many samples the complete record batches of a live sample log hold."""
    if not path.is_file():
        return 0
    n = 0
    try:
        with pa.OSFile(str(path)) as f, pa.ipc.open_stream(f) as reader:
            for batch in reader:
                n += batch.num_rows
    except (pa.ArrowInvalid, OSError):  # a batch being written: count the complete ones
        pass
    return n


@pytest.mark.slow  # a subprocess run
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_the_run_cleanly(tmp_path, signum, code):
    out = tmp_path / "sig"
    # On the wall clock, so that the signal surely lands mid-run (a fast run may be over in
    # less than a poll): the operator's Ctrl-C on a rig.
    proc = _cli(
        ["run", "--scenario", "takeoff", "--realtime", "--duration", "60", "--out", str(out)]
    )
    samples = out / "samples.arrows"
    try:
        # The signal must land mid-run: wait for the first record batch (<= 1 s of samples),
        # not just the start event, after which the run may not have taken a step yet.
        for _ in range(1200):  # bounded: up to 120 s for the start (imports, kernels)
            if _recorded_samples(samples) > 0:
                break
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signum)
        stdout, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    run = read_run(out)
    assert run.summary is not None and run.summary["end"]["exit_code"] == code
    end = [e for e in run.events if e["kind"] == "end"]
    assert end and signal.Signals(signum).name in end[-1]["reason"]
    assert "0 V" in end[-1]["reason"]
    assert run.samples["t"].size > 0
    assert run.samples["t"].size == run.summary["loop"]["steps"]  # every step taken is recorded
    assert f"wrote {out}" in stdout and "run ended early" in err


@pytest.mark.slow  # a subprocess run
def test_a_recorder_failure_ends_the_run_with_exit_5_and_never_hangs(tmp_path):
    import resource

    out = tmp_path / "full"

    def limit() -> None:  # 100 kB per file: meta.json and the window fit, the sample log not
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    proc = _cli(
        ["run", "--scenario", "takeoff", "--duration", "60", "--out", str(out), "--json"],
        preexec_fn=limit,
    )
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 5, err
    summary = json.loads(stdout)
    assert "recorder failed" in summary["end"]["reason"]
    assert summary["loop"]["steps"] < 6000  # stopped early, did not run to the end
    assert summary["run_dir"] == str(out)


@pytest.mark.slow  # a subprocess run
def test_an_unreachable_plant_leaves_nothing_behind(tmp_path):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a port nobody answers on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    shm_before = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    out = tmp_path / "never"
    from evoctl.io.auth import load_or_create_key

    _, key_file, _ = load_or_create_key(tmp_path / "plant.key")  # a key, but no server
    plant = ["--plant", f"udp://127.0.0.1:{port}", "--key-file", str(key_file)]
    proc = _cli(["run", *plant, "--out", str(out)])
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 3, err
    assert "plant" in err and "Traceback" not in err
    assert not out.exists()
    if shm_before:
        # Shared-memory blocks only: the named semaphores (sem.*) belong to whatever else runs
        # on the machine with multiprocessing locks.
        left = {n for n in set(os.listdir("/dev/shm")) - shm_before if not n.startswith("sem.")}
        assert left == set()


@pytest.mark.slow  # a subprocess run
def test_realtime_smoke_records_what_the_os_granted(tmp_path):
    out = tmp_path / "rt"
    with warnings.catch_warnings(record=True):  # a refusal is a warning (with its fix)
        warnings.simplefilter("always")
        summary = run_experiment(
            RunOptions(
                scenario=load_scenario("takeoff"),
                out=out,
                mode="realtime",
                duration=3.0,
                rt_priority=10,
            )
        )
    rt = summary["rt"]
    assert set(rt) >= {"policy", "priority", "cpus", "memory_locked"}
    assert rt["policy"] in ("fifo", "other") and rt["cpus"]
    if rt["policy"] == "fifo":
        assert rt["priority"] == 10 and len(rt["cpus"]) == 1
    assert read_run(out).meta["rt"] == rt
    loop = summary["loop"]
    assert loop["steps"] > 0 and 0.0 <= loop["jitter_p99"] <= loop["jitter_max"]
    assert summary["end"]["exit_code"] == 0
    # the test process is back to normal scheduling afterwards
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def _slow_supervisor(experiment, slow_from: int, n_slow: int) -> None:
    """Make the supervisor take 1.5 periods of simulated time at some samples (injected).

    The chunked fast path hands the supervisor blocks of rows (``on_block``): here they go one
    row at a time through the slow ``on_sample``, with the clock at each row's release, as
    after its step.
    """
    sup = experiment.supervisor
    orig = sup.on_sample
    count = [0]

    def on_sample(*args, **kwargs):
        count[0] += 1
        if slow_from <= count[0] < slow_from + n_slow:
            experiment.clock.advance(1.5 * experiment.o.Ts)
        return orig(*args, **kwargs)

    def on_block(ts, rows, i0, i1):
        t, pitch, yaw, pitch_ref, yaw_ref = ts[i0:i1], *rows[:, i0:i1]
        schedule = experiment.loop.schedule
        for j in range(t.shape[0]):
            release = schedule.t0 + round(float(t[j]) / experiment.o.Ts) * schedule.period
            experiment.clock.sleep_until(release)
            p, y, pr, yr = float(pitch[j]), float(yaw[j]), float(pitch_ref[j]), float(yaw_ref[j])
            d = on_sample(float(t[j]), pr - p, yr - y, p, pitch_ref=pr, yaw_ref=yr)
            if d or experiment.clock.now() != release:
                return i0 + j + 1, d
        return i1, []

    sup.on_sample = on_sample
    sup.on_block = on_block


@pytest.mark.parametrize(("n_slow", "code"), [(12, 4), (5, 0)])
def test_the_overrun_limit_ends_the_run_with_exit_4(tmp_path, n_slow, code):
    from evoctl.runtime import run as run_module

    options = RunOptions(
        scenario=load_scenario("takeoff"), out=tmp_path / "ov", duration=3.0, max_overruns=10
    )
    experiment = run_module._Experiment(options, None)
    _slow_supervisor(experiment, 100, n_slow)
    summary = experiment.run()
    assert summary["end"]["exit_code"] == code
    run = read_run(tmp_path / "ov")
    if code:
        (fault,) = [e for e in run.events if e["kind"] == "fault"]
        assert fault["details"]["kind"] == "overrun" and "10 overrunning" in fault["reason"]
        assert summary["loop"]["steps"] < 300
        assert run.samples["v_pitch"].size > 0
    else:
        assert summary["loop"]["overruns"] == n_slow and summary["loop"]["steps"] == 300


def test_an_injected_failing_recorder_is_an_event_and_never_a_hang(tmp_path):
    from evoctl.runtime import run as run_module

    options = RunOptions(scenario=load_scenario("takeoff"), out=tmp_path / "rec", duration=5.0)
    experiment = run_module._Experiment(options, None)
    writer = experiment.writer

    class FullDisk:
        def write_batch(self, batch):
            raise OSError(28, "No space left on device")

        def close(self):
            pass

    writer._writer = FullDisk()  # fast mode writes inline: the failure is known at the flush
    summary = experiment.run()
    assert summary["end"]["exit_code"] == 5
    assert "No space left" in summary["end"]["reason"]
    assert summary["loop"]["steps"] < 500  # ended at the failure, not at the end
