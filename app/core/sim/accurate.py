"""The accurate integrator: the continuous-time solution of a scenario, to a stated tolerance.

Why: with the controller inside every stage of a fixed-step RK4 (``control = "continuous"``),
the loop near σ = 0 is a stiff discrete map — sig(σ)^ρ and sig(ė)^(2−γ) have an infinite slope
at 0 — and the torque oscillates from step to step. Tracking errors stay accurate, but the
torque's total variation and 2-norm then measure the integrator, not the controller (PUMA 560,
printed β, paper case: TV 1537 N·m with RK4 at dt = 1 ms, 1501 at 0.25 ms, ≈ 175 for the
continuous-time solution).

Method (:func:`simulate_accurate`), two implementations of one problem:

* **compiled** (the default where the compiled kernel is built, :mod:`app.core.sim.kernel`):
  Hairer & Wanner's RODAS4 in C++ (closed_loop.cpp), a Rosenbrock method of order 4(3),
  L-stable and stiffly accurate, with error control (rtol = ``rtol``, default ``RTOL_COMPILED`` =
  1e-8, atol = 10⁻³·rtol), the law's part of the Jacobian exact and the plant's by forward
  differences, on the same right-hand side with the same regularised powers
  (continuous control) or the held torque (sampled control); its steps end on every grid point
  t_k = k·dt (no interpolation), several where the error asks for it. Linearly implicit: one LU
  per step and no Newton iteration to stall, so one method serves both modes. Checked against
  scipy's Radau and DOP853 at tight tolerances (tests/test_compiled.py); ≈ 10× faster than them.
  Why a tighter default than scipy's: at rtol = 1e-7 one paper case (PUMA, printed β, no
  uncertainty nor noise) came out with joint 1's TV 2.7 % above its converged value (an accepted
  step across a switching of sig(ė)^(2−γ)); at 1e-8 all eight paper cases agree with rtol = 1e-9
  to < 0.01 % in TV, for about 1.3× the cost of 1e-7.
* **scipy** (the fallback, and the oracle): as follows.
* **Continuous control**: scipy's Radau (implicit Runge–Kutta of order 5, L-stable,
  error-controlled, rtol = ``rtol``, default ``RTOL`` = 1e-7, atol = 10⁻³·rtol rad and rad/s) on
  ẋ = (q̇, ABA_plant(q, q̇, τ_net(q, q̇, t))), the same right-hand side as :mod:`app.core.sim.simulate`
  (nominal RNEA of the law, actuators, noise). The law's powers with p < 1 are *regularised*,
  sig(x)^p → x·(x² + ε²)^((p−1)/2) with ε = ``eps`` (:func:`~app.core.control.laws.soft_sig`; sign →
  its p = 0 case): at the exact powers the Newton iterations of an implicit method stall where
  the slope is infinite. Measured (tests/test_accurate.py, bench/bench_accurate.py): with
  ε = 1e-6 and rtol = 1e-7 every paper case's TV moves by < 0.5 % when rtol or ε is divided by
  10, so what is reported is the ε → 0 solution to that accuracy. Sign switching (the
  discontinuous TSM, the sign regularised at ε) converges like ε itself: ε/10 lowers its TV by
  0.5 % (inverse-β paper case, both implementations; rtol/10 changes it by < 0.01 %), so its TV
  is the ε → 0 value to about 0.5 %.
  (Tried and rejected: BDF, fast but its TV depends on ε by 2–5 % in the inverse convention unless
  ε is so small that rtol must be 1e-8 or less; LSODA, 4 % off on the noise-free PUMA; DOP853
  on the exact law, stiff: it did not finish the noisy PUMA case in 15 min.)
* **Sampled control**: τ is held between samples, so the plant's ODE is smooth there; DOP853
  (explicit, order 8, rtol = ``rtol``) integrates from sample to sample with the exact law.
* The noise is held over [k·Ts, (k+1)·Ts): every Ts (and every sample) is a segment boundary, and
  segments are at most ``SEGMENT`` long, for progress and ``cancel``.
* **A stateful law** (the super-twisting algorithm, :class:`~app.core.control.laws.SuperTwisting`):
  in continuous control its integrator z joins the state, x = (q, q̇, z) with ż = −β·sign(s), and
  the sign is regularised at ε as the discontinuous TSM's (sign → soft_sig(s, 0), sig(s)^½ →
  soft_sig(s, ½)); RODAS4's Jacobian has z's rows and columns exact too (closed_loop.cpp). In
  sampled control z is updated at each sample as the fixed-step kernels do (z ← z + T_s·ż) and
  held in between. tests/test_sta.py checks the two implementations against each other, the fixed
  step, and ε/10.

The result is recorded on the fixed-step grid t_k = k·dt (dense output), with τ evaluated by the
same law at the recorded state, so :mod:`app.core.sim.metrics` applies unchanged: TV is then the
sampled total variation of the continuous-time torque. Cost (bench/bench_accurate.py): with
scipy about 2–5 s for the paper cases, against 0.15 s for RK4 in Python; compiled, see docs/speed.md.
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
from .kernel import choice, compiled_available, loop_for
from .result import FIELDS, Result, build_result
from .setup import Setup, prepare
from .simulate import Q_LIMIT, V_LIMIT, _bad_state, checkpoint

RTOL = 1e-7  # scipy's default relative tolerance (Radau, DOP853)
RTOL_COMPILED = 1e-8  # RODAS4's default: converged TV on every paper case (module docstring)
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
        controller sees (qm, vm) if given (measured state, sampled mode). A stateful law at z = 0."""
        return self.law_z(t, q, v, None, qm, vm)[:2]

    def law_z(self, t: float, q: np.ndarray, v: np.ndarray, z: np.ndarray | None = None, qm: np.ndarray | None = None,
              vm: np.ndarray | None = None) -> tuple[list[float], list[float], list[float]]:
        """(τ_act, σ, ż) of :meth:`law` with a stateful law's integrator z (ż: its rate; zeros for
        the stateless laws)."""
        qd, vd, ad = self.s.reference.at(t)
        qc, vc = (q, v) if qm is None else (qm, vm)
        ctrl = self.s.controller
        if ctrl.stateful:
            a, sigma, rate = ctrl.law_z(qc.tolist(), vc.tolist(), qd, vd, ad, [0.0] * self.n if z is None else z.tolist())  # type: ignore[attr-defined]
        else:
            (a, sigma), rate = ctrl.law(qc.tolist(), vc.tolist(), qd, vd, ad), [0.0] * self.n
        raw = pin.rnea(self.nm, self.nd, qc, vc, np.array(a))
        act = self.s.actuation
        if qm is not None:
            sigma = ctrl.law(q.tolist(), v.tolist(), qd, vd, ad)[1]
        return [act.saturated(float(x), j) for j, x in enumerate(raw)], sigma, rate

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


def resolved(method: str = "auto") -> tuple[str, float]:
    """(implementation, its default rtol) for ``method`` = auto | compiled | scipy: auto is the
    compiled RODAS4 where the compiled kernel is built (and not forced off), else scipy."""
    if method not in ("auto", "compiled", "scipy"):
        raise ValueError(f"method: must be auto, compiled or scipy, got {method!r}")
    if method == "auto":
        method = "compiled" if choice() != "python" and compiled_available() else "scipy"
    return method, RTOL_COMPILED if method == "compiled" else RTOL


def simulate_accurate(
    sc: Scenario,
    rtol: float | None = None,
    eps: float = EPS,
    progress: Callable[[float, Callable[[], Result] | None], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    stiff: str = STIFF,
    method: str = "auto",
) -> Result:
    """The continuous-time solution of ``sc`` (see the module docstring), as a :class:`Result`
    with ``method = "accurate"`` on the grid t_k = k·dt, metrics included. ``method``: ``auto``
    (compiled RODAS4 where the compiled kernel is built, else scipy), ``compiled`` or ``scipy``
    (``stiff`` is then scipy's method for continuous control). ``rtol``: the relative tolerance,
    by default ``RTOL_COMPILED`` for RODAS4 and ``RTOL`` for scipy."""
    method, default = resolved(method)
    rtol = default if rtol is None else rtol
    if not (0.0 < rtol < 1e-2) or not (0.0 < eps < 1e-2):
        raise ValueError(f"rtol, eps: must be in (0, 0.01), got {rtol!r}, {eps!r}")
    start = time.perf_counter()
    sampled = sc.control != "continuous"
    setup = prepare(sc) if sampled else prepare(sc, soft_sig(eps))
    if method == "compiled":
        return _accurate_compiled(setup, rtol, progress, cancel, start)
    return _accurate_scipy(setup, rtol, progress, cancel, stiff, start)


def _accurate_compiled(setup: Setup, rtol: float, progress: Callable | None, cancel: Callable[[], bool] | None,
                       start: float) -> Result:
    """RODAS4 in C++ segment by segment (noise rows and samples held), the rest as :func:`_accurate_scipy`."""
    from .kernel.compiled import Rodas4, StepFailed

    sc = setup.scenario
    sampled = sc.control != "continuous"
    n, h, steps = sc.dof, sc.dt, setup.steps
    loop = loop_for(setup, kernel="compiled")
    solver = Rodas4(loop, rtol, 1e-3 * rtol, h, Q_LIMIT, V_LIMIT)
    grid = np.arange(steps + 1) * h
    rec = {name: np.empty((steps + 1, n)) for name in FIELDS}
    per_noise = int(round(sc.noise_sample_time / h))
    hold = sc.hold_steps if sampled else None
    x = np.zeros(solver.size)  # (q, q̇), or (q, q̇, z) for a stateful law in continuous control
    x[:2 * n] = tuple(sc.q0) + tuple(sc.v0)
    est = x[:2 * n].copy()  # velocity filter state (z, v̂), as the kernel's
    z = np.zeros(n) if setup.controller.stateful and sampled else None  # sampled: z moves at the samples
    status, message, k = "ok", "", 0
    held: np.ndarray | None = None
    try:
        for stop in _breakpoints(sc, steps, hold):
            w = setup.noise[k // per_noise]
            if sampled and k % hold == 0:  # type: ignore[operator]
                held = _sample(loop.law_z, setup, grid[k], x, est, k // hold, z)  # type: ignore[operator]
            rows = {name: rec[name][k:] for name in ("q", "v", "sigma", "tau")}
            try:
                done = solver.segment(k, stop, h, x, w, held, stop == steps, rows)
            except StepFailed as exc:
                rec["w"][k:k + exc.rows] = w
                k += exc.rows
                diverged = exc.code == 4 or bool(_bad_state(x[:n], x[n:2 * n]))
                status, message = ("diverged", f"diverged at t = {k * h:.3f} s: {exc}") if diverged else (
                    "error", f"the accurate integrator failed: {exc}")
                break
            rec["w"][k:k + done] = w
            k = stop
            stopped = _between_segments(x[:2 * n], n, k, h, steps, cancel, progress)
            if stopped:
                status, message = stopped
                break
    except (OverflowError, ZeroDivisionError, FloatingPointError, RuntimeError, ValueError) as exc:
        status, message = "error", f"{type(exc).__name__}: {exc}"
    return _finish(setup, rec, status, message, k, x, est, loop.law_z, start, z)


def _accurate_scipy(setup: Setup, rtol: float, progress: Callable | None, cancel: Callable[[], bool] | None, stiff: str,
                    start: float) -> Result:
    """scipy's Radau (continuous control) or DOP853 (sampled) on the Python right-hand side."""
    sc = setup.scenario
    sampled = sc.control != "continuous"
    loop = _Closed(setup)
    n, h, steps = sc.dof, sc.dt, setup.steps
    grid = np.arange(steps + 1) * h
    rec = {name: np.empty((steps + 1, n)) for name in FIELDS}
    per_noise = int(round(sc.noise_sample_time / h))
    hold = sc.hold_steps if sampled else None
    x = np.array(tuple(sc.q0) + tuple(sc.v0), dtype=float)
    est = np.array(tuple(sc.q0) + tuple(sc.v0), dtype=float)  # velocity filter state (z, v̂), as the kernel
    stateful = setup.controller.stateful
    z = np.zeros(n) if stateful else None  # a stateful law's integrator (the STA's z)
    status, message, k = "ok", "", 0
    held = np.zeros(n)
    try:
        for stop in _breakpoints(sc, steps, hold):
            w = setup.noise[k // per_noise]
            if sampled and k % hold == 0:  # type: ignore[operator]
                held = _sample(loop.law_z, setup, grid[k], x, est, k // hold, z)  # type: ignore[operator]
            if sampled:
                tau_seg = held
                fun = lambda t, y, tau=tau_seg, w=w: np.concatenate([y[n:], loop.accel(y[:n], y[n:], tau, w)])  # noqa: E731
                method, y0 = "DOP853", x
            elif stateful:  # x = (q, q̇, z), ż the law's rate
                def fun(t: float, y: np.ndarray, w: np.ndarray = w) -> np.ndarray:
                    q, v = y[:n], y[n:2 * n]
                    tau, _, rate = loop.law_z(t, q, v, y[2 * n:])
                    return np.concatenate([v, loop.accel(q, v, tau, w), rate])
                method, y0 = stiff, np.concatenate([x, z])  # type: ignore[list-item]
            else:
                def fun(t: float, y: np.ndarray, w: np.ndarray = w) -> np.ndarray:
                    q, v = y[:n], y[n:]
                    tau, _ = loop.law(t, q, v)
                    return np.concatenate([v, loop.accel(q, v, tau, w)])
                method, y0 = stiff, x
            sol = solve_ivp(fun, (grid[k], grid[stop]), y0, method=method, rtol=rtol, atol=np.full(len(y0), 1e-3 * rtol),
                            t_eval=grid[k:stop + 1])
            if not sol.success:
                status, message = "error", f"the accurate integrator failed at t = {sol.t[-1]:.4f} s: {sol.message}"
                break
            _record(loop, setup, rec, sol.y.T, k, stop, grid, w, held if sampled else None)
            x = sol.y[:2 * n, -1]
            if stateful and not sampled:
                z = sol.y[2 * n:, -1]
            k = stop
            stopped = _between_segments(x, n, k, h, steps, cancel, progress)
            if stopped:
                status, message = stopped
                break
    except (OverflowError, ZeroDivisionError, FloatingPointError, RuntimeError, ValueError) as exc:
        status, message = "error", f"{type(exc).__name__}: {exc}"
    return _finish(setup, rec, status, message, k, x, est, loop.law_z, start, z)


def _between_segments(x: np.ndarray, n: int, k: int, h: float, steps: int, cancel: Callable[[], bool] | None,
                      progress: Callable | None) -> tuple[str, str] | None:
    """:func:`~app.core.sim.simulate.checkpoint` at a segment's end, a divergence said with its time."""
    stopped = checkpoint(x, n, k, h, steps, cancel, progress, None)
    if stopped is not None and stopped[0] == "diverged":
        return "diverged", f"diverged at t = {k * h:.3f} s: {stopped[1]}"
    return stopped


def _finish(setup: Setup, rec: dict[str, np.ndarray], status: str, message: str, k: int, x: np.ndarray, est: np.ndarray,
            law: Callable, start: float, z: np.ndarray | None = None) -> Result:
    """The result from the records: a sampled run's fresh torque at T when T is a sample, the rows
    up to the last good one."""
    sc = setup.scenario
    steps = setup.steps
    if sc.control != "continuous" and status == "ok" and steps % sc.hold_steps == 0:
        rec["tau"][steps] = _sample(law, setup, steps * sc.dt, x, est, steps // sc.hold_steps, z)
    if status == "ok":  # the final row's noise: the sample held at T (as the fixed-step record)
        rec["w"][steps] = setup.noise[step_sample(steps, round(sc.noise_sample_time / sc.dt))]
    count = steps + 1 if status == "ok" else k
    arrays = {name: rec[name][:count] for name in FIELDS}
    return build_result(sc, setup.reference, arrays, status, message, time.perf_counter() - start, True, setup.limits,
                        "accurate", feedforward=setup.feedforward(count))


def _sample(law: Callable, setup: Setup, t: float, x: np.ndarray, est: np.ndarray, index: int,
            z: np.ndarray | None = None) -> np.ndarray:
    """The torque a sampled controller computes at ``t`` from the state ``x`` (measured, and the
    velocity filter ``est`` updated in place, as the fixed-step kernels do); ``law(t, q, q̇)`` gives
    (τ_act, σ) for the controller's view, or, with a stateful law's integrator ``z``, ``law(t, q,
    q̇, z)`` gives (τ_act, σ, ż) and z moves on by the sample period, z ← z + T_s·ż, in place."""
    n = setup.scenario.dof
    q, v = x[:n], x[n:2 * n]
    qm, vm = q, v
    if setup.measurement is not None:
        qm = q + setup.measurement[index]
        if setup.measured == "filtered":
            alpha, gain = setup.filter_gains
            est[n:] = alpha * est[n:] + gain * (qm - est[:n])
            est[:n] = qm
            vm = est[n:].copy()
    if z is None:
        return np.array(law(t, qm, vm)[0], dtype=float)
    tau, _, rate = law(t, qm, vm, z)
    z += setup.scenario.hold_steps * setup.scenario.dt * np.array(rate)
    return np.array(tau, dtype=float)


def _record(loop: _Closed, setup: Setup, rec: dict[str, np.ndarray], states: np.ndarray, k: int, stop: int,
            grid: np.ndarray, w: np.ndarray, held: np.ndarray | None) -> None:
    """Rows k … stop − 1 of the record from the solution's states on the grid (row ``stop`` is the
    next segment's first; the last segment writes row ``steps`` too)."""
    n = setup.scenario.dof
    last = stop + 1 if stop == len(grid) - 1 else stop
    for i, kk in enumerate(range(k, last)):
        q, v, z = states[i, :n], states[i, n:2 * n], states[i, 2 * n:]  # z: a stateful law's integrator
        if held is None:
            tau, sigma, _ = loop.law_z(grid[kk], q, v, z if len(z) else None)
        else:
            qd, vd, ad = setup.reference.at(grid[kk])
            tau, sigma = held, setup.controller.law(q.tolist(), v.tolist(), qd, vd, ad)[1]
        rec["q"][kk], rec["v"][kk], rec["sigma"][kk], rec["tau"][kk], rec["w"][kk] = q, v, sigma, tau, w


def accuracy_cost(sc: Scenario) -> dict[str, Any]:
    """Wall time of :func:`simulate_accurate` and of the fixed-step run of ``sc`` (bench helper)."""
    from .simulate import simulate

    t0 = time.perf_counter()
    fixed = simulate(sc)
    t1 = time.perf_counter()
    acc = simulate_accurate(sc)
    t2 = time.perf_counter()
    return {"rk4": t1 - t0, "accurate": t2 - t1, "status": (fixed.status, acc.status)}
