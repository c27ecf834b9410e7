"""Compare mode: two controllers (or two gain sets) on the same scenario, fairly.

Case B keeps its own controller side (controller, β convention, switching, gains, control
mode, velocity estimate); everything that defines the *situation* is taken from A
(:data:`CONDITIONS`), so both runs face the same robot, plant, actuators, noise sequence and
horizon. Lower is better for every metric; a run that did not finish (diverged) is never the
better one (:func:`better`).

"Better" mixes accuracy and effort: a controller with larger gains tracks better *and* pushes
harder. :func:`match_effort` scales B's gains by one factor c until B uses the same torque as A,
so that the comparison is at equal effort: k1, k2 × c for the sliding-mode laws (their reaching
speed), kp × c², kd × c for computed torque (its natural frequency × c, the same damping ratio),
α × c, β × c² for the super-twisting algorithm (its homogeneity: with (cα, c²β) the surface's
transient s(t) from a given s(0) runs c times faster, s_c(t) = s(c·t), z_c = c·z; λ, the surface,
is kept as the sliding-mode laws keep theirs).

Which torque (:data:`EFFORTS`, the measures of :mod:`app.core.sim.metrics`): ``"peak"`` is the
*transient* peak, max_j of the peak |τ_j| after the initial error step (``peak_transient``: from
the first sample at which the arm has covered 10 % of its initial error). Every case starts at
rest off its reference, so the peak of the whole run is the torque step at t = 0, set by e(0) and
the gains before the arm moves (the opening 2-link case: 70.65 N·m at t = 0 for TSM, STA and
SMC alike within 1 %, while their transient peaks differ, 62.4 / 65.9 / 57.5); matching on it
matches that step, not the motion; ``"peak_all"`` keeps that measure for who wants it. ``"rms"``
is the RMS of the *feedback* part, sqrt(Σ_j ∫(τ_j − τ_ff,j)² dt / T) with τ_ff the nominal inverse
dynamics along q_d (``rms_feedback``): the RMS of τ itself is mostly the torque that holds the
arm against gravity, the same for any law that tracks (``"rms_all"`` keeps it).

The effort need not grow monotonically with c (a weak law that lets the error linger costs
torque too: computed torque's RMS on the clean PUMA falls, then rises, as c grows), so the
search is a bracket and a bisection (:func:`search_factor`): B's effort on a log grid of c over
[1/30, 30], the bracket of the target on a rising part nearest to c = 1 (where more gain is more
effort), then regula falsi (Illinois) on (log c, log effort) inside it; when the target lies
outside what B reaches on the grid, the match says so (:attr:`EffortMatch.why`) and keeps the
closest gains.

The effort is measured where it is true (:func:`matched`): for continuous control the
fixed-step RK4 misstates the torque near σ = 0 (its TV and 2-norm measure the integrator: with
the printed β the clean PUMA's RK4 RMS is 12.85 N·m against 8.28 continuous-time; the peak of a
ρ = 0.2 run is 18 % high), so A's effort is that of the continuous-time solution
(:func:`app.core.sim.accurate.simulate_accurate`), B's gains are searched with the fast fixed step
toward that target, and B's continuous-time effort at the gains found is checked, and corrected
by a safeguarded secant on (log c, log effort) — regula falsi once two continuous-time runs
bracket the target — where it misses. Sampled control's fixed-step torque is the held one,
exact: no correction. :class:`EffortMatch` keeps the target and the effort reached, so a missed
match is said, not hidden.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..scenario.definition import CONDITIONS, Scenario

EFFORTS: dict[str, str] = {  # kind -> its name (what a menu and the compare row say)
    "peak": "transient peak |τ|",
    "peak_all": "peak |τ| incl. the t = 0 step",
    "rms": "RMS of the feedback τ − τ_ff",
    "rms_all": "RMS τ (gravity included)",
}
GRID = tuple(float(c) for c in np.geomspace(1.0 / 30.0, 30.0, 13))  # the factors c a match first tries


def same_conditions(b: Scenario, a: Scenario) -> Scenario:
    """B's controller and gains in A's situation (``ValueError`` if B's gains do not fit A's robot)."""
    return dataclasses.replace(b, **{name: getattr(a, name) for name in CONDITIONS})


def better(a: float, b: float, rel: float = 1e-9, a_ok: bool = True, b_ok: bool = True) -> str:
    """'A', 'B' or '' (a tie, within ``rel``) for two values of a lower-is-better metric;
    ``a_ok``/``b_ok`` False for a run that did not finish: it is never the better one."""
    if not (a_ok and b_ok):
        return "A" if a_ok else ("B" if b_ok else "")
    if math.isinf(a) or math.isinf(b):
        return "" if math.isinf(a) and math.isinf(b) else ("B" if math.isinf(a) else "A")
    if abs(a - b) <= rel * max(abs(a), abs(b)):
        return ""
    return "A" if a < b else "B"


def effort(metrics: list[dict], duration: float, kind: str = "peak") -> float:
    """A run's torque effort of ``kind`` (:data:`EFFORTS`), N·m: ``peak`` = max_j peak_transient_j,
    ``peak_all`` = max_j max|τ_j| (the t = 0 step included), ``rms`` = sqrt(Σ_j rms_feedback_j²)
    (the feedback part, τ − τ_ff), ``rms_all`` = sqrt(Σ_j l2_j² / T) (``duration`` T, s)."""
    if kind not in EFFORTS:
        raise ValueError(f"effort: must be one of {', '.join(EFFORTS)}, got {kind!r}")
    if kind == "peak":
        return max(m["peak_transient"] for m in metrics)
    if kind == "peak_all":
        return max(m["max_tau"] for m in metrics)
    if kind == "rms":
        return math.sqrt(sum(m["rms_feedback"] ** 2 for m in metrics))
    return math.sqrt(sum(m["l2"] ** 2 for m in metrics) / duration)


def scaled(sc: Scenario, c: float) -> Scenario:
    """``sc`` with its effort gains scaled by ``c`` (see the module docstring)."""
    mul = lambda v, f: tuple(x * f for x in v)  # noqa: E731
    if sc.controller == "ctc":
        return dataclasses.replace(sc, kp=mul(sc.kp, c * c), kd=mul(sc.kd, c))
    if sc.controller == "sta":
        return dataclasses.replace(sc, sta_alpha=mul(sc.sta_alpha, c), sta_beta=mul(sc.sta_beta, c * c))
    return dataclasses.replace(sc, k1=mul(sc.k1, c), k2=mul(sc.k2, c))


def match_effort(b: Scenario, target: float, kind: str = "peak", run: Callable[[list[Scenario]], list] | None = None,
                 tol: float = 0.02) -> tuple[Scenario, float]:
    """(B with its gains scaled so that its ``kind`` effort is ``target`` N·m, the effort reached),
    on the fixed step (:func:`search_factor`; ``run(scenarios) -> list of metrics`` runs many
    scenarios at once, default: the batch engine for continuous control, else one by one). Within
    ``tol`` relative, or the closest gains tried when the target is out of reach."""
    c, value, _why = search_factor(b, target, kind, run, tol)
    return scaled(b, c), value


def search_factor(b: Scenario, target: float, kind: str = "peak", run: Callable[[list[Scenario]], list] | None = None,
                  tol: float = 0.02, iterations: int = 12) -> tuple[float, float, str]:
    """(c, B's ``kind`` effort at ``scaled(b, c)``, why no match: "" when within ``tol``).

    B's effort f(c) on :data:`GRID`; the brackets [c_i, c_i+1] where f − target changes sign; of
    those, one where f rises (more gain, more effort) nearest to c = 1, else any nearest to c = 1;
    then regula falsi with the Illinois correction on (ln c, ln f − ln target), which keeps the
    bracket (so it converges where f is continuous, monotone or not), at most ``iterations`` runs."""
    if not target > 0.0:
        raise ValueError(f"target: the effort to match must be > 0, got {target!r}")
    run = run or _runner(b)

    def measure(cs: list[float]) -> list[float]:
        return [effort(m, b.duration, kind) if m is not None else math.nan for m in run([scaled(b, c) for c in cs])]

    grid = list(GRID)
    values = measure(grid)
    tried = [(c, v) for c, v in zip(grid, values) if math.isfinite(v) and v > 0.0]
    if not tried:
        return 1.0, math.nan, f"B's runs diverged at every factor from {grid[0]:.3g} to {grid[-1]:.3g}"
    close = lambda: min(tried, key=lambda p: abs(math.log(p[1] / target)))  # noqa: E731
    c_best, v_best = close()
    pairs = [(i, i + 1) for i in range(len(grid) - 1) if all(math.isfinite(values[k]) and values[k] > 0.0 for k in (i, i + 1))
             and (values[i] - target) * (values[i + 1] - target) <= 0.0]
    if not pairs:
        if abs(v_best - target) <= tol * target:  # touched without crossing
            return c_best, v_best, ""
        low, high = min(v for _, v in tried), max(v for _, v in tried)
        where = "below" if target < low else ("above" if target > high else "between the runs that finished, not")
        return c_best, v_best, (f"no gains reach it: B's {EFFORTS[kind]} spans {low:.4g} to {high:.4g} N·m over gains "
                                f"× {grid[0]:.3g} to {grid[-1]:.3g}, A's {target:.4g} N·m is {where} that")
    rising = [p for p in pairs if values[p[1]] > values[p[0]]]
    i, k = min(rising or pairs, key=lambda p: abs(math.log(grid[p[0]] * grid[p[1]])))
    for end in (i, k):  # an end of the chosen bracket already within tol
        if abs(values[end] - target) <= tol * target:
            return grid[end], values[end], ""
    # regula falsi on g(x) = ln f(e^x) − ln target, x = ln c, the bracket [x0, x1] kept (Illinois)
    x0, x1 = math.log(grid[i]), math.log(grid[k])
    g0, g1 = math.log(values[i] / target), math.log(values[k] / target)
    for _ in range(iterations):
        x = x1 - g1 * (x1 - x0) / (g1 - g0) if g1 != g0 else 0.5 * (x0 + x1)
        if not min(x0, x1) < x < max(x0, x1):
            x = 0.5 * (x0 + x1)
        (v,) = measure([math.exp(x)])
        if not (math.isfinite(v) and v > 0.0):
            return c_best, v_best, f"B's run at gains × {math.exp(x):.3g} diverged inside the bracket"
        tried.append((math.exp(x), v))
        if abs(v - target) <= tol * target:
            return math.exp(x), v, ""
        g = math.log(v / target)
        if g * g1 < 0.0:  # the root lies between x and x1
            x0, g0 = x1, g1
        else:  # between x0 and x: x0 is kept once more, its value halved (Illinois)
            g0 = 0.5 * g0
        x1, g1 = x, g
    c_best, v_best = close()
    return c_best, v_best, f"not within {tol:.0%} after {iterations} refinements"


@dataclass(frozen=True)
class EffortMatch:
    """B scaled to A's effort (:func:`matched`): ``kind`` of :data:`EFFORTS`, ``target`` and
    ``reached`` in N·m, measured by ``measure`` ("continuous-time" or "fixed step"), ``c`` the
    factor applied to B's gains; ``why``, when the match was missed, what stood in the way."""

    scenario: Scenario
    kind: str
    target: float
    reached: float
    measure: str
    c: float
    tol: float = 0.02
    why: str = ""

    @property
    def met(self) -> bool:
        """Whether B's effort is within ``tol`` of the target."""
        return math.isfinite(self.reached) and abs(self.reached - self.target) <= self.tol * self.target

    @property
    def name(self) -> str:
        """The effort matched, in words (:data:`EFFORTS`)."""
        return EFFORTS[self.kind]

    def line(self) -> str:
        """One line for the compare row: the effort matched, the target, the effort reached, and a
        missed match said with its reason."""
        text = (f"equal {self.name} ({self.measure}): A {self.target:.4g} N·m, B {self.reached:.4g} N·m "
                f"at gains × {self.c:.3g}")
        if self.met:
            return text
        return f"{text} — **not matched** within {self.tol:.0%}" + (f": {self.why}" if self.why else "")


def run_effort(sc: Scenario, kind: str) -> tuple[float, str]:
    """(the ``kind`` effort of ``sc``'s run, N·m; how it was measured): the continuous-time
    solution's for continuous control, the fixed step's (exact for held torques) otherwise."""
    from ..sim.accurate import simulate_accurate
    from ..sim.simulate import simulate

    if sc.control == "continuous":
        res = simulate_accurate(sc)
        return (effort(res.metrics, sc.duration, kind) if res.status == "ok" else math.nan), "continuous-time"
    res = simulate(sc)
    return (effort(res.metrics, sc.duration, kind) if res.status == "ok" else math.nan), "fixed step"


def matched(b: Scenario, a: Scenario, kind: str = "peak", tol: float = 0.02, steps: int = 6) -> EffortMatch:
    """B (already in A's situation) with its gains scaled to A's ``kind`` effort, each effort
    measured where it is true (see the module docstring): at most ``steps`` continuous-time runs
    of B after the fixed-step search (:func:`search_factor`)."""
    target, measure = run_effort(a, kind)
    if not target > 0.0:
        raise ValueError(f"A uses no torque ({kind} effort {target!r}): nothing to match")
    c, reached, why = search_factor(b, target, kind, tol=tol)
    if measure != "continuous-time":  # the fixed step measured B too: nothing to correct
        return EffortMatch(scaled(b, c), kind, target, reached, measure, c, tol, why)
    tried: list[tuple[float, float]] = []  # (c, B's continuous-time effort at b scaled by c)
    for _ in range(max(1, steps)):
        value = run_effort(scaled(b, c), kind)[0]
        tried.append((c, value))
        if not math.isfinite(value) or abs(value - target) <= tol * target:
            break
        step = _next_factor(tried, target)
        if step is None:
            break
        c = step
    c_best, reached = min(tried, key=lambda p: abs(p[1] - target) if math.isfinite(p[1]) else math.inf)
    met = math.isfinite(reached) and abs(reached - target) <= tol * target
    if not met and not why:
        why = (f"B's continuous-time effort did not come within {tol:.0%} in {len(tried)} runs"
               if all(math.isfinite(v) for _, v in tried) else "B's continuous-time run did not finish")
    return EffortMatch(scaled(b, c_best), kind, target, reached, measure, c_best, tol, "" if met else why)


def _next_factor(tried: list[tuple[float, float]], target: float) -> float | None:
    """The next c of the continuous-time correction, on (ln c, ln effort): regula falsi between
    the nearest runs on either side of the target once two bracket it; else a secant through the
    last two (from one point: effort taken as proportional to c), its step at most × 3 or ÷ 3;
    None when the points give no direction."""
    pts = [(math.log(c), math.log(f / target)) for c, f in tried if math.isfinite(f) and f > 0.0]
    if not pts:
        return None
    below = [p for p in pts if p[1] < 0.0]
    above = [p for p in pts if p[1] > 0.0]
    if below and above:  # bracketed: interpolate between the closest on each side
        (x0, g0), (x1, g1) = max(below, key=lambda p: p[1]), min(above, key=lambda p: p[1])
        x = x0 - g0 * (x1 - x0) / (g1 - g0)
        return float(math.exp(x))
    x1, g1 = pts[-1]
    slope = 1.0
    if len(pts) >= 2:
        x0, g0 = pts[-2]
        if x0 == x1 or g0 == g1:
            return None
        slope = (g1 - g0) / (x1 - x0)
        if not math.isfinite(slope) or abs(slope) < 1e-3:
            return None
    step = max(-math.log(3.0), min(math.log(3.0), -g1 / slope))
    return float(math.exp(x1 + step))


def _runner(b: Scenario) -> Callable[[list[Scenario]], list]:
    from ..sim.batch import simulate_batch
    from ..sim.simulate import simulate

    def run(scs: list[Scenario]) -> list:
        if b.control == "continuous":
            res = simulate_batch(scs)
            return [m if s == "ok" else None for m, s in zip(res.metrics, res.status)]
        out = []
        for sc in scs:
            r = simulate(sc)
            out.append(r.metrics if r.status == "ok" else None)
        return out

    return run
