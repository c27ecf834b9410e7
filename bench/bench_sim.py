"""Simulation speed, both kernels side by side: ``python bench/bench_sim.py [--repeat N] [--json PATH]``.

For a 10 s paper run of each paper robot, in continuous mode and sampled at 1 kHz and 200 Hz
(and of the UR5 and the Panda preset, continuous), in one process, one after the other: the
whole run (:func:`app.core.simulate`, setup included) with the Python kernel and with the compiled
one, and the two floors of the Pinocchio calls such a run needs, timed right after on the same
models (per RK4 step, continuous mode needs 4 ``rnea`` on the nominal model + 4 ``aba`` on the
plant; sampled mode 4 ``aba`` + 1 ``rnea`` per controller sample): called from Python (the
bindings) and called from C++ (the compiled kernel's library). Best of ``--repeat`` runs each.

Targets (issue 19): the planar continuous run compiled ≤ 2× its C++ floor, i.e. below the
Python-call floor (ratio < 1).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import time

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.core import load_arm, paper_scenario, simulate  # noqa: E402
from app.core.sim.kernel import ENV  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402
from app.core.sim.kernel.compiled import floor as cpp_floor  # noqa: E402


def python_floor(robot: str, steps: int, rnea_per_step: float, aba_per_step: int) -> float:
    arm = load_arm(robot)
    nom, plant = arm.nominal, arm.plant(1.0)
    q = np.array(arm.spec.q0)
    v = np.zeros(arm.dof)
    a = np.zeros(arm.dof)
    n_rnea, n_aba = int(steps * rnea_per_step), steps * aba_per_step
    start = time.perf_counter()
    for _ in range(n_rnea):
        pin.rnea(nom.model, nom.data, q, v, a)
    for _ in range(n_aba):
        pin.aba(plant.model, plant.data, q, v, a)
    return time.perf_counter() - start


def run_time(sc, kernel: str, repeat: int) -> float:
    os.environ[ENV] = kernel
    walls = []
    for _ in range(repeat):
        res = simulate(sc)
        assert res.kernel == kernel and res.status == "ok", (res.kernel, res.status)
        walls.append(res.elapsed)
    return min(walls)


def bench(robot: str, control, repeat: int) -> dict:
    sc = dataclasses.replace(paper_scenario(robot), control=control)
    steps = int(round(sc.duration / sc.dt))
    python = run_time(sc, "python", repeat)
    compiled = run_time(sc, "compiled", repeat)
    rnea_per_step = 4.0 if control == "continuous" else 1.0 / sc.hold_steps
    py_floor = min(python_floor(robot, steps, rnea_per_step, 4) for _ in range(repeat))
    arm = load_arm(robot)
    c_floor = min(cpp_floor(arm.nominal, arm.plant(1.0), int(steps * rnea_per_step), 4 * steps, np.array(arm.spec.q0),
                            np.zeros(arm.dof)) for _ in range(repeat))
    return {
        "robot": robot, "control": control, "steps": steps,
        "python_s": python, "compiled_s": compiled, "speedup": python / compiled,
        "compiled_us_per_step": compiled / steps * 1e6,
        "cpp_floor_us_per_step": c_floor / steps * 1e6,
        "python_floor_us_per_step": py_floor / steps * 1e6,
        "compiled_over_cpp_floor": compiled / c_floor,
        "compiled_over_python_floor": compiled / py_floor,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()
    build(quiet=False)
    rows = [bench(r, c, args.repeat) for r in ("planar_rr", "puma560") for c in ("continuous", 1000.0, 200.0)]
    rows += [bench(r, "continuous", args.repeat) for r in ("ur5", "panda")]  # 6 and 7 joints
    print(f"{os.cpu_count()} cores; 10 s runs, best of {args.repeat}\n")
    print("| robot | control | Python kernel (ms) | compiled (ms) | speed-up | compiled µs/step | C++ floor µs/step | "
          "Python-call floor µs/step | compiled / C++ floor | compiled / Python-call floor |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c = r["control"] if r["control"] == "continuous" else f"{r['control']:g} Hz"
        print(f"| {r['robot']} | {c} | {r['python_s'] * 1e3:.0f} | {r['compiled_s'] * 1e3:.1f} | {r['speedup']:.1f}× | "
              f"{r['compiled_us_per_step']:.2f} | {r['cpp_floor_us_per_step']:.2f} | {r['python_floor_us_per_step']:.2f} | "
              f"{r['compiled_over_cpp_floor']:.2f} | {r['compiled_over_python_floor']:.2f} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
