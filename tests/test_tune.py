"""Tune for me (app.core.studies.tune): the tuned gains beat the panel's and hold the limits in
every case (each re-run on its own with simulate), a seed gives one answer, an impossible
constraint is said, the robust objective is the worst case, cancel stops, the executor's paths
agree, bad input is refused."""
import dataclasses
import math
import threading

import numpy as np
import pytest

from app.core import Constraints, Objective, opening_scenario, robust_cases, simulate, tune
from app.core.run.executors import InThread, Runner
from app.core.run.isolated import IsolatedSimulator
from app.core.studies.tune import PENALTY, evaluate_with, free_gains, run_generation, run_objective

# the 2-link arm's opening case at the paper's u = 1 with its noise, on a 3 s horizon (the
# transient is over by 0.4 s; a short run keeps the test quick)
BASE = dataclasses.replace(opening_scenario("planar_rr"), duration=3.0)
NOISY = [{"uncertainty": 1.0, "seed": 0}, {"uncertainty": 1.0, "seed": 1}]
PEAK = 150.0  # N·m, the limit


@pytest.fixture(scope="module")
def tuned():
    return tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY, ("k1", "k2", "beta"), budget=60, seed=3)


def test_tuned_gains_beat_the_opening_case_and_hold_the_limit_in_every_case(tuned):
    assert BASE.noise_power[0] > 0 and tuned.status == "done" and tuned.evaluations == 60
    assert tuned.feasible, tuned.message
    opening = max(sum(m["iae"] for m in simulate(dataclasses.replace(BASE, **c)).metrics) for c in NOISY)
    assert tuned.baseline.objective == pytest.approx(opening, rel=1e-12)  # the panel's gains, as simulate runs them
    assert tuned.chosen.objective < 0.95 * opening  # better by more than noise
    worst = 0.0
    for case in NOISY:  # each case re-run on its own, through simulate, not the batch
        res = simulate(dataclasses.replace(tuned.best, **case))
        assert res.status == "ok"
        assert max(m["max_tau"] for m in res.metrics) <= PEAK
        worst = max(worst, sum(m["iae"] for m in res.metrics))
    assert worst == pytest.approx(tuned.chosen.objective, rel=1e-9)
    assert tuned.best.k1[0] == tuned.best.k1[1] == tuned.chosen.gains["k1"]  # linked: every joint
    # the history: one row per evaluation, the best-so-far never rises and ends at the chosen fitness
    h = tuned.history
    assert len(h["fitness"]) == 60 and np.all(np.diff(h["best"]) <= 0) and h["best"][-1] == tuned.chosen.fitness
    assert "beats the panel's" in tuned.message


def test_the_same_seed_gives_the_same_result_and_another_seed_another_search(tuned):
    again = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY, ("k1", "k2", "beta"), budget=60, seed=3)
    assert again.chosen.gains == tuned.chosen.gains and np.array_equal(again.history["fitness"], tuned.history["fitness"])
    other = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY, ("k1", "k2", "beta"), budget=30, seed=4)
    assert not np.array_equal(other.history["fitness"][:30], tuned.history["fitness"][:30])


def test_a_constraint_no_gains_can_meet_is_said_not_a_silent_best():
    r = tune(BASE, Objective("iae"), Constraints(peak=1.0), NOISY[:1], ("k1", "k2"), budget=20, seed=0)
    assert not r.feasible and r.chosen.fitness >= PENALTY and r.chosen.violation > 0
    assert r.message.startswith("no gains met peak |τ| ≤ 1 N·m")
    # the least violating of those evaluated
    assert r.chosen.violation == min(r.history["violation"])


def test_the_robust_objective_is_the_worst_case_and_a_dominating_case_decides_it():
    # a case that starts 1 rad further from the reference dominates the tracking error
    loud = {"uncertainty": 1.0, "seed": 0, "q0": tuple(q + 1.0 for q in BASE.q0)}
    cases = [{"uncertainty": 0.0, "seed": 0}, loud]
    worst = tune(BASE, Objective("iae"), Constraints(peak=None), cases, ("k1", "k2"), budget=20, seed=1)
    mean = tune(BASE, Objective("iae", over="mean"), Constraints(peak=None), cases, ("k1", "k2"), budget=20, seed=1)
    for r in (worst, mean):
        per_case = [c["objective"] for c in r.chosen.cases]
        assert per_case[1] > 2 * per_case[0]  # the loud case dominates
    per_case = [c["objective"] for c in worst.chosen.cases]
    assert worst.chosen.objective == max(per_case) and worst.worst_case() == 1
    loud_run = simulate(dataclasses.replace(worst.best, **loud))  # the case re-run on its own
    assert worst.chosen.objective == pytest.approx(sum(m["iae"] for m in loud_run.metrics), rel=1e-9)
    assert mean.chosen.objective == pytest.approx(np.mean([c["objective"] for c in mean.chosen.cases]), rel=1e-12)


def test_objectives_t_e_and_chattering_price():
    ms = [{"iae": 0.1, "tv": 100.0, "t_e": 0.3}, {"iae": 0.2, "tv": 50.0, "t_e": math.inf}]
    assert run_objective(ms, "ok", Objective("iae"), 3.0) == pytest.approx(0.3)
    assert run_objective(ms, "ok", Objective("iae_tv", weight=1e-3), 3.0) == pytest.approx(0.3 + 0.15)
    assert run_objective(ms, "ok", Objective("t_e"), 3.0) == pytest.approx(3.3)  # never settles: T + Σ IAE
    assert run_objective(ms, "ok", Objective("t_e", joint=0), 3.0) == 0.3
    assert run_objective(ms, "diverged", Objective("iae"), 3.0) == math.inf


def test_cancel_stops_the_search_with_the_best_so_far():
    told = threading.Event()
    seen = []

    def progress(fraction, partial):
        seen.append(fraction)
        if partial().evaluations > 0:
            told.set()

    r = tune(BASE, Objective("iae"), Constraints(), NOISY[:1], ("k1", "k2"), budget=200, seed=0,
             progress=progress, cancel=told.is_set)
    assert r.status == "cancelled" and 0 < r.evaluations < 200
    assert r.chosen.fitness <= r.baseline.fitness and len(r.history["fitness"]) == r.evaluations
    assert seen == sorted(seen) and seen[-1] < 1.0


def test_an_executor_runners_path_gives_the_in_process_answer():
    """The app's path (each generation through a runner: a child process here) = the in-process path."""
    here = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY[:1], ("k1", "beta"), budget=20, seed=2)
    child = IsolatedSimulator()
    try:
        there = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY[:1], ("k1", "beta"), budget=20, seed=2,
                     evaluate=evaluate_with(child))
    finally:
        child.close()
    assert there.chosen.gains == here.chosen.gains and np.array_equal(there.history["fitness"], here.history["fitness"])


def test_a_split_generation_equals_the_whole(monkeypatch):
    groups = [[dataclasses.replace(BASE, **c, k1=(k, k)) for k in (2.0, 5.0, 9.0)] for c in NOISY]
    whole = run_generation(groups)
    job = run_generation.split(groups, parts=4)
    assert len(job.parts) == 4
    joined = job.join([fn(*args) for fn, args, _ in job.parts], 0.0)
    assert joined == whole


def test_per_joint_gains_and_bounds():
    free = free_gains(BASE, ["k1[1]", "gamma"], {"k1[1]": (1.0, 10.0)})
    assert [(f.name, f.low, f.high, f.log) for f in free] == [("k1[1]", 1.0, 10.0, True), ("gamma", 1.05, 1.95, False)]
    r = tune(BASE, Objective("iae"), Constraints(peak=None), NOISY[:1], ["k1[1]"], {"k1[1]": (1.0, 10.0)}, budget=10)
    assert r.best.k1[0] == BASE.k1[0] and 1.0 <= r.best.k1[1] <= 10.0


@pytest.mark.parametrize("kwargs, says", [
    ({"free": ["kp"]}, "kp is not a gain of this controller"),
    ({"free": ["zeta"]}, "unknown gain"),
    ({"free": []}, "at least one gain"),
    ({"free": ["k1[5]"]}, "names no joint"),
    ({"free": ["gamma[0]"]}, "gamma is one number"),
    ({"free": ["k1", "k1[0]"]}, "on every joint and on joint 0"),
    ({"bounds": {"k1": (0.0, 5.0)}}, "low > 0"),
    ({"bounds": {"k1": (5.0, math.inf)}}, "finite low < high"),
    ({"budget": 3}, "at least 10 evaluations"),
    ({"budget": 10**9}, "exceeds the tuning budget"),
    ({"cases": []}, "cases: at least one"),
    ({"cases": [{"k1": 3.0}]}, "not the gains"),
    ({"cases": [{"uncertainty": -1.0}]}, "uncertainty"),
    ({"objective": Objective("speed")}, "objective: must be one of"),
    ({"objective": Objective("iae_tv", weight=-1.0)}, "λ must be finite"),
    ({"constraints": Constraints(peak=-5.0)}, "peak: must be"),
])
def test_bad_input_is_refused_naming_the_field(kwargs, says):
    args = dict(base=BASE, free=("k1",), budget=10)
    args.update(kwargs)
    with pytest.raises(ValueError, match=says.replace("|", r"\|").replace("[", r"\[")):
        tune(**args)


def test_robust_cases_are_the_u_values_by_seed_and_one_seed_without_noise():
    assert robust_cases(BASE, (0.0, 1.0, 2.0), 2) == [{"uncertainty": u, "seed": s} for u in (0.0, 1.0, 2.0) for s in (0, 1)]
    quiet = dataclasses.replace(BASE, noise_power=0.0)
    assert robust_cases(quiet, (1.0,), 5) == [{"uncertainty": 1.0, "seed": 0}]


def test_through_passes_the_priority_and_returns_the_runners_value():
    calls = []

    class Spy(InThread):
        def call(self, fn, *args, progress=None, cancel=None, priority=0):
            calls.append(priority)
            return super().call(fn, *args, progress=progress, cancel=cancel)

    runner: Runner = Spy()
    groups = [[BASE]]
    assert evaluate_with(runner, priority=7)(groups, None, None) == run_generation(groups) and calls == [7]


def test_the_pareto_front_is_every_point_no_other_beats_on_both():
    rng = np.random.default_rng(0)
    a, b = rng.random(60), rng.random(60)
    a[3], b[7] = math.inf, math.nan  # left out
    from app.core import pareto_front

    front = pareto_front(a, b)
    brute = [k for k in range(60) if np.isfinite(a[k]) and np.isfinite(b[k]) and not any(
        (a[m] <= a[k] and b[m] <= b[k] and (a[m] < a[k] or b[m] < b[k])) for m in range(60) if np.isfinite(a[m]) and np.isfinite(b[m]))]
    assert sorted(front) == sorted(brute) and [a[k] for k in front] == sorted(a[k] for k in front)


@pytest.mark.slow
def test_the_optimiser_notes_gains_are_what_the_tuning_finds():
    """The 2-link arm's note "what does the optimiser trade away?" quotes a tuning: its settings
    (robot.json, "tuned") re-run give the note's gains to 4 significant digits."""
    from app.core import robot_spec
    from app.core.studies.notes import notes

    raw = robot_spec("planar_rr").raw["notes"][0]
    (note,) = notes("planar_rr")
    how = raw["tuned"]
    base = note.base
    r = tune(base, Objective(how["objective"], over=how["over"]), Constraints(how["peak"]),
             robust_cases(base, how["u"], how["seeds"]), how["free"], budget=how["budget"], seed=how["seed"])
    assert r.feasible and r.status == "done"
    for field in how["free"]:
        assert getattr(note.tried, field)[0] == float(f"{r.chosen.gains[field]:.4g}"), field
    assert f"β = {r.chosen.gains['beta']:.3g}" in note.text and f"k2 = {r.chosen.gains['k2']:.3g}" in note.text


def test_a_time_limit_ends_the_search_after_the_generation_that_passed_it():
    r = tune(BASE, Objective("iae"), Constraints(), NOISY[:1], ("k1", "k2"), budget=100, seed=0, seconds=1e-9)
    assert r.status == "time" and 0 < r.evaluations < 100  # the first generation, then no more
    assert r.evaluations == len(r.history["fitness"]) and r.chosen.fitness <= r.baseline.fitness


def test_a_tuned_gain_at_the_end_of_its_range_is_named():
    r = tune(BASE, Objective("iae"), Constraints(peak=None), NOISY[:1], ("k1", "k2"), {"k2": (1.0, 100.0)}, budget=10, seed=0)
    for k2, edge in ((100.0, ["k2"]), (1.0, ["k2"]), (99.5, ["k2"]), (10.0, []), (95.0, [])):  # 1 % of the log axis: ×1.047
        r.chosen.gains["k2"] = k2
        assert r.at_bounds() == edge, k2
