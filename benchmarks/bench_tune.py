"""T_C of the genetic PID tuning at the paper's setting, beside DEAP and PyGAD; quality; plant.

T_C is the computational time of one optimisation instance of the control-tuning loop (paper
eq. 10): population 30, 20 generations (Table 1: crossover 0.8, mutation 0.02, one elite), each
candidate rated by the ITAE of eq. 9 in the reference scenario of :mod:`evoctl.control.closed_loop`
(N = 400 samples at Ts = 0.01 s on the nominal linear model); the paper reports T_C = 30 s in
MATLAB on a Pentium III. All cases run in this process on the same fitness (genes within the
bounds widened by ``BOUND_MARGIN``, the gains clipped into the bounds, as evoctl does):

- ``evoctl tune``: :func:`evoctl.control.tune.tuning_instance`, the whole instance in one
  compiled call (the engine's breeding kernel, the batch ITAE kernel, copies not simulated again).
- ``evoctl ask/tell``: :class:`evoctl.ga.GeneticAlgorithm` stepped from Python, the batch kernel
  rating each generation in one call.
- ``DEAP`` / ``PyGAD``, ``Python fitness``: each library's idiomatic per-individual fitness, a
  plain-Python simulation of the same closed loop (checked against the kernel below).
- ``DEAP`` / ``PyGAD``, ``evoctl kernel``: the same libraries calling evoctl's kernel once per
  individual.

DEAP runs ``eaSimple``'s loop with ``cxBlend(0.5)`` clipped into the bounds, binary
tournaments, ``mutPolynomialBounded`` (eta 20, 1/G per gene) and the hall of fame's best kept
as one elite; PyGAD
runs tournament selection (K = 2), one elite, single-point crossover 0.8 and random mutation by
replacement 0.02; both run through :mod:`evoctl.peers`. Every case includes its set-up.

Quality: the median ITAE of ``tune`` (fallback and gains designed on the model injected; the
peers and ask/tell inject the fallback only) over 30 seeds against the best that long
``scipy.optimize.differential_evolution`` runs find on the same fitness. Plant: the tuned gains
(seeds 0-4) and Quanser's LQR+I on the nonlinear plant, 10 deg pitch and 30 deg yaw steps from a
settled hover.

Run: ``python benchmarks/bench_tune.py [--quick] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import format_seconds, median, print_table, summarize  # noqa: E402

from evoctl import peers  # noqa: E402
from evoctl.control import _closed_loop_kernels as K  # noqa: E402
from evoctl.control.closed_loop import (  # noqa: E402
    REFERENCE_SCENARIO,
    ReferenceScenario,
    _kernel_args,
    scenario_array,
)
from evoctl.control.experiment import StepExperiment, run_step_experiment  # noqa: E402
from evoctl.control.lqr import quanser_lqri  # noqa: E402
from evoctl.control.pid import DecoupledPID  # noqa: E402
from evoctl.control.tune import (  # noqa: E402
    BOUND_MARGIN,
    DEFAULT_BOUNDS,
    FALLBACK_GAINS,
    design_gains,
    tune,
    tuning_instance,
)
from evoctl.ga import GeneticAlgorithm  # noqa: E402
from evoctl.models import from_params  # noqa: E402
from evoctl.plants.heli2dof import HeliParams  # noqa: E402
from evoctl.plants.sensors import SensorConfig  # noqa: E402

POP, GENS = 30, 20
CROSSOVER_RATE, MUTATION_RATE = 0.8, 0.02
PAPER_T_C = 30.0
MODEL = from_params(HeliParams())
ARGS = _kernel_args(MODEL, REFERENCE_SCENARIO)
LO = np.array([b[0] for b in DEFAULT_BOUNDS])
HI = np.array([b[1] for b in DEFAULT_BOUNDS])
GENE_LO = LO - BOUND_MARGIN * (HI - LO)
GENE_HI = HI + BOUND_MARGIN * (HI - LO)
FALLBACK = np.array([*FALLBACK_GAINS.pitch, *FALLBACK_GAINS.yaw])


# -- the fitness, three ways ---------------------------------------------------------------------


def batch_fitness(genes: np.ndarray) -> np.ndarray:
    out = np.empty(genes.shape[0])
    K.itae_batch_kernel(np.clip(genes, LO, HI), ARGS.plant, ARGS.scen, ARGS.noise, out)
    return out


def kernel_fitness_1(genes: Any) -> float:
    """evoctl's kernel on one individual."""
    out = np.empty(1)
    K.itae_batch_kernel(
        np.clip(np.asarray(genes, dtype=np.float64), LO, HI)[None, :],
        ARGS.plant,
        ARGS.scen,
        ARGS.noise,
        out,
    )
    return float(out[0])


_SC = scenario_array(REFERENCE_SCENARIO)
_PLANT = [float(v) for v in ARGS.plant]
_NOISE = ARGS.noise.tolist()


def python_fitness_1(genes: Any) -> float:
    """One individual's closed loop in plain Python: encoders, noise, eq. 6-8 with the derivative
    filter, load step and pushes, ZOH, eq. 9 + du."""
    g = [min(max(float(x), lo), hi) for x, lo, hi in zip(genes, LO, HI, strict=True)]
    a01p, a11p, g11, g12, b11, b12, a01y, a11y, g21, g22, b21, b22 = _PLANT
    ts, n = _SC[K.S_TS], int(_SC[K.S_N])
    ref = (_SC[K.S_REF_P], _SC[K.S_REF_Y])
    lim = ((_SC[K.S_LO_P], _SC[K.S_HI_P]), (_SC[K.S_LO_Y], _SC[K.S_HI_Y]))
    w = (_SC[K.S_W_P], _SC[K.S_W_Y])
    bound = (_SC[K.S_BOUND_P], _SC[K.S_BOUND_Y])
    k_dist, dist = int(_SC[K.S_K_DIST]), (_SC[K.S_D_P], _SC[K.S_D_Y])
    check = int(_SC[K.S_CHECK])
    q = (_SC[K.S_Q_P], _SC[K.S_Q_Y])
    tf = (_SC[K.S_TF_P], _SC[K.S_TF_Y])
    push = (
        (_SC[K.S_PUSH_P], _SC[K.S_K_PUSH_P0], _SC[K.S_K_PUSH_P1]),
        (_SC[K.S_PUSH_Y], _SC[K.S_K_PUSH_Y0], _SC[K.S_K_PUSH_Y1]),
    )
    th = thd = ps = psd = 0.0
    z = [0.0, 0.0]
    e_prev = [0.0, 0.0]
    d_prev = [0.0, 0.0]
    u_prev = [0.0, 0.0]
    acc = du = 0.0
    for k in range(n):
        seen = [
            (q[a] * math.floor(x * (1.0 / q[a])) if q[a] > 0.0 else x) + _NOISE[k][a]
            for a, x in ((0, th), (1, ps))
        ]
        e = (ref[0] - seen[0], ref[1] - seen[1])
        true_e = (abs(ref[0] - th), abs(ref[1] - ps))
        u = [0.0, 0.0]
        for a in range(2):
            kp, ki, kd = g[3 * a : 3 * a + 3]
            lo, hi = lim[a]
            c = 1.0 / (tf[a] + ts)  # derivative filter (pid_step's rounding)
            d = (
                (tf[a] * c) * d_prev[a] + c * (e[a] - e_prev[a])
                if tf[a] > 0
                else ((e[a] - e_prev[a]) * c)
            )
            d_prev[a] = d
            v = kp * (e[a] + ki * z[a] + kd * d)
            u[a] = min(max(v, lo), hi)
            gi = kp * ki
            if gi != 0.0 and not ((v > hi and gi * e[a] > 0) or (v < lo and gi * e[a] < 0)):
                zlo, zhi = sorted((lo / gi, hi / gi))
                z[a] = min(max(z[a] + ts * e[a], zlo), zhi)
            e_prev[a] = e[a]
        du += abs(u[0] - u_prev[0]) + abs(u[1] - u_prev[1])
        u_prev = list(u)
        d_p, d_y = dist if k >= k_dist else (0.0, 0.0)
        t_p, t_y = (amp if k0 <= k < k1 else 0.0 for amp, k0, k1 in push)  # one axis each
        th, thd = (
            th + a01p * thd + g11 * u[0] + g12 * u[1] + (g11 * (d_p + t_p) + g12 * d_y),
            a11p * thd + b11 * u[0] + b12 * u[1] + (b11 * (d_p + t_p) + b12 * d_y),
        )
        ps, psd = (
            ps + a01y * psd + g21 * u[0] + g22 * u[1] + (g21 * d_p + g22 * (d_y + t_y)),
            a11y * psd + b21 * u[0] + b22 * u[1] + (b21 * d_p + b22 * (d_y + t_y)),
        )
        tk = k * ts
        acc += (tk * w[0]) * true_e[0] + (tk * w[1]) * true_e[1]
        if (k + 1) % check == 0 and not (
            abs(ref[0] - th) <= bound[0] and abs(ref[1] - ps) <= bound[1]
        ):
            return 1e9 * (2.0 - (k + 1) / n)
    return acc * ts + _SC[K.S_W_DU] * (du * ts)


# -- one tuning instance per library -------------------------------------------------------------


def run_evoctl(seed: int) -> float:
    return tuning_instance(MODEL, np.random.default_rng(seed))


def run_ask_tell(seed: int) -> float:
    ga = GeneticAlgorithm(
        np.column_stack([GENE_LO, GENE_HI]),
        population_size=POP,
        rng=np.random.default_rng(seed),
        initial=FALLBACK[None, :],
    )
    for _ in range(GENS + 1):
        ga.tell(batch_fitness(ga.ask()))
    return ga.best.fun


GENE_BOUNDS = np.column_stack([GENE_LO, GENE_HI])


def run_deap(fitness_1: Callable[[Any], float], seed: int) -> float:
    # evoctl.peers sets DEAP up as the module docstring says; the fallback gains are injected.
    return peers.run_deap(
        fitness_1,
        GENE_BOUNDS,
        population_size=POP,
        generations=GENS,
        seed=seed,
        initial=[FALLBACK],
        crossover_rate=CROSSOVER_RATE,
    )


def run_pygad(fitness_1: Callable[[Any], float], seed: int) -> float:
    return peers.run_pygad(
        fitness_1,
        GENE_BOUNDS,
        population_size=POP,
        generations=GENS,
        seed=seed,
        initial=[FALLBACK],
        crossover_rate=CROSSOVER_RATE,
    )


# -- measurements ---------------------------------------------------------------------------------


def timed(run: Callable[[int], float], n: int, warmup: int) -> tuple[Any, list[float]]:
    for k in range(warmup):
        run(10_000 + k)
    times, values = [], []
    for seed in range(n):
        t0 = time.perf_counter()
        values.append(run(seed))
        times.append(time.perf_counter() - t0)
    return summarize(times), values


def t_c_table(quick: bool) -> tuple[list[dict[str, Any]], list[str]]:
    n_fast = 30 if quick else 100
    n_kernel = 5 if quick else 20
    n_python = 2 if quick else 5
    records: list[dict[str, Any]] = []
    notes: list[str] = []

    # T_C of tune is the time inside the instance (tuning_instance); the others are wall times
    # of a whole run, set-up included.
    t_evoctl, _ = timed(run_evoctl, n_fast, 5)
    times = [tuning_instance(MODEL, np.random.default_rng(s)) for s in range(n_fast)]
    records.append(
        {
            "case": "evoctl tune (T_C)",
            "time": summarize(times).as_dict(),
            "median_itae": median(
                tune(MODEL, rng=np.random.default_rng(s)).itae for s in range(10)
            ),
        }
    )
    records.append({"case": "evoctl tune (wall, incl. validation)", "time": t_evoctl.as_dict()})
    t, v = timed(run_ask_tell, n_fast, 3)
    records.append({"case": "evoctl ask/tell", "time": t.as_dict(), "median_itae": median(v)})
    installed = peers.available()
    for lib, key, run in (("DEAP", "deap", run_deap), ("PyGAD", "pygad", run_pygad)):
        if not installed[key]:
            notes.append(f"{lib} is not installed (pip install .[bench]): skipped")
            continue
        t, v = timed(lambda s, r=run: r(kernel_fitness_1, s), n_kernel, 1)
        records.append(
            {"case": f"{lib}, evoctl kernel", "time": t.as_dict(), "median_itae": median(v)}
        )
        t, v = timed(lambda s, r=run: r(python_fitness_1, s), n_python, 0)
        records.append(
            {"case": f"{lib}, Python fitness", "time": t.as_dict(), "median_itae": median(v)}
        )
    return records, notes


def kernel_speed() -> dict[str, float]:
    """ns per candidate and sample of the batch kernel, for 32 and 600 candidates."""
    out = {}
    rng = np.random.default_rng(0)
    for n in (32, 600):
        x = rng.uniform(LO, HI, size=(n, 6))
        x[:, [0, 3]] = rng.uniform(100.0, 300.0, size=(n, 2))  # stable, not diverging early
        f = np.empty(n)
        K.itae_batch_kernel(x, ARGS.plant, ARGS.scen, ARGS.noise, f)
        ts = []
        for _ in range(200 if n == 32 else 20):
            t0 = time.perf_counter()
            K.itae_batch_kernel(x, ARGS.plant, ARGS.scen, ARGS.noise, f)
            ts.append(time.perf_counter() - t0)
        out[f"ns_per_candidate_step_{n}"] = median(ts) / (n * REFERENCE_SCENARIO.n_steps) * 1e9
    return out


def quality(quick: bool) -> dict[str, Any]:
    from scipy.optimize import differential_evolution

    n_seeds = 10 if quick else 30
    itaes = [tune(MODEL, rng=np.random.default_rng(s)).itae for s in range(n_seeds)]
    best = math.inf
    best_x = None
    for seed in range(2 if quick else 4):
        res = differential_evolution(
            lambda X: batch_fitness(np.ascontiguousarray(X.T)),
            list(zip(GENE_LO, GENE_HI, strict=True)),
            maxiter=500 if quick else 2000,
            popsize=20,
            tol=0.0,
            seed=seed,
            polish=False,
            vectorized=True,
            updating="deferred",
        )
        if res.fun < best:
            best, best_x = float(res.fun), np.clip(res.x, LO, HI)
    med = median(itaes)
    return {
        "n_seeds": n_seeds,
        "median_itae": med,
        "p10_itae": float(np.percentile(itaes, 10)),
        "p90_itae": float(np.percentile(itaes, 90)),
        "de_best_itae": best,
        "de_best_gains": None if best_x is None else [float(v) for v in best_x],
        "median_over_de_best": med / best,
        "fallback_itae": float(batch_fitness(FALLBACK[None, :])[0]),
        "design_itae": float(batch_fitness(np.asarray(design_gains(MODEL))[None, :])[0]),
    }


def plant(quick: bool) -> dict[str, Any]:
    seeds = range(2 if quick else 5)
    rows = []
    for s in seeds:
        g = tune(MODEL, rng=np.random.default_rng(s)).gains
        r = run_step_experiment(DecoupledPID(g))
        rows.append(
            {
                "seed": s,
                "itae": r.itae,
                "pitch_overshoot": r.pitch.overshoot,
                "pitch_settling": r.pitch.settling_time,
                "yaw_overshoot": r.yaw.overshoot,
                "yaw_settling": r.yaw.settling_time,
                "stable": r.stable,
            }
        )
    b = run_step_experiment(quanser_lqri())
    base = {
        "itae": b.itae,
        "pitch_overshoot": b.pitch.overshoot,
        "pitch_settling": b.pitch.settling_time,
        "yaw_overshoot": b.yaw.overshoot,
        "yaw_settling": b.yaw.settling_time,
        "stable": b.stable,
    }
    return {"pid": rows, "lqr": base}


RIG_SENSORS = SensorConfig(noise_std=(math.radians(0.02), math.radians(0.02)))
"""The rig's encoders (4096 and 8192 counts per rev) and 0.02 deg of noise on each angle."""
EQ9 = ReferenceScenario(quantization=(0.0, 0.0), noise_std=(0.0, 0.0), du_weight=0.0)
"""The fitness of eq. 9 alone on exact angles (the tuning before it became noise-aware)."""


def _chatter_and_itae(make: Callable[[], Any], seed: int) -> tuple[list[float], list[float]]:
    # Mean |dV| per sample over 10 s of hover, and the ITAE of each axis in the steps, on the
    # nonlinear plant with RIG_SENSORS.
    hover = StepExperiment(pitch_step=0.0, yaw_step=0.0)
    r = run_step_experiment(
        make(), experiment=hover, sensors=RIG_SENSORS, rng=np.random.default_rng(seed)
    )
    du = np.abs(np.diff(r.voltages, axis=0)).mean(axis=0)
    ex = StepExperiment()
    r = run_step_experiment(
        make(), experiment=ex, sensors=RIG_SENSORS, rng=np.random.default_rng(1000 + seed)
    )
    e = np.abs(r.reference - r.states[:, :2]) / [ex.pitch_step, ex.yaw_step]
    itae_axes = (r.t[:, None] * e).sum(axis=0) * ex.ts
    return [float(v) for v in du], [float(v) for v in itae_axes]


def chatter(quick: bool) -> dict[str, Any]:
    """Noise-aware tuning against eq. 9 alone and LQR+I: chatter at hover, ITAE per axis."""
    seeds = range(2 if quick else 5)
    out: dict[str, Any] = {}
    lqr = [_chatter_and_itae(quanser_lqri, s) for s in seeds]
    out["LQR+I"] = lqr
    for name, scenario in (("PID, noise-aware", REFERENCE_SCENARIO), ("PID, eq. 9 only", EQ9)):
        rows = []
        for s in seeds:
            g = tune(MODEL, rng=np.random.default_rng(s), scenario=scenario).gains
            rows.append(_chatter_and_itae(lambda g=g: DecoupledPID(g), s))
        out[name] = rows
    summary = {}
    base_du = np.median([r[0] for r in lqr], axis=0)
    base_itae = np.median([r[1] for r in lqr], axis=0)
    for name, rows in out.items():
        du = np.median([r[0] for r in rows], axis=0)
        it = np.median([r[1] for r in rows], axis=0)
        worst_du = np.max([np.array(r[0]) / base_du for r in rows], axis=0)
        worst_it = np.max([np.array(r[1]) / base_itae for r in rows], axis=0)
        summary[name] = {
            "mean_du": du.tolist(),
            "itae": it.tolist(),
            "worst_du_over_lqr": worst_du.tolist(),
            "worst_itae_over_lqr": worst_it.tolist(),
        }
    return {"n_seeds": len(seeds), "summary": summary}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and seeds")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)

    # The plain-Python fitness must be the same function as the kernel.
    probe = np.random.default_rng(1).uniform(GENE_LO, GENE_HI, size=(6, 6))
    probe[0] = FALLBACK
    for row in probe:
        a, b = python_fitness_1(row), kernel_fitness_1(row)
        assert abs(a - b) <= 1e-9 * max(1.0, abs(b)), (a, b)

    records, notes = t_c_table(args.quick)
    speed = kernel_speed()
    q = quality(args.quick)
    p = plant(args.quick)
    c = chatter(args.quick)
    t_c = records[0]["time"]["median_s"]
    if args.json:
        json.dump(
            {
                "T_C": t_c,
                "paper_T_C": PAPER_T_C,
                "cases": records,
                "kernel": speed,
                "quality": q,
                "plant": p,
                "chatter": c,
                "notes": notes,
            },
            sys.stdout,
            indent=2,
        )
        sys.stdout.write("\n")
        return 0
    rows = []
    for r in records:
        t = r["time"]
        spread = f"{format_seconds(t['p10_s'])}-{format_seconds(t['p90_s'])}"
        ratio = f"{PAPER_T_C / t['median_s']:.3g}x"
        itae = f"{r.get('median_itae', math.nan):.4g}"
        rows.append([r["case"], format_seconds(t["median_s"]), spread, ratio, itae])
    print_table(
        f"One tuning instance (P = {POP}, {GENS} generations, "
        f"N = {REFERENCE_SCENARIO.n_steps}), paper T_C = 30 s",
        ["case", "median", "p10-p90", "vs paper", "median ITAE"],
        rows,
    )
    for n in notes:
        print(n)
    print(
        f"batch kernel: {speed['ns_per_candidate_step_32']:.3g} ns per candidate-sample (32), "
        f"{speed['ns_per_candidate_step_600']:.3g} ns (600)"
    )
    print(
        f"quality over {q['n_seeds']} seeds: median ITAE {q['median_itae']:.4g} "
        f"(p10 {q['p10_itae']:.4g}, p90 {q['p90_itae']:.4g}); "
        f"long DE best {q['de_best_itae']:.4g}; median / DE best = "
        f"{q['median_over_de_best']:.3f}; fallback {q['fallback_itae']:.4g}; "
        f"designed {q['design_itae']:.4g}"
    )
    keys = ("itae", "pitch_overshoot", "pitch_settling", "yaw_overshoot", "yaw_settling")
    prow = [
        [f"PID seed {r['seed']}", *(f"{r[k]:.4g}" for k in keys), str(r["stable"])]
        for r in p["pid"]
    ]
    prow.append(["LQR+I", *(f"{p['lqr'][k]:.4g}" for k in keys), str(p["lqr"]["stable"])])
    print_table(
        "Nonlinear plant, 10 deg pitch + 30 deg yaw steps from a settled hover",
        ["controller", "ITAE", "pitch OS %", "settle s", "yaw OS %", "settle s", "stable"],
        prow,
    )
    crow = []
    for name, v in c["summary"].items():
        crow.append(
            [
                name,
                *(f"{x:.3f}" for x in v["mean_du"]),
                *(f"{x:.3f}" for x in v["itae"]),
                *(f"{x:.2f}" for x in v["worst_du_over_lqr"]),
                *(f"{x:.3f}" for x in v["worst_itae_over_lqr"]),
            ]
        )
    print_table(
        f"Nonlinear plant, encoders + 0.02 deg noise: mean |dV| per sample at hover (V) and step "
        f"ITAE per axis, medians over {c['n_seeds']} seeds; worst seed / LQR+I",
        ["controller", "dV pitch", "dV yaw", "ITAE pitch", "ITAE yaw",
         "dV/LQR p", "dV/LQR y", "ITAE/LQR p", "ITAE/LQR y"],
        crow,
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
