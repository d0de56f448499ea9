"""Campaigns on Dask: results, failing cells, resume, the report, a real scheduler, a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from evoctl.campaign import load_spec, run_campaign
from evoctl.campaign.driver import connect
from evoctl.campaign.report import build_sweep_report
from evoctl.campaign.store import results_schema
from evoctl.errors import ConfigError
from evoctl.models import from_params

FIELDS = ("k11", "k12", "k21", "k22", "a_p", "a_y")
ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "results.parquet").to_pylist()


def test_campaign_with_a_failing_cell_resumes_and_reports(write_spec, tmp_path):
    # Ts = 0.003 s is no divisor of the learner's 0.01 s: the run itself raises.
    spec = load_spec(
        write_spec("seeds = [0, 1]\n[grid]\nK_pp_scale = [1.25]\nTs = [0.01, 0.003]\n")
    )
    out = tmp_path / "campaign"
    seen = []
    result = run_campaign(spec, out, workers=2, processes=False, on_progress=seen.append)
    assert (result.cells, result.done, result.skipped, result.failed) == (4, 2, 0, 2)
    assert seen[-1].done + seen[-1].failed == 4
    table = pq.read_table(out / "results.parquet")
    assert table.schema.equals(results_schema(spec))
    rows = table.to_pylist()
    assert [r["cell_id"] for r in rows] == [c.cell_id for c in spec.cells()]
    p0 = spec.scenario.params()
    for r in rows:
        assert r["K_pp_scale"] == 1.25
        if r["Ts"] == 0.003:
            assert r["status"] == "error"
            assert "multiple" in r["error"] and "Traceback" in r["traceback"]
            assert r["itae_pitch"] is None
            continue
        assert r["status"] == "ok", r["error"]
        assert r["samples"] == 1200
        # the truth at the end: the unit (K_pp x1.25) after the scenario's change (x0.8)
        true = from_params(p0._replace(K_pp=p0.K_pp * 1.25 * 0.8))
        for k in FIELDS:
            assert np.isclose(r[f"true_{k}"], getattr(true, k))
        # over the parameters the default structure ``paper`` evolves (a_p, a_y stay nominal)
        evolved = ("k11", "k12", "k21", "k22")
        err = max(abs(r[f"final_{k}"] - getattr(true, k)) / abs(getattr(true, k)) for k in evolved)
        assert np.isclose(r["model_error"], err)
        assert r["itae_pitch"] == pytest.approx(r["seg0_itae_pitch"] + r["seg1_itae_pitch"])
        lqri = r["lqri_itae_pitch"] + r["lqri_itae_yaw"]
        assert r["itae_ratio"] == pytest.approx((r["itae_pitch"] + r["itae_yaw"]) / lqri)
        assert 0 <= r["segments_beating_lqri"] <= 2
        assert 0.0 < r["lqri_mean_abs_du_pitch"] < 1.0 and 0.0 < r["lqri_mean_abs_du_yaw"] < 1.0
        assert r["adaptation_latency_s"] >= 0.0
        assert r["wall_time_s"] > 0.0 and r["mean_abs_du_pitch"] > 0.0
    ok = [r for r in rows if r["status"] == "ok"]
    # noise-free sensors: the seeds share the baseline (each run simulates it)
    assert ok[0]["seg0_lqri_itae_pitch"] == ok[1]["seg0_lqri_itae_pitch"]
    assert ok[0]["itae_pitch"] != ok[1]["itae_pitch"]  # the seeds differ
    assert not (out / "journal.jsonl").exists() and not (out / "runs").exists()

    again = run_campaign(spec, out, workers=1, processes=False)
    assert (again.done, again.skipped, again.failed) == (0, 4, 0)
    assert _rows(out) == rows

    report = build_sweep_report(out)
    assert report.html.is_file() and (report.out_dir / "distributions.png").is_file()
    assert report.stats["status"] == {"error": 2, "ok": 2}
    assert report.stats["shares"]["failed"]["k"] == 2
    lo, hi = report.stats["shares"]["failed"]["ci95"]
    assert lo < 0.5 < hi
    page = report.html.read_text()
    assert "Failures and faults" in page and "whole multiple" in page


def test_a_directory_of_another_campaign_is_refused(write_spec, tmp_path):
    out = tmp_path / "c"
    run_campaign(
        load_spec(write_spec("seeds = [0]\nduration = 2.0\n")), out, workers=1, processes=False
    )
    other = load_spec(
        write_spec("seeds = [0]\nduration = 2.0\n[grid]\nB_y_scale = [1.1]\n", "o.toml")
    )
    with pytest.raises(ConfigError, match="another campaign"):
        run_campaign(other, out, workers=1, processes=False)


def test_robustness_map_over_two_grid_keys(write_spec, tmp_path):
    spec = load_spec(
        write_spec(
            "seeds = [0]\nduration = 3.0\n[grid]\nK_pp_scale = [0.9, 1.1]\nB_y_scale = [0.9, 1.1]\n"
        )
    )
    out = tmp_path / "c"
    run_campaign(spec, out, workers=2, processes=False, keep_runs=True)
    rows = _rows(out)
    assert len(list((out / "runs").iterdir())) == 4
    assert (out / "runs" / rows[0]["cell_id"] / "summary.json").is_file()
    report = build_sweep_report(out)
    m = report.stats["robustness_map"]
    assert (m["x"], m["y"]) == ("K_pp_scale", "B_y_scale")
    med = np.array(m["median"], dtype=float)
    for r in rows:
        i = [0.9, 1.1].index(r["K_pp_scale"])
        j = [0.9, 1.1].index(r["B_y_scale"])
        assert med[j, i] == pytest.approx(r["itae_ratio"])
    assert (report.out_dir / "robustness_map.png").is_file()


@pytest.mark.slow
def test_local_cluster_with_processes_through_the_cli(write_spec, tmp_path):
    spec = write_spec("seeds = [0, 1]\nduration = 3.0\n")
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "evoctl", "sweep", str(spec), "--out", str(out), "--workers", "2"]
    proc = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 0, proc.stderr
    counts = json.loads(proc.stdout)
    assert {k: counts[k] for k in ("cells", "done", "skipped", "failed")} == {
        "cells": 2,
        "done": 2,
        "skipped": 0,
        "failed": 0,
    }
    rows = _rows(out)
    assert len({r["worker"] for r in rows}) >= 1 and all(r["status"] == "ok" for r in rows)
    with connect(workers=2) as client:
        # read in the workers (os.environ.get itself would be pickled with this process's)
        env = client.run(lambda: __import__("os").environ.get("NUMBA_NUM_THREADS"))
        assert len(env) == 2 and set(env.values()) == {"1"}

        # forked from the warmed server: the chunk kernel is compiled before any cell
        def compiled() -> int:
            from evoctl.runtime.fastpath import advance_chunk

            return len(advance_chunk.signatures)

        loaded = client.run(compiled)
        assert all(n > 0 for n in loaded.values()), loaded
    rep = subprocess.run(
        [sys.executable, "-m", "evoctl", "sweep-report", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert rep.returncode == 0, rep.stderr
    assert json.loads(rep.stdout)["cells"] == 2


def _wait_for(path: Path, proc: subprocess.Popen, deadline_s: float) -> None:
    end = time.monotonic() + deadline_s
    while not path.exists():
        assert proc.poll() is None, "process ended early"
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.2)


@pytest.mark.slow
def test_real_scheduler_and_worker_on_loopback(write_spec, tmp_path):
    spec = load_spec(write_spec("seeds = [0, 1, 2]\nduration = 3.0\n"))
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dask",
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(sched_file),
                ],
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        _wait_for(sched_file, procs[0], 60)
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dask",
                    "worker",
                    "--scheduler-file",
                    str(sched_file),
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--death-timeout",
                    "60",
                ],
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        result = run_campaign(spec, tmp_path / "c", scheduler=address)
        assert (result.done, result.failed, result.workers) == (3, 0, 1)
        rows = _rows(tmp_path / "c")
        assert [r["seed"] for r in rows] == [0, 1, 2]
        assert len({r["worker"] for r in rows}) == 1
    finally:
        for p in reversed(procs):
            p.kill()
            p.wait(timeout=30)


@pytest.mark.slow
def test_resume_after_the_driver_is_killed(write_spec, tmp_path):
    spec_path = write_spec("seeds = [0, 1, 2, 3, 4, 5, 6, 7]\nduration = 4.0\n")
    out = tmp_path / "c"
    driver = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "evoctl",
            "sweep",
            str(spec_path),
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        end = time.monotonic() + 240
        journal = out / "journal.jsonl"
        while not (journal.exists() and b"\n" in journal.read_bytes()):
            assert driver.poll() is None, "the driver ended before it was killed"
            assert time.monotonic() < end, "no row reached the journal"
            time.sleep(0.05)
    finally:
        os.killpg(driver.pid, signal.SIGKILL)  # the driver and its cluster's processes
        driver.wait(timeout=30)
    assert not (out / "results.parquet").exists()
    written = {
        json.loads(line)["cell_id"]
        for line in journal.read_text().splitlines(keepends=True)
        if line.endswith("\n")
    }
    assert 1 <= len(written) < 8
    spec = load_spec(spec_path)
    result = run_campaign(spec, out, workers=2, processes=False)
    assert result.skipped == len(written) and result.done == 8 - len(written)
    ids = [r["cell_id"] for r in _rows(out)]
    assert sorted(ids) == sorted(c.cell_id for c in spec.cells()) and len(set(ids)) == 8


def test_warm_up_flies_a_short_run_and_a_ready_client_runs_the_campaign(write_spec, tmp_path):
    from evoctl import __version__
    from evoctl.campaign.driver import warm_up

    info = warm_up(0.5)  # a short paper run in a temporary directory
    assert info["evoctl"] == __version__ and info["warm_up_s"] > 0.0
    assert warm_up(0.0)["warm_up_s"] < info["warm_up_s"]
    spec = load_spec(write_spec("seeds = [0, 1]\n"))
    with connect(workers=2, processes=False, warm_up_s=0.5) as client:
        result = run_campaign(spec, tmp_path / "c", client=client, workers=99)
        assert client.status == "running"  # the campaign leaves the caller's client open
    assert (result.cells, result.done, result.failed, result.workers) == (2, 2, 0, 2)
    rows = pq.read_table(tmp_path / "c" / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "ok"]


def test_the_cli_says_when_the_workers_server_compiles(write_spec, tmp_path, capsys, monkeypatch):
    # the notice comes once the spec is read; the local workers' server starts before that
    import evoctl._jit
    import evoctl.campaign.driver as driver
    import evoctl.campaign.forkserver as forkserver
    from evoctl.cli import main

    started = []
    monkeypatch.setattr(forkserver, "start_worker_server", lambda: started.append(1))

    def no_campaign(spec, out, **kwargs):
        return driver.CampaignResult(0, 0, 0, 0, 0.0, 0, Path(out) / "results.parquet")

    monkeypatch.setattr(driver, "run_campaign", no_campaign)
    monkeypatch.setattr("evoctl.campaign.run_campaign", no_campaign, raising=False)
    spec = str(write_spec("seeds = [0]\n"))
    monkeypatch.setattr(evoctl._jit, "kernels_cached", lambda: False)
    assert main(["sweep", spec, "--out", str(tmp_path / "a"), "--json"]) == 0
    assert capsys.readouterr().err.startswith("compiling kernels (first run only")
    assert started == [1]
    assert main(["sweep", spec, "--out", str(tmp_path / "b"), "--scheduler", "x:1"]) == 0
    assert "compiling" not in capsys.readouterr().err  # remote workers compile on their hosts
    monkeypatch.setattr(evoctl._jit, "kernels_cached", lambda: True)
    assert main(["sweep", spec, "--out", str(tmp_path / "c"), "--json"]) == 0
    assert "compiling" not in capsys.readouterr().err and started == [1, 1]
    assert main(["sweep", spec, "--out", str(tmp_path / "d"), "--workers", "0"]) == 2
    assert started == [1, 1]  # a bad option starts nothing
    monkeypatch.setattr(evoctl._jit, "kernels_cached", lambda: False)
    bad = str(write_spec("seeds = [0]\n[grid]\nK_pp_scale = [-1.0]\n"))
    assert main(["sweep", bad, "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "compiling" not in err and err.startswith("error:")  # an invalid spec: the error only
