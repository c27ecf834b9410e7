"""Compare mode's core rules: B in A's situation; lower is better."""
import dataclasses
import math

import pytest

from app.core import paper_scenario
from app.core.scenario.definition import CONDITIONS
from app.core.studies.compare import better, same_conditions


def test_b_keeps_its_controller_and_takes_a_situation():
    a = dataclasses.replace(paper_scenario("puma560"), uncertainty=0.3, seed=4, duration=3.0, noise_power=0.0)
    b = dataclasses.replace(paper_scenario("puma560"), controller="smc", lam=7.0, control=200.0)
    mixed = same_conditions(b, a)
    assert (mixed.controller, mixed.lam, mixed.control) == ("smc", (7.0,) * 3, 200.0)
    for name in CONDITIONS:
        assert getattr(mixed, name) == getattr(a, name)


def test_b_from_another_robot_does_not_fit():
    with pytest.raises(ValueError, match="must have 2 entries"):
        same_conditions(paper_scenario("puma560"), paper_scenario("planar_rr"))


def test_better():
    assert better(1.0, 2.0) == "A" and better(3.0, 2.0) == "B" and better(2.0, 2.0) == ""
    assert better(math.inf, 1.0) == "B" and better(math.inf, math.inf) == ""
