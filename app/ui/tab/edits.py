"""What a change of a control does: the panel is read (coalesced: at most once per period, the
newest values, the last change always) and run, or refused at once, saying why, with the
control put back to the value in force.

A number box sends its value when it is committed (Enter, or leaving the box: the page keeps the
keys to itself before that, :mod:`app.ui.views.boxes`), so a refused value is a finished one and
the box can be put back at once: it shows what ran (issue 31; before, the page sent every key,
and a box could only be put back once the user had moved on, issue 24).
"""
from __future__ import annotations

import math
from typing import Any, Callable

from ...core import Scenario, switch_controller
from .coalesce import Coalesce
from .controls import CONTROLLER_KEYS, Controls
from ..views.callbacks import run, short_numbers


class Edits:
    """The edit path of one tab (``tab``: its :class:`~app.ui.tab.session.Session`, whose views
    it reads and whose runs it starts; ``changes``: the tab's coalescing of its reads)."""

    def __init__(self, tab: Any, changes: Coalesce):
        self.tab, self.changes = tab, changes
        self.refusal = ""  # the refusal that stands: said before the run's status until a valid value is submitted

    def submit(self, read: Callable[[], Scenario], handle: Any = None) -> None:
        """Run the scenario ``read()`` gives (in live mode: apply it to the running arm); a bad
        value (``handle``'s, when a control changed) is refused at once (:meth:`refuse`) and the
        controls not in force are put back (:meth:`back_to_in_force`)."""
        before = None if handle is None else handle.value
        refusal, self.refusal = self.refusal, ""  # a valid value ends it (its "running…" is said without it)
        try:
            if self.tab.live.on:
                self.tab.live.submit(read())
            else:
                self.tab.runs.submit(read)
        except ValueError as exc:  # the core (or a slider's range) names the field
            if handle is not None and not _same(handle.value, before):
                self.refusal = refusal
                return  # committed again meanwhile: the newer value's own callback runs it (or refuses it)
            self.refuse(str(exc), self.back_to_in_force())
            return
        if self.tab.live.on:  # the panel reads: a refusal on show is over (a batch run's "running…" replaces it)
            self.tab.live.notice("")

    def back_to_in_force(self) -> list[str]:
        """Put every control that differs from the scenario in force (the one running, or live)
        back to it; what was put back, as "β1 back to 15"."""
        good = self.tab.live.scenario if self.tab.live.on else self.tab.runs.wanted
        if good is None:
            return []
        said = []
        controls = self.tab.controls
        for h in controls.inputs():
            value = controls.value_in(h, good)
            if value is None or _same(h.value, value):
                continue
            with self.tab._silently():
                h.value = value
            said.append(f"{h.label} back to {value:g}" if isinstance(value, float) else f"{h.label} back to the value in force")
        return said

    def changed(self, handle: Any) -> None:
        """A control changed (a GUI callback): the panel is read and run, at most once per
        :data:`~app.ui.tab.session.COALESCE` s (:class:`Coalesce`: the newest values, the last change always)."""
        if self.tab._muted():
            return
        c = self.tab.controls
        if handle is c.controller:  # a controller in its textbook form (e.g. eq. 10-11: sign, k1 = 0)
            def read() -> Scenario:
                sc = switch_controller(c.read(), CONTROLLER_KEYS[c.controller.value])
                with self.tab._silently():
                    c.show(sc)
                self.tab.longjobs.tuner.follow(sc.controller)
                return sc

            self.changes.call(lambda: run(handle, lambda: self.submit(read)))  # (run: through the tab's guard)
            return
        if handle in (c.control, c.switching, c.filtered, c.plant):
            c.show_relevant(_peek(c))
        self.changes.call(lambda: run(handle, lambda: self.submit(self._read_and_say, handle)))

    def _read_and_say(self) -> Scenario:
        """The panel's scenario (ValueError as :meth:`Controls.read` says); the controls it uses are
        shown and the case line says what changed since the case was applied."""
        sc = self.tab.controls.read()
        self.tab.controls.show_relevant(sc)
        self.tab.case_changed(self.tab.controls.changed())
        return sc

    def refuse(self, message: str, back: list[str] | None = None) -> None:
        """A bad value is not run, and the status says why at once, and what was put back (``back``)."""
        put = f" — {'; '.join(back)}" if back else ""
        self.refusal = short_numbers(f"not run: {message}{put}")
        self.tab.on_status(self.tab._status)  # said before the run's status, which stands unchanged
        if self.tab.live.on:
            self.tab.live.notice(self.refusal)


def _same(a: Any, b: Any) -> bool:
    """``a == b``, NaN equal to NaN (a box left at NaN is still the refused value)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def _peek(controls: Controls) -> Scenario | None:
    """The panel's scenario if it reads, else None (for showing the relevant controls)."""
    try:
        return controls.read()
    except ValueError:
        return None
