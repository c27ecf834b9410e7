"""Closed-loop simulation: fixed-step RK4 on the plant, the controller on the nominal model.

State x = (q, q̇); q̈ = ABA_plant(q, q̇, τ + w) (eq. 7 with the true parameters), where
τ = RNEA_nominal(q, q̇, a_cmd) is the inverse-dynamics torque of the controller (eq. 11/13) and
w the band-limited noise (held over each step). ``control = "continuous"`` evaluates the
controller at every RK4 stage (the paper's Simulink setting); a rate f in Hz evaluates it at
t = m/f only and holds τ in between (zero-order hold, what a real robot runs), through all four
RK4 stages even when f = 1/dt. The last record, at t = T, carries the controller's σ there and
τ_cmd = a fresh sample (continuous, or sampled with T on the sampling grid) or the held τ.

Between controller and plant sit the actuators of :mod:`app.core.model.actuators` (optional torque
saturation at the effort limits, optional joint friction); in sampled mode the controller may
measure q with noise and estimate q̇ by a filtered difference (``q_noise``, ``velocity``).

The steps themselves run in a kernel of :mod:`app.core.sim.kernel` (compiled C++, or generated
Python where nothing is built: the same floats); this module cuts the run into chunks of
``CHUNK`` steps, feeds each its reference rows, checks divergence and ``cancel`` and reports
progress between them. What the run is made of comes from :func:`~app.core.sim.setup.prepare`,
its record is a :class:`~app.core.sim.result.Result`.

A run stops early, cleanly, when the state leaves |q| ≤ 1e3 rad, |q̇| ≤ 1e4 rad/s or becomes
non-finite ("diverged"), when ``cancel()`` returns True ("cancelled"), when Pinocchio raises
("error") or, in a batch, when its stop rule says so ("stopped"). The records then end at the
last good sample.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from ..model.noise import step_sample
from ..model.trajectory import ExpTrajectory
from ..scenario.definition import Scenario
from .kernel import Loop, Records, State, loop_for
from .result import Result, Snapshot, build_result
from .setup import Setup, prepare

Q_LIMIT = 1e3  # rad
V_LIMIT = 1e4  # rad/s
CHUNK = 250  # steps between checks of divergence, cancel and progress


class ReferenceRows:
    """(q_d, q̇_d, q̈_d) at t_k and at t_k + dt/2 for the chunk that starts at step k, as the kernels
    take them ((3, steps + 1, dof) and (3, steps, dof)), computed once per chunk: the runs of a
    batch share one (the same floats as computing them run by run)."""

    def __init__(self, reference: ExpTrajectory, h: float, keep: bool = False):
        self.reference, self.h, self.keep = reference, h, keep  # keep: for the next run of a batch
        self._chunks: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def chunk(self, k: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        got = self._chunks.get((k, stop))
        if got is None:
            t0 = np.arange(k, stop + 1) * self.h
            got = np.stack(self.reference(t0)), np.stack(self.reference(t0[:-1] + 0.5 * self.h))
            if self.keep:
                self._chunks[(k, stop)] = got
        return got


def _bad_state(q: Any, v: Any) -> str:
    """Why (q, q̇) counts as diverged, or '' if it does not."""
    for x in q:
        if not abs(x) <= Q_LIMIT:
            return f"|q| left {Q_LIMIT:g} rad" if math.isfinite(x) else "q became non-finite"
    for x in v:
        if not abs(x) <= V_LIMIT:
            return f"|q̇| left {V_LIMIT:g} rad/s" if math.isfinite(x) else "q̇ became non-finite"
    return ""


def checkpoint(x: Any, n: int, k: int, h: float, steps: int, cancel: Callable[[], bool] | None,
               progress: Callable | None, snapshot: Callable[[], Result] | None) -> tuple[str, str] | None:
    """Between two chunks of a run, at step ``k`` with state ``x`` = (q, q̇): ("diverged", why) or
    ("cancelled", when) if the run must stop, else None after reporting ``progress``."""
    why = _bad_state(x[:n], x[n:])
    if why:
        return "diverged", why
    if cancel is not None and cancel():
        return "cancelled", f"cancelled at t = {k * h:.3f} s"
    if progress is not None and k < steps:
        progress(k / steps, snapshot)
    return None


def simulate(
    sc: Scenario,
    progress: Callable[[float, Callable[[], Result]], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Result:
    """Run scenario ``sc``; returns a :class:`Result` with metrics.

    ``progress(fraction, snapshot)`` is called every few hundred steps; ``snapshot()`` builds
    the partial result so far (only when the caller wants it; ``snapshot.rows(k)`` only its rows
    from k on: a :class:`~app.core.sim.result.Snapshot`). ``cancel()`` is polled as
    often; when it returns True the run stops with status ``cancelled``.
    """
    start = time.perf_counter()
    return run_setup(prepare(sc), progress, cancel, start=start)


def run_setup(setup: Setup, progress: Callable | None = None, cancel: Callable[[], bool] | None = None,
              loop: Loop | None = None, rows: ReferenceRows | None = None, start: float | None = None,
              watch: Callable[[int, Records], bool] | None = None) -> Result:
    """:func:`simulate` of a prepared run (a batch prepares its situation once); ``loop`` and
    ``rows`` may be given (a batch's thread reuses its C++ arms, its runs share the rows).
    ``watch(k, records)`` is asked after every chunk before the end (``k`` steps recorded):
    True ends the run there with status ``stopped`` (a batch's stop rule)."""
    start = time.perf_counter() if start is None else start
    sc = setup.scenario
    n, h, steps = sc.dof, sc.dt, setup.steps
    loop = loop or loop_for(setup)
    rows = rows or ReferenceRows(setup.reference, h)
    spn, hold = sc.noise_sample_time / h, sc.hold_steps
    rec = Records(steps + 1, n)
    state = State.initial(sc.q0, sc.v0)  # τ = 0: the first step computes it
    status, message = "ok", ""
    snapshot = Snapshot(sc, setup.reference, rec.arrays, lambda: time.perf_counter() - start, loop.kernel)
    k = 0
    try:
        while k < steps:
            stop = min(steps, k + CHUNK)
            ref, mid = rows.chunk(k, stop)
            loop.run(k, stop - k, state, ref, mid, setup.noise, spn, hold, setup.measurement, rec)
            k = stop
            stopped = checkpoint(state.x, n, k, h, steps, cancel, progress, snapshot)
            if stopped:
                status, message = stopped
                break
            if watch is not None and k < steps and watch(k, rec):
                status, message = "stopped", f"stopped by its rule at t = {k * h:.3f} s"
                break
    except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
        status, message = "diverged", f"arithmetic overflow ({exc})"
    except (RuntimeError, ValueError) as exc:  # Pinocchio raises these on bad input
        status, message = "error", f"{type(exc).__name__}: {exc}"

    if status == "ok":
        rec.append(**_final_sample(setup, state))
    elif status != "stopped":  # (a stopped run's records are all good: its last chunk passed the checks)
        _trim_bad(rec)
        if status == "diverged":
            message = f"diverged at t = {len(rec) * h:.3f} s: {message}"
    arrays = rec.arrays()
    return build_result(sc, setup.reference, arrays, status, message, time.perf_counter() - start, True, setup.limits,
                        kernel=loop.kernel, feedforward=setup.feedforward(len(arrays["q"])))


def _final_sample(setup: Setup, state: State) -> dict[str, Any]:
    """The record at t = T: the state, the controller's σ there and τ_cmd, a fresh sample
    (continuous, or sampled with T on the sampling grid; a stateful law's at its integrator z
    there) or the held one."""
    sc, nominal = setup.scenario, setup.nominal
    n, h, steps, hold = sc.dof, sc.dt, setup.steps, sc.hold_steps
    q, v, z = state.x[:n].tolist(), state.x[n:].tolist(), state.z.tolist()
    qd, vd, ad = (r[0].tolist() for r in setup.reference(np.array([steps * h])))
    _, sigma = setup.controller.law(q, v, qd, vd, ad, z)
    tau = state.tau.tolist()
    if sc.control == "continuous" or steps % hold == 0:
        qc, vc = q, v  # what the controller sees at T
        if setup.measurement is not None:
            qc = [a + b for a, b in zip(q, setup.measurement[steps // hold].tolist())]
            if setup.measured == "filtered":
                al, bl = setup.filter_gains
                est = state.est.tolist()
                vc = [al * vh + bl * (z - zp) for z, zp, vh in zip(qc, est[:n], est[n:])]
        a_cmd, _ = setup.controller.law(qc, vc, qd, vd, ad, z)
        raw = pin.rnea(nominal.model, nominal.data, np.array(qc), np.array(vc), np.array(a_cmd)).tolist()
        tau = [setup.actuation.saturated(t, j) for j, t in enumerate(raw)]
    return dict(q=q, v=v, sigma=sigma, tau=tau, w=setup.noise[step_sample(steps, sc.noise_sample_time / h)])


def _trim_bad(rec: Records) -> None:
    """Drop the records from the first diverged or non-finite sample on."""
    a = rec.arrays()
    finite = np.all(np.isfinite(a["sigma"]), axis=1) & np.all(np.isfinite(a["tau"]), axis=1)
    inside = np.all(np.abs(a["q"]) <= Q_LIMIT, axis=1) & np.all(np.abs(a["v"]) <= V_LIMIT, axis=1)
    bad = np.flatnonzero(~(finite & inside))
    if bad.size:
        rec.truncate(int(bad[0]))
