"""Closed-loop simulation: fixed-step RK4 on the plant, the controller on the nominal model.

State x = (q, q̇); q̈ = ABA_plant(q, q̇, τ + w) (eq. 7 with the true parameters), where
τ = RNEA_nominal(q, q̇, a_cmd) is the inverse-dynamics torque of the controller (eq. 11/13) and
w the band-limited noise (held over each step). ``control = "continuous"`` evaluates the
controller at every RK4 stage (the paper's Simulink setting); a rate f in Hz evaluates it at
t = m/f only and holds τ in between (zero-order hold, what a real robot runs), through all four
RK4 stages even when f = 1/dt. The last record, at t = T, carries the controller's σ there and
τ_cmd = a fresh sample (continuous, or sampled with T on the sampling grid) or the held τ.

Between controller and plant sit the actuators of :mod:`app.core.actuators` (optional torque
saturation at the effort limits, optional joint friction); in sampled mode the controller may
measure q with noise and estimate q̇ by a filtered difference (``q_noise``, ``velocity``).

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
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from .actuators import Actuation, actuation
from .controllers import ComputedTorquePD, ContinuousTSM, Controller, ConventionalSMC, DiscontinuousTSM, sig
from .dynamics import ArmDynamics, joint_limits, load_arm
from .kernel import make_loop
from .metrics import Limits, joint_metrics
from .noise import band_limited_noise, measurement_noise, step_sample
from .robots import robot_spec
from .scenario import Scenario
from .trajectory import ExpTrajectory

Q_LIMIT = 1e3  # rad
V_LIMIT = 1e4  # rad/s
CHUNK = 250  # steps between checks of divergence, cancel and progress
FIELDS = ("q", "v", "sigma", "tau", "w")  # what a run records per step (tau = τ_cmd after saturation)


def thin(k: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` samples out of ``k``, evenly spread, first and last
    included (what a plot draws of a long record)."""
    if k <= max_points:
        return np.arange(k)
    return np.unique(np.linspace(0, k - 1, max_points).astype(int))


@dataclass
class Result:
    """Recorded run, sampled at every integrator step t_k = k·dt (arrays are (K, dof)).

    ``tau_cmd`` is the actuators' torque (the controller's, clipped at the effort limits when
    the scenario saturates), ``tau`` the applied one (τ_cmd + noise).
    ``status``: ``ok``, ``diverged``, ``cancelled``, ``error`` or ``running`` (a partial
    snapshot). ``metrics`` holds one dict per joint (see :mod:`app.core.metrics`); ``method``
    says which integrator made the run (``rk4`` or ``accurate``); ``theory`` holds the
    predictions of :func:`app.core.theory.predict` when someone asked for them.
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
    method: str = "rk4"

    @property
    def t_end(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def diverged_at(self) -> float | None:
        """The time at which a diverged run stopped (None if it did not diverge)."""
        return self.t_end if self.status == "diverged" else None


def make_controller(sc: Scenario, power: Callable[[float, float], float] = sig) -> Controller:
    """The controller object of ``sc.controller`` with the scenario's gains; ``power`` is the
    sig(x)^p of the TSM and switching laws (exact; regularised in :mod:`app.core.accurate`)."""
    if sc.controller == "tsm":
        return ContinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.rho, power)  # type: ignore[arg-type]
    if sc.controller == "tsm_discontinuous":
        return DiscontinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.switching, sc.boundary, power)  # type: ignore[arg-type]
    if sc.controller == "smc":
        return ConventionalSMC(sc.lam, sc.k1, sc.k2, sc.switching, sc.boundary, power)  # type: ignore[arg-type]
    return ComputedTorquePD(sc.kp, sc.kd)  # type: ignore[arg-type]


@dataclass
class Setup:
    """Everything a run of ``scenario`` is made of, built once by :func:`prepare` for both the
    fixed-step simulator and the accurate integrator (:mod:`app.core.accurate`)."""

    scenario: Scenario
    nominal: ArmDynamics
    plant: ArmDynamics
    traj: ExpTrajectory
    controller: Controller
    noise: np.ndarray  # (samples, dof), the torque noise held over [k·Ts, (k+1)·Ts)
    actuation: Actuation
    limits: Limits
    measurement: np.ndarray | None  # (controller samples, dof) of q noise, sampled mode with measurement
    filter_gains: tuple[float, float]  # (α, (1 − α)/T_s) of the filtered velocity

    @property
    def steps(self) -> int:
        return int(round(self.scenario.duration / self.scenario.dt))

    @property
    def measured(self) -> str:
        """"" (the controller sees the true state), "exact" (noisy q, true q̇) or "filtered"."""
        return "" if self.measurement is None else self.scenario.velocity


def prepare(sc: Scenario, power: Callable[[float, float], float] = sig) -> Setup:
    """The models, reference, controller, noise sequences and actuators of one run of ``sc``."""
    arm = load_arm(sc.robot)
    nominal = arm.nominal
    plant = arm.plant(sc.uncertainty, sc.uncertainty_mix) if sc.plant == "true" else ArmDynamics(nominal.model.copy())
    n = sc.dof
    measurement, gains = None, (0.0, 0.0)
    if sc.control != "continuous" and (sc.q_noise > 0.0 or sc.velocity == "filtered"):
        samples = int(round(sc.duration * float(sc.control))) + 2
        measurement = measurement_noise(sc.q_noise, samples, n, sc.seed)
        period = 1.0 / float(sc.control)
        alpha = math.exp(-2.0 * math.pi * sc.velocity_cutoff * period)
        gains = (alpha, (1.0 - alpha) / period)
    return Setup(
        scenario=sc,
        nominal=nominal,
        plant=plant,
        traj=ExpTrajectory.from_spec(arm.spec),
        controller=make_controller(sc, power),
        noise=band_limited_noise(sc.noise_power, sc.noise_sample_time, sc.duration, n, sc.seed),
        actuation=actuation(arm.spec, joint_limits(sc.robot)[0], bool(sc.saturate), sc.friction),
        limits=Limits(*joint_limits(sc.robot)),
        measurement=measurement,
        filter_gains=gains,
    )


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


STREAMED = ("q", "v", "sigma", "tau_cmd", "tau")  # the arrays a partial result is made of


def result_from(sc: Scenario, arrays: dict[str, np.ndarray], status: str, message: str = "", elapsed: float = 0.0,
                method: str = "rk4") -> Result:
    """A :class:`Result` (no metrics) from its :data:`STREAMED` arrays on the grid t_k = k·dt; the
    reference and the errors are computed here."""
    q = arrays["q"]
    t = np.arange(len(q)) * sc.dt
    qd, vd, _ = ExpTrajectory.from_spec(robot_spec(sc.robot))(t)
    return Result(sc, t, q, arrays["v"], qd, vd, q - qd, arrays["v"] - vd, arrays["sigma"], arrays["tau_cmd"],
                  arrays["tau"], status, message, elapsed, method=method)


def build_result(sc: Scenario, arrays: dict[str, np.ndarray], status: str, message: str, elapsed: float, final: bool,
                 limits: Limits | None = None, method: str = "rk4") -> Result:
    """A :class:`Result` from the recorded ``arrays`` (:data:`FIELDS`, on the grid t_k = k·dt);
    with ``final``, its metrics too (the predictions of :mod:`app.core.theory` are separate)."""
    tau_cmd = arrays["tau"]
    res = result_from(sc, {"q": arrays["q"], "v": arrays["v"], "sigma": arrays["sigma"], "tau_cmd": tau_cmd,
                           "tau": tau_cmd + arrays["w"]}, status, message, elapsed, method)
    if final and len(res.t) > 0:
        res.metrics = joint_metrics(res.t, res.e, res.sigma, tau_cmd, sc.band, res.v, limits, status)
    return res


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
    traj, nominal = setup.traj, setup.nominal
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
    snapshot = lambda: build_result(sc, rec.arrays(), "running", "", time.perf_counter() - start, False)  # noqa: E731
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
    return build_result(sc, rec.arrays(), status, message, time.perf_counter() - start, True, setup.limits)


def _trim_bad(rec: _Recorder) -> None:
    """Drop the records from the first diverged or non-finite sample on."""
    a = rec.arrays()
    finite = np.all(np.isfinite(a["sigma"]), axis=1) & np.all(np.isfinite(a["tau"]), axis=1)
    inside = np.all(np.abs(a["q"]) <= Q_LIMIT, axis=1) & np.all(np.abs(a["v"]) <= V_LIMIT, axis=1)
    bad = np.flatnonzero(~(finite & inside))
    if bad.size:
        rec.truncate(int(bad[0]))
