"""A panel section that runs one long background job: Run / Cancel buttons, progress, status."""
from __future__ import annotations

import math
from typing import Any


def short(x: float) -> str:
    """A number for the background tabs' summaries: 3 significant digits, or ∞."""
    return "∞" if not math.isfinite(x) else f"{x:.3g}"


class BackgroundView:
    """Subclasses call :meth:`_controls` in their ``__init__`` and implement ``show(result)``."""

    def _controls(self, gui: Any, run_label: str, intro: str) -> None:
        self.note = ""  # said after the status while a job that ran again goes, and with its end
        self.run = gui.add_button(run_label)
        self.cancel = gui.add_button("Cancel", visible=False, color="red")
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.intro = intro
        self.status = gui.add_markdown(intro)

    def started(self, text: str = "queued…") -> None:
        self.note = ""
        self.run.visible, self.cancel.visible = False, True
        self.progress.visible, self.progress.value = True, 0.0
        self.status.content = text

    def again(self, why: str) -> None:
        """The job runs once more from the start (its process died: ``why``); its status says so
        until the next job starts."""
        self.note = f" — run again from the start: {why.split(';')[0]}"
        self.progressed(0.0)

    def progressed(self, fraction: float, snapshot: Any = None) -> None:
        """The job's progress (``snapshot``: its partial result, for views that draw one)."""
        self.progress.value = 100.0 * fraction
        self.status.content = f"running: {100 * fraction:.0f} %{self.note}"

    def stopped(self, text: str) -> None:
        self.run.visible, self.cancel.visible, self.progress.visible = True, False, False
        self.status.content = text + self.note

    def forget(self) -> None:
        """Back to the section as it opened (no job, the intro as its status); subclasses also
        remove what they showed."""
        self.note = ""
        self.stopped(self.intro)

    def show(self, result: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
