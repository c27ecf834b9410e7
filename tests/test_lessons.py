"""Every claim a lesson makes holds in the runs it sets up; so do the sentences of the first page."""
import dataclasses
import math
import re

import pytest

from app.core import simulate
from app.core.scenario.cases import opening_scenario
from app.core.studies.lessons import lessons, paper_claims

LESSONS = lessons()


def test_four_to_six_lessons_covering_the_required_topics():
    keys = [lesson.key for lesson in LESSONS]
    assert 4 <= len(keys) <= 6 and len(set(keys)) == len(keys)
    assert {"finite-time", "chattering", "beta", "k1-k2", "rho", "robustness"} <= set(keys)
    for lesson in LESSONS:
        sentences = [x for x in re.split(r"(?<!eq)[.!?](?:\s|$)", lesson.text) if x.strip()]  # "eq. 10" is no end
        assert lesson.claims and lesson.highlight and len(sentences) <= 2, (lesson.key, sentences)


@pytest.mark.parametrize("index", range(len(LESSONS)), ids=[lesson.key for lesson in LESSONS])
def test_every_claim_of_the_lesson_holds(index):
    results = LESSONS[index].verify()
    failed = [text for text, ok in results if not ok]
    assert not failed, failed


def test_the_opening_case_converges_in_finite_time_under_the_papers_uncertainty_and_noise():
    """The first page: every joint of the 2-link arm with t_e finite and < 1 s at u = 1 and P = 0.1."""
    sc = opening_scenario("planar_rr")
    assert sc.uncertainty == 1.0 and sc.noise_power == (0.1, 0.1) and sc.surface == "inverse"
    res = simulate(sc)
    assert all(m["t_e"] < 1.0 for m in res.metrics)
    assert all(math.isfinite(m["t_e"]) for m in simulate(dataclasses.replace(sc, noise_power=0.0)).metrics)
    assert 60.0 < max(m["max_tau"] for m in res.metrics) < 80.0  # "a peak |τ| of about 71 N·m"


def test_why_the_papers_own_gains_do_not_converge():
    failed = [text for text, ok in paper_claims() if not ok]
    assert not failed, failed


def test_lesson_1_is_on_the_exact_model_and_its_claim_would_catch_the_true_arm():
    """"Exact model" was u = 0 on the true arm (masses 0.5/1.5 kg against the model's 0.4/1.2), whose
    joint 2 levels off at 1.3e-5 rad; its claim was checked on joint 1 only. Now the plant is the
    model, and the claim on every joint fails on the old case."""
    lesson = LESSONS[0]
    assert lesson.a.plant == "nominal" and lesson.a.uncertainty == 0.0 and lesson.a.noise_power == (0.0, 0.0)
    old = dataclasses.replace(lesson, a=dataclasses.replace(lesson.a, plant="true"),
                              b=dataclasses.replace(lesson.b, plant="true"))
    plunge = next(c for c in lesson.claims if "1e-8 on every joint" in c.text)
    assert not plunge.holds(old.run())


def test_lesson_3_says_what_joint_2_does():
    """"σ enters the band within 0.02 s" held at the instant, but joint 2 leaves it at once."""
    lesson = next(x for x in LESSONS if x.key == "beta")
    assert "joint 2" in lesson.text and "t_σ = ∞" in lesson.text
    assert any("joint 2 σ is out of the band" in c.text for c in lesson.claims)


def test_lesson_5_does_not_teach_that_a_larger_gamma_always_shortens_sliding():
    """Not general: with b = 0.01 from |e| = 0.2, γ = 1.6 slides in 0.0820 s, γ = 1.9 in 0.0873 s."""
    from app.core.sim.metrics import sliding_time

    assert sliding_time(0.2, 0.01, 1.9) > sliding_time(0.2, 0.01, 1.6)  # the counter-example
    lesson = next(x for x in LESSONS if x.key == "rho")
    assert "not in general" in lesson.text


@pytest.mark.parametrize("index", range(len(LESSONS)), ids=[lesson.key for lesson in LESSONS])
def test_no_lesson_quotes_an_integrator_artefact(index):
    """The metrics a lesson's sentences and claims rest on (t_e, IAE, the highlighted metric, TV
    where a claim quotes it, the peak torque where the lesson matches it) agree between the
    fixed-step run the page shows and the continuous-time solution, on A and B."""
    from app.core import simulate_accurate
    from app.core.sim.accuracy import agreement

    lesson = LESSONS[index]
    runs = lesson.run()
    keys = {"t_e", "iae"} | {h.split(":", 1)[1] for h in lesson.highlight if h.startswith("metric:")}
    keys |= {"tv"} if any("TV" in c.text and "artefact" not in c.text for c in lesson.claims) else set()  # (lesson 5 shows one as one)
    for res in (runs.a, runs.b):
        if res is None:
            continue
        acc = simulate_accurate(res.scenario)
        flags = agreement(res.metrics, acc.metrics, res.scenario.dt)
        bad = [(j + 1, k, res.metrics[j][k], acc.metrics[j][k]) for j in range(len(flags)) for k in keys if not flags[j][k]]
        assert not bad, (lesson.key, bad)
        if lesson.equal_effort:  # the effort matched (max over the joints, or their RMS) agrees too
            from app.core.studies.compare import effort

            fixed, true = effort(res.metrics, 10.0, lesson.equal_effort), effort(acc.metrics, 10.0, lesson.equal_effort)
            assert fixed == pytest.approx(true, rel=0.02), lesson.key


# ---- what each win cost (issue 32) ------------------------------------------------------------
@pytest.fixture(scope="module")
def runs():
    return {lesson.key: lesson.run() for lesson in LESSONS}


def test_every_lesson_says_what_its_win_cost_with_the_numbers_of_its_runs(runs):
    """Each cost sentence quotes the TV and a torque of its own runs (continuous-time for continuous
    control, the fixed step's for sampled control), formatted as the sentence formats them."""
    from app.core.studies.lessons import _n

    for lesson in LESSONS:
        r = runs[lesson.key]
        line = lesson.cost_line(r)
        assert line.startswith("What ") and line.endswith("."), lesson.key
        sides = [r.true_a] + ([r.true_b] if r.b is not None else [])
        for ms in sides:
            assert " / ".join(_n(m["tv"]) for m in ms) in line, (lesson.key, line)
        a = r.true_a[0]
        assert _n(a["peak_transient"]) in line or _n(a["max_tau"]) in line, (lesson.key, line)
        if lesson.a.control == "continuous":  # the continuous-time solution's, not the fixed step's
            for mine, theirs in zip(r.true_a, lesson_accurate(lesson.a)):
                assert mine["tv"] == pytest.approx(theirs["tv"], rel=1e-9), lesson.key


def lesson_accurate(sc):
    from app.core import simulate_accurate

    return simulate_accurate(sc).metrics


def test_a_cost_sentence_follows_its_runs_numbers(runs):
    """Change a run's numbers and the sentence changes with them: nothing in it is written by hand."""
    import copy

    for lesson in LESSONS:
        r = copy.deepcopy(runs[lesson.key])
        before = lesson.cost_line(r)
        for m in r.true_a:
            m["tv"] *= 3.0
            m["peak_transient"] *= 3.0
            m["max_tau"] *= 3.0
        after = lesson.cost_line(r)
        assert after != before, lesson.key
        assert f"{r.true_a[0]['tv']:.3g}".replace("e+0", "e").replace("e+", "e") in after, lesson.key


def test_the_cost_of_chattering_and_of_a_small_rho_in_numbers(runs):
    """Issue 32's re-solve: lesson 2's sampled TV is 1330-1950× A's and its B peaks at 342 N·m
    against A's 70.6 (t = 0); lesson 5's ρ = 0.2 run has a fixed-step TV of 4.35e4 / 1.26e5 N·m and
    peak 138 N·m against 95 / 75 and 32 (here: its continuous-time TV 354 / 317 and peak 117 N·m are
    what the sentence quotes, the fixed-step TV said as the artefact it is)."""
    r = runs["chattering"]
    ratios = [b["tv"] / a["tv"] for a, b in zip(r.true_a, r.true_b)]
    assert 1300 < ratios[0] < 1360 and 1900 < ratios[1] < 2000
    line = next(x for x in LESSONS if x.key == "chattering").cost_line(r)
    assert f"{ratios[0]:.0f} / {ratios[1]:.0f}×" in line and "342 (0.11 s)" in line and "70.6 (t = 0)" in line
    r = runs["rho"]
    line = next(x for x in LESSONS if x.key == "rho").cost_line(r)
    assert "4.35e4 / 1.26e5" in line and "354 / 317" in line and "94.9 / 74.7" in line and "117 (0.146 s)" in line
    assert r.a.metrics[0]["max_tau"] == pytest.approx(138, abs=0.5) and r.true_a[0]["max_tau"] == pytest.approx(117, abs=0.5)
