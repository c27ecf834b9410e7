"""The accurate integrator: the continuous-time solution of a scenario, to a stated tolerance.

Why: with the controller inside every stage of a fixed-step RK4 (``control = "continuous"``),
the loop near σ = 0 is a stiff discrete map — sig(σ)^ρ and sig(ė)^(2−γ) have an infinite slope
at 0 — and the torque oscillates from step to step. Tracking errors stay accurate, but the
torque's total variation and 2-norm then measure the integrator, not the controller (PUMA 560,
printed β, paper case: TV 1537 N·m with RK4 at dt = 1 ms, 1501 at 0.25 ms, ≈ 175 for the
continuous-time solution).

Method (:func:`simulate_accurate`):

* **Continuous control**: scipy's Radau (implicit Runge–Kutta of order 5, L-stable,
  error-controlled, rtol = ``rtol``, atol = 10⁻³·rtol rad and rad/s) on
  ẋ = (q̇, ABA_plant(q, q̇, τ_net(q, q̇, t))), the same right-hand side as :mod:`app.core.sim.simulate`
  (nominal RNEA of the law, actuators, noise). The law's powers with p < 1 are *regularised*,
  sig(x)^p → x·(x² + ε²)^((p−1)/2) with ε = ``eps`` (:func:`~app.core.control.laws.soft_sig`; sign →
  its p = 0 case): at the exact powers the Newton iterations of an implicit method stall where
  the slope is infinite. Measured (tests/test_accurate.py, bench/bench_accurate.py): with
  ε = 1e-6 and rtol = 1e-7 every paper case's TV moves by < 0.5 % when rtol or ε is divided by
  10, including sign switching, so what is reported is the ε → 0 solution to that accuracy.
  (Tried and rejected: BDF, fast but its TV depends on ε by 2–5 % in the inverse convention unless
  ε is so small that rtol must be 1e-8 or less; LSODA, 4 % off on the noise-free PUMA; DOP853
  on the exact law, stiff: it did not finish the noisy PUMA case in 15 min.)
* **Sampled control**: τ is held between samples, so the plant's ODE is smooth there; DOP853
  (explicit, order 8, rtol = ``rtol``) integrates from sample to sample with the exact law.
* The noise is held over [k·Ts, (k+1)·Ts): every Ts (and every sample) is a segment boundary, and
  segments are at most ``SEGMENT`` long, for progress and ``cancel``.

The result is recorded on the fixed-step grid t_k = k·dt (dense output), with τ evaluated by the
same law at the recorded state, so :mod:`app.core.sim.metrics` applies unchanged: TV is then the
sampled total variation of the continuous-time torque. Cost (bench/bench_accurate.py): about
2–5 s for the paper cases, against 0.15 s for RK4.
"""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from ..control.laws import soft_sig
from ..model.noise import step_sample
from ..scenario.definition import Scenario
from .result import FIELDS, Result, build_result
from .setup import Setup, prepare
from .simulate import checkpoint

RTOL = 1e-7
EPS = 1e-6  # rad (σ) and rad/s (ė): the regularisation of the powers p < 1
STIFF = "Radau"  # scipy's implicit Runge-Kutta (order 5, L-stable) for continuous control
SEGMENT = 0.25  # s, the longest piece integrated between checks of cancel and progress


class _Closed:
    """The closed loop of one run as functions of (t, q, q̇): τ_cmd, τ_net and the state derivative."""

    def __init__(self, setup: Setup):
        self.s = setup
        self.n = setup.scenario.dof
        self.nm, self.nd = setup.nominal.model, setup.nominal.data
        self.pm, self.pd, self.hook = setup.plant.model, setup.plant.data, setup.plant.state_hook

    def law(self, t: float, q: np.ndarray, v: np.ndarray, qm: np.ndarray | None = None,
            vm: np.ndarray | None = None) -> tuple[list[float], list[float]]:
        """(τ_act, σ): the law's torque after saturation at (t, q, q̇), and σ of that state; the
        controller sees (qm, vm) if given (measured state, sampled mode)."""
        qd, vd, ad = self.s.reference.at(t)
        qc, vc = (q, v) if qm is None else (qm, vm)
        a, sigma = self.s.controller.law(qc.tolist(), vc.tolist(), qd, vd, ad)
        raw = pin.rnea(self.nm, self.nd, qc, vc, np.array(a))
        act = self.s.actuation
        if qm is not None:
            sigma = self.s.controller.law(q.tolist(), v.tolist(), qd, vd, ad)[1]
        return [act.saturated(float(x), j) for j, x in enumerate(raw)], sigma

    def accel(self, q: np.ndarray, v: np.ndarray, tau: list[float], w: np.ndarray) -> np.ndarray:
        """q̈ of the plant for the actuators' torque ``tau`` and the noise ``w``."""
        _, net = self.s.actuation.applied(tau, w.tolist(), v.tolist())
        if self.hook is not None:
            self.hook(q)
        return pin.aba(self.pm, self.pd, q, v, np.array(net))


def _breakpoints(sc: Scenario, steps: int, sample_steps: int | None) -> list[int]:
    """Step indices where a segment ends: noise changes, controller samples, at most SEGMENT apart."""
    per_noise = int(round(sc.noise_sample_time / sc.dt))
    longest = max(1, int(round(SEGMENT / sc.dt)))
    marks = set(range(per_noise, steps, per_noise)) | set(range(longest, steps, longest)) | {steps}
    if sample_steps is not None:
        marks |= set(range(sample_steps, steps, sample_steps))
    return sorted(marks)


def simulate_accurate(
    sc: Scenario,
    rtol: float = RTOL,
    eps: float = EPS,
    progress: Callable[[float, Callable[[], Result] | None], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    stiff: str = STIFF,
) -> Result:
    """The continuous-time solution of ``sc`` (see the module docstring), as a :class:`Result`
    with ``method = "accurate"`` on the grid t_k = k·dt, metrics included."""
    if not (0.0 < rtol < 1e-2) or not (0.0 < eps < 1e-2):
        raise ValueError(f"rtol, eps: must be in (0, 0.01), got {rtol!r}, {eps!r}")
    start = time.perf_counter()
    sampled = sc.control != "continuous"
    setup = prepare(sc) if sampled else prepare(sc, soft_sig(eps))
    loop = _Closed(setup)
    n, h, steps = sc.dof, sc.dt, setup.steps
    grid = np.arange(steps + 1) * h
    rec = {name: np.empty((steps + 1, n)) for name in FIELDS}
    per_noise = int(round(sc.noise_sample_time / h))
    hold = sc.hold_steps if sampled else None
    x = np.array(tuple(sc.q0) + tuple(sc.v0), dtype=float)
    est = np.array(tuple(sc.q0) + tuple(sc.v0), dtype=float)  # velocity filter state (z, v̂), as the kernel
    status, message, k = "ok", "", 0
    held: list[float] = [0.0] * n
    atol = np.full(2 * n, 1e-3 * rtol)
    try:
        for stop in _breakpoints(sc, steps, hold):
            w = setup.noise[k // per_noise]
            if sampled and k % hold == 0:  # type: ignore[operator]
                held = _sample(loop, setup, grid[k], x, est, k // hold)  # type: ignore[operator]
            if sampled:
                tau_seg = held
                fun = lambda t, y, tau=tau_seg, w=w: np.concatenate([y[n:], loop.accel(y[:n], y[n:], tau, w)])  # noqa: E731
                method = "DOP853"
            else:
                def fun(t: float, y: np.ndarray, w: np.ndarray = w) -> np.ndarray:
                    q, v = y[:n], y[n:]
                    tau, _ = loop.law(t, q, v)
                    return np.concatenate([v, loop.accel(q, v, tau, w)])
                method = stiff
            sol = solve_ivp(fun, (grid[k], grid[stop]), x, method=method, rtol=rtol, atol=atol, t_eval=grid[k:stop + 1])
            if not sol.success:
                status, message = "error", f"the accurate integrator failed at t = {sol.t[-1]:.4f} s: {sol.message}"
                break
            _record(loop, setup, rec, sol.y.T, k, stop, grid, w, held if sampled else None)
            x = sol.y[:, -1]
            k = stop
            stopped = checkpoint(x, n, k, h, steps, cancel, progress, None)
            if stopped:
                status, message = stopped
                if status == "diverged":
                    message = f"diverged at t = {k * h:.3f} s: {message}"
                break
    except (OverflowError, ZeroDivisionError, FloatingPointError, RuntimeError, ValueError) as exc:
        status, message = "error", f"{type(exc).__name__}: {exc}"
    if sampled and status == "ok" and steps % hold == 0:  # type: ignore[operator]
        rec["tau"][steps] = _sample(loop, setup, grid[steps], x, est, steps // hold)  # type: ignore[operator]
    count = steps + 1 if status == "ok" else k
    arrays = {name: rec[name][:count] for name in FIELDS}
    return build_result(sc, setup.reference, arrays, status, message, time.perf_counter() - start, True, setup.limits, "accurate")


def _sample(loop: _Closed, setup: Setup, t: float, x: np.ndarray, est: np.ndarray, index: int) -> list[float]:
    """The torque a sampled controller computes at ``t`` from the state ``x`` (measured, and the
    velocity filter ``est`` updated in place, as the generated loop does)."""
    n = setup.scenario.dof
    q, v = x[:n], x[n:]
    if setup.measurement is None:
        return loop.law(t, q, v)[0]
    qm = q + setup.measurement[index]
    if setup.measured == "filtered":
        alpha, gain = setup.filter_gains
        est[n:] = alpha * est[n:] + gain * (qm - est[:n])
        est[:n] = qm
        vm = est[n:].copy()
    else:
        vm = v
    return loop.law(t, q, v, qm, vm)[0]


def _record(loop: _Closed, setup: Setup, rec: dict[str, np.ndarray], states: np.ndarray, k: int, stop: int,
            grid: np.ndarray, w: np.ndarray, held: list[float] | None) -> None:
    """Rows k … stop − 1 of the record from the solution's states on the grid (row ``stop`` is the
    next segment's first; the last segment writes row ``steps`` too)."""
    n = setup.scenario.dof
    last = stop + 1 if stop == len(grid) - 1 else stop
    for i, kk in enumerate(range(k, last)):
        q, v = states[i, :n], states[i, n:]
        if held is None:
            tau, sigma = loop.law(grid[kk], q, v)
        else:
            qd, vd, ad = setup.reference.at(grid[kk])
            tau, sigma = held, setup.controller.law(q.tolist(), v.tolist(), qd, vd, ad)[1]
        rec["q"][kk], rec["v"][kk], rec["sigma"][kk], rec["tau"][kk], rec["w"][kk] = q, v, sigma, tau, w
    if last == len(grid):  # the final row's noise: the sample held at T (as the fixed-step record)
        rec["w"][last - 1] = setup.noise[step_sample(len(grid) - 1, round(setup.scenario.noise_sample_time / setup.scenario.dt))]


def accuracy_cost(sc: Scenario) -> dict[str, Any]:
    """Wall time of :func:`simulate_accurate` and of the fixed-step run of ``sc`` (bench helper)."""
    from .simulate import simulate

    t0 = time.perf_counter()
    fixed = simulate(sc)
    t1 = time.perf_counter()
    acc = simulate_accurate(sc)
    t2 = time.perf_counter()
    return {"rk4": t1 - t0, "accurate": t2 - t1, "status": (fixed.status, acc.status)}
