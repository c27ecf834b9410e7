"""Tuning speed: ``python bench/bench_tune.py [--budget 200] [--duration 10] [--robots planar_rr,puma560] [--repeats 3]``.

The app's default tuning per robot, around its opening case: (β, k1, k2) for the worst-case
Σ IAE over 4 cases (u ∈ {0, 1} × 2 noise seeds) under the URDF effort limits, 200 evaluations,
seed 0, in this process (``threads=1``), with racing off, racing on, and racing with screening
(issue 33; ``--modes`` picks and orders them, the first the reference): the RK4 steps simulated
(exact counts), the CPU seconds of this process and the wall seconds (the median of
``--repeats`` runs of each, alternated), the tuning's cost in runs of the opening case (one
``simulate`` of it timed between the tunings: the median of 5 each time; by CPU time, which the
other work of a shared machine moves far less than the wall time), and whether a mode gave the
reference's answer: the same gains evaluated in the same order (the same selections), the same
tuned gains and best-so-far, bit for bit (racing must; screening searches otherwise).

``--executors``: instead, the time per executor (in process, one embedded child process as the
app runs it, a LocalCluster of 2 single-threaded dask workers with ``reserve=0``) of a tuning
over u ∈ {0, 1} (one seed), and whether they give the same answer bit for bit.

``--searches``: instead, the search's own quality: the best worst-case Σ IAE found (3 s runs,
seeds 0-3) at 100 and 300 evaluations by a random search (one Latin-hypercube population of the
whole budget: DE stopped after its first population), DE with scipy's default population (15 per
free gain) and with the app's (5 per free gain, :func:`app.core.studies.tune.population_size`),
unscreened, and the app's DE screened (its default, :data:`app.core.studies.tune.SCREEN`).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import sys
import time
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
import numpy as np  # noqa: E402

from app.core import Constraints, DaskExecutor, Objective, opening_scenario, robust_cases, simulate, tune  # noqa: E402
from app.core.run.isolated import IsolatedSimulator  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402
from app.core.studies.tune import SCREEN, evaluate_with  # noqa: E402


def timed(base, budget, evaluate=None, cases=({"uncertainty": 0.0}, {"uncertainty": 1.0}), **kwargs):
    """(the tuning, its wall time, its CPU time in this process), s."""
    t0, c0 = time.perf_counter(), time.process_time()
    r = tune(base, Objective("iae"), Constraints("urdf"), list(cases), ("beta", "k1", "k2"), budget=budget, seed=0,
             evaluate=evaluate, **kwargs)
    return r, time.perf_counter() - t0, time.process_time() - c0


def one_run(base, count=5) -> tuple[float, float]:
    """The median wall time and the median CPU time of ``count`` runs of ``base`` (s)."""
    wall, cpu = [], []
    for _ in range(count):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate(base)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def same(a, b) -> bool:
    """The same search and answer: the same gains evaluated in order (so the same selections), the
    same tuned gains, best-so-far and exact history rows."""
    exact = ~a.history["bound"] & ~b.history["bound"]
    return (a.chosen == b.chosen and np.array_equal(a.history["gains"], b.history["gains"])
            and np.array_equal(a.history["best"], b.history["best"])
            and np.array_equal(a.history["fitness"][exact], b.history["fitness"][exact]))


MODES = {"off": dict(race=False, screen=0.0), "racing": dict(race=True, screen=0.0),
         "racing + screening": dict(race=True, screen=SCREEN)}


def racing(robots: list[str], budget: int, duration: float, repeats: int, modes: list[str]) -> None:
    """The table of the default mode (README, "Speed and load"): per robot and mode, the steps, the
    median CPU and wall seconds and the cost in runs of the case (by CPU time: on a shared machine
    the wall time follows the other work); the same answer as the first mode or not."""
    print(f"{os.cpu_count()} cores; the default tuning ({budget} evaluations × 4 cases of {duration:g} s), "
          f"median of {repeats}, in one process\n")
    print(f"| robot | mode | steps simulated (ratio) | CPU s (ratio) | wall s | runs of the case (CPU) | "
          f"tuned Σ IAE (opening's) | same answer as {modes[0]} |")
    print("|---|---|---|---|---|---|---|---|")
    for robot in robots:
        base = dataclasses.replace(opening_scenario(robot), duration=duration)
        cases = robust_cases(base, (0.0, 1.0), 2)
        timed(dataclasses.replace(base, duration=0.1), 10)  # warm: imports, the arm's models
        runs, secs, results = [], {m: [] for m in modes}, {}
        for k in range(repeats):
            for mode in (modes if k % 2 == 0 else modes[::-1]):  # alternated: a drift in the load hits every mode
                runs.append(one_run(base))
                results[mode], wall, cpu = timed(base, budget, cases=cases, **MODES[mode])
                secs[mode].append((wall, cpu))
        run_wall, run_cpu = (float(np.median([r[i] for r in runs])) for i in (0, 1))
        ref = results[modes[0]]
        ref_cpu = float(np.median([c for _, c in secs[modes[0]]]))
        for mode, r in results.items():
            wall, cpu = (float(np.median([x[i] for x in secs[mode]])) for i in (0, 1))
            alike = "—" if mode == modes[0] else "bit for bit" if same(ref, r) else "no (another search)"
            print(f"| {robot} | {mode} | {r.steps:.3g} ({r.steps / ref.steps:.2f}) | {cpu:.1f} ({cpu / ref_cpu:.2f}) | "
                  f"{wall:.1f} | {cpu / run_cpu:.0f}× | {r.chosen.objective:.4g} ({r.baseline.objective:.4g}) | {alike} |", flush=True)
        print(f"| {robot} | one run of the case | | {run_cpu * 1e3:.0f} ms | {run_wall * 1e3:.0f} ms | 1× | | |", flush=True)


def executors(robots: list[str], budget: int, duration: float) -> None:
    """The table of ``--executors``."""
    bases = {r: dataclasses.replace(opening_scenario(r), duration=duration) for r in robots}
    out = {}
    for r in robots:
        out[r, "here"] = timed(bases[r], budget)
    child = IsolatedSimulator()
    child.start()
    try:
        for r in robots:
            out[r, "child"] = timed(bases[r], budget, evaluate_with(child))
    finally:
        child.close()
    executor = DaskExecutor.local(2, reserve=0)
    try:
        for r in robots:
            out[r, "dask"] = timed(bases[r], budget, evaluate_with(executor.runner()))
    finally:
        executor.close()
    print(f"{os.cpu_count()} cores; a tuning of β, k1, k2 ({budget} evaluations × 2 cases of {duration:g} s) per robot\n")
    print("| robot | in process: s (eval/s) | embedded child (the app): s (eval/s) | dask, 2 workers: s (eval/s) | "
          "tuned Σ IAE (opening's) | same answer |")
    print("|---|---|---|---|---|---|")
    for r in robots:
        (ref, th, _), (rc, tc, _), (rd, td, _) = (out[r, k] for k in ("here", "child", "dask"))
        alike = all(x.chosen == ref.chosen and all(np.array_equal(x.history[k], v) for k, v in ref.history.items())
                    for x in (rc, rd))
        n = ref.evaluations + 1
        print(f"| {r} | {th:.1f} ({n / th:.1f}) | {tc:.1f} ({n / tc:.1f}) | {td:.1f} ({n / td:.1f}) | "
              f"{ref.chosen.objective:.4g} ({ref.baseline.objective:.4g}) | {'bit for bit' if alike else 'NO'} |")


def searches(seeds: int = 4) -> None:
    """The table of ``--searches`` (README, "Decisions")."""
    base = dataclasses.replace(opening_scenario("planar_rr"), duration=3.0)
    cases = [{"uncertainty": 0.0}, {"uncertainty": 1.0}]
    print("| evaluations | random search | DE, 15 per gain | DE, 5 per gain | DE, 5 per gain, screened |\n|---|---|---|---|---|")
    for budget in (100, 300):
        row = []
        # (a population of the whole budget: its first generation only)
        for population, screen in ((budget, 0.0), (45, 0.0), (None, 0.0), (None, SCREEN)):
            best = [tune(base, Objective("iae"), Constraints("urdf"), cases, ("beta", "k1", "k2"), budget=budget, seed=seed,
                         population=population, screen=screen).chosen.objective for seed in range(seeds)]
            row.append(f"{np.mean(best):.5f} ({min(best):.4f}–{max(best):.4f})")
        print(f"| {budget} | " + " | ".join(row) + " |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--budget", type=int, default=200)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robots", default="planar_rr,puma560")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--modes", default=",".join(MODES), help="of: " + ", ".join(MODES) + " (the first is the reference)")
    parser.add_argument("--executors", action="store_true")
    parser.add_argument("--searches", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    build(quiet=False)
    if args.searches:
        searches()
    elif args.executors:
        executors(args.robots.split(","), args.budget, args.duration)
    else:
        racing(args.robots.split(","), args.budget, args.duration, args.repeats, args.modes.split(","))


if __name__ == "__main__":  # dask's worker processes (spawn) import this module too
    main()
