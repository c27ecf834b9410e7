"""Performance metrics of a run, per joint (the columns of the paper's Tables I and II, and more).

The paper does not define its metrics (docs/paper-notes.md, print error 4); ours are, on the
recorded samples t_0 = 0 … t_K = T (step dt):

* ``iae``   = ∫₀ᵀ |e| dt (trapezoid), rad·s — integrated absolute tracking error;
* ``tv``    = Σ_k |τ_{k+1} − τ_k| of the actuators' torque τ_cmd, N·m — total variation (the
  paper's measure of chattering);
* ``l2``    = sqrt(∫₀ᵀ τ² dt) of τ_cmd, N·m·s^½ — the "2-norm" (control energy);
* ``t_sigma``, ``t_e`` = the first time after which |σ|, |e| stay ≤ ``band`` (default 0.01)
  until T, s — and only if they then stay inside for at least the *dwell* :func:`dwell`
  (0.5 s, or a tenth of a shorter run) before T; else ``inf`` (never settled within the run);
* ``max_tau`` = max |τ_cmd|, N·m;
* ``at_limit`` = the share of samples (0 … 1) at which |τ_cmd| reaches the joint's effort limit
  (the URDF's; with saturation on, the time spent saturated);
* ``v_ratio`` = max |q̇| / the joint's velocity limit (> 1: the URDF limit was exceeded).

A diverged run's metrics describe its records up to the divergence; the status says so, and
displays must not compare them with a finished run's (:func:`comparable`).
"""
from __future__ import annotations

import math

import numpy as np

from ..model.dynamics import Limits

METRIC_KEYS = ("iae", "tv", "l2", "t_sigma", "t_e", "max_tau", "at_limit", "v_ratio")
DWELL = 0.5  # s a signal must stay inside the band before the end of the run to count as settled


def dwell(duration: float) -> float:
    """The minimum time in the band that a settling time needs: 0.5 s, or 10 % of runs < 5 s."""
    return min(DWELL, 0.1 * duration)


def settle_time(t: np.ndarray, x: np.ndarray, band: float, min_dwell: float | None = None) -> float:
    """First time after which |x| ≤ band for the rest of the record, s; ``inf`` if the record
    ends outside the band or stays inside for less than ``min_dwell`` (default
    :func:`dwell` of the record's length) before its end. A NaN sample is outside the band."""
    if len(t) == 0:
        return math.inf
    outside = np.flatnonzero(~(np.abs(x) <= band))
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= len(t):
        return math.inf
    start = float(t[last + 1])
    need = dwell(float(t[-1] - t[0])) if min_dwell is None else min_dwell
    return start if float(t[-1]) - start >= need - 1e-12 else math.inf


def joint_metrics(
    t: np.ndarray,
    e: np.ndarray,
    sigma: np.ndarray,
    tau: np.ndarray,
    band: float,
    v: np.ndarray | None = None,
    limits: Limits | None = None,
    status: str = "ok",
) -> list[dict]:
    """One dict per joint with :data:`METRIC_KEYS`; arrays are (K, dof), ``t`` is (K,).
    Without ``limits`` (or ``v``) the limit metrics are 0."""
    out = []
    for j in range(e.shape[1]):
        tj = tau[:, j]
        row = {
            "iae": float(np.trapezoid(np.abs(e[:, j]), t)) if len(t) > 1 else 0.0,
            "tv": float(np.sum(np.abs(np.diff(tj)))),
            "l2": float(math.sqrt(np.trapezoid(tj * tj, t))) if len(t) > 1 else 0.0,
            "t_sigma": settle_time(t, sigma[:, j], band),
            "t_e": settle_time(t, e[:, j], band),
            "max_tau": float(np.max(np.abs(tj))) if len(tj) else 0.0,
            "at_limit": 0.0,
            "v_ratio": 0.0,
        }
        if limits is not None and len(tj):
            row["at_limit"] = float(np.mean(np.abs(tj) >= limits.effort[j] * (1.0 - 1e-12)))
            if v is not None:
                row["v_ratio"] = float(np.max(np.abs(v[:, j])) / limits.velocity[j])
        if status == "diverged":  # a diverged run never settled
            row["t_sigma"] = row["t_e"] = math.inf
        out.append(row)
    return out


class Accumulator:
    """The metrics of many runs at once, accumulated sample by sample (the batch engine keeps no
    time series: memory O(runs × dof)). Same definitions as :func:`joint_metrics`, which a test
    checks: feed :meth:`add` the samples k = 0, 1, … (arrays (runs, dof)) and ``alive`` (runs,),
    the runs whose sample k exists."""

    def __init__(self, runs: int, dof: int, dt: float, band: float, limits: Limits | None = None):
        shape = (runs, dof)
        self.dt, self.band, self.limits = dt, band, limits
        self.count = np.zeros(runs, dtype=int)
        self.abs_e = np.zeros(shape)  # Σ|e| (trapezoid: first and last halved at the end)
        self.first_e = np.zeros(shape)
        self.last_e = np.zeros(shape)
        self.tau2 = np.zeros(shape)
        self.first_t2 = np.zeros(shape)
        self.last_t2 = np.zeros(shape)
        self.tv = np.zeros(shape)
        self.prev = np.zeros(shape)
        self.peak = np.zeros(shape)
        self.vpeak = np.zeros(shape)
        self.at = np.zeros(shape)
        self.out_s = np.full(shape, -1)  # last sample index outside the band
        self.out_e = np.full(shape, -1)

    def add(self, k: int, e: np.ndarray, sigma: np.ndarray, tau: np.ndarray, v: np.ndarray, alive: np.ndarray) -> None:
        a = alive[:, None]
        ae, t2 = np.abs(e), tau * tau
        first = (self.count == 0)[:, None] & a
        self.first_e = np.where(first, ae, self.first_e)
        self.first_t2 = np.where(first, t2, self.first_t2)
        self.abs_e += np.where(a, ae, 0.0)
        self.tau2 += np.where(a, t2, 0.0)
        self.last_e = np.where(a, ae, self.last_e)
        self.last_t2 = np.where(a, t2, self.last_t2)
        self.tv += np.where(a & ~first, np.abs(tau - self.prev), 0.0)
        self.prev = np.where(a, tau, self.prev)
        self.peak = np.where(a, np.maximum(self.peak, np.abs(tau)), self.peak)
        self.vpeak = np.where(a, np.maximum(self.vpeak, np.abs(v)), self.vpeak)
        if self.limits is not None:
            self.at += a & (np.abs(tau) >= np.array(self.limits.effort) * (1.0 - 1e-12))
        self.out_s = np.where(a & ~(np.abs(sigma) <= self.band), k, self.out_s)  # NaN: outside, as settle_time
        self.out_e = np.where(a & ~(np.abs(e) <= self.band), k, self.out_e)
        self.count += alive

    def metrics(self, r: int, status: str = "ok") -> list[dict]:
        """The metrics of run ``r`` (one dict per joint, as :func:`joint_metrics`)."""
        k, dt = int(self.count[r]), self.dt
        out = []
        for j in range(self.abs_e.shape[1]):
            trap = lambda total, a, b: dt * (total - 0.5 * (a + b)) if k > 1 else 0.0  # noqa: E731
            row = {
                "iae": float(trap(self.abs_e[r, j], self.first_e[r, j], self.last_e[r, j])),
                "tv": float(self.tv[r, j]),
                "l2": float(math.sqrt(max(trap(self.tau2[r, j], self.first_t2[r, j], self.last_t2[r, j]), 0.0))),
                "t_sigma": self._settle(int(self.out_s[r, j]), k),
                "t_e": self._settle(int(self.out_e[r, j]), k),
                "max_tau": float(self.peak[r, j]),
                "at_limit": float(self.at[r, j] / k) if self.limits is not None and k else 0.0,
                "v_ratio": float(self.vpeak[r, j] / self.limits.velocity[j]) if self.limits is not None else 0.0,
            }
            if status == "diverged":
                row["t_sigma"] = row["t_e"] = math.inf
            out.append(row)
        return out

    def _settle(self, last: int, count: int) -> float:
        """:func:`settle_time` from the last sample outside the band and the number of samples."""
        if count == 0 or last + 1 >= count:
            return math.inf
        start = (last + 1) * self.dt
        end = (count - 1) * self.dt
        return start if end - start >= dwell(end) - 1e-12 else math.inf


OVER_JOINTS = {"iae": sum, "tv": sum, "t_e": max, "max_tau": max}  # how a run's joints combine


def over_joints(metrics: list[dict], status: str = "ok", keys: tuple[str, ...] = tuple(OVER_JOINTS)) -> dict[str, float]:
    """A run summarised over its joints, as the gain maps, studies and tunings compare runs
    (``keys`` of :data:`OVER_JOINTS`): ``iae`` and ``tv`` summed, ``t_e`` and ``max_tau`` of the
    slowest / most loaded joint; all ∞ for a run that did not finish (``status`` not "ok")."""
    if status != "ok":
        return dict.fromkeys(keys, math.inf)
    return {k: OVER_JOINTS[k](m[k] for m in metrics) for k in keys}


def comparable(status: str) -> bool:
    """Whether a run's metrics may be compared with another's (only a finished run's)."""
    return status == "ok"


def sliding_time(e0: float, b: float, gamma: float) -> float:
    """Time for e to reach 0 on σ = e + b·sig(ė)^γ = 0 from e0, s.

    On σ = 0, ė = −sig(e/b)^(1/γ); separating variables, ∫ |e|^(−1/γ) de = b^(−1/γ) dt gives
    T = γ/(γ−1)·b^(1/γ)·|e0|^((γ−1)/γ) (finite, since 1/γ < 1)."""
    return gamma / (gamma - 1.0) * b ** (1.0 / gamma) * abs(e0) ** ((gamma - 1.0) / gamma)


def manifold_velocity(e: np.ndarray, b: float, gamma: float) -> np.ndarray:
    """ė on the sliding manifold σ = e + b·sig(ė)^γ = 0: ė = −sig(e/b)^(1/γ) (rad/s)."""
    e = np.asarray(e, dtype=float)
    return -np.sign(e) * np.abs(e / b) ** (1.0 / gamma)


def manifold_for(scenario, joint: int, e: np.ndarray) -> np.ndarray:
    """ė on the controller's surface σ = 0 for joint ``joint`` (the line a phase portrait shows):
    TSM: −sig(e/b)^(1/γ); SMC and super-twisting: −λe; computed torque: −(kp/kd)e."""
    if scenario.controller in ("tsm", "tsm_discontinuous"):
        return manifold_velocity(e, scenario.b[joint], scenario.gamma)
    if scenario.controller in ("smc", "sta"):
        return -scenario.lam[joint] * np.asarray(e, dtype=float)
    return -(scenario.kp[joint] / scenario.kd[joint]) * np.asarray(e, dtype=float)
