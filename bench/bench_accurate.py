"""Cost of the accurate integrator: ``python bench/bench_accurate.py [--repeat N] [--json PATH]``.

For each paper case (both robots, both β conventions, the paper's u = 1 and P = 0.1), the
discontinuous TSM (sign, eq. 10-11) and a 200 Hz sampled run, it times the fixed-step RK4 run
(:func:`app.core.sim.simulate`) and the accurate continuous-time solution
(:func:`app.core.sim.accurate.simulate_accurate`), best of ``--repeat``, and reports the ratio and
how far RK4's TV is from the accurate one. This is the price of the background accuracy check
that follows every run in the app.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.core import paper_scenario, simulate, simulate_accurate, switch_controller


def cases():
    for robot in ("planar_rr", "puma560"):
        for surface in ("printed", "inverse"):
            yield f"{robot} {surface}", dataclasses.replace(paper_scenario(robot), surface=surface)
    inverse = dataclasses.replace(paper_scenario("planar_rr"), surface="inverse")
    yield "planar_rr disc. TSM (sign)", switch_controller(inverse, "tsm_discontinuous")
    yield "puma560 printed 200 Hz", dataclasses.replace(paper_scenario("puma560"), control=200.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    rows = []
    print("| case | RK4 (s) | accurate (s) | ratio | TV joint 1: RK4 / accurate |")
    print("|---|---|---|---|---|")
    for name, sc in cases():
        fixed = min((simulate(sc) for _ in range(args.repeat)), key=lambda r: r.elapsed)
        acc = min((simulate_accurate(sc) for _ in range(args.repeat)), key=lambda r: r.elapsed)
        row = {"case": name, "rk4_s": fixed.elapsed, "accurate_s": acc.elapsed, "ratio": acc.elapsed / fixed.elapsed,
               "tv_rk4": fixed.metrics[0]["tv"], "tv_accurate": acc.metrics[0]["tv"]}
        rows.append(row)
        print(f"| {name} | {row['rk4_s']:.2f} | {row['accurate_s']:.2f} | {row['ratio']:.0f}× | "
              f"{row['tv_rk4']:.4g} / {row['tv_accurate']:.4g} |", flush=True)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
