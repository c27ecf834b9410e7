"""Performance metrics of a run, per joint (the columns of the paper's Tables I and II).

The paper does not define its metrics (NOTES.md, print error 4); ours are, on the recorded
samples t_0 = 0 … t_K = T (step dt):

* ``iae``   = ∫₀ᵀ |e| dt (trapezoid), rad·s — integrated absolute tracking error;
* ``tv``    = Σ_k |τ_{k+1} − τ_k| of the *commanded* torque, N·m — total variation;
* ``l2``    = sqrt(∫₀ᵀ τ² dt) of the commanded torque, N·m·s^½ — the "2-norm" (control energy);
* ``t_sigma``, ``t_e`` = the first time after which |σ|, |e| stay ≤ ``band`` (default 0.01)
  until T, s; ``inf`` if the last sample is outside the band;
* ``max_tau`` = max |τ| of the commanded torque, N·m.

:func:`theory` gives the finite times that formulas predict (NOTES.md, "Numerics"):

* ``t_reach_law`` — time for σ̇ = −k1σ − k2·sig(σ)^ρ alone to bring σ(0) to 0,
  ln((k1|σ0|^(1−ρ) + k2)/k2) / (k1(1−ρ)). The paper's closed loop multiplies σ̇ by
  βγ|ė|^(γ−1), which vanishes at ė = 0, so the measured reaching time differs; shown for scale.
* ``t_slide`` — on σ = 0, ė = −sig(e/b)^(1/γ) brings e from e(t_σ) to 0 in
  γ/(γ−1)·b^(1/γ)·|e(t_σ)|^((γ−1)/γ); ``t_e_pred`` = t_σ + the time to get from |e(t_σ)| into the
  band. Applies to both TSM controllers.
"""
from __future__ import annotations

import math

import numpy as np

METRIC_KEYS = ("iae", "tv", "l2", "t_sigma", "t_e", "max_tau")


def settle_time(t: np.ndarray, x: np.ndarray, band: float) -> float:
    """First time after which |x| ≤ band for the rest of the record (inf if never)."""
    outside = np.flatnonzero(np.abs(x) > band)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < len(t) else math.inf


def joint_metrics(t: np.ndarray, e: np.ndarray, sigma: np.ndarray, tau: np.ndarray, band: float) -> list[dict]:
    """One dict per joint with :data:`METRIC_KEYS`; arrays are (K, dof), ``t`` is (K,)."""
    out = []
    for j in range(e.shape[1]):
        tj = tau[:, j]
        out.append(
            {
                "iae": float(np.trapezoid(np.abs(e[:, j]), t)) if len(t) > 1 else 0.0,
                "tv": float(np.sum(np.abs(np.diff(tj)))),
                "l2": float(math.sqrt(np.trapezoid(tj * tj, t))) if len(t) > 1 else 0.0,
                "t_sigma": settle_time(t, sigma[:, j], band),
                "t_e": settle_time(t, e[:, j], band),
                "max_tau": float(np.max(np.abs(tj))) if len(tj) else 0.0,
            }
        )
    return out


def reaching_time(sigma0: float, k1: float, k2: float, rho: float) -> float:
    """Time for σ̇ = −k1σ − k2·sig(σ)^ρ to reach 0 from σ0 (eq. 12 alone), s."""
    s = abs(sigma0) ** (1.0 - rho)
    if k2 == 0.0:
        return math.inf if sigma0 != 0.0 else 0.0
    if k1 == 0.0:
        return s / (k2 * (1.0 - rho))
    return math.log((k1 * s + k2) / k2) / (k1 * (1.0 - rho))


def sliding_time(e0: float, b: float, gamma: float) -> float:
    """Time for e to reach 0 on σ = e + b·sig(ė)^γ = 0 from e0, s."""
    return gamma / (gamma - 1.0) * b ** (1.0 / gamma) * abs(e0) ** ((gamma - 1.0) / gamma)


def theory(scenario, t: np.ndarray, e: np.ndarray, sigma: np.ndarray, metrics: list[dict]) -> list[dict] | None:
    """Predicted times per joint for the TSM controllers (``None`` where no formula applies)."""
    if scenario.controller not in ("tsm", "tsm_discontinuous") or len(t) == 0:
        return None
    out = []
    for j, m in enumerate(metrics):
        b, g = scenario.b[j], scenario.gamma
        row: dict[str, float] = {"t_reach_law": reaching_time(float(sigma[0, j]), scenario.k1[j], scenario.k2[j], scenario.rho)}
        if scenario.controller == "tsm_discontinuous":
            row["t_reach_law"] = reaching_time(float(sigma[0, j]), scenario.k1[j], scenario.k2[j], 0.0)
        ts = m["t_sigma"]
        if math.isfinite(ts):
            e_s = abs(float(np.interp(ts, t, e[:, j])))
            row["t_slide"] = sliding_time(e_s, b, g)
            into_band = max(0.0, row["t_slide"] - sliding_time(scenario.band, b, g)) if e_s > scenario.band else 0.0
            row["t_e_pred"] = ts + into_band
        else:
            row["t_slide"] = row["t_e_pred"] = math.inf
        out.append(row)
    return out


def manifold_velocity(e: np.ndarray, b: float, gamma: float) -> np.ndarray:
    """ė on the sliding manifold σ = e + b·sig(ė)^γ = 0: ė = −sig(e/b)^(1/γ) (rad/s)."""
    e = np.asarray(e, dtype=float)
    return -np.sign(e) * np.abs(e / b) ** (1.0 / gamma)


def manifold_for(scenario, joint: int, e: np.ndarray) -> np.ndarray:
    """ė on the controller's surface σ = 0 for joint ``joint`` (the line a phase portrait shows):
    TSM: −sig(e/b)^(1/γ); SMC: −λe; computed torque: −(kp/kd)e."""
    if scenario.controller in ("tsm", "tsm_discontinuous"):
        return manifold_velocity(e, scenario.b[joint], scenario.gamma)
    if scenario.controller == "smc":
        return -scenario.lam[joint] * np.asarray(e, dtype=float)
    return -(scenario.kp[joint] / scenario.kd[joint]) * np.asarray(e, dtype=float)
