"""Reproduce the paper's Tables I and II: ``python -m app.reproduce [--json PATH]``.

For each robot, the paper preset (§4.1.1 / §4.2.1: u = 1, noise P = 0.1, Ts = 0.1 s, 10 s,
continuous control) is solved with both β conventions, and again without uncertainty and noise
(u = 0, P = 0). Every number is that of the continuous-time solution, from the accurate
integrator (:mod:`app.core.sim.accurate`; compiled RODAS4 where the compiled kernel is built, else scipy's
Radau); a second table shows where the fixed-step RK4 at
dt = 1 ms differs from it by more than 2 % (the integrator artefact in TV and the 2-norm). Our
metrics are defined in :mod:`app.core.sim.metrics`; the paper's are not defined (docs/paper-notes.md,
print error 4), so its numbers are printed beside ours, not matched.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from typing import Callable

from .core import METRIC_KEYS, paper_scenario, robot_spec, simulate
from .core.sim.accuracy import agrees
from .core.sim.accurate import EPS, resolved, simulate_accurate

CASES = (
    ("paper (u=1, P=0.1)", dict()),
    ("clean (u=0, P=0)", dict(uncertainty=0.0, noise_power=0.0)),
)
COLUMNS = ("iae", "tv", "l2", "t_sigma", "t_e")
INTEGRATOR = {"compiled": "RODAS4, compiled", "scipy": "scipy's Radau"}
NAMES = {"iae": "IAE", "tv": "TV", "l2": "2-norm", "t_sigma": "t_σ", "t_e": "t_e"}


ROBOTS = ("planar_rr", "puma560")


def run_all(say: Callable[[str], None] | None = None, robots: tuple[str, ...] = ROBOTS) -> list[dict]:
    """Every case's rows; ``say`` gets a line per case as it is done (the time so far and the time
    left, extrapolated from the cases done)."""
    plan = [(robot, surface, label, change) for robot in robots for surface in ("printed", "inverse")
            for label, change in CASES]
    rows, start = [], time.monotonic()
    for done, (robot, surface, label, change) in enumerate(plan, 1):
        table = robot_spec(robot).paper_table
        sc = dataclasses.replace(paper_scenario(robot), surface=surface, **change)
        acc, rk4 = simulate_accurate(sc), simulate(sc)
        for j, (m, f) in enumerate(zip(acc.metrics, rk4.metrics)):
            rows.append(
                {
                    "robot": robot,
                    "table": table["name"],
                    "surface": surface,
                    "case": label,
                    "joint": j + 1,
                    "status": acc.status,
                    "ours": {k: m[k] for k in METRIC_KEYS},
                    "rk4": {k: f[k] for k in METRIC_KEYS},
                    "paper": {k: table[k][j] for k in COLUMNS},
                    "seconds": {"accurate": acc.elapsed, "rk4": rk4.elapsed},
                }
            )
        if say is not None:
            spent = time.monotonic() - start
            say(f"case {done}/{len(plan)}: {robot}, β {surface}, {label} ({spent:.0f} s so far, "
                f"about {spent / done * (len(plan) - done):.0f} s left)")
    return rows


def _fmt(x: float) -> str:
    return "∞" if not math.isfinite(x) else f"{x:.4g}"


def markdown(rows: list[dict]) -> str:
    """The rows as Markdown tables, one per robot (ours / paper in every cell), then the cells
    where the fixed-step RK4 disagrees with the accurate solution."""
    method, rtol = resolved()
    out = []
    for robot in dict.fromkeys(r["robot"] for r in rows):
        sub = [r for r in rows if r["robot"] == robot]
        out.append(f"**{sub[0]['table']}** — each cell: ours / paper\n")
        out.append("| β convention | case | joint | IAE | TV | 2-norm | t_σ (s) | t_e (s) |")
        out.append("|---|---|---|---|---|---|---|---|")
        for r in sub:
            cells = [f"{_fmt(r['ours'][k])} / {r['paper'][k]:g}" for k in COLUMNS]
            out.append(f"| {r['surface']} | {r['case']} | {r['joint']} | " + " | ".join(cells) + " |")
        out.append("")
    out.append(
        "IAE = ∫|e|dt (rad·s); TV = Σ|Δτ| on the run's grid, dt = 1 ms (N·m) and 2-norm = sqrt(∫τ²dt) (N·m·s^½) of the "
        "actuators' torque; t_σ, t_e: first time after which |σ|, |e| ≤ 0.01 until 10 s, staying at least 0.5 s "
        f"(∞: never). Continuous-time solution (accurate integrator: {INTEGRATOR[method]}, rtol {rtol:g}, ε = {EPS:g}), "
        "continuous control."
    )
    out.append("")
    out.append("**Fixed-step RK4 (dt = 1 ms) against the continuous-time solution** — cells that differ by more than 2 %:\n")
    out.append("| robot | β convention | case | joint | metric | RK4 | accurate |")
    out.append("|---|---|---|---|---|---|---|")
    for r in rows:
        for k in COLUMNS:
            if not agrees(k, r["rk4"][k], r["ours"][k], 1e-3):
                out.append(f"| {r['robot']} | {r['surface']} | {r['case']} | {r['joint']} | {NAMES[k]} | "
                           f"{_fmt(r['rk4'][k])} | {_fmt(r['ours'][k])} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    args = parser.parse_args(argv)
    rows = run_all(lambda line: print(line, file=sys.stderr, flush=True))  # progress on stderr, the tables on stdout
    print(markdown(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=lambda x: None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
