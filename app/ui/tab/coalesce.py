"""A tab's waiting calls on one thread (:class:`Later`) and the coalescing of its changes
(:class:`Coalesce`): however fast a tab sends changes (a dragged slider: 20 a second; a raw
client: hundreds), its panel is read and submitted at most once per period, the last change always.
"""
from __future__ import annotations

import threading
import time
import traceback
from typing import Callable


class Later:
    """Calls, per key, the newest of the functions handed to :meth:`call` after its delay, on one
    thread (started at the first call, ended by :meth:`close`): a burst of calls costs one thread,
    not one each (a Timer per call: 3000 refused values, 277 threads), a newer call replaces the
    one of its key still waiting, and one thread serves a tab's keys (its refusals, its changes)."""

    def __init__(self, name: str):
        self.name = name
        self._cond = threading.Condition()
        self._pending: dict[str, tuple[float, Callable[[], None]]] = {}  # key -> (when, what)
        self._thread: threading.Thread | None = None
        self._closed = False

    def call(self, delay: float, fn: Callable[[], None], key: str = "") -> None:
        """``fn()`` in ``delay`` s, unless another call of ``key`` comes first (then that one, in its delay)."""
        with self._cond:
            if self._closed:
                return
            self._pending[key] = (time.monotonic() + delay, fn)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=f"later-{self.name}", daemon=True)
                self._thread.start()
            self._cond.notify()

    def _due(self) -> str | None:
        """(Under the lock.) The key whose call is due, else None."""
        now = time.monotonic()
        return next((k for k, (when, _) in self._pending.items() if when <= now), None)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (key := self._due()) is None:
                    soonest = min((when for when, _ in self._pending.values()), default=None)
                    self._cond.wait(None if soonest is None else soonest - time.monotonic())
                if self._closed:
                    return
                fn = self._pending.pop(key)[1]
            try:
                fn()
            except Exception:  # a closing tab's handles may be gone: the thread serves on
                traceback.print_exc()

    def close(self) -> None:
        """Nothing more is called; the thread ends (joined)."""
        with self._cond:
            self._closed = True
            self._pending.clear()
            self._cond.notify()
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)


class Coalesce:
    """At most one call per ``period`` s of the newest function handed to :meth:`call`, and the
    last one always made: a call that comes within ``period`` s of the previous one (or while one
    runs) waits, replacing any that waits, until the period is over (on a :class:`Later`
    thread). So a burst of changes from one tab (a dragged slider: 20 a second; a raw client:
    hundreds) costs at most one read and submit per period, of its newest values; the first
    change of a pause is made at once, in the caller's thread. ``clock``: monotonic seconds
    (a test drives its own); ``later``: the thread that makes the calls that wait (shared with
    the tab's other waits, under the key ``name``)."""

    def __init__(self, period: float, name: str, later: Later, clock: Callable[[], float] = time.monotonic):
        self.period, self.name, self.clock = period, name, clock
        self._lock = threading.Lock()
        self._pending: Callable[[], None] | None = None
        self._busy = False  # a call is being made (by the thread that made it busy)
        self._next = float("-inf")  # no call starts before this (clock s)
        self._later = later
        self.made = 0  # calls made so far

    def call(self, fn: Callable[[], None]) -> None:
        """Make ``fn()`` now if the period allows and none runs, else as soon as it does (unless a
        newer call replaces it)."""
        with self._lock:
            self._pending = fn
            if not self._take():
                return
        self._drain()

    def _take(self) -> bool:
        """(Under the lock, a call pending.) Become the thread that makes calls, or leave it to the
        one making them, or to the Later thread at the end of the period."""
        if self._busy:
            return False
        if self.clock() < self._next:
            self._defer()
            return False
        self._busy = True
        return True

    def _defer(self) -> None:
        """(Under the lock.) The pending call at the end of the period, on the Later thread."""
        self._later.call(max(0.0, self._next - self.clock()), self._flush, self.name)

    def _flush(self) -> None:
        with self._lock:
            if self._pending is None or not self._take():
                return
        self._drain()

    def _drain(self) -> None:
        """(Busy.) Make the pending call, then any that came meanwhile, as the period allows."""
        while True:
            with self._lock:
                fn = self._pending
                if fn is None or self.clock() < self._next:
                    self._busy = False
                    if fn is not None:
                        self._defer()
                    return
                self._pending, self._next = None, self.clock() + self.period
                self.made += 1
            try:
                fn()
            except BaseException:
                with self._lock:
                    self._busy = False
                    if self._pending is not None:
                        self._defer()
                raise

    def drop(self) -> None:
        """Forget the call waiting, if any (what it would read has been replaced)."""
        with self._lock:
            self._pending = None

    def idle(self) -> bool:
        """No call waiting or being made."""
        with self._lock:
            return self._pending is None and not self._busy

    def close(self) -> None:
        """No more calls (the Later thread is its owner's to end)."""
        with self._lock:
            self._pending = None
