"""Reference trajectories of the paper, eq. (16) (2-link) and (18) (PUMA 560).

Each joint follows q_d(t) = c0 + c1·e^(−r1·t) + c2·e^(−r2·t) with (r1, r2) = (1, 4) s⁻¹,
e.g. q_d1 = 1.25 − (7/5)e^(−t) + (7/20)e^(−4t). Derivatives are exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robots import RobotSpec


@dataclass(frozen=True)
class ExpTrajectory:
    """q_d(t) = c0 + c1·exp(−r1·t) + c2·exp(−r2·t), per joint (rad, t in s)."""

    c0: tuple[float, ...]
    c1: tuple[float, ...]
    c2: tuple[float, ...]
    rates: tuple[float, float] = (1.0, 4.0)

    @classmethod
    def from_spec(cls, spec: RobotSpec) -> "ExpTrajectory":
        r = spec.reference
        return cls(r["c0"], r["c1"], r["c2"], (r["rates"][0], r["rates"][1]))

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at times ``t``; arrays of shape ``t.shape + (dof,)``."""
        t = np.asarray(t, dtype=float)[..., None]
        r1, r2 = self.rates
        e1 = np.array(self.c1) * np.exp(-r1 * t)
        e2 = np.array(self.c2) * np.exp(-r2 * t)
        return np.array(self.c0) + e1 + e2, -r1 * e1 - r2 * e2, r1 * r1 * e1 + r2 * r2 * e2

    def at(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """(q_d, q̇_d, q̈_d) at one time ``t``, as lists of floats."""
        qd, vd, ad = self(np.array([t]))
        return qd[0].tolist(), vd[0].tolist(), ad[0].tolist()
