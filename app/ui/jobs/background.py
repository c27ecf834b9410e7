"""A panel section that runs one long background job: Run / Cancel buttons, progress, status."""
from __future__ import annotations

import math
from typing import Any

from ..views.callbacks import short_numbers


def short(x: float) -> str:
    """A number for the background tabs' summaries: 3 significant digits, or ∞."""
    return "∞" if not math.isfinite(x) else f"{x:.3g}"


class BackgroundView:
    """Subclasses call :meth:`_controls` in their ``__init__`` and implement ``show(result)``.

    The status line is the job's own (queued, its progress, how it ended), after a refusal that
    stands (:meth:`refuse`: a start or a setting refused) until a job starts: the progress of a
    job that runs, or the end of one, cannot hide it (issue 35: the running tuning's next
    progress line replaced the "not run" at once)."""

    def _controls(self, gui: Any, run_label: str, intro: str) -> None:
        self.note = ""  # said after the status while a job that ran again goes, and with its end
        self.refusal = ""  # a refusal that stands: said before the job's status until a job starts
        self._line = intro  # the job's own status
        self.run = gui.add_button(run_label)
        self.cancel = gui.add_button("Cancel", visible=False, color="red")
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.intro = intro
        self.status = gui.add_markdown(intro)

    def say(self, line: str) -> None:
        """The job's status ``line``, after the refusal that stands (the intro: not said after it)."""
        self._line = line
        self.status.content = (line if not self.refusal else self.refusal if line == self.intro
                               else f"{self.refusal} · {line}")

    def refuse(self, message: str) -> None:
        """A start or a setting refused ("<field>: <why>"): "not run: …" stands before the job's
        status (of a job that runs: its buttons and progress stay) until a job starts."""
        self.refusal = f"not run: {short_numbers(message)}"
        self.say(self._line)

    def started(self, text: str = "queued…") -> None:
        self.note = self.refusal = ""
        self.run.visible, self.cancel.visible = False, True
        self.progress.visible, self.progress.value = True, 0.0
        self.say(text)

    RETRIED = "a part ran again"  # what :meth:`again` says ran once more (a gain map: a slice of rows)

    def again(self, why: str) -> None:
        """A call of the job ran once more on a fresh process (the one before died: ``why``); the
        job goes on from where it was, and its status says so until the next job starts."""
        self.note = f" — {self.RETRIED}: {why.split(';')[0]}"
        self.progressed(self.progress.value / 100.0)

    def progressed(self, fraction: float, snapshot: Any = None) -> None:
        """The job's progress (``snapshot``: its partial result, for views that draw one)."""
        self.progress.value = 100.0 * fraction
        self.say(f"running: {100 * fraction:.0f} %{self.note}")

    def stopped(self, text: str) -> None:
        self.run.visible, self.cancel.visible, self.progress.visible = True, False, False
        self.say(text + self.note)

    def forget(self) -> None:
        """Back to the section as it opened (no job, no refusal, the intro as its status);
        subclasses also remove what they showed."""
        self.note = self.refusal = ""
        self.stopped(self.intro)

    def show(self, result: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
