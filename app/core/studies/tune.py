"""Tune for me: the gains that do best under the arm's limits, over a set of cases.

:func:`tune` searches the *free* gains (:data:`~app.core.studies.sweep.GAINS` fields the
controller reads, each linked across the joints — ``"k1"`` — or of one joint — ``"k1[0]"``)
within their bounds for the lowest objective, the same gains run in every case of ``cases``
(each case a set of scenario fields: the uncertainty factor u, the noise seed, …):

* objective of one run (lower is better), over the joints or of one joint ``joint``:
  ``"iae"``: Σ_j IAE_j (rad·s); ``"t_e"``: max_j t_e,j (s), a run that never settles counted as
  T + Σ_j IAE_j (behind every settling run, ordered by its error); ``"iae_tv"``: Σ_j IAE_j +
  λ·Σ_j TV_j (λ in rad·s per N·m: the price of chattering);
* robust objective J: the worst case (``over="worst"``: max over the cases) or their mean;
* constraints, in *every* case: peak |τ_j| ≤ limit_j (the URDF's effort limit with ``"urdf"``,
  where with saturation on any time at the limit counts as a violation; or one value in N·m),
  Σ_j TV_j ≤ ``tv`` (N·m), max |q̇_j| ≤ the URDF velocity limit (``velocity=True``); a run that
  diverged violates everything. The violation v is the worst case's sum of relative excesses
  (e.g. a peak of 165 N·m under 150 N·m adds 0.1);
* search fitness: J where v = 0, else PENALTY·(1 + v): any gains that meet the constraints beat
  any that do not, and among those that do not, the least violating wins (Deb's feasibility
  rule as a penalty). When no evaluated gains meet them the result says so (``feasible`` False,
  ``message``), with the least violating gains: never a silent "best".

The search is scipy's ``differential_evolution`` (``vectorized=True``, ``updating="deferred"``,
no polish), on the unit cube mapped to each gain's range (log axes for the positive gains, linear
for γ and ρ, as the gain maps' axes), seeded by ``seed``: the same seed gives the same result.
Why DE: it is derivative-free (the metrics are piecewise in the gains: t_e jumps, divergence),
global, bounded by construction, deterministic under a seed, and its generations are whole
populations, so one generation is one batch per case (:func:`run_generation`), which an
executor may split across workers (:func:`split_generation`; a dask cluster's workers as a
gain map's rows) with the same floats as one batch. The panel's own gains (when inside the
bounds) are a member of the first population, so the tuned gains are never worse than them.

Every run is the app's fixed-step run (RK4 at the scenario's dt, the batch engine), so a tuning
costs what a gain map costs per cell; in continuous mode its TV near σ = 0 is the fixed step's
(an overestimate, docs/paper-notes.md "Numerics"), so an ``"iae_tv"`` objective or a TV limit
prices the fixed step's chattering — the page's accuracy check gives the continuous-time value of
the tuned gains once they are loaded.

``evaluate(groups, progress, cancel)`` runs a generation: one list of scenarios per case, the
population in the same order in each; it returns ``[(metrics, status), …]`` per group (per run:
the per-joint metrics dicts, and "ok" / "diverged" / "cancelled"). The default runs
:func:`run_generation` in this process; the app passes one that calls its executor's runner.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..run.executors import Split, splittable
from ..scenario.cases import CONTROLLER_FIELDS
from ..scenario.definition import Scenario
from ..sim.batch import check_batch, simulate_batch
from ..sim.metrics import over_joints
from .sweep import GAINS

OBJECTIVES = {"iae": "Σ IAE", "t_e": "slowest t_e", "iae_tv": "Σ IAE + λ·Σ TV"}
OVER = ("worst", "mean")
PENALTY = 1e12  # fitness of gains that break a constraint: PENALTY·(1 + violation)
MAX_TUNE_WORK = 200_000_000  # evaluations × cases × joint-steps of one tuning (≈ 3 min for the 2-link arm, 2 cores)
MIN_EVALUATIONS = 10
Groups = list[list[Scenario]]
Scored = list[tuple[list[list[dict]], list[str]]]  # per group: (per run: per-joint metrics, per run: status)


@dataclass(frozen=True)
class Objective:
    """What to minimise (module docstring): ``metric`` in :data:`OBJECTIVES`, ``weight`` the λ
    of ``"iae_tv"`` (rad·s per N·m), ``joint`` None for all joints (sum, or max for t_e) or one
    joint's index, ``over`` the cases' ``"worst"`` or ``"mean"``."""

    metric: str = "iae"
    weight: float = 0.0
    joint: int | None = None
    over: str = "worst"

    def label(self) -> str:
        name = OBJECTIVES[self.metric].replace("λ", f"{self.weight:g}")
        if self.joint is not None:
            name = name.replace("Σ ", "").replace("slowest ", "") + f" of joint {self.joint + 1}"
        return f"{name}, {self.over} case" if self.over == "worst" else f"{name}, mean of the cases"


@dataclass(frozen=True)
class Constraints:
    """Limits every case must respect: ``peak`` ``"urdf"`` (the effort limits), a value in N·m
    or None; ``tv`` Σ TV in N·m or None; ``velocity``: |q̇| within the URDF velocity limits."""

    peak: float | str | None = "urdf"
    tv: float | None = None
    velocity: bool = False

    def label(self) -> str:
        parts = []
        if self.peak == "urdf":
            parts.append("peak |τ| ≤ the URDF effort limits")
        elif self.peak is not None:
            parts.append(f"peak |τ| ≤ {self.peak:g} N·m")
        if self.tv is not None:
            parts.append(f"Σ TV ≤ {self.tv:g} N·m")
        if self.velocity:
            parts.append("|q̇| ≤ the URDF velocity limits")
        return ", ".join(parts) or "no constraints"


@dataclass(frozen=True)
class Free:
    """One free gain: scenario ``field``, the joint it sets (None: every joint, or a scalar gain),
    its range and whether the search axis is logarithmic."""

    field: str
    joint: int | None
    low: float
    high: float
    log: bool

    @property
    def name(self) -> str:
        return self.field if self.joint is None else f"{self.field}[{self.joint}]"

    def value(self, x: float) -> float:
        """The gain at ``x`` ∈ [0, 1] of the search cube."""
        if self.log:
            return float(self.low * (self.high / self.low) ** x)
        return float(self.low + x * (self.high - self.low))

    def current(self, base: Scenario) -> float:
        """Its value in ``base`` (a linked gain: its first joint's)."""
        value = getattr(base, self.field)
        return float(value[self.joint or 0] if isinstance(value, tuple) else value)

    def unit(self, value: float) -> float:
        """The inverse of :meth:`value` (outside [0, 1] when ``value`` is outside the range)."""
        if self.log:
            return math.log(value / self.low) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)


@dataclass
class Candidate:
    """Gains as evaluated: their values per free gain, J, v and, for the best, each case's metrics."""

    gains: dict[str, float]
    objective: float
    violation: float
    fitness: float
    cases: list[dict[str, Any]] = field(default_factory=list)  # per case: overrides, status, J, v, metrics

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


@dataclass
class TuneResult:
    """A tuning: ``best`` the scenario with the tuned gains (the least violating when nothing met
    the constraints), ``baseline`` the base's own gains over the same cases, the history of every
    evaluation (in order), ``status`` "done" (budget spent), "converged" (DE's tolerance),
    "time" (the seconds ran out) or "cancelled"."""

    base: Scenario
    objective: Objective
    constraints: Constraints
    cases: list[dict[str, Any]]
    free: list[Free]
    best: Scenario
    chosen: Candidate
    baseline: Candidate
    status: str
    evaluations: int
    budget: int
    elapsed: float
    history: dict[str, np.ndarray]  # per evaluation: "objective", "violation", "fitness", "iae", "peak", "tv", "best"

    @property
    def feasible(self) -> bool:
        return self.chosen.feasible

    @property
    def message(self) -> str:
        if not self.feasible:
            return (f"no gains met {self.constraints.label()} in every case ({self.evaluations} evaluated); "
                    f"the least violating exceed them by {100 * self.chosen.violation:.3g} %")
        gain = "beats" if self.chosen.objective < self.baseline.objective else "matches"
        return (f"{self.objective.label()}: {self.chosen.objective:.4g} ({gain} the panel's {self.baseline.objective:.4g}), "
                f"{self.constraints.label()} in every case")

    def at_bounds(self, margin: float = 0.01) -> list[str]:
        """The free gains whose tuned value lies within ``margin`` of an end of its range (in the
        search's unit axis): the optimum may lie outside; widen the range."""
        return [g.name for g in self.free if not margin < g.unit(self.chosen.gains[g.name]) < 1.0 - margin]

    def worst_case(self) -> int:
        """Index of the case with the highest objective for the chosen gains."""
        return int(np.argmax([c["objective"] for c in self.chosen.cases]))


class _Stop(Exception):
    """Raised inside the search's objective to end it (cancel, time)."""


# ---- the inputs ---------------------------------------------------------------------------
def free_gains(base: Scenario, names: Sequence[str], bounds: dict[str, tuple[float, float]] | None = None) -> list[Free]:
    """The free gains ``names`` (``"k1"``: every joint; ``"k1[0]"``: joint 1 only; γ and ρ are
    one number) with ``bounds`` by name or field (default: the gain maps' ranges)."""
    if not names:
        raise ValueError("free: choose at least one gain to tune")
    used = CONTROLLER_FIELDS[base.controller]
    out: list[Free] = []
    for name in names:
        m = re.fullmatch(r"([a-z0-9_]+)(?:\[(\d+)\])?", str(name))
        fld = m.group(1) if m else str(name)
        if m is None or fld not in GAINS:
            raise ValueError(f"free: unknown gain {name!r}; gains: {', '.join(GAINS)}")
        if fld not in used:
            raise ValueError(f"free: {fld} is not a gain of this controller ({base.controller}: {', '.join(f for f in used if f in GAINS)})")
        joint = None if m.group(2) is None else int(m.group(2))
        scalar = not isinstance(getattr(base, fld), tuple)
        if joint is not None and (scalar or not 0 <= joint < base.dof):
            raise ValueError(f"free: {name} names no joint (" + (f"{fld} is one number)" if scalar else f"joints 0 to {base.dof - 1})"))
        low, high, log = GAINS[fld]
        lo_hi = (bounds or {}).get(str(name), (bounds or {}).get(fld, (low, high)))
        lo, hi = (float(v) for v in lo_hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and (lo > 0 or not log)):
            raise ValueError(f"bounds: {name} needs finite low < high" + (" with low > 0" if log else "") + f", got {lo_hi!r}")
        out.append(Free(fld, joint, lo, hi, log))
    names_seen = [f.name for f in out]
    if len(set(names_seen)) != len(names_seen):
        raise ValueError("free: each gain once")
    for f in out:
        if f.joint is not None and f.field in names_seen:
            raise ValueError(f"free: {f.field} is free on every joint and on joint {f.joint} at once")
    return out


def robust_cases(base: Scenario, u: Sequence[float] = (0.0, 1.0), seeds: int = 1) -> list[dict[str, Any]]:
    """The cases u ∈ ``u`` × ``seeds`` noise seeds (base.seed, base.seed + 1, …; one when the base
    has no noise: every seed would run the same case)."""
    if not 1 <= seeds <= 20:
        raise ValueError(f"seeds: must be 1 to 20, got {seeds}")
    noisy = any(p > 0 for p in base.noise_power)  # type: ignore[union-attr]
    return [{"uncertainty": float(x), "seed": base.seed + k} for x in dict.fromkeys(u) for k in range(seeds if noisy else 1)]


def apply(base: Scenario, free: Sequence[Free], values: Sequence[float]) -> Scenario:
    """``base`` with each free gain at its value (a linked gain on every joint)."""
    changes: dict[str, Any] = {}
    for f, v in zip(free, values):
        current = changes.get(f.field, getattr(base, f.field))
        if f.joint is None:
            changes[f.field] = tuple(float(v) for _ in current) if isinstance(current, tuple) else float(v)
        else:
            changes[f.field] = tuple(float(v) if j == f.joint else c for j, c in enumerate(current))
    return dataclasses.replace(base, **changes)


def check_tune(base: Scenario, objective: Objective, constraints: Constraints, cases: Sequence[dict[str, Any]],
               free: Sequence[str], bounds: dict[str, tuple[float, float]] | None, budget: int) -> tuple[list[Scenario], list[Free]]:
    """The case scenarios and the free gains of a :func:`tune`, after every input is checked
    (``ValueError`` naming the field: what the app says before anything is queued)."""
    gains = free_gains(base, free, bounds)
    if objective.metric not in OBJECTIVES:
        raise ValueError(f"objective: must be one of {', '.join(OBJECTIVES)}, got {objective.metric!r}")
    if objective.over not in OVER:
        raise ValueError(f"over: must be worst or mean, got {objective.over!r}")
    if not (math.isfinite(objective.weight) and objective.weight >= 0):
        raise ValueError(f"weight: λ must be finite and ≥ 0, got {objective.weight!r}")
    if objective.joint is not None and not 0 <= objective.joint < base.dof:
        raise ValueError(f"joint: must be 0 to {base.dof - 1} or None, got {objective.joint!r}")
    peak = constraints.peak
    if peak is not None and peak != "urdf" and not (isinstance(peak, (int, float)) and math.isfinite(peak) and peak > 0):
        raise ValueError(f"peak: must be 'urdf', None or a torque > 0 in N·m, got {peak!r}")
    if constraints.tv is not None and not (math.isfinite(constraints.tv) and constraints.tv > 0):
        raise ValueError(f"tv: must be None or > 0 N·m, got {constraints.tv!r}")
    if not cases:
        raise ValueError("cases: at least one")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < MIN_EVALUATIONS:
        raise ValueError(f"budget: at least {MIN_EVALUATIONS} evaluations, got {budget!r}")
    scenarios = []
    for case in cases:
        bad = [k for k in case if k in CONTROLLER_FIELDS[base.controller] or k == "controller"]
        if bad:
            raise ValueError(f"cases: a case sets the situation, not the gains ({', '.join(bad)})")
        scenarios.append(dataclasses.replace(base, **case))
    check_batch([base])
    for sc in scenarios:
        check_batch([sc])
    work = budget * len(cases) * base.duration / base.dt * base.dof
    if work > MAX_TUNE_WORK:
        raise ValueError(f"budget: evaluations × cases × duration/dt × joints = {work:.3g} exceeds the tuning budget of "
                         f"{MAX_TUNE_WORK:.0e}; fewer evaluations or cases, or a shorter run")
    return scenarios, gains


# ---- a generation: one batch per case -----------------------------------------------------
def score(scenarios: list[Scenario], progress: Callable | None = None, cancel: Callable[[], bool] | None = None,
          threads: int = 1) -> tuple[list[list[dict]], list[str]]:
    """One batch: (per run: per-joint metrics, per run: status)."""
    res = simulate_batch(scenarios, progress=None if progress is None else lambda f: progress(f, None),
                         cancel=cancel, threads=threads)
    return res.metrics, res.status


def split_generation(groups: Groups, parts: int) -> Split:
    """:func:`run_generation` as at most about ``parts`` batches (each group cut into even runs of
    consecutive members), joined back in order."""
    per = max(1, math.ceil(max(1, parts) / len(groups)))
    pieces: list[tuple[Callable, tuple, float]] = []
    shape: list[int] = []
    for group in groups:
        cuts = np.linspace(0, len(group), min(per, len(group)) + 1).round().astype(int)
        shape.append(len(cuts) - 1)
        pieces += [(score, (group[a:b],), float(b - a)) for a, b in zip(cuts[:-1], cuts[1:])]
    return Split(pieces, functools.partial(_join_groups, shape))


def _join_groups(shape: list[int], values: list[tuple[list, list[str]]], _elapsed: float) -> Scored:
    out, k = [], 0
    for count in shape:
        metrics, status = [], []
        for m, s in values[k:k + count]:
            metrics += m
            status += s
        out.append((metrics, status))
        k += count
    return out


@splittable(split_generation)
def run_generation(groups: Groups, progress: Callable | None = None, cancel: Callable[[], bool] | None = None,
                   threads: int = 1) -> Scored:
    """Each group (one case's population) as one batch, one after the other; ``progress(f, None)``
    over all of them. A group the cancel cut short has "cancelled" runs."""
    total = sum(len(g) for g in groups) or 1
    out: Scored = []
    done = 0
    for group in groups:
        tell = None if progress is None else (lambda f, _s=None, d=done, n=len(group): progress((d + f * n) / total, None))
        out.append(score(group, tell, cancel, threads))
        done += len(group)
    return out


# ---- scoring ------------------------------------------------------------------------------
def run_objective(metrics: list[dict], status: str, objective: Objective, duration: float) -> float:
    """The objective of one run (module docstring); ∞ for a run that did not finish."""
    if status != "ok":
        return math.inf
    s = over_joints(metrics if objective.joint is None else [metrics[objective.joint]], keys=("iae", "tv", "t_e"))
    if objective.metric == "iae":
        return s["iae"]
    if objective.metric == "iae_tv":
        return s["iae"] + objective.weight * s["tv"]
    return s["t_e"] if math.isfinite(s["t_e"]) else duration + s["iae"]


def run_violation(metrics: list[dict], status: str, constraints: Constraints, effort: Sequence[float],
                  velocity: Sequence[float]) -> float:
    """The sum of relative excesses over the constraints of one run (0: all met; ∞: not finished)."""
    if status != "ok":
        return math.inf
    v = 0.0
    if constraints.peak is not None:
        limits = effort if constraints.peak == "urdf" else [float(constraints.peak)] * len(metrics)
        v += max(0.0, max(m["max_tau"] / lim for m, lim in zip(metrics, limits)) - 1.0)
        if constraints.peak == "urdf":
            v += max(m["at_limit"] for m in metrics)
    if constraints.tv is not None:
        v += max(0.0, over_joints(metrics, keys=("tv",))["tv"] / constraints.tv - 1.0)
    if constraints.velocity:
        v += max(0.0, max(m["v_ratio"] for m in metrics) - 1.0)
    return v


def fitness(objective: float, violation: float) -> float:
    """What the search minimises: J where the constraints hold, else PENALTY·(1 + v) (finite)."""
    if violation == 0.0:
        return objective if math.isfinite(objective) else PENALTY * 0.5
    return PENALTY * (1.0 + min(violation, 1e6))


# ---- the search ---------------------------------------------------------------------------
def tune(
    base: Scenario,
    objective: Objective = Objective(),
    constraints: Constraints = Constraints(),
    cases: Sequence[dict[str, Any]] | None = None,
    free: Sequence[str] = ("beta", "k1", "k2"),
    bounds: dict[str, tuple[float, float]] | None = None,
    budget: int = 200,
    seed: int = 0,
    seconds: float | None = None,
    progress: Callable[[float, Callable[[], TuneResult]], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    evaluate: Callable[[Groups, Callable | None, Callable[[], bool] | None], Scored | None] | None = None,
    threads: int = 1,
    population: int | None = None,
) -> TuneResult:
    """Tune ``free`` gains of ``base`` (module docstring) with at most ``budget`` evaluations (one
    evaluation: one gain set run in every case; the panel's gains are one more) and, if given,
    about ``seconds`` of wall time (checked between generations). ``cases`` default:
    :func:`robust_cases` of ``base`` (u = 0 and 1, one seed). ``progress(fraction, partial)``
    after every generation and as runs finish (``partial()`` the result so far); ``cancel()``
    polled between chunks of steps: the result is then the best so far, status "cancelled".
    ``threads``: the default ``evaluate``'s batch threads (a notebook's choice; the app uses 1).
    ``population``: DE's population size (default :func:`population_size`)."""
    from scipy.optimize import differential_evolution

    start = time.perf_counter()
    cases = [dict(c) for c in (robust_cases(base) if cases is None else cases)]
    scenarios, gains = check_tune(base, objective, constraints, cases, free, bounds, budget)
    limits = _limits(base)
    evaluate = evaluate or (lambda groups, p, c: run_generation(groups, progress=p, cancel=c, threads=threads))
    n = len(gains)
    population = population or population_size(n, budget)
    popsize = max(1, math.ceil(population / n))
    records: list[tuple[np.ndarray, ...]] = []  # per generation: objective, violation, fitness, iae, peak, tv
    state: dict[str, Any] = {"evaluated": 0, "best": None, "status": "done", "baseline": None}
    stopped = lambda: cancel is not None and cancel()  # noqa: E731

    def run(values: np.ndarray, fraction_done: float, fraction_span: float) -> list[Candidate]:
        """Evaluate gain sets ``values`` (S, n) over the cases: one candidate per set."""
        groups = [[apply(sc, gains, row) for row in values] for sc in scenarios]
        tell = None if progress is None or not fraction_span else (  # (none for the panel's own gains: no partial yet)
            lambda f, _s=None: progress(min(1.0, fraction_done + f * fraction_span), partial))
        scored = evaluate(groups, tell, cancel)
        if scored is None or stopped() or any("cancelled" in st for _, st in scored):
            raise _Stop("cancelled")
        return [_candidate(gains, row, [(cases[c], m[i], st[i]) for c, (m, st) in enumerate(scored)],
                           objective, constraints, limits, base.duration) for i, row in enumerate(values)]

    def partial() -> TuneResult:
        return _result(base, objective, constraints, cases, gains, state, records, budget, time.perf_counter() - start)

    def generation(x: np.ndarray) -> np.ndarray:
        """DE's vectorized objective: x (n, S) in the unit cube → fitness (S,)."""
        take = min(x.shape[1], budget - state["evaluated"])
        if take <= 0 or (seconds is not None and time.perf_counter() - start > seconds and state["evaluated"] > 0):
            state["status"] = "time" if take > 0 else "done"
            raise _Stop(state["status"])
        values = np.array([[g.value(float(u)) for g, u in zip(gains, col)] for col in np.clip(x[:, :take], 0.0, 1.0).T])
        found = run(values, state["evaluated"] / budget, take / budget)
        for cand in found:
            if state["best"] is None or cand.fitness < state["best"].fitness:
                state["best"] = cand
        state["evaluated"] += take
        records.append(tuple(np.array(col) for col in zip(*[
            (c.objective, c.violation, c.fitness, _worst(c, "iae"), _worst(c, "peak"), _worst(c, "tv")) for c in found])))
        if progress is not None:
            progress(state["evaluated"] / budget, partial)
        out = np.full(x.shape[1], PENALTY * 1e6)  # members beyond the budget: never selected
        out[:take] = [c.fitness for c in found]
        return out

    state["baseline"] = run(np.array([[g.current(base) for g in gains]]), 0.0, 0.0)[0]

    def stop_asked(intermediate_result: Any) -> bool:  # DE's callback, after each generation
        return stopped()

    x0 = np.array([g.unit(g.current(base)) for g in gains])
    inside = bool(np.all((x0 >= 0.0) & (x0 <= 1.0)))
    try:
        out = differential_evolution(
            generation, [(0.0, 1.0)] * n, popsize=popsize, maxiter=max(1, budget // (popsize * n)), vectorized=True,
            updating="deferred", polish=False, rng=np.random.default_rng(seed), x0=x0 if inside else None,
            init="latinhypercube", tol=0.01, callback=stop_asked)
        state["status"] = "cancelled" if stopped() else ("converged" if out.success and state["evaluated"] < budget else "done")
    except _Stop as stop:
        state["status"] = str(stop)
    return partial()


def population_size(free: int, budget: int) -> int:
    """DE's population for ``free`` gains and ``budget`` evaluations: 5 per gain, at most a third
    of the budget (≥ 3 generations), at least 5. Measured (README, "Decisions"): on the 2-link
    arm's (β, k1, k2), 5 per gain found a lower worst-case Σ IAE than scipy's default 15 per gain
    and than a Latin-hypercube random search of the same budget, at 100 and at 300 evaluations,
    for each of 4 seeds (more generations beat a wider first population at these budgets)."""
    return max(5, min(5 * free, budget // 3))


def _limits(base: Scenario) -> tuple[tuple[float, ...], tuple[float, ...]]:
    from ..sim.setup import prepare

    lim = prepare(base).limits
    return tuple(lim.effort), tuple(lim.velocity)


def _candidate(gains: list[Free], row: np.ndarray, runs: list[tuple[dict, list[dict], str]], objective: Objective,
               constraints: Constraints, limits: tuple, duration: float) -> Candidate:
    cases = []
    for case, metrics, status in runs:
        cases.append({"case": case, "status": status, "metrics": metrics,
                      "objective": run_objective(metrics, status, objective, duration),
                      "violation": run_violation(metrics, status, constraints, *limits)})
    js = [c["objective"] for c in cases]
    j = max(js) if objective.over == "worst" else float(np.mean(js))
    v = max(c["violation"] for c in cases)
    return Candidate({g.name: float(x) for g, x in zip(gains, row)}, j, v, fitness(j, v), cases)


def _worst(c: Candidate, key: str) -> float:
    """Over the cases, the worst Σ IAE, peak |τ| (N·m, the largest joint's) or Σ TV (∞ if a run failed)."""
    key = "max_tau" if key == "peak" else key
    return max(over_joints(case["metrics"], case["status"])[key] for case in c.cases)


def _result(base: Scenario, objective: Objective, constraints: Constraints, cases: list[dict], gains: list[Free],
            state: dict, records: list, budget: int, elapsed: float) -> TuneResult:
    names = ("objective", "violation", "fitness", "iae", "peak", "tv")
    history = {k: np.concatenate([r[i] for r in records]) if records else np.zeros(0) for i, k in enumerate(names)}
    history["best"] = np.minimum.accumulate(history["fitness"]) if records else np.zeros(0)
    baseline = state.get("baseline")
    chosen = state["best"] or baseline  # cancelled before the first generation ended: the panel's gains
    best = apply(base, gains, [chosen.gains[g.name] for g in gains])
    return TuneResult(base, objective, constraints, cases, gains, best, chosen, baseline, state["status"],
                      state["evaluated"], budget, elapsed, history)


def evaluate_with(runner: Any, priority: int = 0) -> Callable[[Groups, Callable | None, Callable[[], bool] | None], Scored | None]:
    """An ``evaluate`` for :func:`tune` that runs each generation as one call of ``runner`` (an
    executor's :class:`~app.core.run.executors.Runner`: a child process, or a dask cluster that
    splits it, :func:`split_generation`); None when the call was cancelled before it started."""
    return lambda groups, progress, cancel: runner.call(run_generation, groups, progress=progress, cancel=cancel,
                                                        priority=priority)
