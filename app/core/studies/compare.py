"""Compare mode: two controllers (or two gain sets) on the same scenario, fairly.

Case B keeps its own controller side (controller, β convention, switching, gains, control
mode, velocity estimate); everything that defines the *situation* is taken from A
(:data:`CONDITIONS`), so both runs face the same robot, plant, actuators, noise sequence and
horizon. Lower is better for every metric; a run that did not finish (diverged) is never the
better one (:func:`better`).

"Better" mixes accuracy and effort: a controller with larger gains tracks better *and* pushes
harder. :func:`match_effort` scales B's gains by one factor c until B uses the same torque as A
(peak max|τ| over the joints, or RMS sqrt(Σ_j ∫τ_j² dt / T)), so that the comparison is at
equal effort: k1, k2 × c for the sliding-mode laws (their reaching speed), kp × c², kd × c for
computed torque (its natural frequency × c, the same damping ratio).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ..scenario.definition import CONDITIONS, Scenario

EFFORTS = ("peak", "rms")


def same_conditions(b: Scenario, a: Scenario) -> Scenario:
    """B's controller and gains in A's situation (``ValueError`` if B's gains do not fit A's robot)."""
    return dataclasses.replace(b, **{name: getattr(a, name) for name in CONDITIONS})


def better(a: float, b: float, rel: float = 1e-9, a_ok: bool = True, b_ok: bool = True) -> str:
    """'A', 'B' or '' (a tie, within ``rel``) for two values of a lower-is-better metric;
    ``a_ok``/``b_ok`` False for a run that did not finish: it is never the better one."""
    if not (a_ok and b_ok):
        return "A" if a_ok else ("B" if b_ok else "")
    if math.isinf(a) or math.isinf(b):
        return "" if math.isinf(a) and math.isinf(b) else ("B" if math.isinf(a) else "A")
    if abs(a - b) <= rel * max(abs(a), abs(b)):
        return ""
    return "A" if a < b else "B"


def effort(metrics: list[dict], duration: float, kind: str = "peak") -> float:
    """A run's torque effort, N·m: ``peak`` = max_j max|τ_j|, ``rms`` = sqrt(Σ_j l2_j² / T)."""
    if kind not in EFFORTS:
        raise ValueError(f"effort: must be one of {', '.join(EFFORTS)}, got {kind!r}")
    if kind == "peak":
        return max(m["max_tau"] for m in metrics)
    return math.sqrt(sum(m["l2"] ** 2 for m in metrics) / duration)


def scaled(sc: Scenario, c: float) -> Scenario:
    """``sc`` with its effort gains scaled by ``c`` (see the module docstring)."""
    mul = lambda v, f: tuple(x * f for x in v)  # noqa: E731
    if sc.controller == "ctc":
        return dataclasses.replace(sc, kp=mul(sc.kp, c * c), kd=mul(sc.kd, c))
    return dataclasses.replace(sc, k1=mul(sc.k1, c), k2=mul(sc.k2, c))


def match_effort(b: Scenario, target: float, kind: str = "peak", run: Callable[[list[Scenario]], list] | None = None,
                 tol: float = 0.02) -> tuple[Scenario, float]:
    """(B with its gains scaled so that its ``kind`` effort is ``target`` N·m, the effort reached).

    Searches c on a log grid over [1/30, 30], then refines between the two grid points around
    the crossing of the target nearest to c = 1 (the effort need not grow monotonically with c); ``run(scenarios) -> list of metrics`` runs many scenarios
    at once (default: the batch engine for continuous control, else one by one). Within
    ``tol`` relative, or the closest grid point if the target is out of reach."""
    if not target > 0.0:
        raise ValueError(f"target: the effort to match must be > 0, got {target!r}")
    run = run or _runner(b)
    grid = np.geomspace(1.0 / 30.0, 30.0, 9)
    best = (math.inf, b, math.nan)
    for _ in range(4):
        scs = [scaled(b, float(c)) for c in grid]
        values = [effort(m, b.duration, kind) if m is not None else math.nan for m in run(scs)]
        for sc, v in zip(scs, values):
            if math.isfinite(v) and abs(v - target) < best[0]:
                best = (abs(v - target), sc, v)
        if best[0] <= tol * target:
            break
        # effort need not grow monotonically with c (slow tracking costs torque too): refine the
        # bracket whose sign change lies nearest to the original gains (c = 1)
        brackets = [(grid[i], grid[i + 1]) for i in range(len(grid) - 1)
                    if math.isfinite(values[i]) and math.isfinite(values[i + 1]) and (values[i] - target) * (values[i + 1] - target) <= 0]
        if not brackets:
            break
        lo, hi = min(brackets, key=lambda p: abs(math.log(p[0] * p[1])))
        grid = np.geomspace(lo, hi, 9)
    return best[1], best[2]


def _runner(b: Scenario) -> Callable[[list[Scenario]], list]:
    from ..sim.batch import simulate_batch
    from ..sim.simulate import simulate

    def run(scs: list[Scenario]) -> list:
        if b.control == "continuous":
            res = simulate_batch(scs)
            return [m if s == "ok" else None for m, s in zip(res.metrics, res.status)]
        out = []
        for sc in scs:
            r = simulate(sc)
            out.append(r.metrics if r.status == "ok" else None)
        return out

    return run
