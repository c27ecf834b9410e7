"""A classroom challenge (issue 34): the teacher sets a goal, a limit and the situation; each
student answers with the gains of their panel; the server checks every answer with the accurate
integrator and ranks them.

Decisions, said once here:

* **What the challenge fixes.** The teacher's case gives the robot, the controller, the situation (:data:`~app.core.scenario.definition.CONDITIONS`: u, plant,
  noise, seed, duration, initial state, band) and the numerics (dt, control rate, velocity
  measurement). A student's answer brings only the gains that controller reads
  (:data:`~app.core.scenario.cases.CONTROLLER_FIELDS`, and how β is read): :func:`entry_case`. An answer on another
  robot or controller is refused, said in words.
* **The check.** Each answer runs with the accurate integrator
  (:func:`~app.core.sim.accurate.simulate_accurate`: error-controlled, so the rank does not
  reward an integrator artefact of the fixed-step RK4 the panel shows) — :func:`score`.
* **The goal** (:data:`GOALS`) is minimised; ``target`` (optional) is the bar to reach ("t_e <
  0.2 s"): answers under it are marked as reaching it and all are ranked by the goal.
* **The limit.** ``peak`` N·m on every joint's peak |τ| (``peak_of``: the transient's, after the
  t = 0 step, or the whole run's, see :data:`~app.core.studies.tune.PEAK_OF`); an answer that
  breaks it, diverges or does not settle is *refused* (not ranked), with the reason.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..scenario.cases import CONTROLLER_FIELDS, arm_name, controller_label
from ..scenario.definition import Scenario
from ..sim.result import Result
from .tune import PEAK_OF

# goal key -> (its words, unit, how it is read from a run's per-joint metrics)
GOALS: dict[str, tuple[str, str]] = {
    "t_e": ("the slowest joint's t_e", "s"),
    "t_sigma": ("the slowest joint's t_σ", "s"),
    "iae": ("Σ IAE over the joints", "rad·s"),
    "tv": ("Σ TV of τ over the joints", "N·m"),
}
MAX_NAME = 24  # characters of a display name


@dataclass(frozen=True)
class Challenge:
    """What the teacher asks: minimise ``goal`` on ``base``'s case (its situation and controller),
    with every joint's peak |τ| ≤ ``peak`` N·m (None: no limit) of ``peak_of``; ``target``: the bar
    (in the goal's unit) a good answer gets under, or None."""

    base: Scenario
    goal: str = "t_e"
    target: float | None = None
    peak: float | None = None
    peak_of: str = "transient"

    def __post_init__(self) -> None:
        if self.goal not in GOALS:
            raise ValueError(f"goal: one of {', '.join(GOALS)}, got {self.goal!r}")
        if self.peak_of not in PEAK_OF:
            raise ValueError(f"peak_of: one of {', '.join(PEAK_OF)}, got {self.peak_of!r}")
        for name in ("target", "peak"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: a finite number > 0 or none, got {v!r}")

    def words(self) -> str:
        """The challenge in one sentence, as the students read it."""
        what, unit = GOALS[self.goal]
        bar = f"reach {what} < {self.target:g} {unit}" if self.target is not None else f"make {what} as small as you can"
        limit = f", {PEAK_OF[self.peak_of][1]} ≤ {self.peak:g} N·m on every joint" if self.peak is not None else ""
        return (f"{bar}{limit} — {controller_label(self.base)} on the {arm_name(self.base.robot)}, "
                f"u = {self.base.uncertainty:g}, {'with' if self.noise() else 'without'} noise, {self.base.duration:g} s")

    def noise(self) -> bool:
        return any(p > 0 for p in self.base.noise_power)  # (a tuple per joint, once the scenario is built)


@dataclass(frozen=True)
class Score:
    """An answer's check: ``value`` of the goal (inf if not settled), ``peak`` the largest peak
    |τ| over the joints (N·m), ``ok`` whether it is ranked, ``why`` the reason when it is not,
    ``reached`` whether it is under the challenge's target."""

    value: float
    peak: float
    ok: bool
    why: str = ""
    reached: bool = False


def entry_case(challenge: Challenge, answer: Scenario) -> Scenario:
    """The case an answer is checked on: the challenge's case with the answer's gains (the fields
    its controller reads). ValueError, in words, for an answer on another robot or controller."""
    base = challenge.base
    if answer.robot != base.robot:
        raise ValueError(f"the challenge is on the {arm_name(base.robot)}: switch the robot to answer "
                         f"(yours: {arm_name(answer.robot)})")
    if answer.controller != base.controller:
        raise ValueError(f"the challenge is for the {controller_label(base)}: switch the controller to answer "
                         f"(yours: {controller_label(answer)})")
    gains = {f: getattr(answer, f) for f in CONTROLLER_FIELDS[base.controller]}
    if "beta" in gains:  # (β as the student reads it: printed, or 1/β)
        gains["surface"] = answer.surface
    return dataclasses.replace(base, **gains)


def goal_value(goal: str, metrics: list[dict[str, Any]]) -> float:
    """The goal's value from a run's per-joint metrics: the worst joint's time, or a sum."""
    values = [float(m[goal]) for m in metrics]
    return max(values) if goal in ("t_e", "t_sigma") else sum(values)


def score(challenge: Challenge, res: Result) -> Score:
    """The check of one answer's accurate run ``res`` (see the module docstring)."""
    if res.status != "ok" or not res.metrics:
        return Score(math.inf, math.nan, False, f"the run did not finish ({res.message or res.status})")
    key = PEAK_OF[challenge.peak_of][0]
    peak = max(float(m[key]) for m in res.metrics)
    value = goal_value(challenge.goal, res.metrics)
    if challenge.peak is not None and peak > challenge.peak:
        return Score(value, peak, False, f"{PEAK_OF[challenge.peak_of][1]} {peak:.4g} N·m is above the limit {challenge.peak:g} N·m")
    if not math.isfinite(value):
        return Score(value, peak, False, f"{GOALS[challenge.goal][0]} is not reached within the run: it does not settle")
    reached = challenge.target is not None and value < challenge.target
    return Score(value, peak, True, "", reached)


def display_name(text: Any) -> str:
    """A student's display name: printable characters, spaces folded, at most :data:`MAX_NAME`;
    ValueError if nothing is left."""
    if not isinstance(text, str):
        raise ValueError("a display name is text")
    name = " ".join("".join(c for c in text if c.isprintable()).split())[:MAX_NAME]
    if not name:
        raise ValueError("type a display name first (any name: no account, the class sees it on the leaderboard)")
    return name
