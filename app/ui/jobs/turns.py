"""Long jobs take turns: time slices of the scheduler's long-job worker (issue 35).

One long job (a gain map, a robustness study, a tuning) holds the server's long-job place at a
time (:data:`~app.ui.jobs.scheduler.MAX_LONG`). Without turns, a five-minute tuning made every
long job queued behind it wait five minutes, and five tabs made a sixth wait 25. With turns, a
long job's body runs in a *driver thread* of its own, and the scheduler's worker that grants it a
turn lends it its runner and waits. At each *yield point* of the body (before each call of the
runner: a tuning's generation, a gain map's slice of rows; each progress report of a study, which
runs on dask in waves) the job checks its turn: once it has held it :data:`SLICE` s and another
long job waits, it goes back to the queue (round-robin across owners: the one served longest ago
goes first, so a newcomer goes next) and gives the worker back; the next grant, by any worker,
resumes it where it stopped, with that worker's runner. A job alone is never interrupted. So a
newcomer's long job waits for the slice in progress, at most :data:`SLICE` s plus one call, not
for the whole queue; its numbers are those it would have had alone, bit for bit (a body does not
know it paused).

Decisions: the slice is a time (not a count of calls) so that a PUMA tuning's long generations
and a 2-link map's short rows get the same share of the worker; a call is never cut (a turn ends
between calls), so a slice is :data:`SLICE` s plus at most one call. The worker waits while the
driver holds its turn, so the capacity rules (background kinds on at most ``workers − 1``
workers) count a turn as they counted the whole job.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

SLICE = 3.0  # s a long job holds its turn before it yields to a waiting long job (at its next yield point)


class Stopped(Exception):
    """The long job was cancelled (or the server stops): seen at a yield point, or while it
    waited for its next turn."""


class Lane:
    """The turns of one long job. ``cond`` is the scheduler's condition (one lock for its queues
    and every lane); ``stale()`` whether the job is cancelled or the server stops;
    ``others_wait()`` (under the lock) whether another long job waits for a turn; ``requeue()``
    (under the lock) puts the job back in the queue, or returns False if it cannot go back (a
    newer job of its tab replaced it)."""

    def __init__(self, cond: threading.Condition, stale: Callable[[], bool], others_wait: Callable[[], bool],
                 requeue: Callable[[], bool], slice_s: float = SLICE):
        self.cond, self.stale, self.others_wait, self.requeue = cond, stale, others_wait, requeue
        self.slice = slice_s
        self.runner: Any = None  # the runner of the worker whose turn the job holds
        self.held = False  # whether the job holds a turn now
        self.since = 0.0  # time.monotonic() of the grant
        self.used = False  # whether the job has used its turn (a call, a progress report) since the grant
        self.ended = False

    # ---- the worker's side -------------------------------------------------------------
    def grant(self, runner: Any, start: Callable[[], None] | None = None) -> None:
        """Give the job a turn on ``runner`` (``start``: its driver thread, for the first turn)
        and wait until it gives the turn back (it yielded, or it ended). A job that ended
        meanwhile (cancelled between the queue and this grant: its driver saw it and stopped)
        takes no turn: nobody would give it back."""
        with self.cond:
            if self.ended:
                return
            self.runner, self.held, self.since, self.used = runner, True, time.monotonic(), False
            self.cond.notify_all()
        if start is not None:
            start()
        with self.cond:  # (no other grant can come meanwhile: the job stays running until this worker lets go)
            self.cond.wait_for(lambda: not self.held)

    # ---- the driver's side -------------------------------------------------------------
    def hold(self) -> Any:
        """A yield point: the runner of the turn the job holds, after yielding it first if it
        has used its turn, its slice is over and another long job waits (then waiting for the
        next turn; a turn is never given back unused, so two jobs cannot pass it to each other
        for ever). Raises :class:`Stopped` if the job is stale while it waits."""
        with self.cond:
            if self.stale():
                raise Stopped()
            if self.held and self.used and time.monotonic() - self.since >= self.slice and self.others_wait():
                if not self.requeue():
                    raise Stopped()
                self.held = False
                self.cond.notify_all()  # the worker goes on to the next job
            self.cond.wait_for(lambda: self.held or self.stale())
            if not self.held or self.stale():  # (cancelled as the grant came: not one more call)
                raise Stopped()
            self.used = True
            return self.runner

    def end(self) -> None:
        """The job ended: give the turn back for good."""
        with self.cond:
            self.ended, self.held = True, False
            self.cond.notify_all()


class LaneRunner:
    """The runner a long job's ``drive`` body calls: each call is a yield point
    (:meth:`Lane.hold`) and runs on the runner of the turn it holds (``wrap(runner)``: the
    scheduler's once-more runner)."""

    def __init__(self, lane: Lane, wrap: Callable[[Any], Any]):
        self.lane, self.wrap = lane, wrap

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        return self.wrap(self.lane.hold()).call(fn, *args, **kwargs)

    def parts(self) -> int:
        """How many parts a split call runs at once on the current turn's runner."""
        return self.lane.runner.parts()
