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

The steps themselves run in the generated loop of :mod:`app.core.sim.kernel.python` (Python floats,
unrolled per joint; see ``bench/bench_sim.py``); this module cuts the run into chunks of
``CHUNK`` steps, checks divergence and ``cancel`` and reports progress between them. What the run
is made of comes from :func:`~app.core.sim.setup.prepare`, its record is a
:class:`~app.core.sim.result.Result`.

A run stops early, cleanly, when the state leaves |q| ≤ 1e3 rad, |q̇| ≤ 1e4 rad/s or becomes
non-finite ("diverged"), when ``cancel()`` returns True ("cancelled") or when Pinocchio raises
("error"). The records then end at the last good sample.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from ..model.noise import step_sample
from ..scenario.definition import Scenario
from .kernel.python import make_loop
from .result import FIELDS, Result, build_result
from .setup import prepare

Q_LIMIT = 1e3  # rad
V_LIMIT = 1e4  # rad/s
CHUNK = 250  # steps between checks of divergence, cancel and progress


class _Recorder:
    """Per-step records. The generated loop appends tuples to the lists; :meth:`flush` (after
    every chunk) copies them into arrays allocated once for the whole run, so a record costs
    8 bytes per value and a snapshot O(1) beyond the new rows (no list is ever rebuilt)."""

    def __init__(self, sc: Scenario, capacity: int):
        self.sc = sc
        self.rows: dict[str, list] = {name: [] for name in FIELDS}
        self.data = {name: np.empty((capacity, sc.dof)) for name in FIELDS}
        self.count = 0  # rows already in ``data``

    def __len__(self) -> int:
        return self.count + len(self.rows["q"])

    def append(self, **row: Any) -> None:
        for name in FIELDS:
            self.rows[name].append(row[name])

    def flush(self) -> None:
        new = min(len(rows) for rows in self.rows.values())  # a step cut short by an exception is dropped
        for name in FIELDS:
            if new:
                self.data[name][self.count:self.count + new] = self.rows[name][:new]
            self.rows[name].clear()
        self.count += new

    def arrays(self) -> dict[str, np.ndarray]:
        """Views of the rows recorded so far, (K, dof) each."""
        self.flush()
        return {name: self.data[name][:self.count] for name in FIELDS}

    def truncate(self, k: int) -> None:
        self.flush()
        self.count = min(self.count, k)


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
    the partial result so far (only when the caller wants it). ``cancel()`` is polled as
    often; when it returns True the run stops with status ``cancelled``.
    """
    start = time.perf_counter()
    setup = prepare(sc)
    n, h = sc.dof, sc.dt
    steps = setup.steps
    traj, nominal = setup.reference, setup.nominal
    noise = setup.noise.tolist()  # rows
    steps_per_noise = sc.noise_sample_time / h
    hold = sc.hold_steps
    rec = _Recorder(sc, steps + 1)
    sampled = sc.control != "continuous"
    run = make_loop(setup.controller.inline(), n, sampled, nominal, setup.plant, h, setup.actuation, setup.measured,
                    setup.filter_gains)
    mrows = setup.measurement.tolist() if setup.measurement is not None else None
    est = list(sc.q0) + list(sc.v0)  # the velocity filter starts at the true initial state
    x = tuple(sc.q0) + tuple(sc.v0)
    tau: tuple = (0.0,) * n  # the held τ_cmd (sampled mode); the first step computes it
    status, message = "ok", ""
    rows = rec.rows
    snapshot = lambda: build_result(sc, setup.reference, rec.arrays(), "running", "", time.perf_counter() - start, False)  # noqa: E731
    k = 0
    try:
        while k < steps:
            stop = min(steps, k + CHUNK)
            t0 = np.arange(k, stop + 1) * h
            ref = tuple(r.tolist() for r in traj(t0))
            mid = tuple(r.tolist() for r in traj(t0[:-1] + 0.5 * h))
            x, tau = run(k, stop - k, x, ref, mid, noise, steps_per_noise, hold, tau, rows["q"], rows["v"], rows["sigma"],
                         rows["tau"], rows["w"], est, mrows)
            rec.flush()
            k = stop
            stopped = checkpoint(x, n, k, h, steps, cancel, progress, snapshot)
            if stopped:
                status, message = stopped
                break
    except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
        status, message = "diverged", f"arithmetic overflow ({exc})"
    except (RuntimeError, ValueError) as exc:  # Pinocchio raises these on bad input
        status, message = "error", f"{type(exc).__name__}: {exc}"

    if status == "ok":  # the final sample t = T, with the controller's values there
        q, v = x[:n], x[n:]
        qd, vd, ad = (r[0].tolist() for r in traj(np.array([steps * h])))
        _, sigma = setup.controller.law(q, v, qd, vd, ad)
        if not sampled or steps % hold == 0:
            qc, vc = q, v  # what the controller sees at T
            if mrows is not None:
                qc = [a + b for a, b in zip(q, mrows[steps // hold])]
                if setup.measured == "filtered":
                    al, bl = setup.filter_gains
                    vc = [al * vh + bl * (z - zp) for z, zp, vh in zip(qc, est[:n], est[n:])]
            a_cmd, _ = setup.controller.law(qc, vc, qd, vd, ad)
            raw = pin.rnea(nominal.model, nominal.data, np.array(qc), np.array(vc), np.array(a_cmd)).tolist()
            tau = tuple(setup.actuation.saturated(t, j) for j, t in enumerate(raw))
        rec.append(q=q, v=v, sigma=sigma, tau=tau, w=noise[step_sample(steps, steps_per_noise)])
    else:
        _trim_bad(rec)
        if status == "diverged":
            message = f"diverged at t = {len(rec) * h:.3f} s: {message}"
    return build_result(sc, setup.reference, rec.arrays(), status, message, time.perf_counter() - start, True, setup.limits)


def _trim_bad(rec: _Recorder) -> None:
    """Drop the records from the first diverged or non-finite sample on."""
    a = rec.arrays()
    finite = np.all(np.isfinite(a["sigma"]), axis=1) & np.all(np.isfinite(a["tau"]), axis=1)
    inside = np.all(np.abs(a["q"]) <= Q_LIMIT, axis=1) & np.all(np.abs(a["v"]) <= V_LIMIT, axis=1)
    bad = np.flatnonzero(~(finite & inside))
    if bad.size:
        rec.truncate(int(bad[0]))
