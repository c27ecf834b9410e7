"""One background simulation worker per session: latest parameters win.

GUI callbacks only call :meth:`SimWorker.submit`, which records the newest scenario, bumps a
generation counter and wakes the worker thread. The running simulation polls ``cancel`` every
few hundred steps and stops as soon as a newer generation exists, so however fast a slider is
dragged there is one thread and at most one stale run finishing its current chunk.
"""
from __future__ import annotations

import threading
import traceback
from typing import Callable

from ..core import Result, Scenario, simulate

ProgressFn = Callable[[int, float, Callable[[], Result]], None]
DoneFn = Callable[[int, Result], None]
ErrorFn = Callable[[int, str], None]


class SimWorker:
    """A daemon thread that runs the newest submitted scenario."""

    def __init__(self, on_progress: ProgressFn, on_done: DoneFn, on_error: ErrorFn, name: str = "sim"):
        self._on_progress, self._on_done, self._on_error = on_progress, on_done, on_error
        self._cond = threading.Condition()
        self._pending: Scenario | None = None
        self._generation = 0
        self._closed = False
        self.started = self.finished = self.cancelled = 0
        self.last_scenario: Scenario | None = None
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    @property
    def generation(self) -> int:
        return self._generation

    def submit(self, scenario: Scenario) -> int:
        """Queue ``scenario`` (replacing any queued one); returns its generation number."""
        with self._cond:
            self._generation += 1
            self._pending = scenario
            self._cond.notify()
            return self._generation

    def busy(self) -> bool:
        with self._cond:
            return self._pending is not None or self._running

    _running = False

    def close(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)

    def alive(self) -> bool:
        return self._thread.is_alive()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                scenario, generation = self._pending, self._generation
                self._pending = None
                self._running = True
            stale = lambda: self._closed or self._generation != generation  # noqa: E731
            self.started += 1
            try:
                result = simulate(
                    scenario,
                    progress=lambda f, snap: None if stale() else self._on_progress(generation, f, snap),
                    cancel=stale,
                )
                if result.status == "cancelled" or stale():
                    self.cancelled += 1
                else:
                    self.finished += 1
                    self.last_scenario = scenario
                    self._on_done(generation, result)
            except Exception:  # never let one run kill the session's worker
                self._on_error(generation, traceback.format_exc(limit=3))
            finally:
                with self._cond:
                    self._running = False
