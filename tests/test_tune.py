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
from app.core.studies.tune import (HISTORY, PENALTY, Race, _limits, _selected, evaluate_with, free_gains, run_generation,
                                   run_objective)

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
        assert max(m["peak_transient"] for m in res.metrics) <= PEAK  # the default: the transient peak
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


def test_the_peak_limit_holds_the_transient_peak_by_default_or_the_whole_run_with_its_step():
    """The opening case's step at t = 0 is 70.65 N·m, its transient peak 63.0 (tests/test_metrics.py):
    a 66 N·m limit on the transient peak passes the panel's gains, on the whole run it does not."""
    from app.core.studies.tune import run_violation

    res = simulate(dataclasses.replace(BASE, **NOISY[0]))
    limits = ((1000.0,) * 2, (100.0,) * 2)
    assert run_violation(res.metrics, "ok", Constraints(peak=66.0), *limits) == 0.0
    whole = run_violation(res.metrics, "ok", Constraints(peak=66.0, peak_of="all"), *limits)
    assert whole == pytest.approx(max(m["max_tau"] for m in res.metrics) / 66.0 - 1.0)
    assert Constraints(peak=66.0).label() == "transient peak |τ| ≤ 66 N·m"
    assert Constraints(peak="urdf", peak_of="all").label() == "peak |τ| incl. t = 0 ≤ the URDF effort limits"
    r = tune(BASE, Objective("iae"), Constraints(peak=PEAK, peak_of="all"), NOISY[:1], ("k1", "k2"), budget=20, seed=0)
    for case in NOISY[:1]:
        assert max(m["max_tau"] for m in simulate(dataclasses.replace(r.best, **case)).metrics) <= PEAK
    assert np.all(r.history["peak"][r.history["violation"] == 0.0] <= PEAK)


def test_a_constraint_no_gains_can_meet_is_said_not_a_silent_best():
    r = tune(BASE, Objective("iae"), Constraints(peak=1.0), NOISY[:1], ("k1", "k2"), budget=20, seed=0)
    assert not r.feasible and r.chosen.fitness >= PENALTY and r.chosen.violation > 0
    assert r.message.startswith("no gains met transient peak |τ| ≤ 1 N·m")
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


RACES = {  # what racing must not change: each objective, the mean, Deb's rule between infeasible gains, screening
    "iae, peak limit": (Objective("iae"), Constraints(peak=PEAK), {}),
    "t_e, no limit (its own bound races)": (Objective("t_e"), Constraints(peak=None), {}),
    "iae + λ·tv, mean, tv limit": (Objective("iae_tv", weight=1e-4, over="mean"), Constraints(peak=PEAK, tv=3000.0), {}),
    "nothing feasible": (Objective("iae"), Constraints(peak=1.0), {}),
    "iae, peak limit, screened": (Objective("iae"), Constraints(peak=PEAK), {"budget": 120}),
}


@pytest.mark.parametrize("objective, constraints, more", RACES.values(), ids=RACES.keys())
def test_racing_gives_the_same_selections_and_tuned_gains_bit_for_bit_for_fewer_steps(objective, constraints, more):
    """Issue 33: each trial's runs stop once it cannot beat its target. The same trials are
    evaluated in the same order (each trial is made from the population: every selection was the
    same), the result is the same to the bit, the best-so-far too; a stopped trial's row holds
    lower bounds of its exact numbers (flagged), above the best so far; fewer steps."""
    kwargs = {**dict(objective=objective, constraints=constraints, cases=NOISY, free=("k1", "k2"), budget=60, seed=3), **more}
    on, off = tune(BASE, **kwargs), tune(BASE, race=False, **kwargs)
    budget, members = kwargs["budget"], 10
    assert on.race and not off.race and on.evaluations == off.evaluations == budget and on.status == off.status
    assert np.array_equal(on.history["gains"], off.history["gains"])
    assert on.chosen == off.chosen and on.best == off.best and on.baseline == off.baseline and not on.chosen.bound
    assert np.array_equal(on.history["best"], off.history["best"])
    stopped = on.history["bound"]
    assert stopped.any() and not off.history["bound"].any() and not stopped[:members].any()  # (the first population: no targets)
    for key in (k for k in HISTORY if k != "bound"):
        assert np.array_equal(on.history[key][~stopped], off.history[key][~stopped]), key
        assert np.all(on.history[key][stopped] <= off.history[key][stopped] * (1 + 1e-9)), key
    h, screened = on.history, on.history["screen"]
    best = np.where(screened, np.minimum.accumulate(np.where(screened, h["fitness"], np.inf)), h["best"])  # (per DE run)
    assert np.all(h["fitness"][stopped] > best[stopped])  # each lost: never the best so far
    if on.history["screen"].any():  # 60 screened on one case, 10 (the second first population: one case more,
        # no targets), 50 on both
        assert on.history["screen"].sum() == 60 and not stopped[60:70].any() and off.steps == (2 + 60 + 10 + 50 * 2) * 3000
    else:
        assert off.steps == off.full_steps == 61 * 2 * 3000
    assert on.steps < 0.85 * off.steps  # (0.44 to 0.80 measured; the mean with a TV limit races least)


def test_racing_costs_the_trials_de_keeps_and_little_more():
    """Where the steps go: the panel's gains, the first population and every trial DE keeps run
    in full; here (Σ IAE under a peak limit, a 10 s horizon) nearly every trial DE rejects was
    stopped, early, so racing costs little more than that floor. It cannot do better without
    changing the search: a kept trial's exact fitness enters the population."""
    base = dataclasses.replace(BASE, duration=10.0)
    r = tune(base, Objective("iae"), Constraints(peak=PEAK), NOISY[:1], ("k1", "k2"), budget=40, seed=1)
    h, steps = r.history, 10_000
    energies, kept = _selected(None, h["fitness"][:10]), 0  # DE's selections, replayed from the history
    for g in range(10, 40, 10):
        trials = np.where(h["bound"][g:g + 10], np.inf, h["fitness"][g:g + 10])
        kept += int(np.sum(trials <= energies))
        energies = _selected(energies, trials)
    assert kept > 0 and h["bound"].sum() >= 0.9 * (30 - kept)  # (a trial that loses by a hair may run to its end)
    floor = (1 + 10 + kept) * steps
    assert floor < r.steps < 1.25 * floor


def test_screening_runs_the_first_generations_on_the_worst_case_and_checks_the_answer_on_every_case():
    """The default screen (half the budget): DE first on the case worst for the panel's gains
    only, then from that population (the panel's gains back in) on every case; the answer is
    gains evaluated on every case (re-run here on their own), the best-so-far leaves the screened
    rows out, and the screened runs of the second run's first population are not made again."""
    loud = {"uncertainty": 1.0, "seed": 0, "q0": tuple(q + 0.2 for q in BASE.q0)}  # the panel's worst case
    cases = [NOISY[1], loud]
    kwargs = dict(objective=Objective("iae"), constraints=Constraints(peak=PEAK), free=("k1", "k2"), seed=3, population=6)
    r = tune(BASE, cases=cases, budget=72, **kwargs)  # 6 per generation: 6 generations screened, then 6 on every case
    h = r.history
    assert h["screen"][:36].all() and not h["screen"][36:].any() and r.evaluations == 72
    assert r.baseline.cases[1]["objective"] > r.baseline.cases[0]["objective"]
    assert not r.chosen.bound and [c["case"] for c in r.chosen.cases] == cases  # evaluated on every case
    worst = max(sum(m["iae"] for m in simulate(dataclasses.replace(r.best, **c)).metrics) for c in cases)
    assert worst == pytest.approx(r.chosen.objective, rel=1e-9)
    assert any(np.array_equal(h["gains"][k], [r.chosen.gains[g.name] for g in r.free]) for k in range(36, 72))
    assert np.all(np.isinf(h["best"][:36])) and h["best"][-1] == r.chosen.fitness == min(h["fitness"][36:][~h["bound"][36:]])
    assert any(np.array_equal(h["gains"][0], x) for x in h["gains"][36:42])  # the panel's gains, in the second first population
    # each screened run made once: the baseline (2), 36 screened (1 each), the second first population (1 more each), …
    assert tune(BASE, cases=cases, budget=72, race=False, **kwargs).steps == (2 + 36 + 6 + 30 * 2) * 3000
    # no screening with one case, or with fewer than 6 generations a run
    for alone in (tune(BASE, cases=cases[:1], budget=72, **kwargs), tune(BASE, cases=cases, budget=66, **kwargs)):
        assert not alone.history["screen"].any()


@pytest.mark.slow
def test_the_apps_default_tuning_of_the_opening_case_costs_a_third_of_the_steps_and_beats_the_opening_gains():
    """Issue 33's acceptance, counted in steps (the seconds are bench/bench_tune.py's): the Tune
    tab's default (200 evaluations × u = 0 and 1 × 2 noise seeds, 10 s, β, k1, k2, worst-case Σ
    IAE under the URDF limits, seed 0) simulates at most a third of the steps of every
    evaluation in full, and beats the opening gains."""
    base = opening_scenario("planar_rr")
    r = tune(base, Objective("iae"), Constraints("urdf"), robust_cases(base, (0.0, 1.0), 2), ("beta", "k1", "k2"),
             budget=200, seed=0)
    assert r.status == "done" and r.evaluations == 200 and r.feasible and r.improved
    assert r.steps <= r.full_steps / 3 and r.full_steps == 201 * 4 * 10_000
    assert r.chosen.objective < 0.5 * r.baseline.objective


def test_the_result_says_whether_the_search_found_better_gains_and_what_they_trade(tuned):
    assert tuned.improved and "beats the panel's" in tuned.message
    trade = tuned.trade()
    peak = tuned.constraints.peak_key  # the peak the limit holds (the transient one by default)
    for key, metric in (("iae", "iae"), ("peak", peak), ("peak_all", "max_tau"), ("tv", "tv"), ("t_e", "t_e")):
        combine = max if metric in (peak, "max_tau", "t_e") else sum
        for side, sc in ((0, BASE), (1, tuned.best)):  # each worst case re-run on its own
            worst = max(combine(m[metric] for m in simulate(dataclasses.replace(sc, **c)).metrics) for c in NOISY)
            assert trade[key][side] == pytest.approx(worst, rel=1e-9), (key, side)
    assert trade["iae"][1] < trade["iae"][0] and trade["peak"][1] <= PEAK
    # k2 = 30 at the top of its range: more k2 would help, none in range does; the result says so
    none = tune(BASE, Objective("iae"), Constraints(peak=None), NOISY[:1], ("k2",), {"k2": (1.0, 30.0)}, budget=10, seed=0)
    assert not none.improved and none.feasible
    assert none.message.startswith("no better gains than the panel's found in 10 evaluations")
    assert none.trade()["iae"][1] >= none.trade()["iae"][0]


def test_the_panels_gains_are_run_as_they_are_per_joint():
    """The PUMA's panel has β = 21, 9, 20: the start is those three values and the baseline runs
    them (not β = 21 on every joint)."""
    puma = dataclasses.replace(opening_scenario("puma560"), duration=0.5)
    r = tune(puma, Objective("iae"), Constraints(peak=None), [{"uncertainty": 1.0}], ("beta", "k1[1]"), budget=10, seed=0)
    assert puma.beta == (21.0, 9.0, 20.0) and r.start() == {"beta": (21.0, 9.0, 20.0), "k1[1]": (20.0,)}
    panel = sum(m["iae"] for m in simulate(dataclasses.replace(puma, uncertainty=1.0)).metrics)
    assert r.baseline.objective == pytest.approx(panel, rel=1e-12)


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
    """The app's path (each call through a runner: a child process here) = the in-process path,
    racing included: the same runs stopped at the same steps, the same bounds recorded."""
    here = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY, ("k1", "beta"), budget=30, seed=2)
    child = IsolatedSimulator()
    try:
        there = tune(BASE, Objective("iae"), Constraints(peak=PEAK), NOISY, ("k1", "beta"), budget=30, seed=2,
                     evaluate=evaluate_with(child))
    finally:
        child.close()
    assert here.history["bound"].any() and there.steps == here.steps < here.full_steps
    assert there.chosen == here.chosen and there.baseline == here.baseline
    for key, values in here.history.items():
        assert np.array_equal(there.history[key], values), key


def test_a_split_generation_equals_the_whole(monkeypatch):
    groups = [[dataclasses.replace(BASE, **c, k1=(k, k)) for k in (2.0, 5.0, 9.0)] for c in NOISY]
    whole = run_generation(groups)
    job = run_generation.split(groups, parts=4)
    assert len(job.parts) == 4
    joined = job.join([fn(*args) for fn, args, _ in job.parts], 0.0)
    assert joined == whole


def test_a_split_racing_call_stops_the_same_runs_as_the_whole():
    """A racing call (one case, each run with its target) cut in parts (a dask cluster's workers):
    each part gets its runs' rows of the rule, so the same runs stop at the same steps."""
    group = [dataclasses.replace(BASE, **NOISY[0], k1=(k, k)) for k in (0.5, 2.0, 5.0, 9.0, 20.0)]
    (full,) = run_generation([group])
    ends = [run_objective(m, st, Objective("iae"), BASE.duration) for m, st in zip(full[0], full[1])]
    targets = tuple(0.9 * j for j in ends[:2]) + tuple(1.1 * j for j in ends[2:])  # the first two cannot win
    rule = Race(Objective("iae"), Constraints(peak=None), _limits(BASE), BASE.duration, 1, targets, (0.0,) * 5, (0.0,) * 5)
    (whole,) = run_generation([group], rule)
    assert whole[1] == ["stopped", "stopped", "ok", "ok", "ok"] and whole[2][2:] == full[2][2:]
    assert whole[0][2:] == full[0][2:] and all(n < BASE.duration / BASE.dt for n in whole[2][:2])
    job = run_generation.split([group], rule, parts=3)
    assert len(job.parts) == 3
    assert job.join([fn(*args) for fn, args, _ in job.parts], 0.0) == [whole]
    with pytest.raises(ValueError, match="a racing call runs one case"):
        run_generation([group, group], rule)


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
    ({"constraints": Constraints(peak_of="t0")}, "peak_of: must be one of transient, all"),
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
    r = tune(base, Objective(how["objective"], over=how["over"]), Constraints(how["peak"], peak_of=how["peak_of"]),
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
