"""Simulation speed: ``python bench/bench_sim.py [--repeat N] [--json PATH]``.

For a 10 s paper run of each paper robot, in continuous mode and sampled at 1 kHz and 200 Hz
(and of the UR5 and the Panda preset, continuous), it
reports the real-time factor, µs per RK4 step, and the ratio of the whole run to the minimal
Pinocchio calls it needs, timed in the same process right after it (same models, same call
count, a tight loop): per RK4 step, continuous mode needs 4 ``rnea`` (controller, nominal
model) + 4 ``aba`` (plant); sampled mode 4 ``aba`` + 1 ``rnea`` per controller sample.
Best of ``--repeat`` runs each. Targets (issue 2): planar_rr continuous ≥ 30× real time and
ratio ≤ 3.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.core import load_arm, paper_scenario, simulate


def pinocchio_floor(robot: str, steps: int, rnea_per_step: float, aba_per_step: int) -> float:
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


def bench(robot: str, control, repeat: int) -> dict:
    sc = dataclasses.replace(paper_scenario(robot), control=control)
    steps = int(round(sc.duration / sc.dt))
    total = min(simulate(sc).elapsed for _ in range(repeat))
    rnea_per_step = 4.0 if control == "continuous" else 1.0 / sc.hold_steps
    floor = min(pinocchio_floor(robot, steps, rnea_per_step, 4) for _ in range(repeat))
    return {
        "robot": robot,
        "control": control,
        "steps": steps,
        "wall_s": total,
        "real_time_factor": sc.duration / total,
        "us_per_step": total / steps * 1e6,
        "pinocchio_us_per_step": floor / steps * 1e6,
        "ratio_to_pinocchio": total / floor,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = [bench(r, c, args.repeat) for r in ("planar_rr", "puma560") for c in ("continuous", 1000.0, 200.0)]
    rows += [bench(r, "continuous", args.repeat) for r in ("ur5", "panda")]  # 6 and 7 joints
    print("| robot | control | real-time factor | µs/step | Pinocchio floor µs/step | ratio |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        c = r["control"] if r["control"] == "continuous" else f"{r['control']:g} Hz"
        print(
            f"| {r['robot']} | {c} | {r['real_time_factor']:.1f}× | {r['us_per_step']:.1f} | "
            f"{r['pinocchio_us_per_step']:.1f} | {r['ratio_to_pinocchio']:.2f} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
