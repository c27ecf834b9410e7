"""Pinned runs: a β or ρ sweep made by hand kept on the same axes (issue 34: A and B alone cannot
show a trend).

"Pin the run on show" keeps the finished run on show; up to :data:`~app.ui.views.plots.MAX_PINS`
runs are drawn over every time plot, thin, in their joint's colour, a dash each, and the legend
says, for each, what it changes of the first pinned run ("pin 2: β 15 → 20"). One is unpinned at a
time, or all at once; another robot unpins them all (their joints are another arm's). A share link
carries the pinned cases after the case itself (their codes joined by "."), and a tab opened from it
runs them again (on the shared scheduler, each under a key of its own, at compare's priority).
"""
from __future__ import annotations

import html
from typing import Any, Callable

from ...core import Result, Scenario, decode, encode, simulate
from ..jobs.scheduler import Job, Scheduler
from ..views.plots import MAX_PINS, PIN_DASH, pin_label
from ..views.callbacks import on
from ..views.table import differences, values_of

NONE = "—"
SEP = "."  # between the codes of a link's case and its pinned cases (not a code's character)


def dash_swatch(dash: list[int], text: str) -> str:
    """A legend entry: a short grey line with ``dash`` (its SVG dasharray, px) and ``text``."""
    pattern = " ".join(str(d) for d in dash)
    return (f'<span><svg width="26" height="8" style="vertical-align:middle"><line x1="0" y1="4" x2="26" y2="4" '
            f'stroke="#555" stroke-width="2" stroke-dasharray="{pattern}"/></svg> {html.escape(text)}</span>')


def split_code(code: str) -> tuple[str, list[str]]:
    """A link's code as (the case's code, the pinned cases' codes)."""
    first, *pins = code.split(SEP)
    return first, pins[:MAX_PINS]


class Pins:
    """The pinned runs of one tab and their controls (in ``container``, the Run tab). ``plots``
    draws them; ``redraw()`` redraws the results column; ``scheduler`` runs a link's pins again."""

    def __init__(self, gui: Any, container: Any, order: float, plots: Any, scheduler: Scheduler, redraw: Callable[[], None]):
        self.plots, self.scheduler, self.redraw = plots, scheduler, redraw
        self.runs: list[Result] = []
        self._wanted: list[Scenario] = []  # a link's pins, while they run again
        with container:
            with gui.add_folder(f"Pinned runs (up to {MAX_PINS} over every plot)", expand_by_default=False, order=order):
                self.pin = gui.add_button("Pin the run on show", hint="keep this run on the plots: make a sweep by hand "
                                          "(β, ρ, …) and see the trend; the legend says what each changes of the first")
                self.pinned = gui.add_dropdown("Pinned", (NONE,), initial_value=NONE)
                self.unpin = gui.add_button_group("Unpin", ("this one", "all"))
        # (self.pin's click is wired by the session: it knows the run on show)
        on(self.unpin, lambda event: self.drop(None if event.target.value == "all" else self._index()))

    def add(self, res: Result | None) -> str:
        """Pin ``res`` (a finished run); what happened, in words ("" if pinned)."""
        if res is None or res.status != "ok":
            return "no finished run on show to pin"
        if len(self.runs) >= MAX_PINS:
            return f"{MAX_PINS} runs are pinned already: unpin one first"
        if any(p.scenario == res.scenario for p in self.runs):
            return "this run is pinned already"
        self.runs.append(res)
        self._changed()
        return ""

    def drop(self, index: int | None) -> None:
        """Unpin run ``index`` (None: every run)."""
        if index is None:
            self.runs = []
        elif 0 <= index < len(self.runs):
            del self.runs[index]
        self._changed()

    def codes(self) -> list[str]:
        """The pinned cases' link codes, in order."""
        return [encode(p.scenario) for p in self.runs]

    def open(self, codes: list[str]) -> list[str]:
        """Run the cases of ``codes`` again and pin them as they finish (a link's pins); the
        codes that are not presets, said (ValueError's words)."""
        bad = []
        for k, code in enumerate(codes[:MAX_PINS]):
            try:
                sc = decode(code)
            except ValueError as exc:
                bad.append(str(exc))
                continue
            self._wanted.append(sc)
            self.scheduler.submit(Job((self, k), "compare", sc, self._arrived, remote=(simulate, (sc,))))
        return bad

    def _arrived(self, job: Job, res: Result) -> None:
        if job.scenario in self._wanted and res.status == "ok":
            self._wanted.remove(job.scenario)
            self.add(res)

    def legend(self) -> list[str]:
        """The legend's lines (HTML) for the pinned runs: each one's dash, name and what it changes."""
        if not self.runs:
            return []
        first = self.runs[0].scenario
        own = values_of(first, [p.scenario for p in self.runs[1:]])
        return [dash_swatch(PIN_DASH[k % len(PIN_DASH)], f"{pin_label(k)}: "
                            + (("the first pinned run" + (f": {own}" if own else "")) if k == 0 else differences(first, p.scenario)))
                for k, p in enumerate(self.runs)]

    def clear_for(self, dof: int) -> None:
        """Another arm: runs of other joints are unpinned."""
        if any(p.scenario.dof != dof for p in self.runs):
            self.runs = [p for p in self.runs if p.scenario.dof == dof]
            self._changed()

    def cancel(self) -> None:
        """The tab closes: a link's pins still running are dropped."""
        for k in range(MAX_PINS):
            self.scheduler.cancel((self, k))

    def _index(self) -> int | None:
        options = list(self.pinned.options)
        return options.index(self.pinned.value) - 1 if self.pinned.value in options and self.pinned.value != NONE else None

    def _changed(self) -> None:
        names = tuple(f"{pin_label(k)}: {'first' if k == 0 else differences(self.runs[0].scenario, p.scenario, 2)}"
                      for k, p in enumerate(self.runs))
        self.pinned.options = (NONE,) + names
        self.pinned.value = names[-1] if names else NONE
        self.plots.set_pins(self.runs)
        self.redraw()
