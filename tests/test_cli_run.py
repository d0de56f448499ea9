"""`evoctl run` end to end through the command line."""

from __future__ import annotations

import json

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
    for name in ("meta.json", "samples.arrows", "events.jsonl", "summary.json"):
        assert (out / name).is_file()


def test_run_text_shows_progress_and_a_closing_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--scenario", "takeoff", "--duration", "11", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "model replacements" in text and f"wrote {out}" in text


def test_bad_options_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--fast", "--realtime", "--out", str(out)]) == 2
    assert main(["run", "--scenario", "no-such-scenario", "--out", str(out)]) == 2
    assert main(["run", "--budget", "0", "--out", str(out)]) == 2
    assert not out.exists()
    assert "error:" in capsys.readouterr().err


def test_kernel_cache_is_found_where_numba_writes_it(tmp_path, monkeypatch) -> None:
    """The first-run notice keys on numba's index files, in NUMBA_CACHE_DIR when that is set."""
    from evoctl._jit import kernels_cached

    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert not kernels_cached()
    (cache / "evoctl" / "plants").mkdir(parents=True)
    (cache / "evoctl" / "plants" / "_kernels.rk4-10.py311.nbi").write_bytes(b"")
    assert kernels_cached()
