"""The guided lessons of the 2-link arm: each one click, each claim checked against its runs.

A :class:`Lesson` sets up case A (and, for most, a case B to compare with), says in one or two
sentences what to look at, and names what the app highlights (a plot, a metric, the log scale).
Its :attr:`Lesson.claims` are functions of the runs the lesson sets up (:class:`Runs`): the
tests (``tests/test_lessons.py``) run them and require every one to hold, so no lesson says what
the app does not show. Claims about chattering (TV) rest on sampled-control runs, whose TV is
converged in dt, never on a continuous-mode fixed-step TV (an integrator artefact,
docs/paper-notes.md, "Numerics").

Every lesson also says what its win cost (:attr:`Lesson.cost`, :meth:`Lesson.cost_line`): one
sentence whose numbers (torque: the transient peak, the step at t = 0, TV) are computed from its
runs, never written in by hand; for continuous control from the continuous-time solution
(:attr:`Runs.true_a`), where the fixed step's TV and peak can be artefacts (lesson 5: RK4's TV is
120× too high), and for sampled control from the fixed step, exact there.

The lessons start from the opening case (:func:`~app.core.scenario.definition.opening_scenario`: the
paper's arm, β read as 1/β, k2 = 30) and change only what they are about.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..scenario.cases import opening_scenario, paper_scenario, switch_controller
from ..scenario.definition import Scenario
from ..sim.result import Result
from ..sim.simulate import simulate
from .compare import effort, matched, same_conditions
from .theory import predict

ROBOT = "planar_rr"


@dataclass
class Runs:
    """The runs a lesson sets up (A, and B in A's situation, effort-matched when the lesson says
    so), the model's predictions for both and, in ``true_a`` / ``true_b``, the metrics that are
    true of each: the continuous-time solution's for continuous control, the fixed step's (exact)
    for sampled control; made by :meth:`Lesson.run` (the page may build one from its runs and
    its accuracy check's metrics)."""

    a: Result
    b: Result | None
    pred_a: list[dict]
    pred_b: list[dict] | None
    true_a: list[dict] | None = None
    true_b: list[dict] | None = None


@dataclass(frozen=True)
class Claim:
    text: str
    holds: Callable[[Runs], bool]


@dataclass(frozen=True)
class Lesson:
    key: str
    title: str
    text: str  # what to look at, one or two sentences (Markdown)
    a: Scenario
    b: Scenario | None = None  # B's controller side (run in A's situation)
    equal_effort: str | None = None  # a kind of compare.EFFORTS ("peak": the transient peak): B's gains scaled to A's torque
    highlight: tuple[str, ...] = ()  # plots ("e", "sigma", "tau", "q") and metrics ("metric:tv", ...)
    log: bool = False  # |e| and |σ| on a log scale
    claims: tuple[Claim, ...] = field(default=())
    teaches: tuple[str, ...] = ()  # the Scenario fields whose controls the lesson is about (the page shows them)
    cost: str = ""  # what the win cost: one sentence, its numbers {a.tv}, {b.peak_transient}, … from the runs (fill)

    @property
    def short(self) -> str:
        """The title up to its first ':' or ',' ("Chattering"): the lesson's name in a menu."""
        return self.title.split(":")[0].split(",")[0]

    def b_scenario(self) -> Scenario | None:
        """B in A's situation, scaled to A's effort if the lesson asks for it (each effort measured
        where it is true: :func:`~app.core.studies.compare.matched`)."""
        if self.b is None:
            return None
        b = same_conditions(self.b, self.a)
        return matched(b, self.a, self.equal_effort).scenario if self.equal_effort else b

    def run(self) -> Runs:
        a = simulate(self.a)
        b_sc = self.b_scenario()
        b = simulate(b_sc) if b_sc is not None else None
        return Runs(a, b, predict(self.a), predict(b_sc) if b_sc is not None else None, true_metrics(a),
                    true_metrics(b) if b is not None else None)

    def cost_line(self, runs: Runs) -> str:
        """What the lesson's win cost, in torque and TV, with the numbers of ``runs`` ("" if the
        lesson has no cost sentence)."""
        return fill(self.cost, runs)

    def verify(self) -> list[tuple[str, bool]]:
        """(claim, whether it holds) for every claim, against fresh runs."""
        runs = self.run()
        return [(c.text, bool(c.holds(runs))) for c in self.claims]


def first_entry(t: np.ndarray, x: np.ndarray, band: float) -> float:
    """The first time |x| ≤ band (not "for good", unlike t_σ and t_e), s; ∞ if never."""
    inside = np.flatnonzero(np.abs(x) <= band)
    return float(t[inside[0]]) if inside.size else math.inf


def _first_below(res: Result, j: int, level: float) -> float:
    below = np.flatnonzero(np.abs(res.e[:, j]) < level)
    return float(res.t[below[0]]) if below.size else math.inf


def _te(res: Result | None, j: int) -> float:
    assert res is not None
    return res.metrics[j]["t_e"]


def _metric(res: Result | None, j: int, key: str) -> float:
    assert res is not None
    return res.metrics[j][key]


def lessons() -> list[Lesson]:
    """The lessons, in order."""
    open_ = opening_scenario(ROBOT)
    # no uncertainty, no noise, and the arm is the controller's own model (the true arm's masses differ)
    exact = dataclasses.replace(open_, uncertainty=0.0, noise_power=0.0, plant="nominal")
    model_error = dataclasses.replace(open_, noise_power=0.0)
    at200 = dataclasses.replace(open_, control=200.0)
    paper = paper_scenario(ROBOT)
    return [
        Lesson(
            "finite-time",
            "Finite time, not exponential",
            "Exact model (the plant is the controller's own model), no noise: the TSM (A) against a conventional SMC "
            "(B, dashed) scaled to the same transient peak torque. On the log scale the TSM's |e| **plunges** to about "
            "10⁻⁸ on every joint within about 0.6 s (finite time; 10⁻⁸ is the 1 ms fixed step's floor, 8× lower at each "
            "halving of dt) while the SMC's decays like an exponential (still above 10⁻⁴ after 1 s, lower at the end: "
            "a fixed step follows an exponential down to round-off), and settles later (t_e).",
            exact, dataclasses.replace(exact, controller="smc"), equal_effort="peak", highlight=("e", "metric:t_e"), log=True, teaches=("controller",),
            claims=(
                Claim("B's transient peak torque equals A's (within 2 %, continuous time)",
                      lambda r: abs(effort(_true(r, "b"), 10.0) - effort(_true(r, "a"), 10.0)) <= 0.02 * effort(_true(r, "a"), 10.0)),
                Claim("the TSM settles first on every joint", lambda r: all(_te(r.a, j) < _te(r.b, j) for j in range(2))),
                Claim("the TSM's |e| is below 1e-8 on every joint within 0.6 s and below 1e-7 from 0.7 s on",
                      lambda r: all(_first_below(r.a, j, 1e-8) <= 0.6 and np.max(np.abs(r.a.e[r.a.t >= 0.7, j])) < 1e-7
                                    for j in range(2))),
                Claim("that floor is the fixed step's: it falls at least 4× when dt is halved",
                      lambda r: _floor_falls_with_dt(r.a.scenario)),
                Claim("the SMC's |e| is above 1e-4 after 1 s on every joint, and below the TSM's at the end",
                      lambda r: all(np.abs(r.b.e[np.searchsorted(r.b.t, 1.0), j]) > 1e-4 and abs(r.b.e[-1, j]) < abs(r.a.e[-1, j])
                                    for j in range(2))),
            ),
            cost=("What the TSM's win cost, B's gains scaled to A's transient peak |τ| ({a.peak_transient} against "
                 "{b.peak_transient} N·m, joint 1 / 2): a TV of {a.tv} against the SMC's {b.tv} N·m (A/B {a/b.tv}) and a "
                 "step at t = 0 of {a.max_tau} against {b.max_tau} N·m."),
        ),
        Lesson(
            "chattering",
            "Chattering: continuous against discontinuous",
            "Both sampled at 200 Hz, as a real robot runs them: the discontinuous TSM (B, eq. 10-11, sign σ) flips its "
            "torque at every sample. Look at τ and at TV, over a thousand times larger for a somewhat lower IAE: the "
            "continuous law (12) removes the chattering.",
            at200, switch_controller(at200, "tsm_discontinuous"), highlight=("tau", "metric:tv"), teaches=("control", "controller"),
            claims=(
                Claim("B's TV is over 1000 × A's on every joint", lambda r: all(_metric(r.b, j, "tv") > 1000 * _metric(r.a, j, "tv")
                                                                             for j in range(2))),
                Claim("B's IAE is lower than A's on every joint, within a factor 2",
                      lambda r: all(0.5 < _metric(r.b, j, "iae") / _metric(r.a, j, "iae") < 1.0 for j in range(2))),
            ),
            cost=("What B's lower IAE ({b.iae} against {a.iae} rad·s) and t_e cost: its TV is {b/a.tv} A's ({b.tv} "
                 "against {a.tv} N·m) and its peak |τ| {b.step} against A's {a.step} N·m (B/A {b/a.max_tau})."),
        ),
        Lesson(
            "beta",
            "β: how fast e slides once σ = 0",
            "The paper's own gains, β = 15 **as printed** (A: σ = e + 15·sig(ė)^γ) and **read as 1/15** (B). As printed, "
            "σ enters the band within 0.02 s (joint 2's leaves it at once and stays near 0.03, where the law balances "
            "the load: t_σ = ∞; joint 1's t_σ of 8.3 s is the noise, which nudges σ1 just out of the band, to 0.012, "
            "until 8.3 s) but e then slides for about 16 s (the predicted t_e), so t_e = ∞ within the run: a "
            "large β slows the sliding phase.",
            paper, dataclasses.replace(paper, surface="inverse"), highlight=("e", "sigma", "metric:t_e"), teaches=("beta", "surface"),
            claims=(
                Claim("A's σ enters the band within 0.02 s", lambda r: all(first_entry(r.a.t, r.a.sigma[:, j], 0.01) < 0.02 for j in range(2))),
                Claim("A's joint 2 σ is out of the band after 0.05 s, near its predicted load offset (within 20 %), t_σ = ∞",
                      lambda r: np.min(np.abs(r.a.sigma[r.a.t > 0.05, 1])) > 0.01 and math.isinf(r.a.metrics[1]["t_sigma"])
                      and abs(np.mean(r.a.sigma[r.a.t > 1.0, 1]) - r.pred_a[1]["offset"]) <= 0.2 * abs(r.pred_a[1]["offset"])),
                Claim("A never settles within 10 s and its predicted t_e is over 10 s",
                      lambda r: all(math.isinf(_te(r.a, j)) and r.pred_a[j]["t_e"] > 10.0 for j in range(2))),
                Claim("B's joint 1 settles within 3 s", lambda r: _te(r.b, 0) < 3.0),
                Claim("A's joint 1 t_σ is 8.3 s (8 to 8.6) because of the noise: σ1 stays within 0.012 after 0.05 s, and "
                      "without the noise within the band (t_σ < 0.05 s)",
                      lambda r: 8.0 < r.a.metrics[0]["t_sigma"] < 8.6 and _sigma_leaves_only_with_noise(r.a.scenario)),
            ),
            cost=("What B's settling costs: a transient peak |τ| of {b.peak_transient} against A's {a.peak_transient} N·m "
                 "(B/A {b/a.peak_transient}); its TV is {b.tv} against {a.tv} N·m (B/A {b/a.tv})."),
        ),
        Lesson(
            "k1-k2",
            "k1 and k2: who holds the model error",
            "The paper's load (u = 1), no noise, k1 + k2 = 35 in both: A (k2 = 30) holds joint 2 within 0.0005 rad, "
            "B (k1 = 30, k2 = 5) keeps the offset where k1·e + k2·sig(e)^ρ balances the load's gravity (dashed bound "
            "lines), above the band. Near e = 0, k2·sig(e)^ρ does the work, not k1·e.",
            model_error, dataclasses.replace(model_error, k1=30.0, k2=5.0), highlight=("e", "metric:t_e"), teaches=("k1", "k2"),
            claims=(
                Claim("the predicted offsets match the runs (within 5 % or 5e-5 rad)",
                      lambda r: all(abs(float(res.e[-1, j]) - p[j]["offset"]) <= max(0.05 * abs(p[j]["offset"]), 5e-5)
                                    for res, p in ((r.a, r.pred_a), (r.b, r.pred_b)) for j in range(2))),
                Claim("A's joint 2 offset is below 0.001 rad and B's above the band",
                      lambda r: abs(r.pred_a[1]["offset"]) < 1e-3 and abs(r.pred_b[1]["offset"]) > 0.01),
                Claim("A settles on both joints, B's joint 2 never", lambda r: _te(r.a, 1) < 1.0 and math.isinf(_te(r.b, 1))),
            ),
            cost=("What A's hold on joint 2 costs: a transient peak |τ| of {a.peak_transient} against B's {b.peak_transient} "
                 "N·m (A/B {a/b.peak_transient}), a peak with the t = 0 step of {a.step} against {b.step} N·m and a TV of "
                 "{a.tv} against {b.tv} N·m."),
        ),
        Lesson(
            "rho",
            "ρ: the finite-time exponent",
            "The same load, ρ = 0.2 (A) against ρ = 0.7 (B): the smaller ρ, the stronger k2·sig(σ)^ρ near σ = 0 and "
            "the smaller the error the model mismatch leaves (bound lines on e). Then move γ and read the predicted "
            "sliding time in the table: here a larger γ shortens it (not in general: it depends on β and on |e| there).",
            dataclasses.replace(model_error, rho=0.2), dataclasses.replace(model_error, rho=0.7), highlight=("e", "metric:t_e"),
            teaches=("rho", "gamma"),
            claims=(
                Claim("A's joint 2 offset is under a tenth of B's",
                      lambda r: abs(r.pred_a[1]["offset"]) < 0.1 * abs(r.pred_b[1]["offset"])
                      and abs(float(r.a.e[-1, 1])) < 0.1 * abs(float(r.b.e[-1, 1]))),
                Claim("B's joint 2 never settles, A's does", lambda r: math.isinf(_te(r.b, 1)) and _te(r.a, 1) < 1.0),
                Claim("A's predicted sliding time falls as γ rises (1.05, 11/9, 1.6, 1.9)",
                      lambda r: _sliding_falls_with_gamma(r.a.scenario)),
                Claim("A's fixed-step TV is over 100× its continuous-time TV on every joint (an integrator artefact)",
                      lambda r: all(r.a.metrics[j]["tv"] > 100 * _true(r, "a")[j]["tv"] for j in range(2))),
            ),
            cost=("What ρ = 0.2's smaller offset costs: a TV of {a.tv} against ρ = 0.7's {b.tv} N·m (A/B {a/b.tv}; the 1 ms "
                 "fixed step shows {a_fixed.tv} for A, an artefact of sig(σ)^0.2's infinite slope) and a peak |τ| of "
                 "{a.step} against {b.step} N·m."),
        ),
        Lesson(
            "robustness",
            "Robustness: twice the model error, three times the noise",
            "u = 2 (twice the paper's bounds of eq. 17) and noise × 3: every joint still settles within about 0.3 s, "
            "and |e| stays within the predicted ultimate bound (dashed lines on e): convergence to a bound, not to 0.",
            dataclasses.replace(open_, uncertainty=2.0, noise_power=tuple(3 * p for p in open_.noise_power)),
            highlight=("e", "metric:t_e"), teaches=("uncertainty", "noise_power"),
            claims=(
                Claim("every joint settles within 1 s", lambda r: all(_te(r.a, j) < 1.0 for j in range(2))),
                Claim("after 5 s |e| stays within the predicted bound",
                      lambda r: all(np.max(np.abs(r.a.e[r.a.t > 5.0, j])) <= r.pred_a[j]["bound"] for j in range(2))),
            ),
            cost=("What the robustness costs: a transient peak |τ| of {a.peak_transient} N·m, a TV of {a.tv} N·m and a "
                 "feedback RMS of {a.rms_feedback} N·m (joint 1 / 2)."),
        ),
    ]


def true_metrics(res: Result) -> list[dict]:
    """The metrics true of ``res``: the continuous-time solution's for continuous control (where
    the fixed step's TV and peak near σ = 0 can be artefacts), the fixed step's for sampled
    control (its held torque is exact)."""
    if res.scenario.control != "continuous":
        return res.metrics
    from ..sim.accurate import simulate_accurate

    return simulate_accurate(res.scenario).metrics


def _true(r: Runs, side: str) -> list[dict]:
    res = r.a if side == "a" else r.b
    assert res is not None
    given = r.true_a if side == "a" else r.true_b
    return given if given is not None else true_metrics(res)


def _n(x: float) -> str:
    """A torque or TV as the cost sentences print it: 3 significant digits (1.26e5 beyond 10⁴)."""
    return f"{x:.3g}".replace("e+0", "e").replace("e+", "e")


def _pair(ms: list[dict], key: str) -> str:
    """The joints' values of ``key``, "x / y"."""
    return " / ".join(_n(m[key]) for m in ms)


def _ratio(a: list[dict], b: list[dict], key: str) -> str:
    """``b``'s ``key`` over ``a``'s per joint, "r1 / r2×" (3 significant digits, whole from 100 on)."""
    ratios = [mb[key] / ma[key] for ma, mb in zip(a, b)]
    return " / ".join(f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}" for x in ratios) + "×"


def _step(ms: list[dict]) -> str:
    """Each joint's peak |τ| with where it is: "70.6 (t = 0)" or "117 (0.146 s)"."""
    return " / ".join(f"{_n(m['max_tau'])} ({'t = 0' if m['t_max_tau'] == 0.0 else format(m['t_max_tau'], '.3g') + ' s'})"
                      for m in ms)


_FIELD = re.compile(r"\{(a|b|a/b|b/a|a_fixed)\.(\w+)\}")


def fill(template: str, r: Runs) -> str:
    """A cost sentence: ``template`` with each ``{side.key}`` replaced by the runs' numbers, joint 1 /
    joint 2: ``a``, ``b`` the metric ``key`` of A, B (their true metrics, :attr:`Runs.true_a`),
    ``a/b``, ``b/a`` their ratio per joint, ``a_fixed`` A's fixed-step value; ``key`` ``step`` is
    the peak |τ| with where it is ("70.6 (t = 0)")."""
    def value(m: re.Match) -> str:
        side, key = m.group(1), m.group(2)
        if side in ("a/b", "b/a"):
            top, bottom = (_true(r, "a"), _true(r, "b")) if side == "a/b" else (_true(r, "b"), _true(r, "a"))
            return _ratio(bottom, top, key)
        ms = r.a.metrics if side == "a_fixed" else _true(r, side)
        return _step(ms) if key == "step" else _pair(ms, key)

    return _FIELD.sub(value, template)


def _floor_falls_with_dt(sc: Scenario, at: float = 0.7) -> bool:
    """The TSM's |e| floor after ``at`` s is the fixed step's: halving dt lowers it at least 4×
    (measured: 1.4e-8, 1.4e-9, 1.7e-10 rad at dt = 1, 0.5, 0.25 ms; the continuous-time solution
    reaches 10⁻¹³)."""
    runs = [simulate(dataclasses.replace(sc, dt=dt, duration=2.0)) for dt in (sc.dt, sc.dt / 2)]
    floors = [float(np.max(np.abs(r.e[r.t >= at]))) for r in runs]
    return floors[1] < 0.25 * floors[0]


def _sigma_leaves_only_with_noise(sc: Scenario, joint: int = 0) -> bool:
    """Joint ``joint``'s σ (printed β) stays within 0.012 from 0.05 s on and is out of the band
    after 1 s, so t_σ is late; without the noise it stays in from 0.05 s on (t_σ < 0.05 s)."""
    noisy, clean = simulate(sc), simulate(dataclasses.replace(sc, noise_power=0.0))
    late = noisy.t > 0.05
    nudged = np.max(np.abs(noisy.sigma[late, joint])) < 0.012 and noisy.metrics[joint]["t_sigma"] > 1.0
    return bool(nudged and np.max(np.abs(clean.sigma[late, joint])) <= 0.01 and clean.metrics[joint]["t_sigma"] < 0.05)


def _sliding_falls_with_gamma(base: Scenario) -> bool:
    slides = [predict(dataclasses.replace(base, gamma=g))[0]["t_slide"] for g in (1.05, 11 / 9, 1.6, 1.9)]
    return all(a > b for a, b in zip(slides, slides[1:]))


def paper_claims() -> list[tuple[str, bool]]:
    """The sentence ``paper_why`` of the 2-link arm's robot.json, checked (tests/test_lessons.py)."""
    paper = paper_scenario(ROBOT)
    printed, inverse = simulate(paper), simulate(dataclasses.replace(paper, surface="inverse"))
    pred_p, pred_i = predict(paper), predict(dataclasses.replace(paper, surface="inverse"))
    return [
        ("printed: σ enters the band within 0.02 s", all(first_entry(printed.t, printed.sigma[:, j], 0.01) < 0.02 for j in range(2))),
        ("printed: e slides for about 16 s (predicted t_e 14-18 s), t_e = ∞ within 10 s",
         all(14.0 < p["t_e"] < 18.0 and math.isinf(m["t_e"]) for p, m in zip(pred_p, printed.metrics))),
        ("inverse: joint 1 settles in about 2.1 s", 1.8 < inverse.metrics[0]["t_e"] < 2.4),
        ("inverse: joint 2 keeps an offset of about 0.034 rad", abs(pred_i[1]["offset"] - 0.034) < 0.002
         and math.isinf(inverse.metrics[1]["t_e"])),
    ]
