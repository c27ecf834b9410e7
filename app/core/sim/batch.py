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
import functools
import threading
import time
from typing import Callable, Protocol

import numpy as np
import pinocchio as pin

from ..control.laws import STATEFUL, ctc_accel, sig_array, smc_accel, tsm_accel, tsm_switching_accel
from ..model.dynamics import ArmDynamics
from ..model.noise import step_sample
from ..scenario.definition import CONDITIONS, Scenario
from .kernel import Records, choice, compiled_available, loop_for
from .kernel.build import Unavailable
from .metrics import Accumulator, joint_metrics
from .result import Result
from .setup import Setup, make_controller, prepare
from .simulate import CHUNK, Q_LIMIT, V_LIMIT, ReferenceRows, run_setup


class StopRule(Protocol):
    """A per-run stop rule: ``rule(run, bounds)`` is asked at chunk boundaries (:func:`checks`) of
    run ``run`` (its index in the batch) with ``bounds``, per joint, lower bounds of the metrics
    the run will have once finished (:meth:`~app.core.sim.metrics.Accumulator.bounds`); True stops that run
    there (status ``stopped``, its metrics those bounds) and the others go on."""

    def __call__(self, run: int, bounds: list[dict]) -> bool: ...


@dataclasses.dataclass
class BatchResult:
    scenarios: list[Scenario]
    status: list[str]  # "ok", "diverged", "cancelled" or "stopped" (by the stop rule) per run
    t_end: np.ndarray  # s, per run
    metrics: list[list[dict]]  # per run, per joint (app.core.sim.metrics; a stopped run's: lower bounds)
    elapsed: float
    steps: np.ndarray  # per run: the RK4 steps simulated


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
    stop: StopRule | None = None,
) -> BatchResult:
    """Run all ``scenarios`` together; metrics per run as :func:`app.core.sim.simulate` gives them
    (no time series is kept beyond the run in progress: memory O(runs × dof + one run)).
    ``stop``: a :class:`StopRule`, asked for every run at the chunk boundaries of :func:`checks`
    in either engine; the runs it stops cost no more steps and leave every other run's floats as
    they are (each run's arithmetic is its own)."""
    start = time.perf_counter()
    check_batch(scenarios)
    if choice() != "python" and compiled_available():
        try:
            return _batch_runs(scenarios, progress, cancel, threads, start, stop=stop)
        except Unavailable:  # an arm or a law the compiled kernel does not model
            if choice() == "compiled":
                raise
    sc0 = scenarios[0]
    if sc0.controller in STATEFUL:  # no NumPy form of the integrator state: run by run, Python kernel
        return _batch_runs(scenarios, progress, cancel, 1, start, kernel="python", stop=stop)
    runs, n, h = len(scenarios), sc0.dof, sc0.dt
    setup = prepare(sc0)
    nominal, plant, traj = setup.nominal, setup.plant, setup.reference
    nom_pool = pin.ModelPool(nominal.model, threads)
    plant_pool = pin.ModelPool(plant.model, threads) if plant.state_hook is None else None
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

    asked = checks(steps)
    # the runs still simulated are the rows ``live`` of the full arrays (runs, dof); Q, V, held and
    # the law hold those rows only (each row's arithmetic is its own: dropping rows changes no float)
    live = np.arange(runs)
    law = _law(scenarios)
    sampled, hold = sc0.control != "continuous", sc0.hold_steps
    held = np.zeros((runs, n))
    Q = np.tile(np.array(sc0.q0), (runs, 1))
    V = np.tile(np.array(sc0.v0), (runs, 1))
    acc = Accumulator(runs, n, h, sc0.band, setup.limits, setup.feedforward())
    alive = np.ones(runs, dtype=bool)
    ended = np.full(runs, steps)  # last good sample per run
    status = ["ok"] * runs
    h2, h6 = 0.5 * h, h / 6.0

    def record(k: int, E, S, tau, V) -> None:
        """Sample k of the live rows into the accumulator (the dropped rows are not alive)."""
        if len(live) == runs:
            acc.add(k, E, S, tau, V, alive)
            return
        full = [np.zeros((runs, n)) for _ in range(4)]
        for f, x in zip(full, (E, S, tau, V)):
            f[live] = x
        acc.add(k, *full, alive)

    k = 0
    with np.errstate(all="ignore"):
        while k < steps:
            stop_at = min(steps, k + CHUNK)
            t0 = np.arange(k, stop_at + 1) * h
            qd0, vd0, ad0 = traj(t0)
            qdm, vdm, adm = traj(t0[:-1] + h2)
            for i in range(stop_at - k):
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
                record(k + i, Q - qd0[i], S, tau, V)
                Q2, V2 = Q + h2 * V, V + h2 * a1
                a2 = f(Q2, V2, qdm[i], vdm[i], adm[i])
                Q3, V3 = Q + h2 * V2, V + h2 * a2
                a3 = f(Q3, V3, qdm[i], vdm[i], adm[i])
                Q4, V4 = Q + h * V3, V + h * a3
                a4 = f(Q4, V4, qd0[i + 1], vd0[i + 1], ad0[i + 1])
                Qn = Q + h6 * (V + 2.0 * V2 + 2.0 * V3 + V4)
                Vn = V + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                up = alive[live]
                bad = up & ~(np.all(np.abs(Qn) <= Q_LIMIT, axis=1) & np.all(np.abs(Vn) <= V_LIMIT, axis=1))
                if bad.any():  # freeze diverged runs at their last good state
                    for r in live[bad]:
                        alive[r], ended[r], status[r] = False, k + i, "diverged"
                    up = alive[live]
                Q = np.where(up[:, None], Qn, Q)
                V = np.where(up[:, None], Vn, V)
            k = stop_at
            if cancel is not None and cancel():
                status = [s if s in ("diverged", "stopped") else "cancelled" for s in status]
                ended = np.minimum(ended, k)
                break
            if stop is not None and k in asked:
                for r in live[alive[live]]:
                    if stop(int(r), acc.bounds(int(r), steps + 1)):
                        alive[r], ended[r], status[r] = False, k, "stopped"
            if not alive[live].all():  # drop the runs that ended (diverged or stopped) from the arrays
                keep = alive[live]
                live, Q, V, held = live[keep], Q[keep], V[keep], held[keep]
                if not len(live):
                    break
                law = _law([scenarios[r] for r in live])
            if progress is not None:
                progress(k / steps)
    if k >= steps and len(live):  # the final sample t = T (sampled: a fresh τ only when a sample is due)
        qd, vd, ad = (x[0] for x in traj(np.array([steps * h])))
        A_cmd, S = law(Q - qd, V - vd, ad)
        tau = held
        if not sampled or steps % hold == 0:
            tau = pin.rneaInParallel(threads, nom_pool, Q.T.copy(), V.T.copy(), A_cmd.T.copy()).T
            tau = act.applied_arrays(tau, np.zeros(n)[None, :], V)[0]
        record(steps, Q - qd, S, tau, V)
    metrics = [acc.bounds(r, steps + 1) if status[r] == "stopped" else acc.metrics(r, status[r]) for r in range(runs)]
    return BatchResult(list(scenarios), status, np.minimum(ended, steps) * h, metrics, time.perf_counter() - start,
                       np.minimum(ended, steps))


def _batch_runs(scenarios: list[Scenario], progress: Callable[[float], None] | None, cancel: Callable[[], bool] | None,
                threads: int, start: float, kernel: str = "compiled", stop: StopRule | None = None) -> BatchResult:
    """The batch run after run through one kernel (``compiled``, or ``python`` for a law the NumPy
    engine has no form of): each :func:`~app.core.sim.simulate.run_setup` of the situation
    prepared once (the arm, the plant, the noise and the reference rows are shared; each run gets
    its controller), on ``threads`` threads (ctypes releases the GIL for the C++ loop, so they use
    as many cores), each with C++ models of its own. ``stop`` reads each run's bounds from its
    records, a chunk at a time (:func:`_watcher`)."""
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
    bounds: list[list[dict] | None] = [None] * runs  # a stopped run's metrics
    fractions = [0.0] * runs
    stopped = threading.Event()

    def cancelled() -> bool:
        if not stopped.is_set() and cancel is not None and cancel():
            stopped.set()
        return stopped.is_set()

    def report(i: int, fraction: float) -> None:
        fractions[i] = fraction
        if progress is not None:
            progress(sum(fractions) / runs)

    def told(i: int, b: list[dict]) -> bool:
        """``stop`` for run ``i``; the bounds it stopped at become the run's metrics."""
        if stop is not None and stop(i, b):
            bounds[i] = b
            return True
        return False

    def work(indices: range) -> None:
        arm = dataclasses.replace(base.arm, nominal=ArmDynamics(base.nominal.model))  # a Data of this thread's own
        arms = (CArm(base.nominal), CArm(base.plant)) if compiled else None
        for i in indices:
            if stopped.is_set():
                break
            sc = scenarios[i]
            setup = dataclasses.replace(base, scenario=sc, arm=arm, controller=make_controller(sc))
            watch = None if stop is None else _watcher(setup, rows, functools.partial(told, i))
            results[i] = run_setup(setup, lambda f, _snapshot, i=i: report(i, f), cancelled,
                                   loop_for(setup, kernel=kernel, arms=arms), rows, watch=watch)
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
    metrics = [bounds[i] if status[i] == "stopped" else r.metrics if r is not None
               else joint_metrics(np.zeros(0), empty, empty, empty, sc0.band, status="cancelled") for i, r in enumerate(results)]
    t_end = np.array([r.t_end if r is not None else 0.0 for r in results])
    steps = np.array([0 if r is None else len(r.t) - (r.status == "ok") for r in results])
    return BatchResult(list(scenarios), status, t_end, metrics, time.perf_counter() - start, steps)


def checks(steps: int) -> set[int]:
    """The steps before the end at which a stop rule is asked: the ends of chunks 1, 2, 3, 4, 6,
    9, 13, 19, … (each a half more than the last): every boundary early, where most runs that
    lose show it, ever fewer later (a run checked at every one of a 10 s run's 40 boundaries spent
    a tenth of its time on the checks; a run stopped late runs at most half as long again)."""
    out, c = set(), 1
    while c * CHUNK < steps:
        out.add(c * CHUNK)
        c += max(1, c // 2)
    return out


def _watcher(setup: Setup, rows: ReferenceRows, stop: Callable[[list[dict]], bool]) -> Callable[[int, Records], bool]:
    """A :func:`~app.core.sim.simulate.run_setup` ``watch`` that, at the steps of :func:`checks`,
    feeds the run's records since the last to an :class:`~app.core.sim.metrics.Accumulator` (the
    errors against the chunks' reference rows) and asks ``stop`` with its bounds."""
    sc = setup.scenario
    acc = Accumulator(1, sc.dof, sc.dt, sc.band, setup.limits)
    samples, asked = setup.steps + 1, checks(setup.steps)

    def watch(k: int, records: Records) -> bool:
        if k not in asked:
            return False
        a, k0 = records.arrays(), int(acc.count[0])
        qd = np.concatenate([rows.chunk(b, min(b + CHUNK, k))[0][0][:-1] for b in range(k0, k, CHUNK)])
        acc.add_block(k0, *(x[:, None, :] for x in (a["q"][k0:k] - qd, a["sigma"][k0:k], a["tau"][k0:k], a["v"][k0:k])))
        return stop(acc.bounds(0, samples))

    return watch
