"""Cost of the accurate integrator: ``python bench/bench_accurate.py [--repeat N] [--json PATH]``.

For each paper case (both robots, both β conventions, the paper's u = 1 and P = 0.1), the
discontinuous TSM (sign, eq. 10-11) and a 200 Hz sampled run, in one process: the fixed-step RK4
run (:func:`app.core.simulate`) with the Python kernel and with the compiled one, and the
continuous-time solution (:func:`app.core.simulate_accurate`) with scipy (Radau / DOP853 on the
Python right-hand side) and compiled (RODAS4 in C++), best of ``--repeat`` each. The ratio that
matters for the app is the compiled accuracy check against the Python fixed-step run it used to
follow (issue 19's target: ≤ 2); TV of joint 1 shows the two accurate solutions agree and how
far RK4's is from them.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.core import paper_scenario, simulate, simulate_accurate, switch_controller  # noqa: E402
from app.core.sim.kernel import ENV  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402


def cases():
    for robot in ("planar_rr", "puma560"):
        for surface in ("printed", "inverse"):
            yield f"{robot} {surface}", dataclasses.replace(paper_scenario(robot), surface=surface)
    inverse = dataclasses.replace(paper_scenario("planar_rr"), surface="inverse")
    yield "planar_rr disc. TSM (sign)", switch_controller(inverse, "tsm_discontinuous")
    yield "puma560 printed 200 Hz", dataclasses.replace(paper_scenario("puma560"), control=200.0)


def best(fn, repeat):
    return min((fn() for _ in range(repeat)), key=lambda r: r.elapsed)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    build(quiet=False)
    rows = []
    print(f"{os.cpu_count()} cores; 10 s runs, best of {args.repeat}\n")
    print("| case | RK4 Python (s) | RK4 compiled (s) | accurate scipy (s) | accurate compiled (s) | "
          "compiled accurate / Python RK4 | scipy / compiled accurate | TV joint 1: RK4 / scipy / compiled |")
    print("|---|---|---|---|---|---|---|---|")
    for name, sc in cases():
        os.environ[ENV] = "python"
        fixed_py = best(lambda: simulate(sc), args.repeat)
        os.environ[ENV] = "compiled"
        fixed_c = best(lambda: simulate(sc), args.repeat)
        acc_s = best(lambda: simulate_accurate(sc, method="scipy"), args.repeat)
        acc_c = best(lambda: simulate_accurate(sc, method="compiled"), args.repeat)
        row = {"case": name, "rk4_python_s": fixed_py.elapsed, "rk4_compiled_s": fixed_c.elapsed,
               "accurate_scipy_s": acc_s.elapsed, "accurate_compiled_s": acc_c.elapsed,
               "check_over_python_run": acc_c.elapsed / fixed_py.elapsed, "scipy_over_compiled": acc_s.elapsed / acc_c.elapsed,
               "tv_rk4": fixed_c.metrics[0]["tv"], "tv_scipy": acc_s.metrics[0]["tv"], "tv_compiled": acc_c.metrics[0]["tv"]}
        rows.append(row)
        print(f"| {name} | {row['rk4_python_s']:.3f} | {row['rk4_compiled_s']:.3f} | {row['accurate_scipy_s']:.2f} | "
              f"{row['accurate_compiled_s']:.3f} | {row['check_over_python_run']:.2f} | {row['scipy_over_compiled']:.0f}× | "
              f"{row['tv_rk4']:.4g} / {row['tv_scipy']:.4g} / {row['tv_compiled']:.4g} |", flush=True)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
