"""What the model predicts for a scenario, before (and independently of) any simulation.

**1. Settling times on the nominal plant (exact error dynamics).** Every controller here is an
inverse-dynamics law: τ = M̂(q)·(q̈_d + v) + n̂(q, q̇) with v = a_cmd − q̈_d. On the nominal plant
without noise or saturation, q̈ = M̂⁻¹(τ − n̂) = q̈_d + v, so each joint's error obeys an
*autonomous, decoupled* second-order system, the same for every arm:

    ë = v(e, ė),   v(e, ė) = a_cmd(e, ė, q̈_d = 0)      (q̈_d cancels)

For the continuous TSM, v = −k1σ − k2·sig(σ)^ρ − sig(ė)^(2−γ)/(bγ) with σ = e + b·sig(ė)^γ, and then
σ̇ = ė + bγ|ė|^(γ−1)·ë = −bγ|ė|^(γ−1)·(k1σ + k2·sig(σ)^ρ) (eq. 14): |σ| never grows. The
closed-form reaching time of eq. (12) alone, ln((k1|σ0|^(1−ρ) + k2)/k2)/(k1(1−ρ)), ignores the
factor bγ|ė|^(γ−1), which is 0 at the paper's initial state (ė(0) = 0) and far from 1 later (2-link
arm: 0.1075 s from eq. 12 against 0.0146 s measured with the printed β, ≈ 2.44 s with the inverse
one), so :func:`predict` integrates the per-joint system instead (adaptive Runge–Kutta, rtol
1e-9; the powers p < 1 regularised at ε = 1e-9 rad, :func:`~app.core.control.laws.soft_sig`, far
below the band) through the *reaching phase*, until |σ| ≤ 10⁻⁴·band, and then uses the exact
*sliding* time: on σ = 0, ė = −sig(e/b)^(1/γ) takes e from e_h to the band in
T_slide(e_h) − T_slide(band), T_slide(e) = γ/(γ−1)·b^(1/γ)·|e|^((γ−1)/γ)
(:func:`~app.core.sim.metrics.sliding_time`). Conventional SMC slides exponentially,
e(t) = e_h·exp(−λ(t − t_h)); computed torque is integrated throughout. With the boundary layer
sat(σ/Δ) the reaching is exponential inside the layer: σ gets into the band in finite time but
never to 0.

**2. The ultimate bound under uncertainty and noise.** With the plant (M, n, friction f) unlike
the model and the noise w, ë = v + d with a disturbance d ≠ 0, and the continuous laws do not
bring e to 0 in finite time but to a neighbourhood. At the quasi-steady state (e, ė ≈ 0, q ≈ q_d)
the torque must be the plant's inverse dynamics along the reference, M̂(q̈_d + v) + n̂ =
τ_plant(q_d, q̇_d, q̈_d) + f(q̇_d) − w, i.e. the law must supply

    v_eq = M̂(q_d)⁻¹·[τ_plant − τ̂ + f − w]  (all at the reference),

and it does so at the error e* where v(e*, 0) = v_eq — for the TSM k1·e* + k2·sig(e*)^ρ = −v_eq
(σ = e* since ė = 0). :func:`predict` gives e* at the end of the run without noise (``offset``:
the steady offset a converged run shows, e.g. joint 2 of the 2-link arm at u = 1; the
mismatch is evaluated at q_d + e*, by fixed-point iteration) and, as ``bound``, |e*|
for |v_eq| + the worst noise Σ_k |M̂⁻¹_jk|·3·sqrt(P_k/Ts) (3 standard deviations) and, with
the PUMA's friction on, its Coulomb level Σ_k |M̂⁻¹_jk|·|G_k|·Tc_k (at rest the friction holds the
arm wherever the law's torque is below it: a dead band; the smoothed tanh model lets it creep on
slowly instead, so a run sits inside this bound). A law whose
v(·, 0) is bounded below |v_eq| (sat or sign with k1 = 0) cannot hold the arm: bound ∞; sign
switching with k2 > |v_eq| holds e* = 0 exactly (in continuous time).

**The super-twisting algorithm** (:class:`~app.core.control.laws.SuperTwisting`) has a state of
its own, so its joint system is (e, ė, z): ë = −λė − α·sig(s)^½ + z, ż = −β·sign(s), s = ė + λe.
Its s does not shrink monotonically (it twists around s = ṡ = 0, crossing zero), so part 1 is
integrated (LSODA, the sign and the power regularised at ε = 1e-9) until the STA is at its origin
(|s| + z²/α² ≤ 10⁻⁴·band), t_σ being s's last entry into the band; on s = 0 the error then decays
as e^(−λt), as for the SMC (t_slide = ∞). Part 2: its
integrator z supplies any constant v_eq with s = 0, hence e = 0: ``offset`` = 0 (β > 0); its
``bound`` is not predicted (NaN): the STA cancels a Lipschitz disturbance exactly (β > L), but
the band-limited noise jumps at every Ts, and how far each jump throws e depends on the transient,
not on a static balance.

Both are continuous-time results. With sampled control (a torque held over each sample) the
hold adds an error of its own (the discontinuous TSM at 200 Hz: |e| up to 2·10⁻³ rad after 5 s
where the continuous-time bound is 10⁻²³), which the bound does not cover: :func:`predict` gives no bound
(NaN) for sampled control, only the offset.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp

from ..control.laws import soft_sig, sta_accel
from ..model.trajectory import ExpTrajectory
from ..scenario.definition import Scenario
from ..sim.metrics import settle_time, sliding_time
from ..sim.setup import Setup, make_controller, prepare

EPS = 1e-9  # regularisation of the powers p < 1 in the predictions (rad, rad/s)
HANDOFF = 1e-4  # the reaching phase ends when |σ| ≤ HANDOFF·band
E_MAX = 10.0  # rad: the largest steady offset searched for


def _joint_law(sc: Scenario, j: int, exact: bool = False):
    """(e, ė) -> (v, σ) of joint ``j`` with q̈_d = 0 (the other joints at 0: the laws are per joint)."""
    ctrl = make_controller(sc) if exact else make_controller(sc, soft_sig(EPS))
    zeros = [0.0] * sc.dof

    def law(e: float, d: float) -> tuple[float, float]:
        q, v = list(zeros), list(zeros)
        q[j], v[j] = float(e), float(d)
        a, s = ctrl.law(q, v, zeros, zeros, zeros)
        return a[j], s[j]

    return law


def _settling(sc: Scenario, j: int, horizon: float, reference: ExpTrajectory) -> dict[str, float]:
    """Predicted t_σ, t_e (s) and the sliding time of joint ``j`` on the nominal plant (part 1)."""
    law = _joint_law(sc, j)
    qd0, vd0, _ = (r[0] for r in reference(np.array([0.0])))
    y0 = [sc.q0[j] - qd0[j], sc.v0[j] - vd0[j]]  # type: ignore[index]
    band = sc.band
    rhs = lambda _t, y: (y[1], law(y[0], y[1])[0])  # noqa: E731
    sig = lambda _t, y: law(y[0], y[1])[1]  # noqa: E731
    grid = np.arange(0.0, horizon + 0.5 * sc.dt, sc.dt)
    if sc.controller == "sta":  # (e, ė, z), twisting around s = 0: integrate throughout
        return _settling_sta(sc, j, y0, horizon, grid)
    if sc.controller == "ctc":  # linear: integrate throughout
        sol = solve_ivp(rhs, (0.0, horizon), y0, method="DOP853", rtol=1e-9, atol=1e-12, t_eval=grid)
        e, s = sol.y[0], np.array([sig(0, y) for y in sol.y.T])
        return {"t_sigma": settle_time(sol.t, s, band, 0.0), "t_e": settle_time(sol.t, e, band, 0.0), "t_slide": math.nan}
    reach = lambda _t, y: abs(sig(0, y)) - band  # noqa: E731
    handoff = lambda _t, y: abs(sig(0, y)) - HANDOFF * band  # noqa: E731
    handoff.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, horizon), y0, method="LSODA", rtol=1e-9, atol=1e-12, events=(reach, handoff),
                    dense_output=True)
    t_sigma = float(sol.t_events[0][0]) if len(sol.t_events[0]) else (0.0 if reach(0, y0) <= 0 else math.inf)
    if not len(sol.t_events[1]):  # still reaching at the horizon (e.g. exponential inside a layer)
        e = sol.sol(grid)[0]
        return {"t_sigma": t_sigma, "t_e": settle_time(grid, e, band, 0.0), "t_slide": math.inf}
    t_h = float(sol.t_events[1][0])
    e_h = float(sol.y_events[1][0][0])
    inside = grid[grid <= t_h]
    e_path = sol.sol(inside)[0] if len(inside) else np.zeros(0)
    # the sliding phase, from the handoff to e = 0: finite for the TSM (even when e is already in
    # the band at the handoff: the manifold phase still lasts), never ending for the SMC
    t_slide = math.inf if sc.controller == "smc" else sliding_time(e_h, sc.b[j], sc.gamma)  # type: ignore[index]
    if abs(e_h) <= band:  # settled during the reaching phase (e only shrinks while sliding)
        out = np.flatnonzero(np.abs(e_path) > band)
        t_e = float(inside[out[-1] + 1]) if out.size and out[-1] + 1 < len(inside) else (t_h if out.size else 0.0)
        return {"t_sigma": t_sigma, "t_e": t_e, "t_slide": t_slide}
    if sc.controller == "smc":  # s = 0: ė = −λe, exponential
        lam = sc.lam[j]  # type: ignore[index]
        return {"t_sigma": t_sigma, "t_e": t_h + math.log(abs(e_h) / band) / lam if lam > 0 else math.inf, "t_slide": math.inf}
    b, g = sc.b[j], sc.gamma  # type: ignore[index]
    return {"t_sigma": t_sigma, "t_e": t_h + t_slide - sliding_time(band, b, g), "t_slide": t_slide}


def _settling_sta(sc: Scenario, j: int, y0: list[float], horizon: float, grid: np.ndarray) -> dict[str, float]:
    """Predicted t_σ, t_e (s) of joint ``j`` under the super-twisting law on the nominal plant, z(0) = 0:
    (e, ė, z) integrated until the STA is at its origin, |s| + z²/α² ≤ HANDOFF·band (s and z both
    ≈ 0, so it stays there), then e = e_h·exp(−λ(t − t_h)) on s = 0."""
    ctrl = make_controller(sc, soft_sig(EPS))
    lam, alpha, beta, band = sc.lam[j], sc.sta_alpha[j], sc.sta_beta[j], sc.band  # type: ignore[index]
    inv_a2 = 1.0 / (alpha * alpha) if alpha > 0.0 else math.inf

    def rhs(_t: float, y: np.ndarray) -> tuple[float, float, float]:
        a, _s, g = sta_accel(y[0], y[1], 0.0, y[2], lam, alpha, beta, ctrl.power, ctrl.w)  # type: ignore[attr-defined]
        return y[1], a, g

    s_of = lambda y: y[1] + lam * y[0]  # noqa: E731
    enter = lambda _t, y: abs(s_of(y)) - band  # noqa: E731 (every entry into the band: the last one counts)
    enter.direction = -1  # type: ignore[attr-defined]
    origin = lambda _t, y: abs(s_of(y)) + y[2] * y[2] * inv_a2 - HANDOFF * band  # noqa: E731
    origin.terminal = True  # type: ignore[attr-defined]
    y_start = [*y0, 0.0]
    sol = solve_ivp(rhs, (0.0, horizon), y_start, method="LSODA", rtol=1e-9, atol=1e-12, events=(enter, origin),
                    dense_output=True)
    entries = sol.t_events[0]
    inside0 = abs(s_of(y_start)) <= band
    if not len(sol.t_events[1]):  # not at the origin within the horizon
        e, s = sol.sol(grid[grid <= sol.t[-1]])[:2]
        return {"t_sigma": settle_time(grid[:len(e)], s + lam * e, band, 0.0) if len(e) else math.inf,
                "t_e": math.inf, "t_slide": math.inf}
    t_h, e_h = float(sol.t_events[1][0]), float(sol.y_events[1][0][0])
    t_sigma = float(entries[-1]) if len(entries) else (0.0 if inside0 else math.inf)
    if abs(e_h) <= band:  # e settled during the transient: its last exit from the band
        inside = grid[grid <= t_h]
        e_path = sol.sol(inside)[0] if len(inside) else np.zeros(0)
        out = np.flatnonzero(np.abs(e_path) > band)
        t_e = float(inside[out[-1] + 1]) if out.size and out[-1] + 1 < len(inside) else (t_h if out.size else 0.0)
    else:
        t_e = t_h + math.log(abs(e_h) / band) / lam if lam > 0 else math.inf
    return {"t_sigma": t_sigma, "t_e": t_e, "t_slide": math.inf}


def _equivalent_accel(setup: Setup, t: float, noise: np.ndarray, e: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(v_eq without noise, the worst |v| the noise and stiction add) per joint, rad/s² (part 2), at the
    reference of time t displaced by the error ``e`` (q = q_d + e, q̇ = q̇_d, q̈ = q̈_d)."""
    qd, vd, ad = (r[0] for r in setup.reference(np.array([t])))
    q = qd if e is None else qd + np.where(np.isfinite(e), e, 0.0)
    act = setup.actuation  # its friction (saturation plays no part at rest)
    friction = np.array([act.friction(float(x), j) for j, x in enumerate(vd)])
    mismatch = setup.plant.inverse_dynamics(q, vd, ad) + friction - setup.nominal.inverse_dynamics(q, vd, ad)
    m_inv = np.linalg.inv(setup.nominal.mass_matrix(q))
    stiction = np.zeros(setup.scenario.dof)  # at rest Coulomb friction holds the arm wherever the law pushes less
    if act.has_friction:
        stiction = np.maximum(np.array(act.coulomb_pos), np.array(act.coulomb_neg))
    return m_inv @ mismatch, np.abs(m_inv) @ (noise + stiction)


def steady_offset(sc: Scenario, v_eq: np.ndarray) -> np.ndarray:
    """Per joint, the error e* with v(e*, 0) = v_eq (the law's own acceleration at rest), rad;
    ∞ where the law cannot supply v_eq. Bisection on the exact law, which decreases in e."""
    ctrl = make_controller(sc)
    n = sc.dof
    zeros = [0.0] * n
    f = lambda e: np.array(ctrl.law([float(x) for x in e], zeros, zeros, zeros, zeros)[0]) - v_eq  # noqa: E731
    lo, hi = np.full(n, -E_MAX), np.full(n, E_MAX)
    f_lo, f_hi = f(lo), f(hi)
    ok = (f_lo >= 0.0) & (f_hi <= 0.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        above = f(mid) > 0.0
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return np.where(ok, 0.5 * (lo + hi), np.inf)


@lru_cache(maxsize=256)
def predict(sc: Scenario) -> list[dict[str, float]]:
    """Per joint: ``t_sigma``, ``t_e`` (s, on the nominal plant; may lie beyond the run),
    ``t_slide`` (s, the sliding phase alone; NaN for computed torque), ``offset`` (rad, the steady
    error e* at the end of the run under the scenario's uncertainty, without noise) and ``bound``
    (rad, |e*| with the worst noise added; NaN for sampled control, which it does not cover). See
    the module docstring for the derivations."""
    horizon = max(4.0 * sc.duration, 10.0)
    setup = prepare(sc)
    noise = 3.0 * np.sqrt(np.array(sc.noise_power) / sc.noise_sample_time)  # 3 standard deviations per joint, N·m
    offset = None
    for _ in range(4):  # fixed point: the mismatch at q_d + e* (gravity moves with the offset)
        v_eq, v_noise = _equivalent_accel(setup, sc.duration, noise, offset)
        offset = steady_offset(sc, v_eq)
    worst = np.maximum(np.abs(steady_offset(sc, np.abs(v_eq) + v_noise)), np.abs(steady_offset(sc, -np.abs(v_eq) - v_noise)))
    if sc.controller == "sta":  # the integrator supplies v_eq at e = 0; no static bound (module docstring)
        offset = np.where(np.array(sc.sta_beta) > 0.0, 0.0, offset)
        worst = np.full(sc.dof, math.nan)
    out = []
    for j in range(sc.dof):
        row = _settling(sc, j, horizon, setup.reference)
        row.update(offset=float(offset[j]), bound=float(worst[j]) if sc.control == "continuous" else math.nan)
        out.append(row)
    return out
