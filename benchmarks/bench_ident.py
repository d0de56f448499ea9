"""T_M of the genetic identification at the paper's setting, side by side with DEAP; accuracy.

T_M is the computational time of one optimisation instance of the identification loop (paper
eq. 10): population 10, 5 generations, a window of N = 1000 samples at Ts = 0.01 s; the paper
reports T_M = 20 s in MATLAB on a Pentium III. All cases run in this process on the same windows
of closed-loop data (simulated hover with PRBS excitation, quantised encoders, 1 mrad noise):

- ``evoctl loop``: :class:`evoctl.ident.IdentificationLoop.step` on successive windows, the
  running model injected (the on-line use); preprocessing and window reduction included.
- ``evoctl identify``: :func:`evoctl.ident.identify` with population 10 and 5 generations from
  scratch (input checks and the filter's nuisance basis included).
- ``DEAP, O(1) criterion``: DEAP's ``eaSimple`` (binary tournament, BLX-0.5, uniform mutation,
  Table 1 rates, set up by :func:`evoctl.peers.run_deap`) calling the same criterion once per
  individual through evoctl's O(1) kernel, after the same preprocessing and window reduction.
- ``DEAP, simulated criterion``: the same, each individual's criterion by simulating the model
  over the window (evoctl's per-candidate kernel), as a straightforward implementation does.

``--accuracy`` also prints the identification accuracy over seeds and noise levels (the table of
docs/identification.md).

``--against TREE`` compares this source tree with another checkout (``TREE/src``) side by side:
in one invocation, alternating between the trees, each round a fresh process per tree that runs
a fast-mode ``paper`` run twice (the second one timed, the compiled kernels loaded) and reports
the identification cost per instance in that run (the ``T_M`` of every instance: everything the
learner does for one identification), and ``T_M`` at Table 1 settings
(:func:`evoctl.bench.time_identification`, 30 instances). Medians over instances, then over
rounds.

``--replay-against TREE`` replays recorded windows through the on-line loop in this tree and in
another checkout (a fresh process each) and compares every instance's outcome to the last bit:
model, criteria, evaluations, warnings, excluded spans, history, and the engine's state at the
end. The windows slide over closed-loop records of the nominal plant and of units with their
constants moved up to 30 %, with and without torque pushes, with and without noise, in both
structures, some as strided views, some without a running model, with a state round trip in
the middle; then the error cases (constant, non-finite, too short, bad shapes).

Run: ``python benchmarks/bench_ident.py [--quick] [--accuracy] [--json]``,
``python benchmarks/bench_ident.py --against /path/to/other/checkout [--rounds 5] [--json]`` or
``python benchmarks/bench_ident.py --replay-against /path/to/other/checkout``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _harness import format_seconds, print_table, summarize

from evoctl import peers
from evoctl.ident import IdentificationLoop, _kernels, closed_loop_data, identify, prepare_window
from evoctl.ident.datagen import Push
from evoctl.ident.identify import DEFAULT_BOUNDS
from evoctl.ident.preprocess import BandPass
from evoctl.models import from_params
from evoctl.plants.heli2dof import get_params

POP, GENS, N = 10, 5, 1000
CROSSOVER_RATE, MUTATION_RATE = 0.8, 0.02
GENES = ("k11", "k12", "k21", "k22")
NAMES = ("k11", "k12", "k21", "k22", "a_p", "a_y")


def _data(duration: float, seed: int, noise: float = 1e-3) -> Any:
    return closed_loop_data(
        rng=np.random.default_rng(seed), noise_std=(noise, noise), duration=duration
    )


def time_loop(d: Any, n_windows: int, hop: int) -> list[float]:
    loop = IdentificationLoop(d.ts, rng=np.random.default_rng(0))
    current = from_params(get_params())
    out = []
    for i in range(n_windows + 3):
        k = (i * hop) % (d.u.shape[0] - N)
        s = loop.step(d.u[k : k + N], d.y[k : k + N], current=current)
        current = s.model
        if i >= 3:  # the first instances load the compiled kernels
            out.append(s.T_M)
    return out


def time_identify(d: Any, n: int) -> list[float]:
    out = []
    for i in range(n + 2):
        r = identify(
            d.u[:N],
            d.y[:N],
            d.ts,
            rng=np.random.default_rng(i),
            population_size=POP,
            generations=GENS,
            polish=False,  # the paper's GA alone, as Table 1 times it
            exclude_transients=False,
        )
        if i >= 2:
            out.append(r.T_M)
    return out


def time_deap(d: Any, n: int, simulated: bool) -> list[float]:
    fixed = np.array(from_params(get_params()))
    band = BandPass(Ts=d.ts)  # the filter is designed once, as in evoctl's own cases
    bounds = np.array([DEFAULT_BOUNDS[g] for g in GENES], dtype=np.float64)
    out = []
    for i in range(n + 2):
        t0 = time.perf_counter()
        w = prepare_window(d.u[:N], d.y[:N], d.ts, band=band)
        q0, h, starts = w.basis
        if simulated:
            row = fixed.copy()[None, :]

            def evaluate(ind: Sequence[float], w: Any = w, row: Any = row) -> float:
                row[0, :4] = ind
                v = _kernels._criterion_batch_sim(
                    w.uf, w.yf, w.ts, w.basis.q0, w.basis.h, w.basis.starts, row
                )
                return float(v[0])
        else:
            r = _kernels._window_factor(w.uf, w.yf, w.ts, q0, h, starts, fixed[4], fixed[5])
            row = np.empty((1, 4))

            def evaluate(ind: Sequence[float], r: Any = r, row: Any = row) -> float:
                row[0] = ind
                return float(_kernels._criterion_batch_factor(r, row)[0])

        # evoctl.peers sets DEAP up as the module docstring says (toolbox set-up timed, too).
        peers.run_deap(
            evaluate,
            bounds,
            population_size=POP,
            generations=GENS,
            seed=i,
            crossover_rate=CROSSOVER_RATE,
            mutation_rate=MUTATION_RATE,
        )
        if i >= 2:
            out.append(time.perf_counter() - t0)
    return out


def accuracy(
    seeds: int, noises: Sequence[float], structures: Sequence[str]
) -> list[dict[str, Any]]:
    rows = []
    unit = _other_unit()
    for structure in structures:
        for noise in noises:
            errs = []
            for s in range(seeds):
                p = unit if structure == "extended" else None
                d = closed_loop_data(
                    p, rng=np.random.default_rng(1000 + s), noise_std=(noise, noise)
                )
                r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(s), structure=structure)
                true = np.array(d.true_model)
                errs.append(np.abs(np.array(r.model) - true) / np.abs(true))
            e = np.array(errs)
            rows.append(
                {
                    "structure": structure,
                    "plant": "other unit" if structure == "extended" else "quanser-2006",
                    "noise_mrad": noise * 1e3,
                    "seeds": seeds,
                    "median_rel_err": dict(zip(NAMES, np.median(e, axis=0).tolist(), strict=True)),
                    "p90_rel_err": dict(
                        zip(NAMES, np.percentile(e, 90, axis=0).tolist(), strict=True)
                    ),
                }
            )
    return rows


def _other_unit() -> Any:
    return get_params(K_pp=0.204 * 0.6, K_yy=0.072 * 0.5, B_p=0.8 * 0.7, B_y=0.318 * 1.5)


def design(seeds: int) -> dict[str, Any]:
    """The two design choices measured: log-scaled genes (offline) and immigrants (on line)."""
    unit = _other_unit()
    genes: dict[str, Any] = {}
    for log in (True, False):
        errs = []
        for s in range(seeds):
            d = closed_loop_data(unit, rng=np.random.default_rng(2000 + s), noise_std=(1e-3, 1e-3))
            r = identify(d.u, d.y, d.ts, rng=np.random.default_rng(s), structure="extended",
                         log_genes=log)  # fmt: skip
            true = np.array(d.true_model)
            errs.append(np.abs(np.array(r.model) - true) / true)
        genes["log" if log else "linear"] = dict(
            zip(NAMES, np.median(errs, axis=0).tolist(), strict=True)
        )
    online: dict[str, Any] = {}
    nominal = from_params(get_params())
    for imm in (0, 2):
        errs, gaps = [], []
        for s in range(seeds):
            d = closed_loop_data(unit, rng=np.random.default_rng(3000 + s), noise_std=(1e-3, 1e-3),
                                 duration=30.0)  # fmt: skip
            loop = IdentificationLoop(d.ts, rng=np.random.default_rng(s), structure="extended",
                                      immigrants=imm)  # fmt: skip
            current = nominal
            for k in range(0, 2000, 50):  # 40 instances, the window moving by 0.5 s
                current = loop.step(d.u[k : k + N], d.y[k : k + N], current=current).model
            w = prepare_window(d.u[1950 : 1950 + N], d.y[1950 : 1950 + N], d.ts)
            v_nom, v_loop, v_true = _kernels._criterion_batch_sim(
                w.uf, w.yf, w.ts, *w.basis, np.array([nominal, current, d.true_model])
            )
            gaps.append((v_nom - v_loop) / (v_nom - v_true))
            true = np.array(d.true_model)
            errs.append(np.abs(np.array(current) - true) / true)
        online[f"immigrants={imm}"] = {
            "median_rel_err": dict(zip(NAMES, np.median(errs, axis=0).tolist(), strict=True)),
            "criterion_gap_closed": float(np.median(gaps)),
        }
    return {"genes_offline_extended": genes, "online_40_instances": online}


_RUN_WORKER = """
import json, sys, tempfile, time
from pathlib import Path
import numpy as np
from evoctl import bench
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario
seed = int(sys.argv[1])
def run():
    out = Path(tempfile.mkdtemp()) / "run"
    t = time.process_time()
    run_experiment(RunOptions(scenario=load_scenario("paper"), out=out, seed=seed))
    cpu = time.process_time() - t
    summary = json.loads((out / "summary.json").read_text())
    return cpu, [i["T_M"] for i in summary["instances"]]
run()  # loads the compiled kernels
cpu, t_m = run()
table1 = bench.time_identification(repeat=30).median
print(json.dumps({"run_cpu_s": cpu, "instance_T_M_s": t_m, "table1_T_M_s": table1}))
"""


def _tree_sample(tree: Path, seed: int) -> dict[str, Any]:
    """One round for one source tree: a fresh process with ``tree/src`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    out = subprocess.run(
        [sys.executable, "-c", _RUN_WORKER, str(seed)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def against(other: Path, rounds: int, seed: int) -> dict[str, Any]:
    """Per-instance identification cost in a fast ``paper`` run and Table 1 T_M, two trees.

    Returns medians over rounds of: the median and mean ``T_M`` over the run's instances, the
    run's process time, and Table 1's median ``T_M``; plus the instance count.
    """
    trees = {"this tree": Path(__file__).resolve().parents[1], "other tree": other.resolve()}
    samples: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    for r in range(rounds):
        order = list(trees) if r % 2 == 0 else list(reversed(trees))  # alternate who goes first
        for name in order:
            samples[name].append(_tree_sample(trees[name], seed))
    report: dict[str, Any] = {"rounds": rounds, "seed": seed}
    for name, rows in samples.items():
        report[name] = {
            "path": str(trees[name]),
            "instances": len(rows[0]["instance_T_M_s"]),
            "instance_median_s": statistics.median(
                statistics.median(x["instance_T_M_s"]) for x in rows
            ),
            "instance_mean_s": statistics.median(
                statistics.fmean(x["instance_T_M_s"]) for x in rows
            ),
            "run_cpu_s": statistics.median(x["run_cpu_s"] for x in rows),
            "table1_T_M_s": statistics.median(x["table1_T_M_s"] for x in rows),
        }
    return report


def replay_digests() -> dict[str, Any]:
    """Replay recorded windows through :class:`IdentificationLoop` (module docstring).

    Returns the SHA-256 of every instance's outcome (its exact bits), in order, and counts.
    """
    nominal = from_params(get_params())
    pushes = (Push(7.0, 0.4, 0.0, 0.5), Push(16.0, 0.0, -0.3, 0.5), Push(24.0, -0.4, 0.3, 0.5))
    digests: list[str] = []
    counts = {"instances": 0, "with_exclusions": 0, "with_warnings": 0}

    def record(*items: Any) -> None:
        digests.append(hashlib.sha256(pickle.dumps(items)).hexdigest()[:16])

    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        scale = 1.0 + 0.3 * (rng.random(4) * 2 - 1) if seed >= 2 else np.ones(4)
        p = get_params(K_pp=0.204 * scale[0], K_yy=0.072 * scale[1], B_p=0.8 * scale[2],
                       B_y=0.318 * scale[3])  # fmt: skip
        noise = 0.0 if seed == 4 else 1e-3
        d = closed_loop_data(p, rng=rng, noise_std=(noise, noise), duration=30.0,
                             pushes=pushes if seed % 2 else ())  # fmt: skip
        for structure in ("paper", "extended") if seed < 2 else ("paper",):
            loop = IdentificationLoop(d.ts, rng=np.random.default_rng(seed), structure=structure)
            current = nominal
            for i, k in enumerate(range(0, 2000, 20)):
                if structure == "extended" and i % 5:
                    continue  # the extended structure simulates every candidate: fewer windows
                u, y = d.u[k : k + N], d.y[k : k + N]
                if i % 7 == 3:
                    u = np.asfortranarray(u)  # a strided view, as columns of a record are
                s = loop.step(u, y, current=None if i % 11 == 5 else current, t0=k * d.ts)
                assert s.history is not None
                record(seed, structure, i, tuple(s.model), s.criterion, s.current_criterion,
                       s.nfev, s.warnings, s.excluded, s.history.best.tobytes(),
                       s.history.mean.tobytes())  # fmt: skip
                counts["instances"] += 1
                counts["with_exclusions"] += bool(s.excluded)
                counts["with_warnings"] += bool(s.warnings)
                if not s.warnings:
                    current = s.model  # a model with a warning never replaces the running one
                if i == 40:  # the state round trip of a restarted learner
                    loop = IdentificationLoop.from_state(
                        pickle.loads(pickle.dumps(loop.get_state()))
                    )
            record("state", seed, structure, pickle.dumps(loop.get_state()["ga"]))
    loop = IdentificationLoop(0.01, rng=np.random.default_rng(0))
    z = np.zeros((N, 2))
    for u, y in [(z, z), (np.full((N, 2), np.nan), z), (z[:10], z[:10]), (np.zeros((N, 3)),) * 2,
                 (z, z[:-1])]:  # fmt: skip
        try:
            s = loop.step(u, y, current=nominal)
            record("ok", tuple(s.model), s.criterion, s.warnings, s.excluded)
        except Exception as exc:  # the error is part of the outcome
            record("error", type(exc).__name__, str(exc))
    return {"digests": digests, **counts}


_REPLAY_WORKER = """
import json, sys
sys.path.insert(0, sys.argv[1])
import bench_ident
print(json.dumps(bench_ident.replay_digests()))
"""


def replay_against(other: Path) -> dict[str, Any]:
    """:func:`replay_digests` in this tree and in ``other`` (fresh processes), compared."""
    here = Path(__file__).resolve()
    out = {}
    for name, tree in (("this tree", here.parents[1]), ("other tree", other.resolve())):
        env = dict(os.environ, PYTHONPATH=str(tree / "src"))
        proc = subprocess.run(
            [sys.executable, "-c", _REPLAY_WORKER, str(here.parent)],
            env=env, check=True, capture_output=True, text=True,
        )  # fmt: skip
        out[name] = json.loads(proc.stdout.strip().splitlines()[-1])
    a, b = out["this tree"]["digests"], out["other tree"]["digests"]
    differ = [i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y]
    return {
        "same": len(a) == len(b) and not differ,
        "records": len(a),
        "first_difference": differ[0] if differ else None,
        **{k: v for k, v in out["this tree"].items() if k != "digests"},
    }


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--smoke", action="store_true", help="a few seconds (tests)")
    parser.add_argument("--accuracy", action="store_true", help="also the accuracy table")
    parser.add_argument("--design", action="store_true", help="also log genes and immigrants")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--plain", action="store_true", help="plain-text tables")
    parser.add_argument("--against", type=Path, help="another checkout to compare with")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of --against")
    parser.add_argument("--seed", type=int, default=1, help="seed of the --against run")
    parser.add_argument(
        "--replay-against", type=Path, help="another checkout: replay windows in both, compare"
    )
    args = parser.parse_args(argv)
    if args.replay_against is not None:
        rep = replay_against(args.replay_against)
        if args.json:
            sys.stdout.write(json.dumps(rep, indent=2) + "\n")
        else:
            print(
                f"replay of {rep['instances']} instances ({rep['with_exclusions']} with "
                f"exclusions, {rep['with_warnings']} with warnings) and the error cases: "
                f"same models, exclusions and warnings: {rep['same']}"
                + ("" if rep["same"] else f" (first difference: record {rep['first_difference']})")
            )
        return rep
    if args.against is not None:
        rep = against(args.against, args.rounds, args.seed)
        if args.json:
            sys.stdout.write(json.dumps(rep, indent=2) + "\n")
            return rep
        keys = [k for k in rep if isinstance(rep[k], dict)]
        print_table(
            f"identification, fast paper run seed {args.seed}, medians of {args.rounds} rounds",
            ["tree", "instances", "per instance (median)", "mean", "run CPU", "Table 1 T_M"],
            [
                [
                    f"{k} ({rep[k]['path']})",
                    str(rep[k]["instances"]),
                    format_seconds(rep[k]["instance_median_s"]),
                    format_seconds(rep[k]["instance_mean_s"]),
                    format_seconds(rep[k]["run_cpu_s"]),
                    format_seconds(rep[k]["table1_T_M_s"]),
                ]
                for k in keys
            ],
            plain=args.plain,
        )
        return rep
    n = 5 if args.smoke else (30 if args.quick else 100)
    d = _data(30.0, 0)
    cases = {
        "evoctl loop (on-line instance)": time_loop(d, n, hop=50),
        "evoctl identify (from scratch)": time_identify(d, n),
    }
    if not peers.available()["deap"]:
        note = "DEAP is not installed (pip install deap): its rows are missing"
    else:
        note = ""
        cases["DEAP, O(1) criterion per individual"] = time_deap(d, n, simulated=False)
        cases["DEAP, simulated criterion per individual"] = time_deap(d, n, simulated=True)
    timings = {k: summarize(v) for k, v in cases.items()}
    report: dict[str, Any] = {
        "setting": {"population": POP, "generations": GENS, "N": N, "Ts": d.ts},
        "paper_T_M_s": 20.0,
        "T_M": {k: t.as_dict() for k, t in timings.items()},
        "note": note,
    }
    if args.accuracy:
        seeds = 3 if args.smoke else 10
        noises = (0.0, 1e-3, 3e-3)
        report["accuracy"] = accuracy(seeds, noises, ("paper", "extended"))
    if args.design:
        report["design"] = design(3 if args.smoke else 10)
    if args.json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
        return report
    rows = [
        [k, format_seconds(t.median), t.spread(), f"{20.0 / t.median:.3g}x"]
        for k, t in timings.items()
    ]
    print_table(
        f"T_M, one instance: population {POP}, {GENS} generations, N = {N}",
        ["case", "median", "p10-p90", "vs paper's 20 s"],
        rows,
        plain=args.plain,
    )
    if note:
        print(note)
    if args.accuracy:
        names = ("k11", "k12", "k21", "k22", "a_p", "a_y")
        acc_rows = []
        for r in report["accuracy"]:
            acc_rows.append(
                [r["structure"], r["plant"], f"{r['noise_mrad']:g}"]
                + [
                    f"{100 * r['median_rel_err'][k]:.2f} / {100 * r['p90_rel_err'][k]:.1f}"
                    for k in names
                ]
            )
        print_table(
            "relative error %, median / p90 over seeds (offline defaults)",
            ["structure", "plant", "noise mrad", *names],
            acc_rows,
            plain=args.plain,
        )
    if args.design:
        dz = report["design"]
        rows = [[f"offline extended, {k} genes", *(f"{100 * v[n]:.2f}" for n in NAMES), "-"]
                for k, v in dz["genes_offline_extended"].items()]  # fmt: skip
        rows += [[f"on line, 40 instances, {k}", *(f"{100 * v['median_rel_err'][n]:.1f}"
                  for n in NAMES), f"{100 * v['criterion_gap_closed']:.0f} %"]
                 for k, v in dz["online_40_instances"].items()]  # fmt: skip
        print_table("design choices: median relative error % (other unit, 1 mrad noise)",
                    ["case", *NAMES, "criterion gap closed"], rows, plain=args.plain)  # fmt: skip
    return report


if __name__ == "__main__":
    main()
