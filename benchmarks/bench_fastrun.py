"""Benchmark of a fast-mode run: the per-sample path beside the compiled chunks, same run.

One invocation runs the same fast-mode experiment (``paper`` by default, seed 0) alternately
with ``RunOptions(chunked=False)`` (one ``ControlLoop.step`` per sample) and ``chunked=True``
(:mod:`evoctl.runtime.fastpath`), after one warm-up run of each (compiled kernels loaded), so
that both see the same host load. Reported per path: the median, p10 and p90 of the run's
compute (the summary's ``wall_time_s``: from the experiment's set-up to its summary, start-up
and imports excluded), the median CPU time of the calling thread over the whole
``run_experiment`` call (set-up included; less sensitive to a loaded host than wall time), and
the time spent in the genetic loops (the learner's ``answer``), which both paths share. The
issue's goal: at most 0.2 s of compute per ``paper`` run. The two paths give the same
samples and events (``tests/runtime/test_fastpath.py``); the benchmark checks that the two
runs' samples are equal.

``--against SRC`` compares the chunked run of this tree with the one of another checkout of
evoctl (its ``src`` folder, e.g. a ``git worktree`` of an older commit): one worker process per
tree, each warmed up by one run, then the runs alternate between the trees, so that both see the
same host load. It checks that both trees write the same samples and events (the measured
compute times aside). ``--no-dir`` runs both without a run directory (``RunOptions(out=None)``,
as a campaign's cells run) and compares their summaries instead (wall-clock fields aside).
``--profile N`` prints the N largest entries (cumulative time) of a
cProfile of one warm chunked run of this tree.

Usage::

    python benchmarks/bench_fastrun.py                       # paper, 5 runs per path
    python benchmarks/bench_fastrun.py --scenario disturbances --repeat 9
    python benchmarks/bench_fastrun.py --json
    python benchmarks/bench_fastrun.py --against ../old/src --repeat 9 --profile 30
    python benchmarks/bench_fastrun.py --against ../old/src --repeat 9 --no-dir
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import format_seconds, print_table, summarize  # noqa: E402

from evoctl.record.rundir import read_run  # noqa: E402
from evoctl.runtime import baseline as baseline_module  # noqa: E402
from evoctl.runtime import learner as learner_module  # noqa: E402
from evoctl.runtime.run import RunOptions, run_experiment  # noqa: E402
from evoctl.runtime.scenario import load_scenario  # noqa: E402

_MEASURED = ("T_M", "T_C", "T")


def _digest(out: Path) -> str:
    """Hash of a run's samples and events, the measured compute times left out."""
    h = hashlib.sha256((out / "samples.arrows").read_bytes())
    for line in (out / "events.jsonl").read_text().splitlines():
        event = json.loads(line)
        for key in _MEASURED:
            event["details"].pop(key, None)
        h.update(json.dumps(event, sort_keys=True).encode())
    return h.hexdigest()


def _summary_digest(summary: dict[str, Any]) -> str:
    """Hash of a summary, its wall-clock fields (wall time, measured compute times) left out."""
    kept = {k: v for k, v in summary.items() if k != "wall_time_s"}
    kept["instances"] = [
        {k: v for k, v in i.items() if k not in _MEASURED} for i in summary["instances"]
    ]
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()


def _run(
    scenario: str,
    seed: int,
    chunked: bool,
    where: Path | None,
    *,
    digest: list[str] | None = None,
) -> tuple[float, float, float, Any]:
    """One run; return its compute and CPU time (s), the genetic loops' time (s), its samples.

    ``where``: the folder of the run directory; None: no run directory (the samples returned
    are then None). ``digest``: append the hash of the run's samples and events (of its summary
    without a directory), then the CPU time of the genetic loops (s).
    """
    spent = [0.0, 0.0]
    answer = learner_module.Learner.answer

    def timed(self: Any, *args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        c = time.thread_time()
        try:
            return answer(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t
            spent[1] += time.thread_time() - c

    learner_module.Learner.answer = timed  # type: ignore[method-assign]
    # each run simulates its own LQR+I baseline: empty the cache a campaign's cells share
    getattr(baseline_module, "_CACHE", {}).clear()
    out = None if where is None else where / f"run-{int(chunked)}"
    try:
        cpu = time.thread_time()
        summary = run_experiment(
            RunOptions(
                scenario=load_scenario(scenario), mode="fast", seed=seed, out=out, chunked=chunked
            )
        )
        cpu = time.thread_time() - cpu
        samples = None if out is None else read_run(out).samples
        if digest is not None:
            digest += [_summary_digest(summary) if out is None else _digest(out), spent[1]]
    finally:
        learner_module.Learner.answer = answer  # type: ignore[method-assign]
        if out is not None:
            shutil.rmtree(out, ignore_errors=True)
    return float(summary["wall_time_s"]), cpu, spent[0], samples


def _worker(scenario: str, seed: int, no_dir: bool) -> int:
    """Run the chunked experiment once per line read; answer with one JSON line per run."""
    with tempfile.TemporaryDirectory() as tmp:
        for _ in sys.stdin:
            digest: list[Any] = []
            where = None if no_dir else Path(tmp)
            wall, cpu, ga, _ = _run(scenario, seed, True, where, digest=digest)
            answer = {"wall": wall, "cpu": cpu, "genetic": ga, "digest": digest[0]}
            print(json.dumps({**answer, "cpu_outside_genetic": cpu - digest[1]}))
            sys.stdout.flush()
    return 0


def _against(args: argparse.Namespace) -> int:
    """This tree's chunked run beside another tree's, alternating (module docstring)."""
    here = Path(__file__).resolve()
    trees = {"this tree": str(here.parents[1] / "src"), "other tree": str(Path(args.against))}
    workers = {}
    for label, src in trees.items():
        env = {**os.environ, "PYTHONPATH": src}
        cmd = [sys.executable, str(here), "--worker", "--scenario", args.scenario]
        cmd += ["--no-dir"] if args.no_dir else []
        workers[label] = subprocess.Popen(
            [*cmd, "--seed", str(args.seed)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
        )

    def one(label: str) -> dict[str, Any]:
        w = workers[label]
        assert w.stdin is not None and w.stdout is not None
        w.stdin.write("run\n")
        w.stdin.flush()
        return dict(json.loads(w.stdout.readline()))

    runs: dict[str, list[dict[str, Any]]] = {label: [] for label in trees}
    try:
        warm = {label: one(label) for label in trees}  # kernels loaded, caches filled
        for _ in range(args.repeat):
            for label in trees:
                runs[label].append(one(label))
    finally:
        for w in workers.values():
            assert w.stdin is not None
            w.stdin.close()
            w.wait(timeout=60)
    same = len({r["digest"] for label in trees for r in [warm[label], *runs[label]]}) == 1
    result: dict[str, Any] = {
        "scenario": args.scenario, "seed": args.seed, "repeat": args.repeat,
        "same_samples_and_events": same, "trees": trees, "run_directory": not args.no_dir,
    }  # fmt: skip
    rows = []
    for label in trees:
        t = summarize([r["wall"] for r in runs[label]])
        c = summarize([r["cpu"] for r in runs[label]])
        g = summarize([r["genetic"] for r in runs[label]])
        o = summarize([r["cpu_outside_genetic"] for r in runs[label]])
        result[label] = {
            **t.as_dict(), "cpu_median": c.median, "genetic_median": g.median,
            "cpu_outside_genetic_median": o.median,
        }  # fmt: skip
        rows.append(
            [label, format_seconds(t.median), t.spread(), format_seconds(c.median),
             format_seconds(g.median), format_seconds(o.median)]
        )  # fmt: skip
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(
            f"chunked fast-mode run of {args.scenario!r} (seed {args.seed}), "
            f"{args.repeat} runs per tree, alternating"
            + (", without a run directory" if args.no_dir else ""),
            [
                "tree",
                "compute median",
                "p10-p90",
                "CPU median",
                "genetic loops",
                "CPU outside them",
            ],  # fmt: skip
            rows,
        )
        what = "summaries" if args.no_dir else "samples and events"
        print(f"same {what}: {same}; goal: <= 0.2 s per paper run")
    return 0


def _profile(args: argparse.Namespace) -> None:
    """Print the largest entries of a cProfile of one warm chunked run of this tree."""
    with tempfile.TemporaryDirectory() as tmp:
        _run(args.scenario, args.seed, True, Path(tmp))  # warm-up
        profile = cProfile.Profile()
        profile.enable()
        _run(args.scenario, args.seed, True, Path(tmp))
        profile.disable()
    text = io.StringIO()
    stats = pstats.Stats(profile, stream=text)
    stats.sort_stats("cumulative").print_stats(args.profile)
    print(text.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=5, help="runs per path (after warm-up)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--against", metavar="SRC", help="another checkout's src folder")
    parser.add_argument("--profile", type=int, metavar="N", default=0)
    parser.add_argument(
        "--no-dir", action="store_true", help="--against: runs without a run directory"
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return _worker(args.scenario, args.seed, args.no_dir)
    if args.against:
        code = _against(args)
        if args.profile:
            _profile(args)
        return code
    if args.profile:
        _profile(args)
        return 0
    times: dict[bool, list[float]] = {False: [], True: []}
    genetic: dict[bool, list[float]] = {False: [], True: []}
    cpus: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(tmp)
        same = True
        first: dict[bool, Any] = {}
        for chunked in (False, True):  # warm-up: kernels loaded, caches filled
            first[chunked] = _run(args.scenario, args.seed, chunked, where)[3]
        for name in first[False]:
            a, b = first[False][name], first[True][name]
            same = same and a.shape == b.shape and bool((a == b).all())
        for _ in range(args.repeat):
            for chunked in (False, True):
                wall, cpu, ga, _ = _run(args.scenario, args.seed, chunked, where)
                times[chunked].append(wall)
                cpus[chunked].append(cpu)
                genetic[chunked].append(ga)
    result = {
        "scenario": args.scenario,
        "seed": args.seed,
        "repeat": args.repeat,
        "same_samples": same,
        "per_sample": {
            **summarize(times[False]).as_dict(),
            "cpu_s": cpus[False],
            "genetic_s": genetic[False],
        },
        "chunked": {
            **summarize(times[True]).as_dict(),
            "cpu_s": cpus[True],
            "genetic_s": genetic[True],
        },
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    rows = []
    for label, chunked in (("per sample", False), ("chunked", True)):
        t = summarize(times[chunked])
        g = summarize(genetic[chunked])
        c = summarize(cpus[chunked])
        rows.append(
            [label, format_seconds(t.median), t.spread(), format_seconds(c.median),
             format_seconds(g.median)]
        )  # fmt: skip
    print_table(
        f"fast-mode run of {args.scenario!r} (seed {args.seed}), {args.repeat} runs per path",
        ["path", "compute median", "p10-p90", "CPU median", "genetic loops"],
        rows,
    )
    ratio = summarize(times[False]).median / summarize(times[True]).median
    print(f"speed-up {ratio:.2f}x; same samples: {same}; goal: <= 0.2 s per paper run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
