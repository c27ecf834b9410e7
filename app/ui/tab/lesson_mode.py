"""A tab in a lesson: the lesson's case, its case B, its display settings and its cost sentence;
and free tuning again, with what the tab had before its first lesson.

The lessons themselves live in :mod:`app.core.studies.lessons`, their navigator in
:mod:`app.ui.tab.lessons`; this is what a tab (``tab``: its :class:`~app.ui.tab.session.Session`)
does when one is chosen. A lesson's setup (log scale, zoom off, effort matching, noise off, its B)
is the lesson's, not the user's: leaving the lessons gives back the case, case B, log scale, zoom
and effort matching the tab had when the first lesson began (a reviewer found free tuning kept
lesson 2's B and its log scale). A lesson on another arm than the tab's unpins the pinned runs
and clears the long jobs' results, as any change of arm does; those do not come back.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ...core import Runs as LessonRuns
from ...core import Scenario, lessons
from .controls import EFFORT_MENU
from .lessons import callout


@dataclass(frozen=True)
class BeforeLesson:
    """What a tab had when its first lesson began, given back by free tuning."""

    case: Scenario | None
    b: Scenario | None  # compare mode's case B (None: no compare)
    log: bool
    zoom: bool
    effort: str  # the effort matching's menu entry


class LessonMode:
    """Lessons in one tab (see the module docstring)."""

    def __init__(self, tab: Any):
        self.tab = tab
        self.before: BeforeLesson | None = None

    def start(self, index: int | None) -> None:
        """Set up lesson ``index`` (its case, its B, its display settings, its slider spotlit);
        None: back to free tuning, with what the tab had before the first lesson."""
        tab = self.tab
        if index is not None and tab.lesson is None:
            self.before = BeforeLesson(tab.runs.wanted, tab.runs.b_side, tab.results.log.value,
                                       tab.results.zoom.value, tab.controls.effort.value)
        tab.lesson = index
        if index is None:
            tab.results.set_lesson("", ())
            before, self.before = self.before, None
            if before is None or before.case is None:
                tab.results.build(tab.runs.wanted.dof if tab.runs.wanted else 2, compare=tab.runs.b_side is not None)
                tab.on_extra()
                return
            self._show(before.case, "before lesson", before.b, before.log, before.zoom, before.effort, ())
            return
        items = lessons()
        lesson = items[index]
        tab.results.set_lesson(callout(index, lesson, len(items)), lesson.highlight)
        effort = {kind: text for text, kind in EFFORT_MENU.items()}.get(lesson.equal_effort, "as set")
        # zoom off: a lesson's story runs over the whole run (β: 16 s of sliding)
        self._show(lesson.a, "lesson", lesson.b, lesson.log, False, effort, lesson.teaches)

    def _show(self, a: Scenario, case: str, b: Scenario | None, log: bool, zoom: bool, effort: str,
              teaches: tuple[str, ...]) -> None:
        """A in the panel, B compared (or no compare), the display settings, ``teaches`` spotlit."""
        tab = self.tab
        with tab._silently():
            tab.results.log.value, tab.results.zoom.value = log, zoom
            tab.controls.effort.value = effort
        if tab.runs.b_side is not None and b is None:
            tab.stop_compare(rebuild=False)  # (rebuilt once, below)
        tab.apply(a, case)
        if b is not None:
            tab.start_compare(b)
        else:
            tab.results.build(a.dof)
            tab.on_extra()
        tab.controls.spotlight(teaches)  # the slider being taught in view, outlined

    def cost(self, r: Any) -> None:
        """The open lesson's cost sentence, from its runs' true metrics (the accuracy checks' for
        continuous control), once they are in (:meth:`app.core.Lesson.cost_line`); ``r``: the
        tab's :class:`~app.ui.jobs.runs.Runs`."""
        index = self.tab.lesson  # (read once: free tuning may be chosen meanwhile, on another thread)
        if index is None:
            return
        lesson = lessons()[index]
        if not lesson.cost or r.result is None:
            return
        true = lambda res, check: (res.metrics if res.scenario.control != "continuous"  # noqa: E731
                                   else check.metrics if check is not None and check.status == "ok" else None)
        true_a = true(r.result, r.accurate)
        true_b = true(r.result_b, r.accurate_b) if r.result_b is not None else None
        if true_a is None or (lesson.b is not None and true_b is None):
            self.tab.results.set_lesson_cost("")
            return
        self.tab.results.set_lesson_cost(lesson.cost_line(LessonRuns(r.result, r.result_b, r.predicted or [], None, true_a, true_b)))
