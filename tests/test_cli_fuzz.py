"""Every subcommand, driven in process with hostile arguments and files: never a traceback.

Each case runs ``evoctl.cli.main(argv)`` in a scratch directory and checks: no exception escapes,
no "Traceback" on stderr, the exit code is 0 or 2, and nothing is written (or changed) when
the exit code is not 0. A case is one command's valid base arguments with one hostile value
(the catalogue, every value once), or a random mix of hostile values and junk tokens
(hypothesis). The hostile values must be refused before any compute, which keeps each case
short: a hostile value that is accepted would start a long run and time out.

``python -m tests.test_cli_fuzz`` prints the counts (cases, exit codes, tracebacks).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evoctl.cli import main

NESTED = "[" * 200_000 + "]" * 200_000

# name -> file content (bytes); written once into the fixture directory
FILES: dict[str, bytes] = {
    "binary.toml": bytes(range(256)) * 8,
    "binary.csv": bytes(range(256)) * 8,
    "binary.json": b"\x00\xff\xfe" * 100,
    "list.json": b"[1, 2, 3]",
    "nested.json": NESTED.encode(),
    "nested.toml": ("a = " + "[" * 5000 + "]" * 5000).encode(),
    "empty.csv": b"",
    "empty.toml": b"",
    "header.csv": b"t,v_pitch,v_yaw\n",
    "nan.csv": b"t,v_pitch,v_yaw\n0,nan,0\n0.01,1,1\n",
    "text.mat": b"not a mat file",
    "stop_margin.toml": b"duration = 2.0\n[[events]]\nt = 0.0\nset = { pitch_ref_deg = -40.0 }\n",
    "tiny_mass.toml": b"duration = 2.0\n[plant]\nm_heli = 1e-300\n",
    "huge.toml": b"duration = 1e300\n",
    "bad_fault.toml": (
        b'duration = 2.0\n[[events]]\nt = 1.0\nfault = { target = "pitch_sensor", kind = "melt", '
        b"duration = 1.0 }\n"
    ),
    "model_list.json": b"[0.1, 0.2]",
    "gains.json": b'{"pitch": {"kp": "x"}}',
}
RUN_DIRS = {  # name -> {file: content}
    "run_empty": {},
    "run_meta_list": {"meta.json": b"[1, 2]"},
    "run_meta_nested": {"meta.json": NESTED.encode()},
    "run_meta_binary": {"meta.json": bytes(range(256))},
    "run_meta_obj": {"meta.json": b'{"config": [], "Ts": "x"}', "samples.arrows": b"\x00" * 64},
}


def _make_fixture_dir(root: Path) -> Path:
    d = root / "in"
    d.mkdir()
    for name, content in FILES.items():
        (d / name).write_bytes(content)
    for name, files in RUN_DIRS.items():
        (d / name).mkdir()
        for f, content in files.items():
            (d / name / f).write_bytes(content)
    (d / "a_dir").mkdir()
    (d / "a_file.csv").write_text("x")
    # a small valid scenario (so that run reaches its own option checks)
    (d / "ok.toml").write_text("duration = 1.0\n")
    # a valid voltage file for simulate
    t = np.arange(20) * 0.01
    rows = "\n".join(f"{x:.2f},12.0,0.0" for x in t)
    (d / "inputs.csv").write_text("t,v_pitch,v_yaw\n" + rows + "\n")
    return d


def _p(d: Path, name: str) -> str:
    return str(d / name)


def catalogue(d: Path, w: Path) -> list[list[str]]:
    """Every command: its valid base arguments plus one hostile value each."""
    bad_in = [_p(d, n) for n in FILES] + [_p(d, "a_dir"), _p(d, "missing.csv"), ""]
    bad_out_file = [_p(d, "a_dir"), str(w / "no" / "such" / "dir" / "x.csv"), ""]
    bad_out_dir = [
        _p(d, "a_file.csv"),
        str(w / "no" / "such" / "dir" / "r"),
        _p(d, "run_meta_list"),
    ]
    bad_int = ["-1", "1e9", "nan", "abc", "99999999999999999999999", ""]
    bad_float = ["nan", "inf", "-inf", "-1", "0", "1e12", "1e-300", "abc", ""]
    run_dirs = [_p(d, n) for n in RUN_DIRS] + [_p(d, "a_file.csv"), _p(d, "missing")]
    cases: list[list[str]] = []

    def one(base: list[str], option: str | None, values: list[str]) -> None:
        for v in values:
            cases.append([*base, option, v] if option else [*base, v])

    one(["plant"], "--params", ["nope", "", "quanser-2006 "])
    sim = ["simulate", "--inputs", _p(d, "inputs.csv"), "--out", str(w / "sim.csv")]
    one(["simulate", "--out", str(w / "sim.csv")], "--inputs", bad_in)
    one(["simulate", "--inputs", _p(d, "inputs.csv")], "--out", [*bad_out_file, str(w / "x.txt")])
    one(sim, "--noise-deg", ["nan", "inf", "-1", "1e300"])
    one(sim, "--seed", ["-1", "abc", "1e3"])
    one(sim, "--dt", bad_float)
    one(sim, "--motor-lag", ["nan", "inf", "-1", "0", "1e300"])
    one(sim, "--params", ["nope"])
    ident = ["identify", _p(d, "inputs.csv")]
    one(["identify"], None, bad_in)
    one(ident, "--population", [*bad_int, "100000000", "0", "1"])
    one(ident, "--generations", [*bad_int, "100000000", "0"])
    one(ident, "--seed", ["-1", "abc"])
    one(ident, "--high-hz", bad_float)
    one(ident, "--high-rad-s", bad_float)
    one(ident, "--a-p", ["nan", "inf", "abc"])
    one(ident, "--plot", [*bad_out_file, str(w / "plot.txt")])
    one(ident, "--structure", ["nope", ""])
    one(ident, "--bound", ["k11=abc", "nope=1:2", "k11=2:1", "k11"])
    one(["tune"], "--model", bad_in)
    tune = ["tune", "--model", _p(d, "model_list.json")]
    one(tune, "--out", bad_out_file)
    one(tune, "--seed", ["-1"])
    one(tune, "--population", ["100000000", "-1"])
    one(tune, "--generations", ["100000000", "-1"])
    run = ["run", "--scenario", _p(d, "ok.toml"), "--out", str(w / "run")]
    one(["run", "--out", str(w / "run")], "--scenario", [*bad_in, "nope"])
    one(["run", "--scenario", _p(d, "ok.toml")], "--out", bad_out_dir)
    one(run, "--seed", ["-1", "abc", "1e3"])
    one(run, "--ts", ["0", "nan", "inf", "-0.01", "1e-9", "2", "0.003", "abc"])
    one(run, "--duration", ["1e12", "0", "-1", "nan", "inf", "abc"])
    one(run, "--budget", ["1e9", "0", "nan", "-1", "inf", "abc"])
    one([*run, "--fast"], "--plant", ["udp://127.0.0.1:1", "tcp://x", "udp://x:99999", "udp://"])
    one(run, "--plant", ["tcp://x", "udp://127.0.0.1:99999", "nope"])
    cases.append([*run, "--fast", "--realtime"])
    one(["report"], None, run_dirs)
    one(["report", _p(d, "run_meta_list")], "--out", bad_out_dir)
    one(["export"], None, run_dirs)
    one(["export", _p(d, "run_meta_list")], "--format", ["xyz", ""])
    one(["export", _p(d, "run_meta_list")], "--out", bad_out_dir)
    server = ["plant-server", "--duration", "0.2"]
    one(server, "--port", ["-1", "70000", "abc", "1e3"])
    one(server, "--ts", ["0", "nan", "-1", "2", "inf"])
    one(server, "--watchdog", ["0", "nan", "-1", "1e9", "inf"])
    one(["plant-server"], "--duration", ["0", "-1", "nan", "1e12", "inf"])
    one(server, "--host", ["0.0.0.0", "not a host", ""])
    one(server, "--params", ["nope"])
    one(["bench"], "--repeat", ["0", "-1", "1000000000", "abc"])
    one(["faults"], "--seed", ["-1", "abc", str(2**80)])
    cases.append(["nope"])
    cases.append(["run", "--no-such-option"])
    return cases


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            st_ = p.stat()
            out[str(p)] = (st_.st_size, st_.st_mtime_ns) if p.is_file() else (-1, 0)
    return out


CASE_TIMEOUT = 20
"""Seconds a case may take: a refusal takes milliseconds; only a run that started takes longer."""


class _Timeout(BaseException):
    pass


def _alarm(signum: int, frame: object) -> None:
    raise _Timeout


def run_case(argv: list[str], root: Path) -> tuple[str, str]:
    """Run one case from ``root``; return (outcome, stderr).

    The outcome is "0", "2", "exit N", "traceback", "timeout" or "wrote on error".
    """
    before = _tree(root)
    err = io.StringIO()
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(root / "work")
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_TIMEOUT)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(argv)
    except _Timeout:
        return "timeout", err.getvalue()
    except BaseException as exc:  # noqa: BLE001 - anything escaping main is the failure
        return "traceback", f"{type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(cwd)
    text = err.getvalue()
    if "Traceback" in text:
        return "traceback", text
    if code not in (0, 2):
        return f"exit {code}", text
    if code != 0:
        after = _tree(root)
        if after != before:
            changed = sorted(set(after.items()) ^ set(before.items()))
            return "wrote on error", f"{changed[:3]} {text}"
    return str(code), text


@pytest.fixture(scope="module")
def root():
    with tempfile.TemporaryDirectory() as tmp:
        r = Path(tmp)
        _make_fixture_dir(r)
        (r / "work").mkdir()
        yield r


def test_the_catalogue_of_hostile_values_is_refused_cleanly(root):
    cases = catalogue(root / "in", root / "work")
    bad = []
    for argv in cases:
        outcome, text = run_case(argv, root)
        if outcome != "2":
            bad.append((argv, outcome, text[-300:]))
    assert not bad, "\n".join(map(str, bad))


def _junk() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(["nan", "inf", "-1", "0", "1e12", "1e-300", "", "--", "-", "=", "--json"]),
        st.text(max_size=12),
        st.integers(-(2**70), 2**70).map(str),
        st.floats().map(repr),
    )


COMMANDS = [
    "plant",
    "simulate",
    "identify",
    "tune",
    "run",
    "report",
    "export",
    "plant-server",
    "bench",
    "faults",
]


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_random_hostile_arguments_never_crash(root, data):
    d, w = root / "in", root / "work"
    cases = catalogue(d, w)
    base = data.draw(st.sampled_from(cases))
    # one catalogue case (all hostile) plus junk: options repeated, junk tokens, files swapped
    extra = data.draw(
        st.lists(
            st.one_of(
                _junk(),
                st.sampled_from([_p(d, n) for n in FILES] + [_p(d, n) for n in RUN_DIRS]),
                st.sampled_from(["--seed", "--out", "--ts", "--json", "--duration", "--budget"]),
            ),
            max_size=4,
        )
    )
    argv = [*base, *extra]
    outcome, text = run_case(argv, root)
    # junk after a hostile value may make a valid command line only by an accident of
    # parsing; such a line must still exit 0 or 2
    assert outcome in ("0", "2"), (argv, outcome, text[-500:])


def _main(n_random: int = 300) -> None:  # pragma: no cover - the measuring entry point
    """Run the catalogue and ``n_random`` seeded random mixes; print the counts as JSON."""
    import random

    rnd = random.Random(0)
    counts: dict[str, Counter[str]] = {"catalogue": Counter(), "random": Counter()}
    failures = []
    junk = ["nan", "inf", "-1", "0", "1e12", "1e-300", "", "--", "-", "=", "--json", "\x00", "é"]
    with tempfile.TemporaryDirectory() as tmp:
        r = Path(tmp)
        d = _make_fixture_dir(r)
        (r / "work").mkdir()
        cases = catalogue(d, r / "work")
        files = [_p(d, n) for n in FILES] + [_p(d, n) for n in RUN_DIRS]
        options = ["--seed", "--out", "--ts", "--json", "--duration", "--budget", "--fast"]
        mixes = [
            [*rnd.choice(cases), *rnd.choices(junk + files + options, k=rnd.randint(0, 4))]
            for _ in range(n_random)
        ]
        for stage, argvs in (("catalogue", cases), ("random", mixes)):
            for argv in argvs:
                print(" ".join(argv)[-150:], file=sys.stderr, flush=True)
                outcome, text = run_case(argv, r)
                counts[stage][outcome] += 1
                if outcome not in ("0", "2") or (stage == "catalogue" and outcome != "2"):
                    failures.append({"argv": argv[:8], "outcome": outcome, "stderr": text[-200:]})
    json.dump({"cases": {k: sum(v.values()) for k, v in counts.items()}, "outcomes": counts,
               "failures": failures}, sys.stdout, indent=1, default=str)  # fmt: skip
    print()


if __name__ == "__main__":  # pragma: no cover
    _main()
