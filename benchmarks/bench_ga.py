"""Benchmark of the evoctl genetic algorithm against DEAP and PyGAD, with the paper's settings.

Runs sphere, Rosenbrock and Rastrigin in 6 dimensions with the two settings of the paper's Table 1
(population 30 for 20 generations, the control-tuning loop; population 10 for 5 generations, the
identification loop), crossover rate 0.8, per-gene mutation rate 0.02, binary tournaments and one
elite, in each library, and prints side by side the median time per run and the median best
fitness over the seeds. It also prints the engine's own overhead per generation (P = 30, G = 6, a
trivial fitness).

Usage::

    python benchmarks/bench_ga.py            # full run (20 seeds), about a minute
    python benchmarks/bench_ga.py --quick    # 10 seeds
    python benchmarks/bench_ga.py --json     # one JSON object on stdout
    python benchmarks/bench_ga.py --seeds 100 --first-seed 1000   # other seeds

The peers are optional (``pip install .[bench]``); a missing one is skipped with a note.

Settings of the peers
---------------------
DEAP
    ``eaSimple``'s generation loop (``selTournament(tournsize=2)``, ``varAnd`` with ``cxpb=0.8``
    and ``mutpb=1.0``) with ``cxBlend(alpha=0.5)`` clipped into the bounds (the DEAP
    documentation's ``checkBounds`` idiom), ``mutPolynomialBounded(eta=20, indpb=1/G)`` and
    elitism by hall of fame (P - 1 offspring plus the ``HallOfFame(1)``'s best); only changed
    individuals are evaluated, one at a time in pure Python, as DEAP does.
PyGAD
    ``parent_selection_type="tournament"``, ``K_tournament=2``, ``keep_elitism=1``,
    ``crossover_probability=0.8`` (``single_point``, its default; it has no blend crossover),
    ``mutation_type="random"`` by replacement within ``gene_space`` with
    ``mutation_probability=0.02``, batch fitness (``fitness_batch_size=P``), the initial
    population drawn uniformly in the box from ``numpy.random.default_rng(seed)``.
evoctl
    :func:`evoctl.ga.evolve` with its defaults (BLX-alpha 0.5 reflected into the bounds, a pair
    not crossed perturbed by polynomial steps, uniform mutation, binary tournaments, one elite),
    batch fitness.

Both peers run through :mod:`evoctl.peers` (the runners ``evoctl bench`` uses). Every run
includes the library's set-up (toolbox, GA object), as a user's call does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import (  # noqa: E402
    format_number,
    format_seconds,
    median,
    print_table,
    summarize,
    time_callable,
)

from evoctl import peers  # noqa: E402
from evoctl.ga import GeneticAlgorithm, MaxGenerations, evolve  # noqa: E402
from evoctl.ga import _kernels as ga_kernels  # noqa: E402

N_GENES = 6
# (population size, generations): Table 1 of the paper (tuning, identification loops) and the
# longer run that compares the engines as optimisers.
SETTINGS = ((30, 20), (10, 5), (30, 50))
CROSSOVER_RATE = 0.8
MUTATION_RATE = 0.02


# -- test functions: batch (P, G) -> (P,) for evoctl and PyGAD, scalar for DEAP -------------------


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def sphere_1(x: Sequence[float]) -> float:
    return sum(v * v for v in x)


def rosenbrock_1(x: Sequence[float]) -> float:
    return sum(100.0 * (x[i + 1] - x[i] * x[i]) ** 2 + (1.0 - x[i]) ** 2 for i in range(len(x) - 1))


def rastrigin_1(x: Sequence[float]) -> float:
    return 10.0 * len(x) + sum(v * v - 10.0 * math.cos(2.0 * math.pi * v) for v in x)


PROBLEMS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], Callable[..., float], float]] = {
    # name: (batch function, scalar function, half-width of the box), optimum 0 at the origin or
    # at (1, ..., 1) for Rosenbrock.
    "sphere": (sphere, sphere_1, 5.12),
    "rosenbrock": (rosenbrock, rosenbrock_1, 2.048),
    "rastrigin": (rastrigin, rastrigin_1, 5.12),
}


# -- one run in each library, returning the best fitness found -------------------------------------


def run_evoctl(problem: str, size: int, generations: int, seed: int) -> float:
    f, _, h = PROBLEMS[problem]
    res = evolve(
        f,
        [(-h, h)] * N_GENES,
        population_size=size,
        generations=generations,
        rng=np.random.default_rng(seed),
    )
    return float(res.fun), int(res.nfev)


def _bounds(problem: str) -> np.ndarray:
    h = PROBLEMS[problem][2]
    return np.array([(-h, h)] * N_GENES)


def run_deap(problem: str, size: int, generations: int, seed: int) -> tuple[float, int]:
    # evoctl.peers sets DEAP up as the module docstring says (polynomial mutation at 1 / G);
    # the fitness is the scalar function.
    count: list[int] = []
    best = peers.run_deap(
        PROBLEMS[problem][1],
        _bounds(problem),
        population_size=size,
        generations=generations,
        seed=seed,
        crossover_rate=CROSSOVER_RATE,
        count=count,
    )
    return best, count[0]


def run_pygad(problem: str, size: int, generations: int, seed: int) -> tuple[float, int]:
    best = peers.run_pygad(
        PROBLEMS[problem][0],
        _bounds(problem),
        population_size=size,
        generations=generations,
        seed=seed,
        crossover_rate=CROSSOVER_RATE,
        mutation_rate=MUTATION_RATE,
        batch=True,
    )
    return best, size * (generations + 1)  # PyGAD rates every individual of each generation


def _probe(name: str) -> Callable[[], Any]:
    return lambda: True if peers.available()[name] else None


LIBRARIES: dict[
    str, tuple[Callable[[], Any], Callable[[str, int, int, int], tuple[float, int]]]
] = {
    "evoctl": (lambda: True, run_evoctl),
    "DEAP": (_probe("deap"), run_deap),
    "PyGAD": (_probe("pygad"), run_pygad),
}


# -- measurements -------------------------------------------------------------------------------


def compare(
    problems: Sequence[str],
    settings: Sequence[tuple[int, int]],
    n_seeds: int,
    warmup: int,
    first_seed: int = 0,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Run every library on every problem and setting over seeds ``first_seed ..`` (``n_seeds``).

    Each seeded run is one timing sample, so the time is a median over ``n_seeds`` repetitions
    and the fitness a median over ``n_seeds`` seeds.
    """
    available = {}
    notes = []
    for name, (probe, run) in LIBRARIES.items():
        if probe() is None:
            notes.append(f"{name} is not installed (pip install .[bench]): skipped")
        else:
            available[name] = run
    records = []
    for problem in problems:
        for size, generations in settings:
            for name, run in available.items():
                for k in range(warmup):
                    run(problem, size, generations, 10_000 + k)
                times, bests, evals = [], [], []
                for seed in range(first_seed, first_seed + n_seeds):
                    t0 = time.perf_counter()
                    best, nfev = run(problem, size, generations, seed)
                    times.append(time.perf_counter() - t0)
                    bests.append(best)
                    evals.append(nfev)
                records.append(
                    {
                        "problem": problem,
                        "population_size": size,
                        "generations": generations,
                        "library": name,
                        "time": summarize(times).as_dict(),
                        "median_best": median(bests),
                        "median_evaluations": median(evals),
                    }
                )
    return records, notes


def engine_overhead(generations: int, repeat: int) -> dict[str, Any]:
    """Per-generation time of the engine alone: P = 30, G = 6, fitness ``X[:, 0]``."""
    bounds = [(-5.0, 5.0)] * N_GENES

    def trivial(x: np.ndarray) -> np.ndarray:
        return x[:, 0]

    ga = GeneticAlgorithm(bounds, population_size=30, rng=np.random.default_rng(0))

    def ask_tell() -> None:
        for _ in range(generations):
            ga.tell(trivial(ga.ask()))

    ask_tell_t = time_callable(ask_tell, repeat=repeat, warmup=1)

    def run() -> None:
        ga.run(trivial, MaxGenerations(generations))

    run_t = time_callable(run, repeat=repeat, warmup=1)

    def facade() -> None:
        evolve(
            trivial,
            bounds,
            population_size=30,
            generations=generations,
            rng=np.random.default_rng(1),
        )

    facade_t = time_callable(facade, repeat=repeat, warmup=1)

    pop = ga.population
    fit = np.random.default_rng(2).random(30)
    b = np.array(bounds)
    u = np.empty(ga_kernels.n_generation_uniforms(30, N_GENES, 1))
    rng = np.random.default_rng(3)
    out, out_f, elite = np.empty_like(pop), np.empty(30), np.empty(1, dtype=np.int64)

    def kernel() -> None:
        for _ in range(generations):
            rng.random(out=u)
            ga_kernels.generation_step_kernel(pop, fit, b, 0.8, 0.02, 0.5, u, out, out_f, elite)

    kernel_t = time_callable(kernel, repeat=repeat, warmup=1)

    def per_gen(t: Any) -> dict[str, float]:
        return {k: v / generations for k, v in t.as_dict().items() if k != "n"}

    return {
        "population_size": 30,
        "n_genes": N_GENES,
        "generations_per_sample": generations,
        "repeat": repeat,
        "ask_tell": per_gen(ask_tell_t),
        "run": per_gen(run_t),
        "evolve": per_gen(facade_t),
        "kernel_and_uniforms": per_gen(kernel_t),
    }


# -- output ---------------------------------------------------------------------------------------


def print_report(
    records: list[dict[str, Any]], notes: list[str], overhead: dict[str, Any], plain: bool
) -> None:
    libs = list(dict.fromkeys(r["library"] for r in records))
    cases = list(
        dict.fromkeys((r["problem"], r["population_size"], r["generations"]) for r in records)
    )
    by = {(r["problem"], r["population_size"], r["generations"], r["library"]): r for r in records}
    n = records[0]["time"]["n"] if records else 0
    header = (
        ["problem", "P x gens"]
        + [f"{lib} time" for lib in libs]
        + [f"{lib} best" for lib in libs]
        + [f"{lib} evals" for lib in libs]
    )
    rows = []
    for problem, size, gens in cases:
        row = [problem, f"{size} x {gens}"]
        row += [format_seconds(by[(problem, size, gens, lib)]["time"]["median_s"]) for lib in libs]
        row += [format_number(by[(problem, size, gens, lib)]["median_best"]) for lib in libs]
        row += [f"{by[(problem, size, gens, lib)]['median_evaluations']:.0f}" for lib in libs]
        rows.append(row)
    print_table(
        f"GA, 6 genes, crossover 0.8 (mutation: evoctl and PyGAD uniform 0.02 per gene, evoctl's "
        f"pairs not crossed polynomial 1/G, DEAP polynomial 1/G): median time per run, best "
        f"fitness and evaluations over {n} seeds",
        header,
        rows,
        plain=plain,
    )
    o = overhead
    orows = [
        [
            label,
            format_seconds(o[key]["median_s"]),
            f"{format_seconds(o[key]['p10_s'])}-{format_seconds(o[key]['p90_s'])}",
        ]
        for label, key in (
            ("ask() + tell()", "ask_tell"),
            ("GeneticAlgorithm.run", "run"),
            ("evolve (incl. set-up)", "evolve"),
            ("uniforms + kernel only", "kernel_and_uniforms"),
        )
    ]
    print_table(
        f"evoctl engine overhead per generation (P = 30, G = 6, fitness X[:, 0], "
        f"{o['generations_per_sample']} generations x {o['repeat']} samples)",
        ["path", "median", "p10-p90"],
        orows,
        plain=plain,
    )
    for note in notes:
        print(f"note: {note}")


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="10 seeds instead of 20")
    parser.add_argument(
        "--smoke", action="store_true", help="a few seconds: 2 seeds, one problem (tests)"
    )
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (timing samples)")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--plain", action="store_true", help="plain-text tables (no rich)")
    args = parser.parse_args(argv)

    problems: Sequence[str] = list(PROBLEMS)
    settings: Sequence[tuple[int, int]] = SETTINGS
    n_seeds, warmup, ov_gens, ov_repeat = 20, 2, 2000, 20
    if args.quick:
        n_seeds, ov_repeat = 10, 10
    if args.smoke:
        problems, settings, n_seeds, warmup, ov_gens, ov_repeat = ["sphere"], [(10, 5)], 2, 1, 50, 2
    if args.seeds is not None:
        n_seeds = args.seeds

    records, notes = compare(problems, settings, n_seeds, warmup, args.first_seed)
    overhead = engine_overhead(ov_gens, ov_repeat)
    report = {"comparison": records, "engine_overhead_per_generation": overhead, "notes": notes}
    if args.json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
    else:
        print_report(records, notes, overhead, args.plain)
    return report


if __name__ == "__main__":
    main()
