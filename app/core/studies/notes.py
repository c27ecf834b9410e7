"""Teaching notes: "what to try" for each paper preset, kept in ``robots/<name>/robot.json``.

Each note has a ``text``, the scenario changes to ``try`` (applied to the paper preset), an
optional ``base`` (changes that give the comparison case; default: the paper preset) and a
``check`` (one, or a list that must all hold) that states what the app shows, so
``tests/test_notes.py`` can hold every note to it: ``finite``/``base_finite`` (is the metric of
joint ``joint`` finite in the tried/base run), ``ratio_at_least`` (tried / base ≥ x) or
``between`` ([lo, hi]: the tried run's value, for a number the text quotes). :func:`measure`
gives the metrics a check reads, and per joint ``e_end`` (rad) and ``tau_end`` (N·m), the error
and the actuators' torque at the end of the run: a continuous-control run's torque metrics (TV,
2-norm) come from the accurate integrator, since the fixed-step values are integrator artefacts
(docs/paper-notes.md, "Numerics").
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
    check: list[dict[str, Any]]


def notes(robot: str) -> list[Note]:
    """The notes of ``robot``'s paper preset, with the scenarios they compare."""
    paper = paper_scenario(robot)
    out = []
    for raw in paper.spec.raw.get("notes", []):
        base = dataclasses.replace(paper, **raw.get("base", {}))
        checks = raw["check"] if isinstance(raw["check"], list) else [raw["check"]]
        out.append(Note(raw["text"], base, dataclasses.replace(paper, **raw["try"]), checks))
    return out


def measure(sc: Scenario, metric: str) -> list[dict]:
    """The metrics of ``sc`` that a check of ``metric`` may rely on (see the module docstring)."""
    from ..sim.accurate import simulate_accurate
    from ..sim.simulate import simulate

    res = simulate_accurate(sc) if metric in ("tv", "l2") and sc.control == "continuous" else simulate(sc)
    return [dict(m, e_end=float(res.e[-1, j]), tau_end=float(res.tau_cmd[-1, j])) for j, m in enumerate(res.metrics)]


def holds(note: Note, base_metrics: list[dict], tried_metrics: list[dict], check: dict[str, Any] | None = None) -> bool:
    """Whether the two runs show what the note says (``check``: one of its checks; default all
    of them, each measured on these runs)."""
    if check is None:
        return all(holds(note, base_metrics, tried_metrics, c) for c in note.check)
    c = check
    j, key = c["joint"] - 1, c["metric"]
    b, t = base_metrics[j][key], tried_metrics[j][key]
    ok = True
    if "finite" in c:
        ok &= math.isfinite(t) == c["finite"]
    if "base_finite" in c:
        ok &= math.isfinite(b) == c["base_finite"]
    if "ratio_at_least" in c:
        ok &= math.isfinite(b) and b > 0 and t / b >= c["ratio_at_least"]
    if "between" in c:
        ok &= c["between"][0] <= t <= c["between"][1]
    return bool(ok)
