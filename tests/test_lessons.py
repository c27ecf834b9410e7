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
