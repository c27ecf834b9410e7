"""Numerical honesty: is a run's metric converged in dt?

:func:`half_dt` gives the same scenario at dt/2; :func:`compare` says, per joint and metric,
whether the value at dt/2 is within ``tol`` (default 2 %) of the value at dt. Settling times
(``t_sigma``, ``t_e``) count as converged when they agree to 2 % or to two coarse steps, and
when both are ∞ (never settled). A metric that is not converged depends on the integrator,
not only on the controller: the table marks it.
"""
from __future__ import annotations

import dataclasses
import math

from .scenario import MAX_STEPS, Scenario

TOLERANCE = 0.02
TIMES = ("t_sigma", "t_e")


def half_dt(sc: Scenario) -> Scenario | None:
    """``sc`` at dt/2, or None if that would exceed the step limit."""
    if sc.duration / (sc.dt / 2) > MAX_STEPS:
        return None
    return dataclasses.replace(sc, dt=sc.dt / 2)


def converged(key: str, coarse: float, fine: float, dt: float, tol: float = TOLERANCE) -> bool:
    if math.isinf(coarse) or math.isinf(fine):
        return math.isinf(coarse) and math.isinf(fine)
    diff = abs(coarse - fine)
    if key in TIMES and diff <= 2 * dt:
        return True
    return diff <= tol * max(abs(fine), 1e-12)


def compare(coarse: list[dict], fine: list[dict], dt: float, tol: float = TOLERANCE) -> list[dict[str, bool]]:
    """Per joint: metric name -> True when converged between dt and dt/2."""
    return [{k: converged(k, c[k], f[k], dt, tol) for k in c} for c, f in zip(coarse, fine)]
