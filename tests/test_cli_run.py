"""`evoctl run` end to end through the command line."""

from __future__ import annotations

import json

import pytest

from evoctl.cli import main


def test_run_json_prints_the_summary_and_writes_the_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["run", "--scenario", "takeoff", "--duration", "12", "--seed", "2", "--out", str(out),
         "--json"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["loop"]["steps"] == 1200 and summary["scenario"] == "takeoff"
    assert summary["run_dir"] == str(out)
    assert summary["end"] == {"reason": "run complete", "exit_code": 0}
    assert summary["rt"]["policy"] == "other"
    for name in ("meta.json", "samples.arrows", "events.jsonl", "summary.json"):
        assert (out / name).is_file()


def test_run_text_is_plain_when_piped_and_ends_with_the_next_command(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--scenario", "takeoff", "--duration", "11", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "model replacements" in text
    lines = text.strip().splitlines()
    assert lines[-2] == f"wrote {out}" and lines[-1] == f"next: evoctl report {out}"
    assert "\x1b[" not in text and "┃" not in text  # no live-panel artefacts


def test_an_existing_run_is_refused_with_the_fix_and_replaced_with_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--scenario", "takeoff", "--duration", "2", "--out", str(out), "--json"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    bad = ["run", "--duration", "2", "--out", str(tmp_path / "other"), "--overwrite"]
    assert main(bad) == 2  # --overwrite replaces run directories only
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_default_run_directories_are_numbered(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["run", "--scenario", "takeoff", "--duration", "1", "--json"]) == 0
    dirs = [json.loads(x)["run_dir"] for x in _json_objects(capsys.readouterr().out)]
    assert dirs == ["runs/takeoff-0", "runs/takeoff-1"]


def _json_objects(text: str) -> list[str]:
    dec = json.JSONDecoder()
    out, i = [], 0
    while i < len(text):
        if text[i].isspace():
            i += 1
            continue
        obj, j = dec.raw_decode(text, i)
        out.append(json.dumps(obj))
        i = j
    return out


def test_bad_options_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--fast", "--realtime", "--out", str(out)]) == 2
    assert main(["run", "--scenario", "no-such-scenario", "--out", str(out)]) == 2
    assert main(["run", "--budget", "0", "--out", str(out)]) == 2
    assert main(["run", "--rt-priority", "100", "--realtime", "--out", str(out)]) == 2
    assert main(["run", "--rt-priority", "10", "--fast", "--out", str(out)]) == 2
    assert main(["run", "--compute-latency", "-1", "--out", str(out)]) == 2
    assert not out.exists()
    assert "error:" in capsys.readouterr().err


def test_kernel_cache_is_found_where_numba_writes_it(tmp_path, monkeypatch) -> None:
    """The first-run notice keys on numba's index files of this installation's kernel folders."""
    from evoctl._jit import kernel_dirs, kernels_cached, numba_subpath

    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert not kernels_cached()
    (cache / "evoctl" / "plants").mkdir(parents=True)  # where no numba writes for this tree
    (cache / "evoctl" / "plants" / "_kernels.rk4-10.py311.nbi").write_bytes(b"")
    assert not kernels_cached()
    folders = kernel_dirs()
    assert len(folders) > 1
    for folder in folders:
        (cache / numba_subpath(folder)).mkdir(parents=True)
        (cache / numba_subpath(folder) / "_kernels.k-10.py311.nbi").write_bytes(b"")
        assert kernels_cached() == (folder == folders[-1])  # every folder's kernels, or none


class _Helper:
    """Stands for the first run's compiling process: records that it was ended."""

    def __init__(self, log: list[str]) -> None:
        self.log = log

    def kill(self) -> None:
        self.log.append("killed")

    def wait(self) -> int:
        self.log.append("waited")
        return -9


def test_a_first_run_says_it_compiles_and_compiles_beside_itself(tmp_path, capsys, monkeypatch):
    import evoctl._jit
    import evoctl.compile_helper as compile_helper

    log: list[str] = []

    def start(budget: float) -> _Helper:
        log.append(f"started {budget}")
        return _Helper(log)

    monkeypatch.setattr(compile_helper, "start_compile_helper", start)
    monkeypatch.setattr(compile_helper, "idle_cpu", lambda: True)
    monkeypatch.setattr(evoctl._jit, "kernels_cached", lambda: False)
    args = ["run", "--scenario", "takeoff", "--duration", "1", "--budget", "0.5", "--json"]
    assert main([*args, "--out", str(tmp_path / "first")]) == 0
    assert capsys.readouterr().err.startswith("compiling kernels (first run only")
    assert log == ["started 0.5", "killed", "waited"]  # ended with the run, never left behind
    log.clear()
    monkeypatch.setattr(compile_helper, "idle_cpu", lambda: False)  # a busy host: no helper
    assert main([*args, "--out", str(tmp_path / "busy")]) == 0
    assert log == [] and capsys.readouterr().err.startswith("compiling kernels")
    monkeypatch.setattr(evoctl._jit, "kernels_cached", lambda: True)
    assert main([*args, "--out", str(tmp_path / "cached")]) == 0
    assert log == [] and "compiling" not in capsys.readouterr().err


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_the_compile_helper_compiles_the_learners_kernels_and_exits(tmp_path) -> None:
    # run for real: its code is a string, so only running it shows that it works (with the
    # kernels cached it loads them and exits; on a fresh cache it compiles them)
    import subprocess

    from evoctl.compile_helper import start_compile_helper

    helper = start_compile_helper(0.5)
    try:
        assert helper.wait(timeout=600) == 0
    except subprocess.TimeoutExpired:
        helper.kill()
        raise


def test_a_scenario_in_the_old_hz_keys_runs_and_says_how_to_update(tmp_path, capsys):
    scenario = tmp_path / "old.toml"
    scenario.write_text('duration = 2.0\n[excitation]\nkind = "multisine"\nf_low = 0.5\n')
    out = tmp_path / "run"
    assert main(["run", "--scenario", str(scenario), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    assert "warning: scenario key 'excitation.f_low' (Hz) is deprecated" in captured.err
    assert "'w_low' = 3.14159" in captured.err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["config"]["scenario"]["excitation"]["w_low"] == 2 * 3.141592653589793 * 0.5
    assert json.loads(captured.out)["run_dir"] == str(out)


@pytest.mark.slow  # a subprocess (python -m evoctl or a fresh interpreter)
def test_a_run_imports_only_what_it_uses(tmp_path) -> None:
    # what a simulated run never needs: the report's libraries, the network link and server,
    # the replay, pandas, scipy's signal module (each costs start-up time)
    import subprocess
    import sys

    argv = ["run", "--scenario", "takeoff", "--duration", "1", "--json", "--out", str(tmp_path)]
    code = (
        "import sys\n"
        "from evoctl.cli import main\n"
        f"main({argv!r})\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('matplotlib', 'pandas', 'control') or m in ('scipy.signal', 'evoctl.io.network', "
        "'evoctl.io.server', 'evoctl.io.replay', 'evoctl.report')))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip().splitlines()[-1] == "[]"
