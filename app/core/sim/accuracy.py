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
from typing import Sequence

from .metrics import METRIC_KEYS, TIME_KEYS

TOLERANCE = 0.02
TIMES = ("t_sigma", "t_e") + TIME_KEYS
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


def agreement(fixed: list[dict], accurate: list[dict], dt: float, tol: float = TOLERANCE,
              keys: Sequence[str] = METRIC_KEYS) -> list[dict[str, bool]]:
    """Per joint: metric name -> True when the fixed-step value agrees with the accurate one, for
    the metrics ``keys`` (default: the table's, :data:`~app.core.sim.metrics.METRIC_KEYS`; add
    :data:`~app.core.sim.metrics.EFFORT_KEYS` for the effort measures, and the peaks' times of
    :data:`~app.core.sim.metrics.TIME_KEYS` are settling-like times: within two steps agree)."""
    return [{k: agrees(k, f[k], a[k], dt, tol) for k in keys if k in f and k in a} for f, a in zip(fixed, accurate)]
