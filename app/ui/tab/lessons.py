"""The lessons navigator: one click sets up a lesson's case, says what to look at, highlights it.

The lessons themselves (cases, texts, claims) live in :mod:`app.core.studies.lessons`; this view shows
the step list in the left column (a dropdown and ◀ ▶), and hands the chosen lesson to the
session (``start``), which applies its scenario, its case B and its display settings, and puts
the lesson's callout at the top of the results column (:func:`callout`).
"""
from __future__ import annotations

import html
from typing import Any, Callable

from ...core import Lesson, lessons
from ..views.callbacks import on

OFF = "— (free tuning)"


def title_of(i: int, lesson: Lesson) -> str:
    """The lesson's entry in the menu ("2. Chattering"); its callout gives the whole title."""
    return f"{i + 1}. {lesson.short}"


def callout(i: int, lesson: Lesson, count: int) -> str:
    """The lesson's box at the top of the results column (HTML)."""
    text = html.escape(lesson.text).replace("**", "")
    look = ", ".join(_what(h) for h in lesson.highlight)
    return (f'<div class="tsmc-lesson"><b>Lesson {i + 1} of {count}: {html.escape(lesson.title)}</b><br>{text}'
            f'<div class="tsmc-note">Highlighted: {look}. ▶ next lesson in the left column.</div></div>')


def _what(key: str) -> str:
    names = {"e": "the e plot", "sigma": "the σ plot", "tau": "the τ plot", "q": "the q plot"}
    return names.get(key, key.replace("metric:", "") + " in the metric row")


class LessonsView:
    """The dropdown and the ◀ ▶ buttons; ``start(index or None)`` applies a lesson (None: stop)."""

    def __init__(self, gui: Any, start: Callable[[int | None], None]):
        self.items = lessons()
        self.start = start
        self.index: int | None = None
        self.pick = gui.add_dropdown("Lesson", (OFF,) + tuple(title_of(i, x) for i, x in enumerate(self.items)), initial_value=OFF)
        self.step = gui.add_button_group("Step", ("◀ back", "next ▶"))
        on(self.pick, lambda _e: self._picked())
        on(self.step, lambda e: self.go(-1 if e.target.value.startswith("◀") else 1))

    def _picked(self) -> None:
        value = self.pick.value
        index = None if value == OFF else [title_of(i, x) for i, x in enumerate(self.items)].index(value)
        if index != self.index:
            self.index = index
            self.start(index)

    def go(self, step: int) -> None:
        """The next (``step`` = 1) or previous (−1) lesson."""
        index = 0 if self.index is None else min(max(self.index + step, 0), len(self.items) - 1)
        self.pick.value = title_of(index, self.items[index])  # runs _picked

    def stopped(self) -> None:
        """The user changed the robot: no lesson is open any more."""
        self.index = None
        self.pick.value = OFF
