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
  where with saturation on any time at the limit counts as a violation; or one value in N·m), the
  peak being the transient one by default (``peak_of="transient"``: after the initial error step,
  ``peak_transient`` of :mod:`app.core.sim.metrics`; the step at t = 0 is set by e(0) and the
  gains before the arm moves, a property of the test's start at rest off the reference) or that of
  the whole run, the t = 0 step included (``peak_of="all"``, ``max_tau``),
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
bounds, and one value for every joint of a gain free on every joint) are a member of the first
population, so the tuned gains are then never worse than them; ``improved`` says whether they
are better, :meth:`TuneResult.trade` what they trade.

Racing (``race=True``, the default): DE keeps trial i of a generation iff its fitness is ≤ that
of population member i, its target (scipy's deferred updating, :func:`_selected`); the first
population has no targets and runs in full, and so do the panel's gains. Each later trial runs
case by case (:func:`_case_order`: the case worst for the best so far first), and its runs stop
at the first chunk boundary where a lower bound of its fitness (:class:`Race`: the bounds of the
batch engine, every case run so far, Deb's rule) already exceeds its target's: a trial stopped
is one DE would reject anyway, and a trial it keeps ran in full, so every selection, the
population, every later trial and the result are those of ``race=False``, bit for bit (tested),
for a fraction of the steps. Σ IAE, Σ IAE + λ·Σ TV and the slowest t_e all race (each is
non-decreasing in metrics that only grow, t_e's bound being the time after the last sample
outside the band); a limit broken decides at once against a target that meets the limits, and
between infeasible ones the excess so far does. A stopped trial's history row holds the lower
bounds it lost with (``bound``); the best-so-far is unchanged, since a stopped trial's bound is
above its target, itself at least the best so far. No polishing: a polish's single points would
have no target.

Screening (``screen``: the share of the budget it takes, default :data:`SCREEN`; 0: none): with
more than one case and a budget of at least :data:`SCREEN_GENERATIONS` populations per run, DE
first runs on one case only, the worst for the panel's gains (a quarter of the work of the app's
four cases, and its J a lower bound of the worst case's); then a second DE run starts from the
screened population (the panel's gains put back in, for its worst member), evaluates it on every
case (the check; its runs on the screened case are not made again) and goes on on every case.
The answer is always gains evaluated on every case; the screened rows of the history are flagged
(``screen``) and the best-so-far leaves them out. Racing works in both runs alike (the same
selections with and without it). Measured (docs/science.md, "Decisions"): at 200 and 300 evaluations it
found a worst-case Σ IAE within 0.5 % of the unscreened search's (better on the PUMA) for about
0.6 of its steps; at 100 evaluations (3 generations a run) 4 % worse, hence the minimum.

Every run is the app's fixed-step run (RK4 at the scenario's dt, the batch engine), so a tuning
costs what a gain map costs per cell; in continuous mode its TV near σ = 0 is the fixed step's
(an overestimate, docs/paper-notes.md "Numerics"), so an ``"iae_tv"`` objective or a TV limit
prices the fixed step's chattering — the page's accuracy check gives the continuous-time value of
the tuned gains once they are loaded.

``evaluate(groups, progress, cancel, stop)`` runs a generation (``stop`` None: one list of
scenarios per case, the population in the same order in each) or one case of a racing
generation (one group, the trials still open, ``stop`` their :class:`Race`); it returns
``[(metrics, status, steps), …]`` per group (per run: the per-joint metrics dicts, "ok" /
"diverged" / "cancelled" / "stopped", the RK4 steps). The default runs :func:`run_generation`
in this process; the app passes one that calls its executor's runner (:func:`evaluate_with`):
every path stops the same runs at the same steps, since a run's stop depends on its own floats
and its rule only.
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
from ..sim.batch import StopRule, check_batch, simulate_batch
from ..sim.metrics import over_joints
from .sweep import GAINS

OBJECTIVES = {"iae": "Σ IAE", "t_e": "slowest t_e", "iae_tv": "Σ IAE + λ·Σ TV"}
OVER = ("worst", "mean")
PEAK_OF = {"transient": ("peak_transient", "transient peak |τ|"), "all": ("max_tau", "peak |τ| incl. t = 0")}
PENALTY = 1e12  # fitness of gains that break a constraint: PENALTY·(1 + violation)
MAX_TUNE_WORK = 200_000_000  # evaluations × cases × joint-steps of one tuning (≈ 3 min for the 2-link arm, 2 cores)
MIN_EVALUATIONS = 10
HISTORY = ("objective", "violation", "fitness", "iae", "peak", "tv", "bound")  # TuneResult.history's per-evaluation numbers
SCREEN = 0.5  # the share of the budget screening takes (docs/science.md, "Decisions": measured against none)
SCREEN_GENERATIONS = 6  # each DE run of a screened tuning has at least as many populations' worth of evaluations
RACE_MARGIN = 1e-6  # relative: by how much a trial's lower bound must exceed its target's fitness to stop it
Groups = list[list[Scenario]]
Scored = list[tuple[list[list[dict]], list[str], list[int]]]  # per group: per run (per-joint metrics), (status), (steps)
Evaluate = Callable[[Groups, "Callable | None", "Callable[[], bool] | None", "Race | None"], "Scored | None"]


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
    or None, on the peak ``peak_of`` (:data:`PEAK_OF`: the transient's, or the whole run's with
    the t = 0 step); ``tv`` Σ TV in N·m or None; ``velocity``: |q̇| within the URDF velocity limits."""

    peak: float | str | None = "urdf"
    tv: float | None = None
    velocity: bool = False
    peak_of: str = "transient"

    @property
    def peak_key(self) -> str:
        """The per-joint metric the peak limit holds: ``peak_transient`` or ``max_tau``."""
        return PEAK_OF[self.peak_of][0]

    def label(self) -> str:
        parts = []
        name = PEAK_OF[self.peak_of][1] if self.peak_of in PEAK_OF else "peak |τ|"
        if self.peak == "urdf":
            parts.append(f"{name} ≤ the URDF effort limits")
        elif self.peak is not None:
            parts.append(f"{name} ≤ {self.peak:g} N·m")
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
    """Gains as evaluated: their values per free gain, J, v and each case's metrics; ``bound``:
    stopped by racing, each number a lower bound (a case's status "stopped": its metrics are
    bounds; "not run": racing decided before it)."""

    gains: dict[str, float]
    objective: float
    violation: float
    fitness: float
    cases: list[dict[str, Any]] = field(default_factory=list)  # per case: overrides, status, J, v, metrics
    bound: bool = False  # racing stopped it: J, v and the fitness are lower bounds (it lost to its target)

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


@dataclass
class TuneResult:
    """A tuning: ``best`` the scenario with the tuned gains (the least violating when nothing met
    the constraints), ``baseline`` the base's own gains (the panel's, per joint as they are) over
    the same cases, the history of every evaluation (in order; a row with ``bound`` True is a
    trial racing stopped: its numbers are lower bounds, never its exact values), ``status``
    "done" (budget spent), "converged" (DE's tolerance), "time" (the seconds ran out) or
    "cancelled"; ``steps`` what it simulated (:attr:`full_steps` without racing or screening)."""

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
    history: dict[str, np.ndarray]  # per evaluation: HISTORY, "gains" (a row each), "screen" (on the screened case only),
    # "best" (the fitness so far of the evaluations on every case; ∞ while screening)
    steps: int = 0  # RK4 steps simulated, summed over every run of the tuning (the panel's gains included)
    race: bool = True  # whether trials raced (stopped once beaten)

    @property
    def feasible(self) -> bool:
        return self.chosen.feasible

    @property
    def improved(self) -> bool:
        """Whether the search found gains better than the panel's (fitness lower by more than
        1e-9 relative: the first population's copy of the panel's gains, through the unit cube and
        back, may differ from them in the last bit). False: "no better gains found in
        ``evaluations`` evaluations", the tuned gains at best the panel's again."""
        return self.chosen.fitness < self.baseline.fitness * (1.0 - 1e-9)

    @property
    def full_steps(self) -> int:
        """The RK4 steps as many evaluations cost without racing or screening: every evaluation
        (and the panel's gains) to the end of every case."""
        per_case = sum(int(round(sc.duration / sc.dt)) for sc in (dataclasses.replace(self.base, **c) for c in self.cases))
        return (self.evaluations + 1) * per_case

    @property
    def message(self) -> str:
        if not self.feasible:
            return (f"no gains met {self.constraints.label()} in every case ({self.evaluations} evaluated); "
                    f"the least violating exceed them by {100 * self.chosen.violation:.3g} %")
        if not self.improved:
            return (f"no better gains than the panel's found in {self.evaluations} evaluations ({self.objective.label()}: "
                    f"the panel's {self.baseline.objective:.4g}, the best found {self.chosen.objective:.4g})")
        return (f"{self.objective.label()}: {self.chosen.objective:.4g} (beats the panel's {self.baseline.objective:.4g}), "
                f"{self.constraints.label()} in every case")

    def trade(self) -> dict[str, tuple[float, float]]:
        """What the tuned gains trade, each the worst case over the cases, (the panel's gains, the
        tuned gains): ``"iae"`` Σ IAE (rad·s), ``"peak"`` the peak |τ| the limit holds (N·m, the
        most loaded joint: :attr:`Constraints.peak_key`, the transient peak by default),
        ``"peak_all"`` the whole run's (the t = 0 step included), ``"tv"`` Σ TV (N·m), ``"t_e"``
        the slowest t_e (s; ∞: a joint never settled)."""
        keys = {"iae": "iae", "peak": self.constraints.peak_key, "peak_all": "max_tau", "tv": "tv", "t_e": "t_e"}
        return {name: (_worst(self.baseline, key), _worst(self.chosen, key)) for name, key in keys.items()}

    def start(self) -> dict[str, tuple[float, ...]]:
        """The panel's value of each free gain before the tuning, per joint (a gain free on every
        joint: every joint's value, which may differ; a joint's gain or γ, ρ: one value)."""
        out = {}
        for g in self.free:
            value = getattr(self.base, g.field)
            linked = isinstance(value, tuple) and g.joint is None
            out[g.name] = tuple(float(v) for v in value) if linked else (g.current(self.base),)
        return out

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
    if constraints.peak_of not in PEAK_OF:
        raise ValueError(f"peak_of: must be one of {', '.join(PEAK_OF)}, got {constraints.peak_of!r}")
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
def score(scenarios: list[Scenario], stop: StopRule | None = None, progress: Callable | None = None,
          cancel: Callable[[], bool] | None = None, threads: int = 1) -> tuple[list[list[dict]], list[str], list[int]]:
    """One batch: (per run: per-joint metrics, per run: status, per run: RK4 steps simulated)."""
    res = simulate_batch(scenarios, progress=None if progress is None else lambda f: progress(f, None),
                         cancel=cancel, threads=threads, stop=stop)
    return res.metrics, res.status, [int(n) for n in res.steps]


def split_generation(groups: Groups, stop: Race | None = None, parts: int = 1) -> Split:
    """:func:`run_generation` as at most about ``parts`` batches (each group cut into even runs of
    consecutive members, each with its rows of ``stop``), joined back in order."""
    per = max(1, math.ceil(max(1, parts) / len(groups)))
    pieces: list[tuple[Callable, tuple, float]] = []
    shape: list[int] = []
    for group in groups:
        cuts = np.linspace(0, len(group), min(per, len(group)) + 1).round().astype(int)
        shape.append(len(cuts) - 1)
        pieces += [(score, (group[a:b], None if stop is None else stop.rows(a, b)), float(b - a))
                   for a, b in zip(cuts[:-1], cuts[1:])]
    return Split(pieces, functools.partial(_join_groups, shape))


def _join_groups(shape: list[int], values: list[tuple[list, list[str], list[int]]], _elapsed: float) -> Scored:
    out, k = [], 0
    for count in shape:
        metrics, status, steps = [], [], []
        for m, s, n in values[k:k + count]:
            metrics += m
            status += s
            steps += n
        out.append((metrics, status, steps))
        k += count
    return out


@splittable(split_generation)
def run_generation(groups: Groups, stop: Race | None = None, progress: Callable | None = None,
                   cancel: Callable[[], bool] | None = None, threads: int = 1) -> Scored:
    """Each group (one case's population) as one batch, one after the other; ``progress(f, None)``
    over all of them. A group the cancel cut short has "cancelled" runs. ``stop``: the stop rule
    of a racing call's one group (:class:`Race`; its runs in the group's order)."""
    if stop is not None and len(groups) != 1:
        raise ValueError("stop: a racing call runs one case (one group)")
    total = sum(len(g) for g in groups) or 1
    out: Scored = []
    done = 0
    for group in groups:
        tell = None if progress is None else (lambda f, _s=None, d=done, n=len(group): progress((d + f * n) / total, None))
        out.append(score(group, stop, tell, cancel, threads))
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
        v += max(0.0, max(m[constraints.peak_key] / lim for m, lim in zip(metrics, limits)) - 1.0)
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


# ---- racing -------------------------------------------------------------------------------
def bound_fitness(objective: float, violation: float) -> float:
    """A lower bound of the fitness of gains whose J is at least ``objective`` and whose v is at
    least ``violation``: :func:`fitness` is non-decreasing in v once v > 0 (where J no longer
    counts), and with v = 0 the gains end with J itself, or infeasible at ≥ PENALTY."""
    return fitness(objective, violation) if violation > 0.0 else min(objective, 0.5 * PENALTY)


def beaten(bound: float, target: float) -> bool:
    """Whether a trial whose fitness is at least ``bound`` loses to a target of fitness ``target``
    (DE keeps a trial that is ≤ its target: a tie is not beaten). :data:`RACE_MARGIN` covers the
    rounding by which a bound summed in another order may exceed the finished value."""
    return bound * (1.0 - RACE_MARGIN) > target


@dataclass(frozen=True)
class Race:
    """The stop rule of one case's batch of DE trials (a :class:`~app.core.sim.batch.StopRule`):
    run ``r`` (a trial) stops once its fitness is sure to exceed ``target[r]``, its target vector's
    fitness, so DE's selection (keep the trial iff its fitness ≤ the target's) rejects it whatever
    the rest of its runs would give.

    Why the selection cannot change: the engine's bounds are lower bounds of the finished run's
    metrics (:meth:`~app.core.sim.metrics.Accumulator.bounds`); Σ IAE, Σ TV and the 2-norm are
    shrunk by :data:`RACE_MARGIN` (their finished values are summed in another order); the run's
    J (:func:`run_objective`: Σ IAE, Σ IAE + λ·Σ TV with λ ≥ 0, and the slowest t_e, whose bound
    is ≤ T while finite, ∞ when it can no longer settle and then T + Σ IAE) and v
    (:func:`run_violation`: each excess grows with peak |τ|, the share at the limit, Σ TV and
    |q̇|) are non-decreasing in every metric, so their values on the bounds are lower bounds; the
    cases run before this one (``prior_j``: their worst J, or the sum of their J for the mean;
    ``prior_v`` their worst v) join this case's as the robust J and v do, the cases still to run
    counting 0; :func:`bound_fitness` bounds Deb's rule; :func:`beaten` compares."""

    objective: Objective
    constraints: Constraints
    limits: tuple[tuple[float, ...], tuple[float, ...]]
    duration: float
    cases: int  # how many cases the robust objective joins
    target: tuple[float, ...]  # per run
    prior_j: tuple[float, ...]
    prior_v: tuple[float, ...]

    def __call__(self, run: int, bounds: list[dict]) -> bool:
        return beaten(self.lower(*self.joined(run, *self.case(bounds, "stopped"))), self.target[run])

    def case(self, metrics: list[dict], status: str) -> tuple[float, float]:
        """(J, v) of one run: exact for a finished run, lower bounds for a ``stopped`` one."""
        if status == "stopped":
            metrics = [dict(m, **{k: m[k] * (1.0 - RACE_MARGIN) for k in ("iae", "tv", "l2")}) for m in metrics]
            status = "ok"
        return (run_objective(metrics, status, self.objective, self.duration),
                run_violation(metrics, status, self.constraints, *self.limits))

    def joined(self, run: int, j: float, v: float) -> tuple[float, float]:
        """The cases so far with this one: (worst J or the sum of J, worst v)."""
        worst = self.objective.over == "worst"
        return (max(self.prior_j[run], j) if worst else self.prior_j[run] + j), max(self.prior_v[run], v)

    def lower(self, joined_j: float, joined_v: float) -> float:
        """A lower bound of the trial's fitness from :meth:`joined` values."""
        return bound_fitness(joined_j if self.objective.over == "worst" else joined_j / self.cases, joined_v)

    def candidate(self, gains: list[Free], row: np.ndarray, cases: list[dict[str, Any]], runs: dict[int, tuple[list[dict], str]],
                  joined_j: float, joined_v: float) -> Candidate:
        """The :class:`Candidate` of a trial that lost its race (``bound``): per case run, its
        (exact or bound) J and v; the cases not run say so; J, v and the fitness are the lower
        bounds it lost with."""
        out = []
        for c, case in enumerate(cases):
            metrics, status = runs.get(c, ([], "not run"))
            j, v = self.case(metrics, status) if c in runs else (0.0, 0.0)
            out.append({"case": case, "status": status, "metrics": metrics, "objective": j, "violation": v})
        j = joined_j if self.objective.over == "worst" else joined_j / self.cases
        return Candidate({g.name: float(x) for g, x in zip(gains, row)}, j, joined_v, self.lower(joined_j, joined_v), out,
                         bound=True)

    def rows(self, a: int, b: int) -> "Race":
        """The rule of runs a … b − 1 only (a split batch's part)."""
        return dataclasses.replace(self, target=self.target[a:b], prior_j=self.prior_j[a:b], prior_v=self.prior_v[a:b])


def _selected(energies: np.ndarray | None, trials: np.ndarray) -> np.ndarray:
    """The population's fitness after a generation, as scipy's deferred, vectorized updating holds
    it (``_differentialevolution.py``, 1.17): the first call is the first population; then trial i
    replaces member i iff its fitness is ≤ member i's; then the lowest is swapped into place 0
    (``_promote_lowest_energy``; no scipy constraints: every member is "feasible" to scipy). Trial i
    of the next generation is compared with member i of this."""
    out = trials.copy() if energies is None else np.where(trials <= energies, trials, energies)
    low = int(np.argmin(out))
    out[[0, low]] = out[[low, 0]]
    return out


def _case_order(best: Candidate) -> list[int]:
    """The order racing runs the cases in: the worst for the best gains so far first (most
    trials lose there soonest). Any order gives the same selections."""
    return sorted(range(len(best.cases)), key=lambda c: (best.cases[c]["violation"], best.cases[c]["objective"]), reverse=True)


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
    evaluate: Evaluate | None = None,
    threads: int = 1,
    population: int | None = None,
    race: bool = True,
    screen: float = SCREEN,
) -> TuneResult:
    """Tune ``free`` gains of ``base`` (module docstring) with at most ``budget`` evaluations (one
    evaluation: one gain set run in every case; the panel's gains are one more) and, if given,
    about ``seconds`` of wall time (checked between generations). ``cases`` default:
    :func:`robust_cases` of ``base`` (u = 0 and 1, one seed). ``progress(fraction, partial)``
    after every generation and as runs finish (``partial()`` the result so far); ``cancel()``
    polled between chunks of steps: the result is then the best so far, status "cancelled".
    ``threads``: the default ``evaluate``'s batch threads (a notebook's choice; the app uses 1).
    ``population``: DE's population size (default :func:`population_size`). ``race``: stop each
    trial's runs once it cannot beat its target (module docstring, "Racing"); False runs every
    evaluation to its end in every case (the same selections and result, more steps).
    ``screen``: the share of the budget the first DE run spends on the worst case alone (module
    docstring, "Screening"; used only with more than one case and when each run gets at least
    :data:`SCREEN_GENERATIONS` populations' worth of evaluations)."""
    from scipy.optimize import differential_evolution

    start = time.perf_counter()
    cases = [dict(c) for c in (robust_cases(base) if cases is None else cases)]
    scenarios, gains = check_tune(base, objective, constraints, cases, free, bounds, budget)
    limits = _limits(base)
    evaluate = evaluate or (lambda groups, p, c, stop=None: run_generation(groups, stop, progress=p, cancel=c, threads=threads))
    n = len(gains)
    population = population or population_size(n, budget)
    popsize = max(1, math.ceil(population / n))
    records: list[dict[str, np.ndarray]] = []  # per generation: the history's arrays (TuneResult.history)
    state: dict[str, Any] = {"evaluated": 0, "best": None, "status": "done", "baseline": None, "steps": 0,
                             "energies": None,  # the population's fitness as scipy holds it
                             "which": list(range(len(cases))), "end": budget,  # the stage's cases, its last evaluation
                             "known": {}}  # (case, gains' bytes) → (metrics, status) of the screening's exact runs
    stopped = lambda: cancel is not None and cancel()  # noqa: E731
    screening = lambda: len(state["which"]) < len(cases)  # noqa: E731

    def scored(groups: Groups, fraction_done: float, fraction_span: float, stop: Race | None = None) -> Scored:
        """``evaluate`` of ``groups``, its progress the span of the whole tuning it covers."""
        tell = None if progress is None or not fraction_span else (  # (none for the panel's own gains: no partial yet)
            lambda f, _s=None: progress(min(1.0, fraction_done + f * fraction_span), partial))
        got = evaluate(groups, tell, cancel, stop)
        if got is None or stopped() or any("cancelled" in st for _, st, _ in got):
            raise _Stop("cancelled")
        state["steps"] += sum(sum(steps) for _, _, steps in got)
        return got

    def run(values: np.ndarray, fraction_done: float, fraction_span: float) -> list[Candidate]:
        """Evaluate gain sets ``values`` (S, n) over the stage's cases, every run to its end (a run
        the screening made, exactly, is not made again): one candidate per set."""
        which, known = state["which"], state["known"]
        todo = [[i for i, row in enumerate(values) if (c, row.tobytes()) not in known] for c in which]
        got = iter(scored([[apply(scenarios[c], gains, values[i]) for i in rows] for c, rows in zip(which, todo) if rows],
                          fraction_done, fraction_span))
        per_case = []
        for c, rows in zip(which, todo):
            made = dict(zip(rows, zip(*next(got)[:2]))) if rows else {}
            per_case.append([made[i] if i in made else known[c, row.tobytes()] for i, row in enumerate(values)])
        return [_candidate(gains, row, [(cases[c], *runs[i]) for c, runs in zip(which, per_case)],
                           objective, constraints, limits, base.duration) for i, row in enumerate(values)]

    def raced(values: np.ndarray, targets: np.ndarray, fraction_done: float, fraction_span: float) -> list[Candidate]:
        """:func:`run` with racing: case by case (:func:`_case_order`), each case one call of
        ``evaluate`` for the trials still open with their :class:`Race`; a trial is closed once it
        is beaten (a run stopped, or the cases run so far decide)."""
        runs: list[dict[int, tuple[list[dict], str]]] = [{} for _ in values]  # per trial: case → (metrics, status)
        prior_j, prior_v = np.zeros(len(values)), np.zeros(len(values))
        still = list(range(len(values)))
        scs, cs = [scenarios[c] for c in state["which"]], [cases[c] for c in state["which"]]
        order = _case_order(state["best"] or state["baseline"]) if len(cs) == len(cases) else list(range(len(cs)))
        every = Race(objective, constraints, limits, base.duration, len(cs), (), (), ())
        for step, c in enumerate(order):
            if not still:
                break
            rule = dataclasses.replace(every, target=tuple(targets[still]), prior_j=tuple(prior_j[still]),
                                       prior_v=tuple(prior_v[still]))
            span = fraction_span / len(order)
            ((metrics, status, _),) = scored([[apply(scs[c], gains, values[i]) for i in still]],
                                             fraction_done + step * span, span, rule)
            going = []
            for r, i in enumerate(still):
                runs[i][c] = (metrics[r], status[r])
                prior_j[i], prior_v[i] = rule.joined(r, *rule.case(metrics[r], status[r]))
                if status[r] != "stopped" and not beaten(every.lower(prior_j[i], prior_v[i]), targets[i]):
                    going.append(i)
            still = going
        out = []
        for i, row in enumerate(values):
            done = [(cs[c], *runs[i][c]) for c in range(len(cs)) if c in runs[i]]
            if len(done) == len(cs) and all(st != "stopped" for _, _, st in done):
                out.append(_candidate(gains, row, done, objective, constraints, limits, base.duration))
            else:
                out.append(every.candidate(gains, row, cs, runs[i], prior_j[i], prior_v[i]))
        return out

    def partial() -> TuneResult:
        return _result(base, objective, constraints, cases, gains, state, records, budget, time.perf_counter() - start, race)

    def generation(x: np.ndarray) -> np.ndarray:
        """DE's vectorized objective: x (n, S) in the unit cube → fitness (S,)."""
        take = min(x.shape[1], state["end"] - state["evaluated"])
        if take <= 0 or (seconds is not None and time.perf_counter() - start > seconds and state["evaluated"] > 0):
            state["status"] = "time" if take > 0 else "done"
            raise _Stop(state["status"])
        values = np.array([[g.value(float(u)) for g, u in zip(gains, col)] for col in np.clip(x[:, :take], 0.0, 1.0).T])
        span = (state["evaluated"] / budget, take / budget)
        targets = state["energies"]  # None: the first population, which has no targets (every run to its end)
        found = raced(values, targets[:take], *span) if race and targets is not None else run(values, *span)
        for cand, row in zip(found, values):
            if not cand.bound and not screening() and (state["best"] is None or cand.fitness < state["best"].fitness):
                state["best"] = cand
            if not cand.bound and screening():  # its runs, for the next stage's first population
                state["known"].update({(c, row.tobytes()): (case["metrics"], case["status"])
                                       for c, case in zip(state["which"], cand.cases)})
        state["evaluated"] += take
        rows = [(c.objective, c.violation, c.fitness, _worst(c, "iae"), _worst(c, constraints.peak_key), _worst(c, "tv"), c.bound)
                for c in found]
        records.append({"gains": values, "screen": np.full(take, screening()),
                        **{k: np.array(col) for k, col in zip(HISTORY, zip(*rows))}})
        if progress is not None:
            progress(state["evaluated"] / budget, partial)
        out = np.full(x.shape[1], PENALTY * 1e6)  # members beyond the budget: never selected
        out[:take] = [c.fitness for c in found]
        state["energies"] = _selected(state["energies"], out)
        return out

    got = scored([[sc] for sc in scenarios], 0.0, 0.0)  # the panel's own gains, as they are (per joint)
    state["baseline"] = _candidate(gains, np.array([g.current(base) for g in gains]),
                                   [(cases[c], m[0], st[0]) for c, (m, st, _) in enumerate(got)],
                                   objective, constraints, limits, base.duration)

    def stop_asked(intermediate_result: Any) -> bool:  # DE's callback, after each generation
        if race and not np.array_equal(intermediate_result.population_energies, state["energies"]):
            raise RuntimeError("racing: scipy's population is not the one tracked for the targets (is this scipy's "
                               "deferred updating as in 1.17?); tune with race=False")
        return stopped()

    x0 = np.array([g.unit(g.current(base)) for g in gains])
    inside = bool(np.all((x0 >= 0.0) & (x0 <= 1.0)))
    members = popsize * n  # scipy's population (≥ 5: population_size)
    stages = [(list(range(len(cases))), budget)]  # per DE run: its cases, the evaluations at its end
    first = members * round(screen * budget / members)
    if screen > 0 and len(cases) > 1 and min(first, budget - first) >= SCREEN_GENERATIONS * members:
        stages.insert(0, (_case_order(state["baseline"])[:1], first))
    rng, init = np.random.default_rng(seed), "latinhypercube"
    try:
        for which, end in stages:
            state.update(which=which, end=end, energies=None)
            out = differential_evolution(
                generation, [(0.0, 1.0)] * n, popsize=popsize, vectorized=True, updating="deferred", polish=False, rng=rng,
                maxiter=end // members - 1 if end < budget else max(1, (budget - state["evaluated"]) // members),
                x0=x0 if inside and isinstance(init, str) else None, init=init, tol=0.01, callback=stop_asked)
            if stopped():
                break
            init = np.array(out.population)  # the screened population, the next stage's first (checked in every case)
            if inside and not np.any(np.all(init == x0, axis=1)):  # the panel's gains back in, for the worst screened
                init[int(np.argmax(out.population_energies))] = x0
        state["status"] = "cancelled" if stopped() else ("converged" if out.success and state["evaluated"] < budget else "done")
    except _Stop as stop:
        state["status"] = str(stop)
    return partial()


def population_size(free: int, budget: int) -> int:
    """DE's population for ``free`` gains and ``budget`` evaluations: 5 per gain, at most a third
    of the budget (≥ 3 generations), at least 5. Measured (docs/science.md, "Decisions"): on the 2-link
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
    """Over the cases, the worst Σ IAE, peak |τ| ("peak" or a peak's metric key: N·m, the largest
    joint's), Σ TV or slowest t_e (∞ if a run failed; of a racing trial, a lower bound from the cases
    it ran)."""
    key = "max_tau" if key == "peak" else key
    return max(over_joints(case["metrics"], "ok" if case["status"] == "stopped" else case["status"])[key]
               for case in c.cases if case["status"] != "not run")


def _result(base: Scenario, objective: Objective, constraints: Constraints, cases: list[dict], gains: list[Free],
            state: dict, records: list, budget: int, elapsed: float, race: bool) -> TuneResult:
    history = {k: np.concatenate([r[k] for r in records]) if records else np.zeros(0, bool if k == "bound" else float)
               for k in HISTORY}
    history["gains"] = np.concatenate([r["gains"] for r in records]) if records else np.zeros((0, len(gains)))
    history["screen"] = np.concatenate([r["screen"] for r in records]) if records else np.zeros(0, bool)
    history["best"] = np.minimum.accumulate(np.where(history["screen"], np.inf, history["fitness"]))
    baseline = state.get("baseline")
    chosen = state["best"] or baseline  # cancelled before the first generation ended: the panel's gains
    best = apply(base, gains, [chosen.gains[g.name] for g in gains])
    return TuneResult(base, objective, constraints, cases, gains, best, chosen, baseline, state["status"],
                      state["evaluated"], budget, elapsed, history, state["steps"], race)


def evaluate_with(runner: Any, priority: int = 0) -> Evaluate:
    """An ``evaluate`` for :func:`tune` that runs each call (a generation, or one case of a racing
    generation) as one call of ``runner`` (an executor's :class:`~app.core.run.executors.Runner`:
    a child process, or a dask cluster that splits it, :func:`split_generation`); None when the
    call was cancelled before it started."""
    return lambda groups, progress, cancel, stop=None: runner.call(run_generation, groups, stop, progress=progress,
                                                                   cancel=cancel, priority=priority)
