"""Compare mode: two controllers (or two gain sets) on the same scenario, fairly.

Case B keeps its own controller side (controller, β convention, switching, gains, control
mode, velocity estimate); everything that defines the *situation* is taken from A
(:data:`CONDITIONS`), so both runs face the same robot, plant, actuators, noise sequence and
horizon. Lower is better for every metric; a run that did not finish (diverged) is never the
better one (:func:`better`).

"Better" mixes accuracy and effort: a controller with larger gains tracks better *and* pushes
harder. :func:`match_effort` scales B's gains by one factor c until B uses the same torque as A
(peak max|τ| over the joints, or RMS sqrt(Σ_j ∫τ_j² dt / T)), so that the comparison is at
equal effort: k1, k2 × c for the sliding-mode laws (their reaching speed), kp × c², kd × c for
computed torque (its natural frequency × c, the same damping ratio), α × c, β × c² for the
super-twisting algorithm (its homogeneity: with (cα, c²β) the surface's transient s(t) from a
given s(0) runs c times faster, s_c(t) = s(c·t), z_c = c·z; λ, the surface, is kept as the
sliding-mode laws keep theirs).

The effort is measured where it is true (:func:`matched`): for continuous control the
fixed-step RK4 misstates the torque near σ = 0 (its TV and 2-norm measure the integrator: with
the printed β the clean PUMA's RK4 RMS is 12.85 N·m against 8.28 continuous-time; the peak of a
ρ = 0.2 run is 18 % high), so A's effort is that of the continuous-time solution
(:func:`app.core.sim.accurate.simulate_accurate`), B's gains are searched with the fast fixed step
toward that target, and B's continuous-time effort at the gains found is checked, and corrected
by a secant iteration on log c where it misses. Sampled control's fixed-step torque is the held
one, exact: no correction. :class:`EffortMatch` keeps the target and the effort reached, so a
missed match is said, not hidden.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..scenario.definition import CONDITIONS, Scenario

EFFORTS = ("peak", "rms")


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
    """A run's torque effort, N·m: ``peak`` = max_j max|τ_j|, ``rms`` = sqrt(Σ_j l2_j² / T)."""
    if kind not in EFFORTS:
        raise ValueError(f"effort: must be one of {', '.join(EFFORTS)}, got {kind!r}")
    if kind == "peak":
        return max(m["max_tau"] for m in metrics)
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
    """(B with its gains scaled so that its ``kind`` effort is ``target`` N·m, the effort reached).

    Searches c on a log grid over [1/30, 30], then refines between the two grid points around
    the crossing of the target nearest to c = 1 (the effort need not grow monotonically with c); ``run(scenarios) -> list of metrics`` runs many scenarios
    at once (default: the batch engine for continuous control, else one by one). Within
    ``tol`` relative, or the closest grid point if the target is out of reach."""
    if not target > 0.0:
        raise ValueError(f"target: the effort to match must be > 0, got {target!r}")
    run = run or _runner(b)
    grid = np.geomspace(1.0 / 30.0, 30.0, 9)
    best = (math.inf, b, math.nan)
    for _ in range(4):
        scs = [scaled(b, float(c)) for c in grid]
        values = [effort(m, b.duration, kind) if m is not None else math.nan for m in run(scs)]
        for sc, v in zip(scs, values):
            if math.isfinite(v) and abs(v - target) < best[0]:
                best = (abs(v - target), sc, v)
        if best[0] <= tol * target:
            break
        # effort need not grow monotonically with c (slow tracking costs torque too): refine the
        # bracket whose sign change lies nearest to the original gains (c = 1)
        brackets = [(grid[i], grid[i + 1]) for i in range(len(grid) - 1)
                    if math.isfinite(values[i]) and math.isfinite(values[i + 1]) and (values[i] - target) * (values[i + 1] - target) <= 0]
        if not brackets:
            break
        lo, hi = min(brackets, key=lambda p: abs(math.log(p[0] * p[1])))
        grid = np.geomspace(lo, hi, 9)
    return best[1], best[2]


@dataclass(frozen=True)
class EffortMatch:
    """B scaled to A's effort (:func:`matched`): ``target`` and ``reached`` in N·m, measured by
    ``measure`` ("continuous-time" or "fixed step"), ``c`` the factor applied to B's gains."""

    scenario: Scenario
    kind: str
    target: float
    reached: float
    measure: str
    c: float
    tol: float = 0.02

    @property
    def met(self) -> bool:
        """Whether B's effort is within ``tol`` of the target."""
        return math.isfinite(self.reached) and abs(self.reached - self.target) <= self.tol * self.target

    def line(self) -> str:
        """One line for the compare row: the target, the effort reached, and a missed match said."""
        name = {"peak": "peak |τ|", "rms": "RMS τ"}[self.kind]
        text = f"equal {name} ({self.measure}): A {self.target:.4g} N·m, B {self.reached:.4g} N·m at gains × {self.c:.3g}"
        return text if self.met else f"{text} — **not matched**: B's gains cannot reach A's effort within {self.tol:.0%}"


def run_effort(sc: Scenario, kind: str) -> tuple[float, str]:
    """(the ``kind`` effort of ``sc``'s run, N·m; how it was measured): the continuous-time
    solution's for continuous control, the fixed step's (exact for held torques) otherwise."""
    from ..sim.accurate import simulate_accurate
    from ..sim.simulate import simulate

    if sc.control == "continuous":
        return effort(simulate_accurate(sc).metrics, sc.duration, kind), "continuous-time"
    return effort(simulate(sc).metrics, sc.duration, kind), "fixed step"


def matched(b: Scenario, a: Scenario, kind: str = "peak", tol: float = 0.02, steps: int = 4) -> EffortMatch:
    """B (already in A's situation) with its gains scaled to A's ``kind`` effort, each effort
    measured where it is true (see the module docstring): at most ``steps`` continuous-time runs
    of B after the fixed-step search."""
    target, measure = run_effort(a, kind)
    if not target > 0.0:
        raise ValueError(f"A uses no torque ({kind} effort {target!r}): nothing to match")
    first, reached = match_effort(b, target, kind, tol=tol)
    c = _factor(b, first)
    if measure != "continuous-time":  # the fixed step measured B too: nothing to correct
        return EffortMatch(first, kind, target, reached, measure, c, tol)
    tried: list[tuple[float, float]] = []  # (c, B's continuous-time effort at b scaled by c)
    for _ in range(max(1, steps)):
        value = run_effort(scaled(b, c), kind)[0]
        tried.append((c, value))
        if not math.isfinite(value) or abs(value - target) <= tol * target:
            break
        c = _next_factor(tried, target)
        if c is None:
            break
    c_best, reached = min(tried, key=lambda p: abs(p[1] - target) if math.isfinite(p[1]) else math.inf)
    return EffortMatch(scaled(b, c_best), kind, target, reached, measure, c_best, tol)


def _factor(b: Scenario, s: Scenario) -> float:
    """The factor c with ``scaled(b, c) == s`` (from the first gain that is not 0)."""
    linear = {"ctc": ("kd",), "sta": ("sta_alpha",)}.get(b.controller, ("k1", "k2"))  # the gains scaled by c itself
    pairs = [(x, y) for name in linear for x, y in zip(getattr(b, name), getattr(s, name))]
    return next((y / x for x, y in pairs if x != 0.0), 1.0)


def _next_factor(tried: list[tuple[float, float]], target: float) -> float | None:
    """The next c: a secant step on (log c, log effort) through the last two points, or, from one
    point, effort taken as proportional to c; None when the points give no direction."""
    c1, f1 = tried[-1]
    if len(tried) == 1 or f1 <= 0.0:
        return c1 * target / f1 if f1 > 0.0 else None
    c0, f0 = tried[-2]
    if f0 <= 0.0 or f0 == f1 or c0 == c1:
        return None
    slope = (math.log(f1) - math.log(f0)) / (math.log(c1) - math.log(c0))
    if not math.isfinite(slope) or abs(slope) < 1e-3:
        return None
    return float(c1 * math.exp((math.log(target) - math.log(f1)) / slope))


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
