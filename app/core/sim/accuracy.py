"""Numerical honesty: does a fixed-step run's metric measure the controller or the integrator?

Every finished run of the app is solved again by the accurate integrator
(:func:`app.core.sim.accurate.simulate_accurate`, the continuous-time solution to its
default tolerance; for
sampled control the exact held-torque solution). :func:`compare` says, per joint and metric,
whether the fixed-step value agrees with the accurate one: within ``tol`` (2 %) relatively;
settling times also when within two steps, or both ∞ (never settled); the share of time at the
effort limit within 2 percentage points. A metric that does not agree is an artefact of the
fixed step (typically TV and the 2-norm of a continuous-mode TSM, whose torque oscillates from
step to step near σ = 0): the table marks it and shows the accurate value.
"""
from __future__ import annotations

import math

TOLERANCE = 0.02
TIMES = ("t_sigma", "t_e")
SHARES = ("at_limit",)


def agrees(key: str, fixed: float, accurate: float, dt: float, tol: float = TOLERANCE) -> bool:
    """Whether metric ``key`` of a fixed-step run (step ``dt``) agrees with the accurate value."""
    if math.isinf(fixed) or math.isinf(accurate):
        return math.isinf(fixed) and math.isinf(accurate)
    diff = abs(fixed - accurate)
    if key in TIMES and diff <= 2 * dt:
        return True
    if key in SHARES:
        return diff <= tol
    return diff <= tol * max(abs(accurate), 1e-12)


def agreement(fixed: list[dict], accurate: list[dict], dt: float, tol: float = TOLERANCE) -> list[dict[str, bool]]:
    """Per joint: metric name -> True when the fixed-step value agrees with the accurate one."""
    return [{k: agrees(k, f[k], a[k], dt, tol) for k in f} for f, a in zip(fixed, accurate)]
