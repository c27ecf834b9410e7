"""Teaching notes: "what to try" for each paper preset, kept in ``robots/<name>/robot.json``.

Each note has a ``text``, the scenario changes to ``try`` (applied to the paper preset), an
optional ``base`` (changes that give the comparison case; default: the paper preset) and a
``check`` that states what the app shows, so ``tests/test_notes.py`` can hold every note to it:
``finite``/``base_finite`` (is the metric of joint ``joint`` finite in the tried/base run) or
``ratio_at_least`` (tried / base ≥ x). :func:`measure` gives the metrics a check reads: a
continuous-control run's torque metrics (TV, 2-norm) come from the accurate integrator, since
the fixed-step values are integrator artefacts (docs/paper-notes.md, "Numerics").
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..scenario.cases import paper_scenario
from ..scenario.definition import Scenario


@dataclass(frozen=True)
class Note:
    text: str
    base: Scenario
    tried: Scenario
    check: dict[str, Any]


def notes(robot: str) -> list[Note]:
    """The notes of ``robot``'s paper preset, with the scenarios they compare."""
    paper = paper_scenario(robot)
    out = []
    for raw in paper.spec.raw.get("notes", []):
        base = dataclasses.replace(paper, **raw.get("base", {}))
        out.append(Note(raw["text"], base, dataclasses.replace(paper, **raw["try"]), raw["check"]))
    return out


def measure(sc: Scenario, metric: str) -> list[dict]:
    """The metrics of ``sc`` that a check of ``metric`` may rely on (see the module docstring)."""
    from ..sim.accurate import simulate_accurate
    from ..sim.simulate import simulate

    if metric in ("tv", "l2") and sc.control == "continuous":
        return simulate_accurate(sc).metrics
    return simulate(sc).metrics


def holds(note: Note, base_metrics: list[dict], tried_metrics: list[dict]) -> bool:
    """Whether the two runs show what the note says."""
    c = note.check
    j, key = c["joint"] - 1, c["metric"]
    b, t = base_metrics[j][key], tried_metrics[j][key]
    ok = True
    if "finite" in c:
        ok &= math.isfinite(t) == c["finite"]
    if "base_finite" in c:
        ok &= math.isfinite(b) == c["base_finite"]
    if "ratio_at_least" in c:
        ok &= math.isfinite(b) and b > 0 and t / b >= c["ratio_at_least"]
    return bool(ok)
