"""The Tune tab: the optimiser finds the gains, under the arm's limits, over the uncertainty.

Shows, top to bottom: what to minimise (Σ IAE, the slowest t_e, or Σ IAE + λ·Σ TV; the worst
case or the mean), the cases (u values × noise seeds), the constraints (peak |τ| against the
URDF's effort limits or a typed value, Σ TV, |q̇| against the velocity limits), the free gains
(those the controller reads; linked across the joints or per joint) and their bounds, the
budget and the seed; Run / Cancel with the progress and the time left. While it works and when
done: the best objective against evaluations (convergence), the best gains so far with their
worst case, every evaluation as a point of Σ IAE against peak |τ| with the Pareto front of those
that meet the limits; when done, "Load the tuned gains" (A), "Compare with what you had" (A =
tuned, B = the panel's gains before), and the check: the tuned gains in each case, the worst
in red. The search is :func:`app.core.studies.tune.tune` (a long job of the shared scheduler
that drives the worker's runner: a generation per call, split across a dask cluster's workers).
"""
from __future__ import annotations

import html
import math
import time
from typing import Any, Callable

import numpy as np
import viser.uplot as uplot

from ...core import (CONTROLLER_FIELDS, OBJECTIVES, Constraints, Objective, Scenario, TuneResult, check_tune, evaluate_with,
                    free_gains, joint_limits, over_joints, pareto_front, robot_spec, robust_cases, tune)
from .background import BackgroundView, short
from .gainmap import front_series, symbol
from ..views.callbacks import on

FREE = ("beta", "k1", "k2", "gamma", "rho", "lam", "kp", "kd", "sta_alpha", "sta_beta")  # the gains a tuning may free
BOUNDS = {"the gain maps' ranges": None, "the panel's ×/÷ 3": 3.0, "the panel's ×/÷ 10": 10.0}
PEAKS = ("the URDF effort limits", "a value (N·m)", "no limit")
PEAK_OF_MENU = {"after the initial step": "transient", "incl. the t = 0 step": "all"}  # which peak the limit holds (app.core's PEAK_OF)
PLACEHOLDER_LIMIT = 150.0  # N·m: the limit offered on an arm whose URDF limits have no source (the 2-link arm's 1000 bound nothing)
DRAW_EVERY = 0.5  # s between redraws of the plots while a tuning runs


def parse_u(text: str) -> tuple[float, ...]:
    """The cases' u values from "0, 1, 2" (ValueError naming the field)."""
    try:
        values = tuple(float(x) for x in text.replace(";", ",").split(",") if x.strip())
    except ValueError:
        raise ValueError(f"cases u: numbers separated by commas, e.g. 0, 1, 2; got {text!r}") from None
    if not values or len(values) > 6 or not all(math.isfinite(u) and 0.0 <= u <= 10.0 for u in values):
        raise ValueError(f"cases u: 1 to 6 values in [0, 10], got {text!r}")
    return values


def bounds_around(base: Scenario, free: list[str], factor: float | None) -> dict[str, tuple[float, float]] | None:
    """Each free gain's range: the gain maps' (``factor`` None), or the panel's value ×/÷
    ``factor`` (γ, ρ: ± a tenth of their range per factor step, within their open intervals)."""
    if factor is None:
        return None
    out = {}
    for g in free_gains(base, free):  # (the gain maps' ranges: g.low, g.high)
        x = g.current(base)
        if g.log:
            x = x if x > 0 else g.low
            out[g.name] = (x / factor, x * factor)
        else:
            half = 0.1 * (g.high - g.low) * factor / 3.0
            out[g.name] = (max(g.low, x - half), min(g.high, x + half))
    return out


class TuneView(BackgroundView):
    """The Tune tab's controls and displays; ``load(sc)`` puts a scenario in the panel,
    ``compare(a, b)`` opens compare mode with A = ``a`` and B = ``b``."""

    def __init__(self, gui: Any, load: Callable[[Scenario], None], compare: Callable[[Scenario, Scenario], None]):
        self.gui, self.load, self.compare = gui, load, compare
        self.result: TuneResult | None = None  # the finished tuning (set last: tests wait for it)
        self.running_budget = 0  # the evaluations of the tuning that runs (issue 35: its progress read the slider)
        self.partial: TuneResult | None = None
        self._drawn = 0.0
        self._controls(gui, "Run tuning",
                       "Differential evolution (scipy) searches the free gains for the lowest objective: the same gains "
                       "in every case, the limits held in every case. The panel's gains are one of the first population.")
        self.summary = gui.add_markdown("")
        self.load_best = gui.add_button("Load the tuned gains (A)", visible=False)
        self.compare_best = gui.add_button("Compare with what you had (B)", visible=False,
                                           hint="A = the tuned gains, B = the panel's gains before the tuning, same situation")
        self.checks = gui.add_html("", visible=False)
        self.box = gui.add_folder("Convergence and the population", visible=False)
        with self.box:  # built once, fed as the search goes (rebuilt at every redraw, they never had their width: issue 31)
            self.convergence = gui.add_uplot(
                (np.ones(2), np.full(2, np.nan)), (uplot.Series(label="evaluations"),
                                                   uplot.Series(label="best meeting the limits", stroke="#1f77b4", width=2)),
                title="Convergence: the best so far", scales={"x": uplot.Scale(time=False, auto=False, range=(0.0, 1.0))},
                axes=(uplot.Axis(label="evaluations", size=28, labelSize=16, labelGap=0), uplot.Axis(label="objective", size=60)),
                height=200, padding=(10, 16, 0, 0), legend=uplot.Legend(live=False))
            self.cloud = gui.add_uplot(*_cloud_data(None, None), title="Every evaluation (worst case, log scales)",
                                       scales={"x": uplot.Scale(time=False, distr=3, log=10), "y": uplot.Scale(distr=3, log=10)},
                                       axes=(uplot.Axis(label="Σ IAE (rad·s)", size=28, labelSize=16, labelGap=0),
                                             uplot.Axis(label="peak |τ| (N·m)", size=60)),
                                       height=240, padding=(10, 16, 0, 0), legend=uplot.Legend(live=False))
        with gui.add_folder("Settings"):  # below the results: the results come up where the eyes are
            self.objective = gui.add_dropdown("Minimise", tuple(OBJECTIVES.values()), initial_value=OBJECTIVES["iae"])
            self.weight = gui.add_number("λ (rad·s per N·m)", 1e-4, min=0.0, step=1e-5, visible=False,
                                         hint="the price of chattering: Σ IAE + λ·Σ TV")
            self.over = gui.add_dropdown("Over the cases", ("the worst case", "their mean"), initial_value="the worst case")
            self.u = gui.add_text("Cases: u =", "0, 1", hint="the uncertainty factors, each run with every noise seed")
            self.seeds = gui.add_slider("Noise seeds", 1, 5, 1, 2)
            self.peak = gui.add_dropdown("Peak |τ| ≤", PEAKS, initial_value=PEAKS[0])
            self.peak_value = gui.add_number("limit (N·m)", PLACEHOLDER_LIMIT, min=0.0, step=1.0, visible=False)
            self.peak_of = gui.add_dropdown("the peak", tuple(PEAK_OF_MENU), initial_value=tuple(PEAK_OF_MENU)[0],
                                            hint="after the initial step: the largest |τ| once the arm has covered 10 % of its "
                                                 "first error (the peak at t = 0 is that step in every case: set by e(0) and k1, k2 "
                                                 "before the arm moves); or the whole run's, the t = 0 step included")
            self.limits_note = gui.add_markdown("")
            self.tv = gui.add_number("Σ TV ≤ (N·m, 0 = none)", 0.0, min=0.0, step=10.0)
            self.velocity = gui.add_checkbox("|q̇| ≤ the velocity limits", False)
            with gui.add_folder("Free gains"):
                self.free = {f: gui.add_checkbox(symbol(f), f in ("beta", "k1", "k2")) for f in FREE}
                self.per_joint = gui.add_checkbox("per joint", False, hint="each joint's gain free on its own (else one value for every joint)")
                self.bounds = gui.add_dropdown("Bounds", tuple(BOUNDS), initial_value=tuple(BOUNDS)[0])
            self.budget = gui.add_slider("Evaluations", 20, 2000, 10, 200)
            self.seconds = gui.add_number("Time limit (s, 0 = none)", 0.0, min=0.0, step=10.0,
                                          hint="wall time from the start, waits for its turn included: stop after the generation "
                                               "that ends past it (the best so far is the answer)")
            self.seed = gui.add_number("Tuning seed", 0, min=0, max=2**31 - 1, step=1)
        on(self.objective, lambda _e: setattr(self.weight, "visible", self.objective.value == OBJECTIVES["iae_tv"]))
        on(self.peak, lambda _e: setattr(self.peak_value, "visible", self.peak.value == PEAKS[1]))
        on(self.load_best, lambda _e: self.result and self.load(self.result.best))
        on(self.compare_best, lambda _e: self.result and self.compare(self.result.best, self.result.base))

    def for_arm(self, robot: str) -> None:
        """Say where the arm's effort limits come from; on an arm whose URDF limits are
        placeholders (no source), offer a typed limit instead of them (issue 32: the 2-link arm's
        1000 N·m bounded nothing, and a default tuning reached 995 N·m "under the limits")."""
        spec = robot_spec(robot)
        effort = ", ".join(f"{x:g}" for x in joint_limits(robot).effort)
        source = spec.limits.get("source")
        self.limits_note.content = (f"<small>URDF effort limits: {effort} N·m — {source}</small>" if source else
                                    f"<small>URDF effort limits: {effort} N·m, placeholders without a source: a typed limit is offered</small>")
        if not source and self.peak.value == PEAKS[0]:
            self.peak.value, self.peak_value.value = PEAKS[1], PLACEHOLDER_LIMIT
        elif source and self.peak.value == PEAKS[1] and self.peak_value.value == PLACEHOLDER_LIMIT:
            self.peak.value = PEAKS[0]

    def follow(self, controller: str) -> None:
        """Offer the gains ``controller`` reads (a tick on a hidden gain is dropped)."""
        used = CONTROLLER_FIELDS[controller]
        for field, box in self.free.items():
            box.visible = field in used
            if field not in used:
                box.value = False

    # ---- a tuning -----------------------------------------------------------------------------
    def settings(self, base: Scenario) -> dict[str, Any]:
        """:func:`tune`'s arguments from the controls (ValueError at once for what the core refuses)."""
        metric = {v: k for k, v in OBJECTIVES.items()}[self.objective.value]
        objective = Objective(metric, float(self.weight.value) if metric == "iae_tv" else 0.0,
                              over="worst" if self.over.value == "the worst case" else "mean")
        peak = {PEAKS[0]: "urdf", PEAKS[1]: float(self.peak_value.value), PEAKS[2]: None}[self.peak.value]
        constraints = Constraints(peak, float(self.tv.value) or None, bool(self.velocity.value), peak_of=PEAK_OF_MENU[self.peak_of.value])
        cases = robust_cases(base, parse_u(self.u.value), int(self.seeds.value))
        fields = [f for f, box in self.free.items() if box.value and f in CONTROLLER_FIELDS[base.controller]]
        per_joint = self.per_joint.value
        free = [f"{f}[{j}]" if per_joint and isinstance(getattr(base, f), tuple) else f
                for f in fields for j in (range(base.dof) if per_joint and isinstance(getattr(base, f), tuple) else (0,))]
        bounds = bounds_around(base, free, BOUNDS[self.bounds.value])
        budget = int(self.budget.value)
        check_tune(base, objective, constraints, cases, free, bounds, budget)
        seconds = float(self.seconds.value)
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"time limit: must be ≥ 0 s (0 = none), got {seconds!r}")
        return dict(objective=objective, constraints=constraints, cases=cases, free=free, bounds=bounds, budget=budget,
                    seed=int(self.seed.value), seconds=seconds or None)

    def driver(self, base: Scenario) -> Callable[[Any, Callable, Callable[[], bool], int], TuneResult]:
        """The long job: ``drive(runner, progress, cancel, priority)`` tunes around ``base``,
        each generation one call of the worker's runner."""
        kwargs = self.settings(base)
        self.running_budget = kwargs["budget"]  # what its progress line says until its first generation is in

        def drive(runner: Any, progress: Callable, cancel: Callable[[], bool], priority: int) -> TuneResult:
            return tune(base, progress=progress, cancel=cancel, evaluate=evaluate_with(runner, priority), **kwargs)

        return drive

    def started(self, text: str = "queued…") -> None:
        super().started(text)
        self.result = self.partial = None
        self.load_best.visible = self.compare_best.visible = self.checks.visible = False
        self.summary.content = ""
        self._started = time.monotonic()

    def again(self, why: str) -> None:
        """A generation's process died mid-call: that generation runs once more on a fresh one
        (the search goes on, to the same numbers); the status says so until the next tuning."""
        self.note = f" — a generation ran again: {why.split(';')[0]}"

    def progressed(self, fraction: float, snapshot: Callable[[], TuneResult] | None = None) -> None:
        """Progress, the time left and, at most every :data:`DRAW_EVERY` s, the plots so far."""
        self.progress.value = 100.0 * fraction
        ran = time.monotonic() - getattr(self, "_started", time.monotonic())
        left = f", about {ran * (1 - fraction) / fraction:.0f} s left" if fraction > 0.02 else ""
        part = snapshot() if snapshot is not None else self.partial
        best = ""
        if part is not None and part.evaluations:
            self.partial = part
            best = f"; best so far {part.objective.label().split(',')[0]} {short(part.chosen.objective)}" + (
                "" if part.feasible else " (breaks a limit)")
            now = time.monotonic()
            if now - self._drawn >= DRAW_EVERY:
                self._drawn = now
                self.draw(part)
        n, budget = (part.evaluations, part.budget) if part is not None else (0, self.running_budget)  # the job's, not the slider's
        self.say(f"running: {100 * fraction:.0f} % ({n} of {budget} evaluations{left}){best}{self.note}")

    def show(self, r: TuneResult) -> None:
        """The finished tuning: summary, buttons, checks and plots; ``self.result`` last. Gains no
        better than the panel's are said outright, without Load and Compare (issue 33: a small
        budget offered the panel's own gains "tuned")."""
        self.draw(r)
        self.summary.content = self._summary(r)
        self.checks.content = checks_html(r)
        self.checks.visible = True
        self.load_best.visible = r.improved
        self.compare_best.visible = r.improved and r.feasible
        ended = {"done": "budget spent", "converged": "converged", "time": "time up", "cancelled": "cancelled"}[r.status]
        raced = int(r.history["bound"].sum()) if "bound" in r.history else 0
        screened = int(r.history["screen"].sum()) if "screen" in r.history else 0
        how = (f"; {raced} stopped early, once they could not win (racing)" if raced else "") + (
            f"; {screened} screened on the panel's worst case alone" if screened else "")
        self.stopped(f"{r.evaluations} evaluations × {len(r.cases)} cases in {r.elapsed:.1f} s ({ended}{how}).")
        self.result = r

    def _summary(self, r: TuneResult) -> str:
        """The answer in words: the gains found (with the panel's, per joint), what they trade, or
        that nothing better was found; a gain at the end of its range."""
        if not r.improved:
            return f"**{html.escape(r.message, quote=False)}**: raise the budget (Evaluations) or widen the bounds; the panel's gains stand."
        start = r.start()
        gains = ", ".join(f"{symbol(f.field)}{'' if f.joint is None else f'[{f.joint + 1}]'} = {r.chosen.gains[f.name]:.4g}"
                          f" (was {', '.join(f'{v:.4g}' for v in start[f.name])})" for f in r.free)
        trade = r.trade()
        peak = "peak |τ| after the initial step" if r.constraints.peak_of == "transient" else "peak |τ| incl. t = 0"
        said = [("Σ IAE", "iae", "rad·s"), (peak, "peak", "N·m"), ("Σ TV", "tv", "N·m"), ("slowest t_e", "t_e", "s")]
        worst = ", ".join(f"{name} {short(trade[key][0])} → {short(trade[key][1])} {unit}" for name, key, unit in said)
        edge = r.at_bounds()
        warn = f" **{', '.join(edge)} at the end of {'its' if len(edge) == 1 else 'their'} range: widen the bounds.**" if edge else ""
        return f"**Tuned**: {gains}. The trade, worst case: {worst}. {html.escape(r.message, quote=False)}.{warn}"

    # ---- drawing ------------------------------------------------------------------------------
    def draw(self, r: TuneResult) -> None:
        """The convergence plot and the population's cloud with its front (their data replaced)."""
        h = r.history
        if len(h["fitness"]) < 2:
            return
        evals = np.arange(1, len(h["fitness"]) + 1, dtype=float)
        exact = ~h.get("bound", np.zeros(len(evals), bool)) & ~h.get("screen", np.zeros(len(evals), bool))  # on every case, to its end
        feasible = (h["violation"] == 0.0) & exact
        best = np.minimum.accumulate(np.where(feasible, h["objective"], np.inf))
        best[~np.isfinite(best)] = np.nan  # no gains within the limits yet: a gap
        name = r.objective.label().split(",")[0]
        title = f"Convergence: best {name} so far"
        if self.convergence.title != title:
            self.convergence.title = title
        finite = best[np.isfinite(best)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-9) * 0.05
        self.convergence.scales = {"x": uplot.Scale(time=False, auto=False, range=(1.0, float(max(evals[-1], 2.0)))),
                                   "y": uplot.Scale(auto=False, range=(lo - pad, hi + pad))}
        self.convergence.data = (evals, best)
        self.cloud.data = _cloud_data(h, feasible)[0]
        self.box.visible = True

    def clear(self) -> None:
        """Another robot: a tuning of the last one does not apply."""
        self.forget()
        self.convergence.data = (np.ones(2), np.full(2, np.nan))
        self.cloud.data = _cloud_data(None, None)[0]
        self.result = self.partial = None
        self.box.visible = self.checks.visible = self.load_best.visible = self.compare_best.visible = False
        self.summary.content = ""


def _cloud_data(h: dict[str, np.ndarray] | None, feasible: np.ndarray | None) -> tuple[tuple[np.ndarray, ...], tuple[Any, ...]]:
    """(data, series) of the cloud: Σ IAE (worst case) against peak |τ| for every evaluation, the
    front of those that meet the limits (``h`` None: no evaluation yet, a placeholder)."""
    dots = {"show": True, "size": 5, "fill": "#fff"}
    series = (uplot.Series(label="Σ IAE (rad·s)"),
              uplot.Series(label="meets the limits", stroke="#1f77b4", width=0, points={**dots, "stroke": "#1f77b4"}),
              uplot.Series(label="breaks a limit", stroke="#bbb", width=0, points={**dots, "stroke": "#bbb"}),
              uplot.Series(label="front", stroke="#e4572e", width=2, points={"show": False}),
              uplot.Series(label="front points", stroke="#e4572e", width=0, points={**dots, "size": 7, "stroke": "#e4572e"}))
    empty = (np.ones(2),) + (np.full(2, np.nan),) * 4
    if h is None or feasible is None:
        return empty, series
    iae, peak = h["iae"], h["peak"]
    exact = ~h.get("bound", np.zeros(len(iae), bool)) & ~h.get("screen", np.zeros(len(iae), bool))  # (racing's lower bounds, one-case screens: left out)
    ok = np.isfinite(iae) & np.isfinite(peak) & (iae > 0) & (peak > 0) & exact
    order = np.argsort(np.where(ok, iae, np.inf), kind="stable")[: int(ok.sum())]
    x, y, meets = iae[order], peak[order], feasible[order]
    if len(x) < 2:
        return empty, series
    front = set(pareto_front(np.where(meets, x, np.inf), y))
    on_front = np.array([k in front for k in range(len(x))])
    if on_front.any():
        _, _, line, front_points = front_series(x, y, on_front)
    else:
        line = front_points = np.full(len(x), np.nan)
    return (x, np.where(meets, y, np.nan), np.where(meets, np.nan, y), line, front_points), series


def checks_html(r: TuneResult) -> str:
    """The tuned gains in each case: u, seed, Σ IAE, peak |τ|, Σ TV, slowest t_e, the limits;
    the worst case's row in red."""
    worst = r.worst_case()
    rows = []
    for k, c in enumerate(r.chosen.cases):
        s, ok = over_joints(c["metrics"], c["status"]), c["status"] == "ok"
        cells = [f"{c['case'].get('uncertainty', r.base.uncertainty):g}", str(c["case"].get("seed", r.base.seed)),
                 short(s["iae"]) if ok else c["status"], short(s["max_tau"]) if ok else "—",
                 short(s["tv"]) if ok else "—", short(s["t_e"]) if ok else "—",
                 "✓" if c["violation"] == 0.0 else f"✗ +{100 * c['violation']:.3g} %"]
        mark = ' class="bad"' if k == worst else ""
        rows.append(f"<tr{mark}>" + "".join(f"<td>{html.escape(x)}</td>" for x in cells) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in ("u", "seed", "Σ IAE", "peak |τ|", "Σ TV", "t_e", "limits"))
    tv = " Σ TV is the fixed step's (in continuous mode an overestimate near σ = 0: load the gains for the ≈ value)." \
        if r.base.control == "continuous" else ""
    return (f'<div class="tsmc-note">The tuned gains in every case (worst in red; {html.escape(r.constraints.label())}).{tv}</div>'
            f'<div class="tsmc-metrics"><table><tr>{head}</tr>{"".join(rows)}</table></div>')
