"""Live mode: one arm simulated without end, a chunk at a time, that can be pushed, retargeted and retuned.

:class:`LiveRun` is the closed loop of :func:`app.core.sim.simulate.simulate` — the same
:class:`~app.core.sim.simulate.Setup` from :func:`~app.core.sim.simulate.prepare` (plant, nominal model,
controller, actuators) and the same RK4 loop (:func:`app.core.sim.kernel.loop_for`: compiled, or Python) — with its state
(q, q̇, the held τ, the velocity estimator) kept between calls of :meth:`LiveRun.advance`. The
kernel takes the reference rows and the torque rows as inputs; this module feeds them:

* **reference** (q_d, q̇_d, q̈_d) at t_k and t_k + dt/2: the paper's (16)/(18) through
  :class:`~app.core.model.trajectory.ExpTrajectory` (the default; the same rows as a batch run), or,
  once a target is set, the output of :class:`Prefilter` (a critically damped third-order filter
  per joint towards the target's joint angles, continuous in q_d, q̇_d and q̈_d);
* **torque rows** w_k = n_k + τ_ext,k (N·m) added to the actuators' torque (eq. 7's τ side):
  n_k the band-limited noise of :mod:`app.core.model.noise` (drawn here as an endless stream whose rows
  are those of :func:`~app.core.model.noise.band_limited_noise`), τ_ext the external torques — kicks
  (a pulse of A N·m for d s on one joint) and the drag spring τ_ext = J(q)ᵀ·K·(p_h − p(q))
  (:mod:`app.core.model.kinematics`), re-evaluated every :data:`DRAG_HOLD` steps and held in between.

Without kicks, drag, target or changes a live run is the batch run step for step (same numbers;
tests/test_live.py). :meth:`LiveRun.change` applies a new scenario at the next step (a new loop
with the new constants, the state kept); every change, kick, drag and target is an
:class:`Event` on the time axis. The last :data:`WINDOW` s are kept (:meth:`LiveRun.window`);
:meth:`LiveRun.metrics` gives IAE and TV over it (:func:`app.core.sim.metrics.joint_metrics`), |e| and
|σ| now and the recovery time after the last disturbance. A run that leaves the state limits of
:mod:`app.core.sim.simulate` stops with status ``diverged``.

:class:`Pacer` says how many steps a real-time loop owes at a wall-clock time (speed 0.1–1×), and
slows down (rather than piling up work) when the loop falls behind.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.dynamics import Arm
from ..model.kinematics import IKResult, ToolKinematics
from ..model.noise import step_sample
from ..scenario.definition import Scenario
from .kernel import Loop, Records, State, loop_for
from .metrics import DWELL, joint_metrics
from .result import Result, thin
from .setup import Setup, prepare
from .simulate import CHUNK, Q_LIMIT, V_LIMIT, checkpoint

WINDOW = 10.0  # s of records kept (the scrolling plots' width)
DRAG_HOLD = 10  # steps over which the drag spring's τ_ext is held (10 ms at dt = 1 ms)
PREFILTER_RATE = 6.0  # ω of the target prefilter, rad/s: (s + ω)³, settles in about 1.5 s
KICK_SPEED = 1.0  # rad/s: the default kick changes joint 1's speed by about this much …
KICK_TIME = 0.05  # s: … over this duration
DRAG_STIFFNESS = 200.0  # N/m: the default K of the drag spring
FIXED = ("robot", "dt", "q0", "v0")  # fields a running arm cannot change (a restart can)
RECORDED = ("q", "v", "qd", "vd", "sigma", "tau", "w", "ext")  # per step; tau = τ_cmd, w = noise + τ_ext


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t`` (s): kind ``change``, ``kick``, ``drag``, ``target``."""

    t: float
    kind: str
    text: str


@dataclass
class Kick:
    """A torque pulse of ``size`` N·m on ``joint`` over steps [start, end)."""

    joint: int
    size: float
    start: int
    end: int


@dataclass
class Recovery:
    """The last disturbance: when it began and ended (s; end None while it acts), whether |e|
    left the band, and when |e| came back within it for good (:data:`~app.core.sim.metrics.DWELL` s)."""

    start: float
    end: float | None = None
    left_band: bool = False
    back_at: float | None = None  # the candidate time of return (confirmed after DWELL)
    recovered: float | None = None  # s from the start of the disturbance to the return

    def text(self, now: float) -> str:
        if self.recovered is not None:
            return f"back within ±band {self.recovered:.3f} s after the disturbance began"
        if not self.left_band and self.end is not None and now - self.end > DWELL:
            return "|e| stayed within ±band"
        return f"recovering: {now - self.start:.2f} s since the disturbance began"


class Prefilter:
    """A critically damped third-order filter per joint from the target angles q* to the
    reference: q_d''' = ω³(q* − q_d) − 3ω² q̇_d − 3ω q̈_d, poles (s + ω)³, so q_d, q̇_d and q̈_d are
    continuous (the control law needs q̈_d) and q_d → q* without overshoot.

    Integrated exactly for q* constant over a call: with z = (q_d, q̇_d, q̈_d) − (q*, 0, 0) and A
    the companion matrix, z(t + τ) = e^(Aτ) z(t), e^(Aτ) = e^(−ωτ)(I + τN + τ²N²/2), N = A + ωI
    (nilpotent: (A + ωI)³ = 0 by Cayley–Hamilton)."""

    def __init__(self, state: np.ndarray, target: np.ndarray, rate: float = PREFILTER_RATE):
        self.z = np.array(state, dtype=float)  # (3, dof): q_d, q̇_d, q̈_d
        self.target = np.array(target, dtype=float)
        w = float(rate)
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-w ** 3, -3.0 * w * w, -3.0 * w]])
        self._n = A + w * np.eye(3)
        self._n2 = self._n @ self._n
        self.rate = w

    def transition(self, tau: np.ndarray) -> np.ndarray:
        """e^(Aτ) for each τ (s) of ``tau``: (len(tau), 3, 3)."""
        tau = np.asarray(tau, dtype=float)[:, None, None]
        return np.exp(-self.rate * tau) * (np.eye(3) + tau * self._n + 0.5 * tau * tau * self._n2)

    def rows(self, k: int, steps: int, h: float) -> np.ndarray:
        """(q_d, q̇_d, q̈_d) at t_k + m·h/2, m = 0 … 2·steps: (2·steps + 1, 3, dof); the state moves
        to the last one (t_k + steps·h)."""
        base = np.zeros_like(self.z)
        base[0] = self.target
        out = self.transition(np.arange(2 * steps + 1) * (0.5 * h)) @ (self.z - base) + base
        self.z = out[-1].copy()
        return out


class _Stream:
    """Rows of independent standard normals (dof each) from one generator, drawn in blocks as
    they are needed (the same numbers as drawing them all at once) and forgotten once used."""

    def __init__(self, seed: Any, dof: int):
        self.rng = np.random.default_rng(seed)
        self.rows = np.zeros((0, dof))
        self.first = 0  # index of rows[0]

    def get(self, i0: int, i1: int) -> np.ndarray:
        """Rows i0 … i1 − 1 (i0 ≥ the first kept)."""
        have = self.first + len(self.rows)
        if i1 > have:
            block = max(i1 - have, 64)
            self.rows = np.vstack([self.rows, self.rng.standard_normal(size=(block, self.rows.shape[1]))])
        return self.rows[i0 - self.first:i1 - self.first]

    def forget(self, before: int) -> None:
        drop = min(before - self.first, len(self.rows))
        if drop > 256:
            self.rows, self.first = self.rows[drop:], self.first + drop


class _Noise:
    """The band-limited torque noise of :func:`app.core.model.noise.band_limited_noise` as an endless
    stream: sample i = z_i·sqrt(P/Ts) (N·m) from ``default_rng(seed)``, held over the steps with
    i = i0 + floor((k − k0)/(Ts/dt)) (k0 = i0 = 0 unless Ts or the seed changed at step k0)."""

    def __init__(self, sc: Scenario):
        self.seed: int = sc.seed
        self.stream = _Stream(sc.seed, sc.dof)
        self.origin = (0, 0)
        self.spn = 1.0
        self.scale = np.zeros(sc.dof)
        self.set(sc, 0)

    def set(self, sc: Scenario, k: int) -> None:
        """The noise of ``sc`` from step ``k`` on."""
        spn = sc.noise_sample_time / sc.dt
        if sc.seed != self.seed:
            self.seed, self.stream, self.origin = sc.seed, _Stream(sc.seed, sc.dof), (k, 0)
        elif spn != self.spn and k > 0:
            self.origin = (k, self.index(k - 1) + 1)
        self.spn = spn
        self.scale = np.sqrt(np.asarray(sc.noise_power, dtype=float) / sc.noise_sample_time)

    def index(self, k: int) -> int:
        k0, i0 = self.origin
        return i0 + step_sample(k - k0, self.spn)

    def rows(self, k: int, steps: int) -> np.ndarray:
        """The noise of steps k … k + steps − 1, (steps, dof)."""
        k0, i0 = self.origin
        idx = i0 + step_sample(np.arange(k, k + steps) - k0, self.spn)
        z = self.stream.get(int(idx[0]), int(idx[-1]) + 1)
        self.stream.forget(int(idx[0]))
        return z[idx - idx[0]] * self.scale


class _Measurement:
    """The joint-angle measurement noise of :func:`app.core.model.noise.measurement_noise` as an endless
    stream: sample m = std·z_m from ``default_rng([seed, 1])``, one per controller sample, m = the
    sample's step k // hold (shifted when the rate or the seed changes)."""

    def __init__(self, sc: Scenario):
        self.seed = sc.seed
        self.stream = _Stream([sc.seed, 1], sc.dof)
        self.hold = sc.hold_steps
        self.origin = (0, 0)
        self.std = sc.q_noise

    def set(self, sc: Scenario, k: int) -> None:
        if sc.seed != self.seed:
            self.seed, self.stream, self.origin = sc.seed, _Stream([sc.seed, 1], sc.dof), (k, 0)
        elif sc.hold_steps != self.hold:
            self.origin = (k, self.sample(k) + 1)
        self.hold, self.std = sc.hold_steps, sc.q_noise

    def sample(self, k: int) -> int:
        k0, m0 = self.origin
        return m0 + k // self.hold - k0 // self.hold

    def rows(self, k: int, steps: int) -> list[list[float]]:
        """Rows for the kernel's ``mrows[(off + i) // hold]``, off = k % hold, i < steps."""
        first, last = self.sample(k), self.sample(k + steps - 1)
        out = (self.std * self.stream.get(first, last + 1)).tolist()
        self.stream.forget(first)
        return out


class _Window:
    """The last ``capacity`` steps of :data:`RECORDED` (and their step index), in arrays of twice
    that size written in order (moved to the front when full: O(1) per row, views without copies)."""

    def __init__(self, capacity: int, dof: int):
        self.capacity = capacity
        self.k = np.zeros(2 * capacity, dtype=np.int64)
        self.data = {name: np.zeros((2 * capacity, dof)) for name in RECORDED}
        self.end = 0

    def append(self, k0: int, rows: dict[str, np.ndarray]) -> None:
        count = len(rows["q"])
        if count > self.capacity:
            k0, rows, count = k0 + count - self.capacity, {n: r[-self.capacity:] for n, r in rows.items()}, self.capacity
        if self.end + count > 2 * self.capacity:
            keep = self.capacity - count
            for arr in (self.k, *self.data.values()):
                arr[:keep] = arr[self.end - keep:self.end]
            self.end = keep
        self.k[self.end:self.end + count] = np.arange(k0, k0 + count)
        for name in RECORDED:
            self.data[name][self.end:self.end + count] = rows[name]
        self.end += count

    def view(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        start = max(0, self.end - self.capacity)
        return self.k[start:self.end], {name: a[start:self.end] for name, a in self.data.items()}


class LiveRun:
    """The state and the records of one live arm; see the module docstring. Not thread-safe: the
    caller serialises :meth:`advance` and the changes (the UI holds one lock around both)."""

    def __init__(self, sc: Scenario, window: float = WINDOW):
        self.sc = sc
        n = sc.dof
        self.n, self.h = n, sc.dt
        self.k = 0
        self.state = State.initial(sc.q0, sc.v0)  # (q, q̇), the held τ, the velocity filter
        self.status, self.message = "running", ""
        self.setup: Setup = prepare(sc)
        self.kinematics = ToolKinematics(self.setup.arm)
        self.loop: Loop = loop_for(self.setup)
        self.noise = _Noise(sc)
        self.measurement = _Measurement(sc)
        self.prefilter: Prefilter | None = None  # None: the paper's reference
        self.target_q: np.ndarray | None = None
        self.kicks: list[Kick] = []
        self.spring: tuple[np.ndarray, float] | None = None  # (handle position, K)
        self.events: list[Event] = []
        self.segments: list[tuple[int, Scenario]] = [(0, sc)]  # the scenario in force from step k on
        self.recovery: Recovery | None = None
        self._window = _Window(max(1, int(round(window / sc.dt))), n)
        self.last_ref = np.array(self.setup.reference.at(0.0))  # (3, dof): q_d, q̇_d, q̈_d at t_k

    @property
    def t(self) -> float:
        """The time of the state, s."""
        return self.k * self.h

    @property
    def x(self) -> tuple[float, ...]:
        """The state (q, q̇), rad and rad/s."""
        return tuple(self.state.x.tolist())

    @property
    def q(self) -> np.ndarray:
        return self.state.x[:self.n].copy()

    @property
    def kernel(self) -> str:
        """Which kernel steps the arm: "compiled" or "python"."""
        return self.loop.kernel

    @property
    def running(self) -> bool:
        return self.status == "running"

    # ---- inputs ---------------------------------------------------------------------------------
    def change(self, sc: Scenario) -> list[str]:
        """Run ``sc`` from the next step on (gains, controller, β convention, u, noise, actuators,
        sampling…), keeping the state; returns the fields that changed. ``ValueError`` for a field
        of :data:`FIXED` (restart the run for those)."""
        changed = [f.name for f in dataclasses.fields(Scenario) if getattr(sc, f.name) != getattr(self.sc, f.name)]
        fixed = [name for name in changed if name in FIXED]
        if fixed:
            raise ValueError(f"{fixed[0]}: a live run keeps its robot, step and initial state; restart it to change them")
        changed = [name for name in changed if name != "duration"]  # a live run has no end
        if not changed:
            self.sc = sc
            return []
        was_measured = self.setup.measured
        self.setup = prepare(sc, arm=self.setup.arm)
        self.loop = loop_for(self.setup)
        self.noise.set(sc, self.k)
        self.measurement.set(sc, self.k)
        if self.setup.measured and not was_measured:  # the filter starts at the true state
            self.state.est[:] = self.state.x
        if sc.controller != self.sc.controller:  # a stateful law (the STA) starts with an empty integrator
            self.state.z[:] = 0.0
        self.sc = sc
        self.segments.append((self.k, sc))
        self.events.append(Event(self.t, "change", ", ".join(changed)))
        return changed

    def scenario_at(self, k: int) -> Scenario:
        """The scenario in force at step ``k``."""
        return [sc for start, sc in self.segments if start <= k][-1]

    def kick(self, joint: int, size: float, duration: float) -> None:
        """A torque pulse of ``size`` N·m on ``joint`` (0-based) for ``duration`` s from the next step."""
        if not 0 <= joint < self.n:
            raise ValueError(f"joint: must be 1 to {self.n}, got {joint + 1}")
        steps = max(1, int(round(duration / self.h)))
        self.kicks.append(Kick(joint, float(size), self.k, self.k + steps))
        self.events.append(Event(self.t, "kick", f"kick joint {joint + 1}: {size:g} N·m for {steps * self.h:g} s"))
        self.recovery = Recovery(self.t, end=(self.k + steps) * self.h)

    def drag(self, handle: np.ndarray | None, stiffness: float = 0.0) -> None:
        """Pull the tool towards ``handle`` (m) with a spring of ``stiffness`` K (N/m), from the
        next step; None releases it."""
        if handle is None:
            if self.spring is not None:
                self.events.append(Event(self.t, "drag", "drag released"))
                if self.recovery is not None and self.recovery.end is None:
                    self.recovery.end = self.t
            self.spring = None
            return
        if self.spring is None:
            self.events.append(Event(self.t, "drag", f"drag, K = {stiffness:g} N/m"))
            self.recovery = Recovery(self.t)
        self.spring = (np.asarray(handle, dtype=float), float(stiffness))

    def drag_force(self) -> np.ndarray:
        """F = K·(p_h − p(q)), N, at the present state (zero without a drag)."""
        if self.spring is None:
            return np.zeros(3)
        handle, stiffness = self.spring
        return stiffness * (handle - self.kinematics.position(self.q))

    def set_target(self, position: np.ndarray, mark: bool = True) -> IKResult:
        """Make the reference follow the tool target ``position`` (m): q* by inverse kinematics
        (from the previous target's angles), then :class:`Prefilter` from the present reference;
        ``mark``: log it as an event (a handle being dragged marks only the start of the drag)."""
        start = self.target_q if self.target_q is not None else self.last_ref[0]
        result = self.kinematics.solve(position, start)
        self.target_q = result.q
        if self.prefilter is None:
            self.prefilter = Prefilter(self.last_ref, result.q)
        else:
            self.prefilter.target = result.q.copy()
        if mark:
            self.events.append(Event(self.t, "target", result.status))
        return result

    # ---- stepping ---------------------------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """``steps`` RK4 steps (fewer if the run stops: see ``status``)."""
        while steps > 0 and self.running:
            s = min(steps, DRAG_HOLD if self.spring is not None else CHUNK)
            self._chunk(s)
            steps -= s

    def _reference(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows at t_k … t_k+s, rows at t_k + h/2 … ): arrays (s + 1, 3, dof) and (s, 3, dof)."""
        if self.prefilter is not None:
            out = self.prefilter.rows(self.k, s, self.h)
            return out[0::2], out[1::2]
        t0 = np.arange(self.k, self.k + s + 1) * self.h  # as simulate() computes them
        ref = np.stack(self.setup.reference(t0), axis=1)
        mid = np.stack(self.setup.reference(t0[:-1] + 0.5 * self.h), axis=1)
        return ref, mid

    def _external(self, s: int) -> np.ndarray | None:
        """τ_ext of steps k … k + s − 1 (N·m, (s, dof)), or None if nothing pushes the arm."""
        k = self.k
        self.kicks = [kick for kick in self.kicks if kick.end > k]
        if not self.kicks and self.spring is None:
            return None
        ext = np.zeros((s, self.n))
        for kick in self.kicks:
            a, b = max(kick.start, k) - k, min(kick.end, k + s) - k
            if b > a:
                ext[a:b, kick.joint] += kick.size
        if self.spring is not None:
            ext += self.kinematics.external_torque(self.q, self.drag_force())
        return ext

    def _chunk(self, s: int) -> None:
        k, n, sc = self.k, self.n, self.sc
        ref, mid = self._reference(s)
        w = self.noise.rows(k, s)
        ext = self._external(s)
        if ext is not None:
            w = w + ext
        hold = sc.hold_steps
        off = k % hold  # the kernel's step numbers: off … off + s − 1 (sampling at multiples of hold)
        noise = np.concatenate([np.repeat(w[:1], off, axis=0), w]) if off else np.ascontiguousarray(w)  # row of step off + i
        mrows = np.array(self.measurement.rows(k, s)) if self.setup.measured else None
        rec = Records(s, n)
        try:
            self.loop.run(off, s, self.state, np.ascontiguousarray(ref.transpose(1, 0, 2)),
                          np.ascontiguousarray(mid.transpose(1, 0, 2)), noise, 1.0, hold, mrows, rec)
            stopped = checkpoint(self.state.x, n, k + s, self.h, k + s, None, None, None)
        except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
            stopped = ("diverged", f"arithmetic overflow ({exc})")
        except (RuntimeError, ValueError) as exc:  # Pinocchio raises these on bad input
            stopped = ("error", f"{type(exc).__name__}: {exc}")
        done = rec.count
        block = dict(rec.arrays())
        block["qd"], block["vd"] = ref[:done, 0], ref[:done, 1]
        block["ext"] = ext[:done] if ext is not None else np.zeros((done, n))
        if stopped:
            done = _first_bad(block)
            block = {name: r[:done] for name, r in block.items()}
        self._window.append(k, block)
        self.k = k + s if not stopped else k + done
        self.last_ref = ref[s] if not stopped else ref[done]
        self._track_recovery(block, k)
        if stopped:
            self.status = stopped[0]
            self.message = f"{stopped[0]} at t = {self.t:.3f} s: {stopped[1]}"

    def _track_recovery(self, block: dict[str, np.ndarray], k0: int) -> None:
        """Update :attr:`recovery` with the new rows (|e| = |q − q_d| against the band)."""
        r = self.recovery
        if r is None or r.recovered is not None or not len(block["q"]):
            return
        t = (k0 + np.arange(len(block["q"]))) * self.h
        outside = np.max(np.abs(block["q"] - block["qd"]), axis=1) > self.sc.band
        r.left_band = r.left_band or bool(outside.any())
        for ti, out in zip(t, outside):
            if r.end is None or ti < r.end:
                continue
            if out:
                r.back_at = None
            elif r.back_at is None:
                r.back_at = float(ti)
            elif r.left_band and ti - r.back_at >= DWELL:
                r.recovered = r.back_at - r.start
                return

    # ---- outputs ----------------------------------------------------------------------------------
    def window(self, points: int | None = None) -> Result:
        """The last :data:`WINDOW` s as a :class:`~app.core.sim.simulate.Result` (copies; status ``running``
        or how the run stopped; ``tau`` = τ_cmd + noise + τ_ext, the torque the plant gets before
        friction); with ``points``, at most that many samples, evenly spread, first and last kept."""
        k, d = self._window.view()
        pick = thin(len(k), points) if points else slice(None)
        return self._result(k[pick].copy(), {name: a[pick].copy() for name, a in d.items()})

    def _result(self, k: np.ndarray, d: dict[str, np.ndarray]) -> Result:
        """Window rows (step indices ``k``, :data:`RECORDED` arrays ``d``) as a Result."""
        status = "running" if self.running else self.status
        return Result(self.sc, k * self.h, d["q"], d["v"], d["qd"], d["vd"], d["q"] - d["qd"], d["v"] - d["vd"], d["sigma"],
                      d["tau"], d["tau"] + d["w"], status, self.message)

    def external(self) -> np.ndarray:
        """τ_ext of the window's steps, (K, dof) N·m."""
        return self._window.view()[1]["ext"]

    def metrics(self) -> list[dict]:
        """Per joint over the window: ``iae`` (rad·s), ``tv`` (N·m) and the rest of
        :func:`app.core.sim.metrics.joint_metrics`, plus ``e_now``, ``sigma_now`` (the last |e|, |σ|)."""
        res = self._result(*self._window.view())
        if len(res.t) == 0:
            return [{"iae": 0.0, "tv": 0.0, "e_now": 0.0, "sigma_now": 0.0} for _ in range(self.n)]
        rows = joint_metrics(res.t, res.e, res.sigma, res.tau_cmd, self.sc.band, status=res.status)
        for j, row in enumerate(rows):
            row["e_now"], row["sigma_now"] = float(abs(res.e[-1, j])), float(abs(res.sigma[-1, j]))
        return rows

    def recent_events(self) -> list[Event]:
        """The events within the window (older ones are forgotten)."""
        start = self.t - self._window.capacity * self.h
        self.events = [e for e in self.events if e.t >= start]
        return list(self.events)


def default_kick(arm: Arm) -> float:
    """A kick size for ``arm`` (N·m, two significant digits): M₁₁(q0)·KICK_SPEED/KICK_TIME, the
    torque that changes joint 1's speed by about 1 rad/s in 50 ms (M of the nominal model)."""
    size = float(arm.nominal.mass_matrix(np.array(arm.spec.q0))[0, 0]) * KICK_SPEED / KICK_TIME
    return float(f"{size:.2g}")


def _first_bad(block: dict[str, np.ndarray]) -> int:
    """The number of rows before the first diverged or non-finite one (as simulate's records are trimmed)."""
    finite = np.all(np.isfinite(block["sigma"]), axis=1) & np.all(np.isfinite(block["tau"]), axis=1)
    inside = np.all(np.abs(block["q"]) <= Q_LIMIT, axis=1) & np.all(np.abs(block["v"]) <= V_LIMIT, axis=1)
    bad = np.flatnonzero(~(finite & inside))
    return int(bad[0]) if bad.size else len(block["q"])


@dataclass
class Pacer:
    """Real-time pacing: the simulated time follows the wall clock × ``speed`` (0.1–1), and a loop
    that cannot keep up is slowed down instead of owing ever more steps.

    :meth:`due` (at wall time ``now``, s) returns the steps to run now: those that bring the
    simulation to speed × (now − anchor), at most ``max_lag`` s of simulated time; when it had to
    cut, the anchor moves (the backlog is dropped) and :attr:`behind` says so. :attr:`rate`
    is the achieved speed (simulated s per wall s) over about the last second."""

    dt: float
    speed: float = 1.0
    max_lag: float = 0.1  # s of simulated time one call may ask for at the most
    behind: bool = False
    rate: float = 0.0
    _anchor: tuple[float, float] | None = None  # (wall time, simulated time)
    _marks: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not 0.1 <= self.speed <= 1.0:  # (NaN too: due() would raise in the loop)
            raise ValueError(f"speed: must be in [0.1, 1], got {self.speed!r}")

    def set_speed(self, speed: float, now: float, sim_t: float) -> None:
        if not 0.1 <= speed <= 1.0:
            raise ValueError(f"speed: must be in [0.1, 1], got {speed!r}")
        self.speed = float(speed)
        self._anchor = (now, sim_t)

    def due(self, now: float, sim_t: float) -> int:
        """The steps to run at wall time ``now`` from simulated time ``sim_t``."""
        if self._anchor is None:
            self._anchor = (now, sim_t)
        wall0, sim0 = self._anchor
        goal = sim0 + self.speed * (now - wall0)
        owed = goal - sim_t
        cap = self.max_lag * self.speed
        self.behind = owed > cap
        if self.behind:  # drop the backlog: from here on the clock starts again
            owed = cap
            self._anchor = (now, sim_t + cap)
        return max(0, int(round(owed / self.dt)))

    def mark(self, now: float, sim_t: float) -> None:
        """Record (wall, simulated) time after a step batch, for :attr:`rate`."""
        self._marks.append((now, sim_t))
        while len(self._marks) > 2 and now - self._marks[0][0] > 1.0:
            self._marks.pop(0)
        (w0, s0), (w1, s1) = self._marks[0], self._marks[-1]
        self.rate = (s1 - s0) / (w1 - w0) if w1 > w0 else self.speed

    def reset(self) -> None:
        self._anchor, self._marks, self.behind = None, [], False
