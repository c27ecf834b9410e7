"""Tuning speed per executor: ``python bench/bench_tune.py [--budget 200] [--duration 10] [--robots planar_rr,puma560]``.

Times a tuning of (β, k1, k2) for the worst-case Σ IAE over u ∈ {0, 1} (one noise seed each)
under the URDF effort limits, per robot, around its opening case: in this process (one batch per
case and generation, ``threads=1``), through one child process of the embedded executor (what
``python -m app`` does by default: each generation one call of the worker's child, the search
in the server), and on a LocalCluster of 2 single-threaded dask workers (``reserve=0``: each
generation's population split across both). Reports evaluations per second (an evaluation: one
gain set run in every case) and the cost of the whole tuning, and checks that the three give the
same tuned gains and the same history (bit for bit). Each cluster and child is started (and
warmed) before its clock starts.

``--searches``: instead, the search's own quality: the best worst-case Σ IAE found (3 s runs,
seeds 0-3) at 100 and 300 evaluations by a random search (one Latin-hypercube population of the
whole budget: DE stopped after its first population), DE with scipy's default population (15 per
free gain) and with the app's (5 per free gain, :func:`app.core.studies.tune.population_size`).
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

from app.core import Constraints, DaskExecutor, Objective, opening_scenario, tune  # noqa: E402
from app.core.run.isolated import IsolatedSimulator  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402
from app.core.studies.tune import evaluate_with  # noqa: E402


def timed(base, budget, evaluate=None):
    t0 = time.perf_counter()
    r = tune(base, Objective("iae"), Constraints("urdf"), [{"uncertainty": 0.0}, {"uncertainty": 1.0}],
             ("beta", "k1", "k2"), budget=budget, seed=0, evaluate=evaluate)
    return r, time.perf_counter() - t0


def searches() -> None:
    """The table of ``--searches`` (README, "Decisions")."""
    base = dataclasses.replace(opening_scenario("planar_rr"), duration=3.0)
    cases = [{"uncertainty": 0.0}, {"uncertainty": 1.0}]
    print("| evaluations | random search | DE, 15 per gain | DE, 5 per gain |\n|---|---|---|---|")
    for budget in (100, 300):
        row = []
        for population in (budget, 45, None):  # (a population of the whole budget: its first generation only)
            best = [tune(base, Objective("iae"), Constraints("urdf"), cases, ("beta", "k1", "k2"), budget=budget, seed=seed,
                         population=population).chosen.objective for seed in range(4)]
            row.append(f"{np.mean(best):.5f} ({min(best):.4f}–{max(best):.4f})")
        print(f"| {budget} | " + " | ".join(row) + " |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--budget", type=int, default=200)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robots", default="planar_rr,puma560")
    parser.add_argument("--searches", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    build(quiet=False)
    if args.searches:
        searches()
        return
    robots = args.robots.split(",")
    bases = {r: dataclasses.replace(opening_scenario(r), duration=args.duration) for r in robots}
    out = {}
    for r in robots:
        out[r, "here"] = timed(bases[r], args.budget)
    child = IsolatedSimulator()
    child.start()
    try:
        for r in robots:
            out[r, "child"] = timed(bases[r], args.budget, evaluate_with(child))
    finally:
        child.close()
    executor = DaskExecutor.local(2, reserve=0)
    try:
        for r in robots:
            out[r, "dask"] = timed(bases[r], args.budget, evaluate_with(executor.runner()))
    finally:
        executor.close()
    print(f"{os.cpu_count()} cores; a tuning of β, k1, k2 ({args.budget} evaluations × 2 cases of {args.duration:g} s) per robot\n")
    print("| robot | in process: s (eval/s) | embedded child (the app): s (eval/s) | dask, 2 workers: s (eval/s) | "
          "tuned Σ IAE (opening's) | same answer |")
    print("|---|---|---|---|---|---|")
    for r in robots:
        (ref, th), (rc, tc), (rd, td) = (out[r, k] for k in ("here", "child", "dask"))
        same = all(x.chosen.gains == ref.chosen.gains and np.array_equal(x.history["fitness"], ref.history["fitness"])
                   for x in (rc, rd))
        n = ref.evaluations + 1
        print(f"| {r} | {th:.1f} ({n / th:.1f}) | {tc:.1f} ({n / tc:.1f}) | {td:.1f} ({n / td:.1f}) | "
              f"{ref.chosen.objective:.4g} ({ref.baseline.objective:.4g}) | {'bit for bit' if same else 'NO'} |")


if __name__ == "__main__":  # dask's worker processes (spawn) import this module too
    main()
