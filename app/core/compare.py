"""Compare mode: two controllers (or two gain sets) on the same scenario.

Case B keeps its own controller side (controller, β convention, switching, gains, control
mode); everything that defines the *situation* is taken from A (:data:`CONDITIONS`), so both
runs face the same robot, plant, noise sequence and horizon. Lower is better for every metric.
"""
from __future__ import annotations

import dataclasses
import math

from .scenario import Scenario

CONDITIONS = ("robot", "uncertainty", "uncertainty_mix", "plant", "noise_power", "noise_sample_time", "seed", "duration", "dt", "q0", "v0", "band")


def same_conditions(b: Scenario, a: Scenario) -> Scenario:
    """B's controller and gains in A's situation (``ValueError`` if B's gains do not fit A's robot)."""
    return dataclasses.replace(b, **{name: getattr(a, name) for name in CONDITIONS})


def better(a: float, b: float, rel: float = 1e-9) -> str:
    """'A', 'B' or '' (a tie, within ``rel``) for two values of a lower-is-better metric."""
    if math.isinf(a) or math.isinf(b):
        return "" if math.isinf(a) and math.isinf(b) else ("B" if math.isinf(a) else "A")
    if abs(a - b) <= rel * max(abs(a), abs(b)):
        return ""
    return "A" if a < b else "B"
