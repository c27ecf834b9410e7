"""Closed-loop simulation: fixed-step RK4 on the plant, the controller on the nominal model.

State x = (q, q̇); q̈ = ABA_plant(q, q̇, τ + w) (eq. 7 with the true parameters), where
τ = RNEA_nominal(q, q̇, a_cmd) is the inverse-dynamics torque of the controller (eq. 11/13) and
w the band-limited noise (held over each step). ``control = "continuous"`` evaluates the
controller at every RK4 stage (the paper's Simulink setting); a rate f in Hz evaluates it at
t = m/f only and holds τ in between (zero-order hold, what a real robot runs).

The loop works on Python floats for the 2-3 joints (NumPy's per-call overhead on tiny arrays
would dominate) and hands NumPy arrays to Pinocchio only; see ``bench/bench_sim.py``.

A run stops early, cleanly, when the state leaves |q| ≤ 1e3 rad, |q̇| ≤ 1e4 rad/s or becomes
non-finite ("diverged"), when ``cancel()`` returns True ("cancelled") or when Pinocchio raises
("error"). The records then end at the last good sample.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from .controllers import ComputedTorquePD, ContinuousTSM, Controller, ConventionalSMC, DiscontinuousTSM
from .dynamics import ArmDynamics, load_arm
from .metrics import joint_metrics, theory
from .noise import band_limited_noise
from .scenario import Scenario
from .trajectory import ExpTrajectory

Q_LIMIT = 1e3  # rad
V_LIMIT = 1e4  # rad/s
CHUNK = 250  # steps between checks of divergence, cancel and progress


@dataclass
class Result:
    """Recorded run, sampled at every integrator step t_k = k·dt (arrays are (K, dof)).

    ``tau_cmd`` is the controller's torque, ``tau`` the applied one (τ_cmd + noise).
    ``status``: ``ok``, ``diverged``, ``cancelled``, ``error`` or ``running`` (a partial
    snapshot). ``metrics`` holds one dict per joint (see :mod:`app.core.metrics`).
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    e: np.ndarray
    ed: np.ndarray
    sigma: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    status: str = "ok"
    message: str = ""
    elapsed: float = 0.0  # wall-clock seconds
    metrics: list[dict] = field(default_factory=list)
    theory: list[dict] | None = None

    @property
    def t_end(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def make_controller(sc: Scenario) -> Controller:
    """The controller object of ``sc.controller`` with the scenario's gains."""
    if sc.controller == "tsm":
        return ContinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.rho)  # type: ignore[arg-type]
    if sc.controller == "tsm_discontinuous":
        return DiscontinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.switching, sc.boundary)  # type: ignore[arg-type]
    if sc.controller == "smc":
        return ConventionalSMC(sc.lam, sc.k1, sc.k2, sc.switching, sc.boundary)  # type: ignore[arg-type]
    return ComputedTorquePD(sc.kp, sc.kd)  # type: ignore[arg-type]


class _Recorder:
    """Per-step records kept as Python objects; turned into arrays on demand."""

    def __init__(self, sc: Scenario, traj: ExpTrajectory):
        self.sc, self.traj = sc, traj
        self.q: list = []
        self.v: list = []
        self.sigma: list = []
        self.tau: list = []
        self.w: list = []

    def __len__(self) -> int:
        return len(self.q)

    def truncate(self, k: int) -> None:
        for rows in (self.q, self.v, self.sigma, self.tau, self.w):
            del rows[k:]

    def result(self, status: str, message: str, elapsed: float, final: bool) -> Result:
        sc, n = self.sc, self.sc.dof
        k = len(self.q)
        t = np.arange(k) * sc.dt
        arr = lambda rows: np.array(rows, dtype=float).reshape(k, n)  # noqa: E731
        q, v, sigma, tau_cmd = arr(self.q), arr(self.v), arr(self.sigma), arr(self.tau)
        tau = tau_cmd + arr(self.w)
        qd, vd, _ = self.traj(t)
        res = Result(sc, t, q, v, qd, vd, q - qd, v - vd, sigma, tau_cmd, tau, status, message, elapsed)
        if final and k > 0:
            res.metrics = joint_metrics(t, res.e, sigma, tau_cmd, sc.band)
            res.theory = theory(sc, t, res.e, sigma, res.metrics)
        return res


def _bad_state(q: list[float], v: list[float]) -> str:
    """Why (q, q̇) counts as diverged, or '' if it does not."""
    for x in q:
        if not abs(x) <= Q_LIMIT:
            return f"|q| left {Q_LIMIT:g} rad" if math.isfinite(x) else "q became non-finite"
    for x in v:
        if not abs(x) <= V_LIMIT:
            return f"|q̇| left {V_LIMIT:g} rad/s" if math.isfinite(x) else "q̇ became non-finite"
    return ""


def simulate(
    sc: Scenario,
    progress: Callable[[float, Callable[[], Result]], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Result:
    """Run scenario ``sc``; returns a :class:`Result` with metrics.

    ``progress(fraction, snapshot)`` is called every few hundred steps; ``snapshot()`` builds
    the partial result so far (only when the caller wants it). ``cancel()`` is polled as
    often; when it returns True the run stops with status ``cancelled``.
    """
    start = time.perf_counter()
    arm = load_arm(sc.robot)
    nominal = arm.nominal
    plant = arm.plant(sc.uncertainty, sc.uncertainty_mix) if sc.plant == "true" else ArmDynamics(nominal.model.copy())
    traj = ExpTrajectory.from_spec(arm.spec)
    law = make_controller(sc).law
    n, h = sc.dof, sc.dt
    steps = int(round(sc.duration / h))
    noise = list(band_limited_noise(sc.noise_power, sc.noise_sample_time, sc.duration, n, sc.seed))  # rows
    steps_per_noise = sc.noise_sample_time / h
    hold = sc.hold_steps
    rec = _Recorder(sc, traj)

    nm, ndata, pm, pdata = nominal.model, nominal.data, plant.model, plant.data
    hook = plant.state_hook
    rnea, aba, arr = pin.rnea, pin.aba, np.array

    def accel(q: list[float], v: list[float], tau_app: np.ndarray) -> list[float]:
        if hook is not None:
            hook(q)
        return aba(pm, pdata, arr(q), arr(v), tau_app).tolist()

    def closed_loop(q, v, qd, vd, ad, w, law=law, rnea=rnea, aba=aba, arr=arr, hook=hook):
        """One continuous-mode evaluation: (q̈, σ, τ_cmd)."""
        a_cmd, sigma = law(q, v, qd, vd, ad)
        qa, va = arr(q), arr(v)
        tau = rnea(nm, ndata, qa, va, arr(a_cmd))
        if hook is not None:
            hook(q)
        return aba(pm, pdata, qa, va, tau + w).tolist(), sigma, tau

    def stage(q, v, qd, vd, ad, w, law=law, rnea=rnea, aba=aba, arr=arr, hook=hook):
        """RK4 stages 2-4 of the continuous mode: q̈ only (same law as ``closed_loop``)."""
        qa, va = arr(q), arr(v)
        tau = rnea(nm, ndata, qa, va, arr(law(q, v, qd, vd, ad)[0]))
        if hook is not None:
            hook(q)
        return aba(pm, pdata, qa, va, tau + w).tolist()

    q, v = list(sc.q0), list(sc.v0)
    h2, h6 = 0.5 * h, h / 6.0
    status, message = "ok", ""
    tau_hold = None
    k = 0
    try:
        while k < steps:
            stop = min(steps, k + CHUNK)
            t0 = np.arange(k, stop + 1) * h
            qd0, vd0, ad0 = (x.tolist() for x in traj(t0))
            qdm, vdm, adm = (x.tolist() for x in traj(t0[:-1] + h2))
            for i in range(stop - k):
                w = noise[int((k + i) / steps_per_noise + 1e-9)]
                if hold == 1:  # controller inside every RK4 stage
                    a1, sigma, tau = closed_loop(q, v, qd0[i], vd0[i], ad0[i], w)
                    q2 = [x + h2 * y for x, y in zip(q, v)]
                    v2 = [x + h2 * y for x, y in zip(v, a1)]
                    a2 = stage(q2, v2, qdm[i], vdm[i], adm[i], w)
                    q3 = [x + h2 * y for x, y in zip(q, v2)]
                    v3 = [x + h2 * y for x, y in zip(v, a2)]
                    a3 = stage(q3, v3, qdm[i], vdm[i], adm[i], w)
                    q4 = [x + h * y for x, y in zip(q, v3)]
                    v4 = [x + h * y for x, y in zip(v, a3)]
                    a4 = stage(q4, v4, qd0[i + 1], vd0[i + 1], ad0[i + 1], w)
                else:  # sampled controller, zero-order hold
                    a_cmd, sigma = law(q, v, qd0[i], vd0[i], ad0[i])
                    if (k + i) % hold == 0 or tau_hold is None:
                        tau_hold = rnea(nm, ndata, arr(q), arr(v), arr(a_cmd))
                    tau = tau_hold
                    tau_app = tau + w
                    a1 = accel(q, v, tau_app)
                    q2 = [x + h2 * y for x, y in zip(q, v)]
                    v2 = [x + h2 * y for x, y in zip(v, a1)]
                    a2 = accel(q2, v2, tau_app)
                    q3 = [x + h2 * y for x, y in zip(q, v2)]
                    v3 = [x + h2 * y for x, y in zip(v, a2)]
                    a3 = accel(q3, v3, tau_app)
                    q4 = [x + h * y for x, y in zip(q, v3)]
                    v4 = [x + h * y for x, y in zip(v, a3)]
                    a4 = accel(q4, v4, tau_app)
                rec.q.append(q)
                rec.v.append(v)
                rec.sigma.append(sigma)
                rec.tau.append(tau)
                rec.w.append(w)
                q = [x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(q, v, v2, v3, v4)]
                v = [x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(v, a1, a2, a3, a4)]
            k = stop
            why = _bad_state(q, v)
            if why:
                status, message = "diverged", why
                break
            if cancel is not None and cancel():
                status, message = "cancelled", f"cancelled at t = {k * h:.3f} s"
                break
            if progress is not None and k < steps:
                progress(k / steps, lambda: rec.result("running", "", time.perf_counter() - start, False))
    except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
        status, message = "diverged", f"arithmetic overflow ({exc})"
    except (RuntimeError, ValueError) as exc:  # Pinocchio raises these on bad input
        status, message = "error", f"{type(exc).__name__}: {exc}"

    if status == "ok":  # the final sample t = T, with the controller's values there
        qd, vd, ad = (x[0].tolist() for x in traj(np.array([steps * h])))
        a_cmd, sigma = law(q, v, qd, vd, ad)
        tau = rnea(nm, ndata, arr(q), arr(v), arr(a_cmd)) if hold == 1 else tau_hold
        rec.q.append(q)
        rec.v.append(v)
        rec.sigma.append(sigma)
        rec.tau.append(tau)
        rec.w.append(noise[int(steps / steps_per_noise + 1e-9)])
    else:
        _trim_bad(rec)
        if status == "diverged":
            message = f"diverged at t = {len(rec) * h:.3f} s: {message}"
    return rec.result(status, message, time.perf_counter() - start, final=True)


def _trim_bad(rec: _Recorder) -> None:
    """Drop the records from the first diverged or non-finite sample on."""
    for k in range(len(rec)):
        if _bad_state(rec.q[k], rec.v[k]) or not (
            all(map(math.isfinite, rec.sigma[k])) and np.all(np.isfinite(rec.tau[k]))
        ):
            rec.truncate(k)
            return
