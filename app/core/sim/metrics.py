"""Performance metrics of a run, per joint (the columns of the paper's Tables I and II, and more).

The paper does not define its metrics (docs/paper-notes.md, print error 4); ours are, on the
recorded samples t_0 = 0 … t_K = T (step dt):

* ``iae``   = ∫₀ᵀ |e| dt (trapezoid), rad·s — integrated absolute tracking error;
* ``tv``    = Σ_k |τ_{k+1} − τ_k| of the actuators' torque τ_cmd, N·m — total variation (the
  paper's measure of chattering);
* ``l2``    = sqrt(∫₀ᵀ τ² dt) of τ_cmd, N·m·s^½ — the "2-norm" (control energy);
* ``t_sigma``, ``t_e`` = the first time after which |σ|, |e| stay ≤ ``band`` (default 0.01)
  until T, s — and only if they then stay inside for at least the *dwell* :func:`dwell`
  (0.5 s, or a tenth of a shorter run) before T; else ``inf`` (never settled within the run);
* ``max_tau`` = max |τ_cmd|, N·m;
* ``at_limit`` = the share of samples (0 … 1) at which |τ_cmd| reaches the joint's effort limit
  (the URDF's; with saturation on, the time spent saturated);
* ``v_ratio`` = max |q̇| / the joint's velocity limit (> 1: the URDF limit was exceeded);
* ``t_max_tau`` = the time of ``max_tau``, s (0 in every paper and opening case: see below).

Effort that sees the transient (:data:`EFFORT_KEYS`). Every case starts with an error e(0) ≠ 0 at
rest (ė(0) = 0) on a reference without a prefilter, so the controller's first sample commands a
torque step set by e(0) and the gains alone, before the arm has moved: ``max_tau`` is that step
(the opening 2-link case: 70.65 N·m at t = 0, the braking bump of the motion 62.4 N·m at 0.26 s).
``max_tau`` keeps its meaning, *peak |τ| including the t = 0 step*; two measures look past it:

* ``peak_transient`` = max |τ_cmd,j(t)| over t ≥ ``t_transient``, N·m — the *transient peak*,
  with ``t_peak_transient`` its time (s, a marker on the τ plot). ``t_transient`` (s, the same
  for every joint of a run) is the first sample at which the arm has covered
  :data:`TRANSIENT_FALL` (10 %) of its initial error, ‖e(t)‖ ≤ 0.9·‖e(0)‖ (Euclidean norm over
  the joints, rad): from there the arm is moving under feedback, and the torque is the motion's,
  not the step's. It is 0 when e(0) = 0 (no step) and ∞ when the error never falls by 10 %
  within the run (then no transient can be told from the step, and ``peak_transient`` is taken
  over the whole run: ``max_tau``, never an understatement). Why a fraction of the error and not
  a stated time (say 0.05 s): an effort match scales the gains by c, which scales the transient's
  time; a cut at a fixed share of the error's fall cuts the same part of every such transient, a
  fixed time does not. Why the error and not σ: σ is each law's own surface (SMC s = ė + λe,
  the TSM's σ = e + b·sig(ė)^γ), e is common to all, so A and B are cut by the same rule;
* ``rms_feedback`` = sqrt(∫₀ᵀ (τ_cmd,j − τ_ff,j)² dt / T), N·m — the RMS of the *feedback part*,
  τ_ff(t) = M̂(q_d)q̈_d + Ĉ(q_d, q̇_d)q̇_d + Ĝ(q_d) the controller's nominal inverse dynamics along
  the reference (what any law that tracks q_d exactly with the nominal model commands: every
  law here gives τ = τ_ff at e = ė = 0). The RMS of τ itself mostly measures holding the arm up
  against gravity, the same for any controller (the PUMA's opening case: RMS τ 8.92 N·m over its
  three joints, while the nominal gravity alone has an RMS of 6.99 along q_d and τ_ff of 7.46;
  its feedback part: 5.94); the feedback part is what the law spends on the error and the model
  mismatch (the STA's integrator z included: it is feedback). Without a
  feed-forward (``feedforward=None``: live windows) τ_ff is taken as 0.

Why not the alternatives: the peak of the feedback part still sits at t = 0 (the step *is*
feedback on e(0)); a peak after a fixed time is not invariant under a gain scaling (above); the
RMS of the transient window alone would make ``rms_feedback`` depend on a cut it does not need
(an RMS is not dominated by one sample).

A diverged run's metrics describe its records up to the divergence; the status says so, and
displays must not compare them with a finished run's (:func:`comparable`).

*Bounds* (:meth:`Accumulator.bounds`): what the first k samples of a run say about the metrics
it will have once finished, each key a lower bound of its final value: IAE, TV, the 2-norm, peak
|τ| and max |q̇| only grow with more samples (sums of terms ≥ 0, maxima); the share at the limit
is bounded by the samples at the limit so far over the finished run's samples; a settling time
is at least the time of the sample after the last one outside the band so far (a later sample
outside only moves it later), and ∞ once the run's end is nearer than the dwell (no later start
can dwell either). A stop rule (:func:`app.core.sim.batch.simulate_batch`) reads them.
"""
from __future__ import annotations

import math

import numpy as np

from ..model.dynamics import Limits

METRIC_KEYS = ("iae", "tv", "l2", "t_sigma", "t_e", "max_tau", "at_limit", "v_ratio")  # the table's metrics
EFFORT_KEYS = ("peak_transient", "rms_feedback")  # effort that sees the transient (module docstring), N·m
TIME_KEYS = ("t_max_tau", "t_transient", "t_peak_transient")  # where the peaks are (s): markers on the τ plot
TRANSIENT_FALL = 0.1  # the share of ‖e(0)‖ the arm must have covered for its torque to count as the transient's
DWELL = 0.5  # s a signal must stay inside the band before the end of the run to count as settled
SLACK = 1e-9  # relative: how far outside the band a sample of Accumulator.add_block must be to count as outside


def dwell(duration: float) -> float:
    """The minimum time in the band that a settling time needs: 0.5 s, or 10 % of runs < 5 s."""
    return min(DWELL, 0.1 * duration)


def settle_time(t: np.ndarray, x: np.ndarray, band: float, min_dwell: float | None = None) -> float:
    """First time after which |x| ≤ band for the rest of the record, s; ``inf`` if the record
    ends outside the band or stays inside for less than ``min_dwell`` (default
    :func:`dwell` of the record's length) before its end. A NaN sample is outside the band."""
    if len(t) == 0:
        return math.inf
    outside = np.flatnonzero(~(np.abs(x) <= band))
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= len(t):
        return math.inf
    start = float(t[last + 1])
    need = dwell(float(t[-1] - t[0])) if min_dwell is None else min_dwell
    return start if float(t[-1]) - start >= need - 1e-12 else math.inf


def transient_start(t: np.ndarray, e: np.ndarray, fall: float = TRANSIENT_FALL) -> tuple[int, float]:
    """(k, t*): t* (s) the time at which ‖e(t)‖ first reaches (1 − ``fall``)·‖e(0)‖, the start of
    the transient (module docstring), linear between the samples k − 1 and k around it (so that
    the transient peak moves continuously with the gains, not by a sample at a time); k the first
    sample at or after t*. (0, 0.0) when e(0) = 0; (0, ∞) when the error never falls that far (the
    peak is then taken over the whole run). ``e`` is (K, dof), rad."""
    if len(t) == 0:
        return 0, math.inf
    norm = np.sqrt(np.sum(np.asarray(e, dtype=float) ** 2, axis=1))
    if not norm[0] > 0.0:
        return 0, 0.0
    level = (1.0 - fall) * norm[0]
    inside = np.flatnonzero(norm <= level)  # NaN (a diverged run) is never inside
    if not inside.size:
        return 0, math.inf
    k = int(inside[0])  # ≥ 1: norm[0] > level
    w = (norm[k - 1] - level) / (norm[k - 1] - norm[k])  # in (0, 1]
    return k, float(t[k - 1] + w * (t[k] - t[k - 1]))


def transient_peak(t: np.ndarray, tau: np.ndarray, k: int, t_star: float) -> tuple[float, float]:
    """(max |τ| over t ≥ t*, N·m; its time, s) of one joint's torque record ``tau`` (K,), the
    torque at t* taken linearly between its samples; k, t* of :func:`transient_start` (t* = ∞:
    the whole record)."""
    if len(tau) == 0:
        return 0.0, 0.0
    if not math.isfinite(t_star) or k == 0:
        i = int(np.argmax(np.abs(tau)))
        return float(abs(tau[i])), float(t[i])
    i = k + int(np.argmax(np.abs(tau[k:])))
    w = (t_star - t[k - 1]) / (t[k] - t[k - 1])
    at_start = abs(tau[k - 1] + w * (tau[k] - tau[k - 1]))
    return (float(at_start), t_star) if at_start > abs(tau[i]) else (float(abs(tau[i])), float(t[i]))


def joint_metrics(
    t: np.ndarray,
    e: np.ndarray,
    sigma: np.ndarray,
    tau: np.ndarray,
    band: float,
    v: np.ndarray | None = None,
    limits: Limits | None = None,
    status: str = "ok",
    feedforward: np.ndarray | None = None,
) -> list[dict]:
    """One dict per joint with :data:`METRIC_KEYS`, :data:`EFFORT_KEYS` and :data:`TIME_KEYS`;
    arrays are (K, dof), ``t`` is (K,); ``feedforward`` the rows of τ_ff(t_k) (N·m, module
    docstring; None: 0). Without ``limits`` (or ``v``) the limit metrics are 0."""
    out = []
    start, t_start = transient_start(t, e)
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    for j in range(e.shape[1]):
        tj = tau[:, j]
        fb = tj - feedforward[: len(tj), j] if feedforward is not None else tj  # τ − τ_ff(q_d): the feedback part
        peak_at = int(np.argmax(np.abs(tj))) if len(tj) else 0
        peak_tr, t_peak_tr = transient_peak(t, tj, start, t_start)
        row = {
            "iae": float(np.trapezoid(np.abs(e[:, j]), t)) if len(t) > 1 else 0.0,
            "tv": float(np.sum(np.abs(np.diff(tj)))),
            "l2": float(math.sqrt(np.trapezoid(tj * tj, t))) if len(t) > 1 else 0.0,
            "t_sigma": settle_time(t, sigma[:, j], band),
            "t_e": settle_time(t, e[:, j], band),
            "max_tau": float(np.abs(tj[peak_at])) if len(tj) else 0.0,
            "at_limit": 0.0,
            "v_ratio": 0.0,
            "peak_transient": peak_tr,
            "rms_feedback": float(math.sqrt(np.trapezoid(fb * fb, t) / span)) if span > 0 else 0.0,
            "t_max_tau": float(t[peak_at]) if len(tj) else 0.0,
            "t_transient": t_start,
            "t_peak_transient": t_peak_tr,
        }
        if limits is not None and len(tj):
            row["at_limit"] = float(np.mean(np.abs(tj) >= limits.effort[j] * (1.0 - 1e-12)))
            if v is not None:
                row["v_ratio"] = float(np.max(np.abs(v[:, j])) / limits.velocity[j])
        if status == "diverged":  # a diverged run never settled
            row["t_sigma"] = row["t_e"] = math.inf
        out.append(row)
    return out


class Accumulator:
    """The metrics of many runs at once, accumulated sample by sample (the batch engine keeps no
    time series: memory O(runs × dof)). Same definitions as :func:`joint_metrics`, which a test
    checks: feed :meth:`add` the samples k = 0, 1, … (arrays (runs, dof)) and ``alive`` (runs,),
    the runs whose sample k exists; ``feedforward`` the rows τ_ff(t_k) (N·m) shared by the runs."""

    def __init__(self, runs: int, dof: int, dt: float, band: float, limits: Limits | None = None,
                 feedforward: np.ndarray | None = None):
        shape = (runs, dof)
        self.dt, self.band, self.limits, self.feedforward = dt, band, limits, feedforward
        self.count = np.zeros(runs, dtype=int)
        self.abs_e = np.zeros(shape)  # Σ|e| (trapezoid: first and last halved at the end)
        self.first_e = np.zeros(shape)
        self.last_e = np.zeros(shape)
        self.tau2 = np.zeros(shape)
        self.first_t2 = np.zeros(shape)
        self.last_t2 = np.zeros(shape)
        self.fb2 = np.zeros(shape)  # Σ(τ − τ_ff)², trapezoid as above
        self.first_fb2 = np.zeros(shape)
        self.last_fb2 = np.zeros(shape)
        self.tv = np.zeros(shape)
        self.prev = np.zeros(shape)
        self.peak = np.zeros(shape)
        self.peak_k = np.zeros(shape, dtype=int)
        self.e0 = np.zeros(runs)  # ‖e(0)‖ per run
        self.prev_norm = np.zeros(runs)  # ‖e‖ at the previous sample
        self.start_k = np.full(runs, -1)  # the transient's first sample (-1: not yet)
        self.t_star = np.full(runs, math.inf)  # its start t*, s (transient_start)
        self.peak_tr = np.zeros(shape)
        self.peak_tr_t = np.zeros(shape)  # s
        self.vpeak = np.zeros(shape)
        self.at = np.zeros(shape)
        self.out_s = np.full(shape, -1)  # last sample index outside the band
        self.out_e = np.full(shape, -1)

    def add(self, k: int, e: np.ndarray, sigma: np.ndarray, tau: np.ndarray, v: np.ndarray, alive: np.ndarray) -> None:
        a = alive[:, None]
        ae, t2 = np.abs(e), tau * tau
        fb = tau - self.feedforward[k] if self.feedforward is not None else tau
        f2 = fb * fb
        at_first = (self.count == 0) & alive
        first = at_first[:, None]
        self.first_e = np.where(first, ae, self.first_e)
        self.first_t2 = np.where(first, t2, self.first_t2)
        self.first_fb2 = np.where(first, f2, self.first_fb2)
        self.abs_e += np.where(a, ae, 0.0)
        self.tau2 += np.where(a, t2, 0.0)
        self.fb2 += np.where(a, f2, 0.0)
        self.last_e = np.where(a, ae, self.last_e)
        self.last_t2 = np.where(a, t2, self.last_t2)
        self.last_fb2 = np.where(a, f2, self.last_fb2)
        before = self.prev
        self.tv += np.where(a & ~first, np.abs(tau - self.prev), 0.0)
        self.prev = np.where(a, tau, self.prev)
        at = np.abs(tau)
        higher = a & (first | (at > self.peak))  # the first sample of the largest |τ|, as np.argmax
        self.peak = np.where(higher, at, self.peak)
        self.peak_k = np.where(higher, k, self.peak_k)
        norm = np.sqrt(np.sum(e * e, axis=1))
        self.e0 = np.where(at_first, norm, self.e0)
        level = (1.0 - TRANSIENT_FALL) * self.e0
        none = ~(self.e0 > 0.0)  # no initial error: the transient is the whole run
        starts = alive & (self.start_k < 0) & (none | (norm <= level))
        with np.errstate(divide="ignore", invalid="ignore"):  # the crossing between k − 1 and k, as transient_start
            w = np.where(none | at_first, 1.0, (self.prev_norm - level) / (self.prev_norm - norm))
        t_star = np.where(none, k * self.dt, (k - 1 + w) * self.dt)
        at_star = np.abs(before + w[:, None] * (tau - before))  # |τ(t*)|, linear between the samples
        self.start_k = np.where(starts, k, self.start_k)
        self.t_star = np.where(starts, t_star, self.t_star)
        begin = starts[:, None] & ~none[:, None] & (at_star > at)  # the value at t* beats sample k's
        self.peak_tr = np.where(starts[:, None], np.where(begin, at_star, at), self.peak_tr)
        self.peak_tr_t = np.where(starts[:, None], np.where(begin, t_star[:, None], k * self.dt), self.peak_tr_t)
        higher = a & (self.start_k >= 0)[:, None] & ~starts[:, None] & (at > self.peak_tr)
        self.peak_tr = np.where(higher, at, self.peak_tr)
        self.peak_tr_t = np.where(higher, k * self.dt, self.peak_tr_t)
        self.prev_norm = np.where(alive, norm, self.prev_norm)
        self.vpeak = np.where(a, np.maximum(self.vpeak, np.abs(v)), self.vpeak)
        if self.limits is not None:
            self.at += a & (np.abs(tau) >= np.array(self.limits.effort) * (1.0 - 1e-12))
        self.out_s = np.where(a & ~(np.abs(sigma) <= self.band), k, self.out_s)  # NaN: outside, as settle_time
        self.out_e = np.where(a & ~(np.abs(e) <= self.band), k, self.out_e)
        self.count += alive

    def add_block(self, k: int, e: np.ndarray, sigma: np.ndarray, tau: np.ndarray, v: np.ndarray) -> None:
        """The samples k … k + B − 1 of every run at once (arrays (B, runs, dof), every run
        alive), for :meth:`bounds` of records whose final metrics :func:`joint_metrics` computes
        (their errors may differ from ours in the last bits): a sample counts as outside the band
        only when it is outside by more than :data:`SLACK` relative (or NaN), so that the last
        sample outside is never later than the final metrics' one."""
        n = len(e)
        if n == 0:
            return
        shape = self.abs_e.shape
        self._transient_block(k, e, tau)
        # each (runs·dof, B), contiguous: NumPy reduces a long last axis many times faster than a long first one
        e, sigma, tau, v = (np.ascontiguousarray(np.reshape(x, (n, -1)).T) for x in (e, sigma, tau, v))
        ae, at, t2 = np.abs(e), np.abs(tau), tau * tau
        first = (self.count == 0)[:, None]
        flat = lambda x: x.reshape(shape)  # noqa: E731
        self.first_e = np.where(first, flat(ae[:, 0]), self.first_e)
        self.first_t2 = np.where(first, flat(t2[:, 0]), self.first_t2)
        self.abs_e += flat(ae.sum(axis=1))
        self.tau2 += flat(t2.sum(axis=1))
        self.last_e, self.last_t2 = flat(ae[:, -1]), flat(t2[:, -1])
        self.tv += flat(np.abs(np.diff(tau, axis=1)).sum(axis=1)) + np.where(first, 0.0, np.abs(flat(tau[:, 0]) - self.prev))
        self.prev = flat(tau[:, -1])
        self.peak = np.maximum(self.peak, flat(at.max(axis=1)))
        self.vpeak = np.maximum(self.vpeak, flat(np.abs(v).max(axis=1)))
        if self.limits is not None:
            self.at += np.sum(at.reshape(*shape, n) >= np.array(self.limits.effort)[:, None] * (1.0 - 1e-12), axis=2)
        band = self.band * (1.0 + SLACK)
        for name, x in (("out_s", sigma), ("out_e", e)):
            out = ~(np.abs(x) <= band)
            last = k + n - 1 - np.argmax(out[:, ::-1], axis=1)
            setattr(self, name, np.where(flat(out.any(axis=1)), flat(last), getattr(self, name)))
        self.count += n

    def _transient_block(self, k: int, e: np.ndarray, tau: np.ndarray) -> None:
        """(:meth:`add_block`, arrays (B, runs, dof).) Where each run's transient begins (its first
        sample k with ‖e_k‖ ≤ (1 − :data:`TRANSIENT_FALL`)·‖e_0‖) and the largest |τ| of the
        samples from there on: a lower bound of the transient peak (the finished run's adds |τ(t*)|
        between two samples), so that a limit on it stops a racing run as soon as it is broken."""
        norm = np.sqrt(np.sum(e * e, axis=2))  # (B, runs)
        if k == 0:
            self.e0 = norm[0].copy()
        level = (1.0 - TRANSIENT_FALL) * self.e0
        none = ~(self.e0 > 0.0)
        below = (norm <= level[None, :]) | none[None, :]
        fresh = (self.start_k < 0) & below.any(axis=0)
        self.start_k = np.where(fresh, k + np.argmax(below, axis=0), self.start_k)
        started = self.start_k >= 0
        if not started.any():
            return
        after = np.arange(len(e))[:, None] >= (self.start_k - k)[None, :]  # (B, runs): at or after the start
        peak = np.max(np.where(after[:, :, None], np.abs(tau), 0.0), axis=0)  # (runs, dof)
        self.peak_tr = np.where(started[:, None], np.maximum(self.peak_tr, peak), self.peak_tr)

    def metrics(self, r: int, status: str = "ok") -> list[dict]:
        """The metrics of run ``r`` (one dict per joint, as :func:`joint_metrics`)."""
        k = int(self.count[r])
        out = []
        for j in range(self.abs_e.shape[1]):
            row = self._sums(r, j, k, k)
            row["t_sigma"] = self._settle(int(self.out_s[r, j]), k)
            row["t_e"] = self._settle(int(self.out_e[r, j]), k)
            row["at_limit"] = float(self.at[r, j] / k) if self.limits is not None and k else 0.0
            if status == "diverged":
                row["t_sigma"] = row["t_e"] = math.inf
            out.append(row)
        return out

    def bounds(self, r: int, samples: int) -> list[dict]:
        """Lower bounds of the metrics run ``r`` will have once it has ``samples`` samples (its
        finished length), from the samples so far (module docstring, "Bounds"): one dict per
        joint with the keys of :func:`joint_metrics`, each ≤ the finished run's value."""
        k = int(self.count[r])
        end = (samples - 1) * self.dt
        need = dwell(end) - 1e-12 - 1e-9  # (settle_time's tolerance, and a nanosecond for the rounding of t)
        out = []
        for j in range(self.abs_e.shape[1]):
            row = self._sums(r, j, k, samples, bound=True)
            for key, last in (("t_sigma", self.out_s[r, j]), ("t_e", self.out_e[r, j])):
                start = (int(last) + 1) * self.dt
                row[key] = start if end - start >= need else math.inf
            row["at_limit"] = float(self.at[r, j] / samples) if self.limits is not None else 0.0
            out.append(row)
        return out

    def _sums(self, r: int, j: int, k: int, samples: int, bound: bool = False) -> dict[str, float]:
        """The keys of run ``r``, joint ``j`` that its ``k`` samples give at once (all but the
        settling times and the share at the limit), for a run of ``samples`` samples in all. With
        ``bound``: lower bounds of the finished run's values (:meth:`bounds`): the RMS of the
        feedback part over the whole run's length; the transient peak so far once the transient has
        begun, else 0 (it may begin later, or never: then it is the whole run's peak, not below 0);
        the peaks' times 0. Records fed by :meth:`add_block` have no feedback part: its bound is 0
        there, which holds."""
        dt = self.dt
        trap = lambda total, a, b: dt * (total - 0.5 * (a + b)) if k > 1 else 0.0  # noqa: E731
        started = self.start_k[r] >= 0
        tr = (self.peak_tr[r, j], self.peak_tr_t[r, j]) if started else (self.peak[r, j], self.peak_k[r, j] * dt)
        span = (samples - 1) * dt
        row = {
            "iae": float(trap(self.abs_e[r, j], self.first_e[r, j], self.last_e[r, j])),
            "tv": float(self.tv[r, j]),
            "l2": float(math.sqrt(max(trap(self.tau2[r, j], self.first_t2[r, j], self.last_t2[r, j]), 0.0))),
            "max_tau": float(self.peak[r, j]),
            "v_ratio": float(self.vpeak[r, j] / self.limits.velocity[j]) if self.limits is not None else 0.0,
            "rms_feedback": float(math.sqrt(max(trap(self.fb2[r, j], self.first_fb2[r, j], self.last_fb2[r, j]), 0.0) / span))
            if k > 1 and span > 0 else 0.0,
            "peak_transient": float(tr[0]) if started or not bound else 0.0,
            "t_max_tau": float(self.peak_k[r, j] * dt),
            "t_transient": float(self.t_star[r]) if started else math.inf,
            "t_peak_transient": float(tr[1]),
        }
        if bound:
            row.update(t_max_tau=0.0, t_transient=0.0, t_peak_transient=0.0)
        return row

    def _settle(self, last: int, count: int) -> float:
        """:func:`settle_time` from the last sample outside the band and the number of samples."""
        if count == 0 or last + 1 >= count:
            return math.inf
        start = (last + 1) * self.dt
        end = (count - 1) * self.dt
        return start if end - start >= dwell(end) - 1e-12 else math.inf


OVER_JOINTS = {"iae": sum, "tv": sum, "t_e": max, "max_tau": max, "peak_transient": max}  # how a run's joints combine


def over_joints(metrics: list[dict], status: str = "ok", keys: tuple[str, ...] = tuple(OVER_JOINTS)) -> dict[str, float]:
    """A run summarised over its joints, as the gain maps, studies and tunings compare runs
    (``keys`` of :data:`OVER_JOINTS`): ``iae`` and ``tv`` summed, ``t_e``, ``max_tau`` and
    ``peak_transient`` of the slowest / most loaded joint; all ∞ for a run that did not finish (``status`` not "ok")."""
    if status != "ok":
        return dict.fromkeys(keys, math.inf)
    return {k: OVER_JOINTS[k](m[k] for m in metrics) for k in keys}


def comparable(status: str) -> bool:
    """Whether a run's metrics may be compared with another's (only a finished run's)."""
    return status == "ok"


def sliding_time(e0: float, b: float, gamma: float) -> float:
    """Time for e to reach 0 on σ = e + b·sig(ė)^γ = 0 from e0, s.

    On σ = 0, ė = −sig(e/b)^(1/γ); separating variables, ∫ |e|^(−1/γ) de = b^(−1/γ) dt gives
    T = γ/(γ−1)·b^(1/γ)·|e0|^((γ−1)/γ) (finite, since 1/γ < 1)."""
    return gamma / (gamma - 1.0) * b ** (1.0 / gamma) * abs(e0) ** ((gamma - 1.0) / gamma)


def manifold_velocity(e: np.ndarray, b: float, gamma: float) -> np.ndarray:
    """ė on the sliding manifold σ = e + b·sig(ė)^γ = 0: ė = −sig(e/b)^(1/γ) (rad/s)."""
    e = np.asarray(e, dtype=float)
    return -np.sign(e) * np.abs(e / b) ** (1.0 / gamma)


def manifold_for(scenario, joint: int, e: np.ndarray) -> np.ndarray:
    """ė on the controller's surface σ = 0 for joint ``joint`` (the line a phase portrait shows):
    TSM: −sig(e/b)^(1/γ); SMC and super-twisting: −λe; computed torque: −(kp/kd)e."""
    if scenario.controller in ("tsm", "tsm_discontinuous"):
        return manifold_velocity(e, scenario.b[joint], scenario.gamma)
    if scenario.controller in ("smc", "sta"):
        return -scenario.lam[joint] * np.asarray(e, dtype=float)
    return -(scenario.kp[joint] / scenario.kd[joint]) * np.asarray(e, dtype=float)
