"""Closed-loop simulation: fixed-step RK4 on the plant, the controller on the nominal model.

State x = (q, q̇); q̈ = ABA_plant(q, q̇, τ + w) (eq. 7 with the true parameters), where
τ = RNEA_nominal(q, q̇, a_cmd) is the inverse-dynamics torque of the controller (eq. 11/13) and
w the band-limited noise (held over each step). ``control = "continuous"`` evaluates the
controller at every RK4 stage (the paper's Simulink setting); a rate f in Hz evaluates it at
t = m/f only and holds τ in between (zero-order hold, what a real robot runs), through all four
RK4 stages even when f = 1/dt. The last record, at t = T, carries the controller's σ there and
τ_cmd = a fresh sample (continuous, or sampled with T on the sampling grid) or the held τ.

The steps themselves run in the generated loop of :mod:`app.core.kernel` (Python floats,
unrolled per joint; see ``bench/bench_sim.py``); this module cuts the run into chunks of
``CHUNK`` steps, checks divergence and ``cancel`` and reports progress between them.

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
from .kernel import make_loop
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
    controller = make_controller(sc)
    n, h = sc.dof, sc.dt
    steps = int(round(sc.duration / h))
    noise = band_limited_noise(sc.noise_power, sc.noise_sample_time, sc.duration, n, sc.seed).tolist()  # rows
    steps_per_noise = sc.noise_sample_time / h
    hold = sc.hold_steps
    rec = _Recorder(sc, traj)

    sampled = sc.control != "continuous"
    run = make_loop(controller.inline(), n, sampled, nominal, plant, h)
    x = tuple(sc.q0) + tuple(sc.v0)
    tau: tuple = (0.0,) * n  # the held τ_cmd (sampled mode); the first step computes it
    status, message = "ok", ""
    k = 0
    try:
        while k < steps:
            stop = min(steps, k + CHUNK)
            t0 = np.arange(k, stop + 1) * h
            ref = tuple(r.tolist() for r in traj(t0))
            mid = tuple(r.tolist() for r in traj(t0[:-1] + 0.5 * h))
            x, tau = run(k, stop - k, x, ref, mid, noise, steps_per_noise, hold, tau, rec.q, rec.v, rec.sigma, rec.tau, rec.w)
            k = stop
            why = _bad_state(x[:n], x[n:])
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
        q, v = x[:n], x[n:]
        qd, vd, ad = (r[0].tolist() for r in traj(np.array([steps * h])))
        a_cmd, sigma = controller.law(q, v, qd, vd, ad)
        if not sampled or steps % hold == 0:
            tau = tuple(pin.rnea(nominal.model, nominal.data, np.array(q), np.array(v), np.array(a_cmd)).tolist())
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
