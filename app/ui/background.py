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
        self.run = gui.add_button(run_label)
        self.cancel = gui.add_button("Cancel", visible=False, color="red")
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.intro = intro
        self.status = gui.add_markdown(intro)

    def started(self, text: str = "queued…") -> None:
        self.run.visible, self.cancel.visible = False, True
        self.progress.visible, self.progress.value = True, 0.0
        self.status.content = text

    def progressed(self, fraction: float) -> None:
        self.progress.value = 100.0 * fraction
        self.status.content = f"running: {100 * fraction:.0f} %"

    def stopped(self, text: str) -> None:
        self.run.visible, self.cancel.visible, self.progress.visible = True, False, False
        self.status.content = text

    def forget(self) -> None:
        """Back to the section as it opened (no job, the intro as its status); subclasses also
        remove what they showed."""
        self.stopped(self.intro)

    def show(self, result: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
