"""Many runs at once: the same situation, different gains (gain maps, :mod:`app.core.studies.sweep`).

Two engines. Where the compiled kernel is built (:mod:`app.core.sim.kernel`), the runs go one
after the other through it, the situation prepared once (arm, plant, noise, reference rows) and
each run exactly :func:`app.core.sim.simulate.simulate`'s (``threads`` > 1 runs them on as many
threads: ctypes releases the GIL). Else, and with ``TSMC_LAB_KERNEL=python``, the NumPy engine:

State arrays have shape (runs, dof); the controller laws of :mod:`app.core.control.laws` are
evaluated on whole arrays, Pinocchio's ``rneaInParallel`` / ``abaInParallel`` on a
``ModelPool`` evaluate the nominal inverse dynamics and the plant for every run in one call
(the planar arm's state-dependent load of eq. 17 needs its parameters per run, so its plant is
called run by run). Integration, noise, actuators and reference are those of :func:`app.core.sim.simulate`:
RK4 with the controller inside every stage (``continuous``) or sampled at a rate with the torque
held through the stages, noise held over each step (measurement noise is not modelled here). The
metrics are accumulated step by step (:class:`~app.core.sim.metrics.Accumulator`), so a batch keeps
no time series: its memory is O(runs × joints) whatever the horizon.

Every run must share robot, plant, uncertainty, noise, seed, horizon, dt, q0 and v0 (the
"situation", :data:`app.core.studies.compare.CONDITIONS`) and the controller type; gains may differ.
A run that diverges is frozen at its last good state and reported ``diverged`` with its time.

A law with a state of its own (the super-twisting algorithm's integrator z) has no NumPy form
here: without the compiled kernel its batch goes run after run through the Python kernel
(:func:`_batch_runs`, ``simulate``'s numbers exactly, slower).
"""
from __future__ import annotations

import dataclasses
import threading
import time
from typing import Callable

import numpy as np
import pinocchio as pin

from ..control.laws import STATEFUL, ctc_accel, sig_array, smc_accel, tsm_accel, tsm_switching_accel
from ..model.dynamics import ArmDynamics
from ..model.noise import step_sample
from ..scenario.definition import CONDITIONS, Scenario
from .kernel import choice, compiled_available, loop_for
from .kernel.build import Unavailable
from .metrics import Accumulator, joint_metrics
from .result import Result
from .setup import make_controller, prepare
from .simulate import CHUNK, Q_LIMIT, V_LIMIT, ReferenceRows, run_setup


@dataclasses.dataclass
class BatchResult:
    scenarios: list[Scenario]
    status: list[str]  # "ok", "diverged" or "cancelled" per run
    t_end: np.ndarray  # s, per run
    metrics: list[list[dict]]  # per run, per joint (app.core.sim.metrics)
    elapsed: float


def _law(scenarios: list[Scenario]) -> Callable:
    """(E, ED, AD) -> (A, S), arrays (runs, dof), for the scenarios' common controller."""
    sc0 = scenarios[0]
    col = lambda name: np.array([getattr(s, name) for s in scenarios], dtype=float)  # noqa: E731
    kind = sc0.controller
    if kind in ("tsm", "tsm_discontinuous"):
        b = np.array([s.b for s in scenarios])
        gamma = col("gamma")[:, None]
        c = 1.0 / (b * gamma)
        k1, k2 = col("k1"), col("k2")
        if kind == "tsm":
            rho = col("rho")[:, None]
            return lambda E, ED, AD: tsm_accel(E, ED, AD, b, c, k1, k2, gamma, rho, sig_array)
        w = _switch(scenarios)
        return lambda E, ED, AD: tsm_switching_accel(E, ED, AD, b, c, k1, k2, gamma, w, sig_array)
    if kind == "smc":
        lam, k1, k2, w = col("lam"), col("k1"), col("k2"), _switch(scenarios)
        return lambda E, ED, AD: smc_accel(E, ED, AD, lam, k1, k2, w)
    kp, kd = col("kp"), col("kd")
    return lambda E, ED, AD: ctc_accel(E, ED, AD, kp, kd)


def _switch(scenarios: list[Scenario]) -> Callable[[np.ndarray], np.ndarray]:
    if scenarios[0].switching == "sign":
        return np.sign
    inv = 1.0 / np.array([[s.boundary] for s in scenarios])
    return lambda s: np.clip(s * inv, -1.0, 1.0)


def check_batch(scenarios: list[Scenario]) -> None:
    """Raise ``ValueError`` unless the scenarios can run as one batch."""
    if not scenarios:
        raise ValueError("scenarios: at least one is needed")
    sc0 = scenarios[0]
    for s in scenarios[1:]:
        for name in CONDITIONS + ("controller", "switching", "surface", "control"):
            if getattr(s, name) != getattr(sc0, name):
                raise ValueError(f"{name}: every scenario of a batch must share it")
    if sc0.q_noise > 0.0 or sc0.velocity == "filtered":
        raise ValueError("q_noise: the batch engine does not model measurement noise or a filtered velocity")


def simulate_batch(
    scenarios: list[Scenario],
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    threads: int = 1,
) -> BatchResult:
    """Run all ``scenarios`` together; metrics per run as :func:`app.core.sim.simulate` gives them
    (no time series is kept beyond the run in progress: memory O(runs × dof + one run))."""
    start = time.perf_counter()
    check_batch(scenarios)
    if choice() != "python" and compiled_available():
        try:
            return _batch_runs(scenarios, progress, cancel, threads, start)
        except Unavailable:  # an arm or a law the compiled kernel does not model
            if choice() == "compiled":
                raise
    sc0 = scenarios[0]
    if sc0.controller in STATEFUL:  # no NumPy form of the integrator state: run by run, Python kernel
        return _batch_runs(scenarios, progress, cancel, 1, start, kernel="python")
    runs, n, h = len(scenarios), sc0.dof, sc0.dt
    setup = prepare(sc0)
    nominal, plant, traj = setup.nominal, setup.plant, setup.reference
    nom_pool = pin.ModelPool(nominal.model, threads)
    plant_pool = pin.ModelPool(plant.model, threads) if plant.state_hook is None else None
    law = _law(scenarios)
    steps = setup.steps
    noise = setup.noise
    per_noise = sc0.noise_sample_time / h
    act = setup.actuation

    def plant_accel(Q, V, net):
        """q̈ of the plant under the net torque ``net`` (runs, dof)."""
        if plant_pool is not None:
            return pin.abaInParallel(threads, plant_pool, Q.T.copy(), V.T.copy(), np.ascontiguousarray(net.T)).T
        model, data, aba, inertia = plant.model, plant.data, pin.aba, plant.state_hook.inertia
        out = []
        for m, q, v, t in zip(plant.state_hook.masses(Q).tolist(), Q, V, net):  # eq. 17: the load's mass per run
            inertia.mass = m
            out.append(aba(model, data, q, v, t))
        return np.array(out)

    def accel(Q, V, A_cmd, w):
        tau = pin.rneaInParallel(threads, nom_pool, Q.T.copy(), V.T.copy(), A_cmd.T.copy()).T  # (runs, dof)
        tau, net = act.applied_arrays(tau, w[None, :], V)
        return plant_accel(Q, V, net), tau

    def stage(Q, V, qd, vd, ad, w):
        A_cmd, S = law(Q - qd, V - vd, ad)
        acc, tau = accel(Q, V, A_cmd, w)
        return acc, S, tau

    def held_accel(Q, V, tau, w):
        """The plant under the held τ (sampled control): the actuators at the stage's velocity."""
        _, net = act.applied_arrays(tau, w[None, :], V)
        return plant_accel(Q, V, net)

    sampled, hold = sc0.control != "continuous", sc0.hold_steps
    held = np.zeros((runs, n))
    Q = np.tile(np.array(sc0.q0), (runs, 1))
    V = np.tile(np.array(sc0.v0), (runs, 1))
    acc = Accumulator(runs, n, h, sc0.band, setup.limits)
    alive = np.ones(runs, dtype=bool)
    ended = np.full(runs, steps)  # last good sample per run
    status = ["ok"] * runs
    h2, h6 = 0.5 * h, h / 6.0
    k = 0
    with np.errstate(all="ignore"):
        while k < steps:
            stop = min(steps, k + CHUNK)
            t0 = np.arange(k, stop + 1) * h
            qd0, vd0, ad0 = traj(t0)
            qdm, vdm, adm = traj(t0[:-1] + h2)
            for i in range(stop - k):
                w = noise[step_sample(k + i, per_noise)]
                if sampled:  # σ at every step, τ every ``hold`` steps and held through the stages
                    A_cmd, S = law(Q - qd0[i], V - vd0[i], ad0[i])
                    if (k + i) % hold == 0:
                        raw = pin.rneaInParallel(threads, nom_pool, Q.T.copy(), V.T.copy(), A_cmd.T.copy()).T
                        held = act.applied_arrays(raw, np.zeros(n)[None, :], V)[0]
                    tau = held
                    f = lambda Qs, Vs, *_ref: held_accel(Qs, Vs, held, w)  # noqa: E731
                    a1 = f(Q, V)
                else:
                    f = lambda Qs, Vs, qd, vd, ad: stage(Qs, Vs, qd, vd, ad, w)[0]  # noqa: E731
                    a1, S, tau = stage(Q, V, qd0[i], vd0[i], ad0[i], w)
                acc.add(k + i, Q - qd0[i], S, tau, V, alive)
                Q2, V2 = Q + h2 * V, V + h2 * a1
                a2 = f(Q2, V2, qdm[i], vdm[i], adm[i])
                Q3, V3 = Q + h2 * V2, V + h2 * a2
                a3 = f(Q3, V3, qdm[i], vdm[i], adm[i])
                Q4, V4 = Q + h * V3, V + h * a3
                a4 = f(Q4, V4, qd0[i + 1], vd0[i + 1], ad0[i + 1])
                Qn = Q + h6 * (V + 2.0 * V2 + 2.0 * V3 + V4)
                Vn = V + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                bad = alive & ~(np.all(np.abs(Qn) <= Q_LIMIT, axis=1) & np.all(np.abs(Vn) <= V_LIMIT, axis=1))
                if bad.any():  # freeze diverged runs at their last good state
                    for r in np.flatnonzero(bad):
                        alive[r], ended[r], status[r] = False, k + i, "diverged"
                Q = np.where(alive[:, None], Qn, Q)
                V = np.where(alive[:, None], Vn, V)
            k = stop
            if cancel is not None and cancel():
                status = [s if s == "diverged" else "cancelled" for s in status]
                ended = np.minimum(ended, k)
                break
            if progress is not None:
                progress(k / steps)
    if k >= steps:  # the final sample t = T (sampled: a fresh τ only when a sample is due)
        qd, vd, ad = (x[0] for x in traj(np.array([steps * h])))
        A_cmd, S = law(Q - qd, V - vd, ad)
        tau = held
        if not sampled or steps % hold == 0:
            tau = pin.rneaInParallel(threads, nom_pool, Q.T.copy(), V.T.copy(), A_cmd.T.copy()).T
            tau = act.applied_arrays(tau, np.zeros(n)[None, :], V)[0]
        acc.add(steps, Q - qd, S, tau, V, alive)
    metrics = [acc.metrics(r, status[r]) for r in range(runs)]
    return BatchResult(list(scenarios), status, np.minimum(ended, steps) * h, metrics, time.perf_counter() - start)


def _batch_runs(scenarios: list[Scenario], progress: Callable[[float], None] | None, cancel: Callable[[], bool] | None,
                threads: int, start: float, kernel: str = "compiled") -> BatchResult:
    """The batch run after run through one kernel (``compiled``, or ``python`` for a law the NumPy
    engine has no form of): each :func:`~app.core.sim.simulate.run_setup` of the situation
    prepared once (the arm, the plant, the noise and the reference rows are shared; each run gets
    its controller), on ``threads`` threads (ctypes releases the GIL for the C++ loop, so they use
    as many cores), each with C++ models of its own."""
    from .kernel.compiled import CArm, supported

    sc0 = scenarios[0]
    base = prepare(sc0)
    compiled = kernel == "compiled"
    why = supported(base.nominal) or supported(base.plant) or ("" if base.controller.parameters() else "this law's power")
    if compiled and why:
        raise Unavailable(f"the compiled kernel does not model {why}")
    rows = ReferenceRows(base.reference, sc0.dt, keep=True)
    runs = len(scenarios)
    results: list[Result | None] = [None] * runs
    fractions = [0.0] * runs
    stopped = threading.Event()

    def stop() -> bool:
        if not stopped.is_set() and cancel is not None and cancel():
            stopped.set()
        return stopped.is_set()

    def report(i: int, fraction: float) -> None:
        fractions[i] = fraction
        if progress is not None:
            progress(sum(fractions) / runs)

    def work(indices: range) -> None:
        arm = dataclasses.replace(base.arm, nominal=ArmDynamics(base.nominal.model))  # a Data of this thread's own
        arms = (CArm(base.nominal), CArm(base.plant)) if compiled else None
        for i in indices:
            if stopped.is_set():
                break
            sc = scenarios[i]
            setup = dataclasses.replace(base, scenario=sc, arm=arm, controller=make_controller(sc))
            results[i] = run_setup(setup, lambda f, _snapshot, i=i: report(i, f), stop,
                                   loop_for(setup, kernel=kernel, arms=arms), rows)
            report(i, 1.0)

    threads = max(1, min(threads, runs))
    if threads == 1:
        work(range(runs))
    else:
        pool = [threading.Thread(target=work, args=(range(t, runs, threads),), name=f"batch-{t}") for t in range(threads)]
        for t in pool:
            t.start()
        for t in pool:
            t.join()
    empty = np.zeros((0, sc0.dof))
    status = [r.status if r is not None else "cancelled" for r in results]
    metrics = [r.metrics if r is not None else joint_metrics(np.zeros(0), empty, empty, empty, sc0.band, status="cancelled")
               for r in results]
    t_end = np.array([r.t_end if r is not None else 0.0 for r in results])
    return BatchResult(list(scenarios), status, t_end, metrics, time.perf_counter() - start)
