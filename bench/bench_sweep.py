"""Gain-map speed: ``python bench/bench_sweep.py [--cells 12] [--threads 1]``.

Times a cells×cells gain map (k2 × β, the paper preset, 10 s each) as one batch and a single
run of the same scenario, and reports the cost per run of the batch against the single run.
The 2-link arm's plant has a state-dependent load (eq. 17), so its ABA is called run by run;
the PUMA's plant goes through Pinocchio's ``abaInParallel``.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.core import paper_scenario, simulate  # noqa: E402
from app.core.batch import simulate_batch  # noqa: E402
from app.core.sweep import axis, with_gains  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=12)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    print(f"| robot | runs | batch wall (s) | per run in batch (ms) | single run (ms) | speed-up per run |")
    print("|---|---|---|---|---|---|")
    for robot in ("planar_rr", "puma560", "ur5"):
        base = paper_scenario(robot)
        base = base.__class__(**{**base.__dict__, "duration": args.duration})
        xs, ys = axis("k2", 1.0, 100.0, args.cells), axis("beta", 1.0, 30.0, args.cells)
        scs = [with_gains(base, "k2", float(x), "beta", float(y)) for y in ys for x in xs]
        t0 = time.perf_counter()
        simulate_batch(scs, threads=args.threads)
        batch = time.perf_counter() - t0
        single = min(simulate(scs[len(scs) // 2]).elapsed for _ in range(3))
        per = batch / len(scs)
        print(f"| {robot} | {len(scs)} | {batch:.1f} | {1e3 * per:.0f} | {1e3 * single:.0f} | {single / per:.1f}× |")


if __name__ == "__main__":
    main()
