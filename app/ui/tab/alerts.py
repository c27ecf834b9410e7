"""A tab's alerts: errors and refusals said in the results column, under the status line, for
:data:`ALERT_SECONDS` each (at most :data:`NOTES` at once, the newest last). Not as viser's
notifications: those stacked over the 3D view and cut their text (issue 31)."""
from __future__ import annotations

import threading
import time
from typing import Any

from .coalesce import Later

NOTES = 2  # alerts a tab shows at once (the newest)
ALERT_SECONDS = 10.0  # s an alert stays


class Alerts:
    """The alerts of one tab, shown by ``results`` (:meth:`app.ui.views.results.Results.set_alerts`);
    each goes after its time, on the tab's ``later`` thread."""

    def __init__(self, results: Any, later: Later):
        self.results, self.later = results, later
        self._lock = threading.Lock()
        self._notes: list[tuple[float, str, str]] = []  # the alerts on show (until, title, text), oldest first

    def say(self, title: str, text: str) -> None:
        """Show ``title``: ``text`` for :data:`ALERT_SECONDS` (the oldest goes beyond :data:`NOTES`)."""
        now = time.monotonic()
        with self._lock:
            self._notes = [n for n in self._notes if n[0] > now] + [(now + ALERT_SECONDS, title, text)]
            self._notes = self._notes[-NOTES:]
            notes = [(t, x) for _, t, x in self._notes]
        self.results.set_alerts(notes)
        self.later.call(ALERT_SECONDS, self._expire, "alerts")

    def _expire(self) -> None:
        """The alerts whose time is over go (on the Later thread); again at the next one's end."""
        now = time.monotonic()
        with self._lock:
            self._notes = [n for n in self._notes if n[0] > now]
            notes = [(t, x) for _, t, x in self._notes]
            soonest = min((n[0] for n in self._notes), default=None)
        self.results.set_alerts(notes)
        if soonest is not None:
            self.later.call(max(0.0, soonest - now), self._expire, "alerts")
