"""Shared simulation capacity: a fixed pool of worker threads for all sessions.

* At most ``workers`` simulations run at once (default: the number of cores), whatever the
  number of sessions.
* Each session has at most one pending and one running job per kind. A new request from a
  session replaces its pending job in its place in the queue (newest parameters win, the
  session keeps its turn), or joins the back: round-robin across sessions, so a session that
  keeps dragging a slider is served once per round with its newest parameters, and neither
  starves others nor is starved by them; except that a ``main`` job that has waited
  :data:`SETTLED` s without being replaced (its tab stopped changing: its last change) goes
  before those of tabs still dragging (final results first). A running ``main`` job
  is left to finish (its result is the newest *finished* one the tab can show while the newer
  waits: under load, cancelling it at every change would leave a dragging tab with no finished
  result at all); a running job of any other kind is cancelled.
* Six kinds, in priority order: ``main`` (what the user asked for), ``compare`` (case B of
  compare mode), ``predict`` (the model's predictions for it, :mod:`app.core.studies.theory`), ``sweep``
  (a gain map or a robustness study: *long* jobs), ``check`` (the accurate integrator's
  solution of a finished run) and ``check_b`` (that of case B). ``sweep``, ``check`` and ``check_b`` are *background* kinds: with more than
  one worker they may hold at most ``workers − 1`` workers together, so that interactive runs
  always have one, whatever long jobs are running; at most :data:`MAX_LONG` long jobs run at
  once across all tabs (one per tab, as every kind), the others wait and are told their position
  (``on_queued``). Long jobs are fair across people: at most :data:`MAX_LONG_PER_OWNER` queued or
  running per ``owner`` (a tab's client address: one person's many tabs), at most
  :data:`MAX_LONG_WAITING` waiting on the server (:meth:`Scheduler.long_refusal`: "queue full: N
  ahead"), and the waiting ones start round-robin across owners, the owner served longest ago
  first (issue 35: five tabs of one person made a sixth wait 5 × 5 min). Long jobs take turns
  (:mod:`app.ui.jobs.turns`): one that has held the long-job place ``slice_s`` s while another
  waits pauses at its next call and goes back in the queue, so a newcomer waits for the turn in
  progress, not for the jobs before it. A job runs :func:`simulate` on its scenario, or ``remote`` = (fn, args), a
  module-level ``fn(*args, progress=, cancel=)``, or ``run(progress, cancel)``, a closure run in
  the worker thread, or ``drive(runner, progress, cancel, priority)``, a closure run in the
  worker thread that makes many calls of that worker's runner (a tuning: one call per
  generation, :func:`app.core.studies.tune.evaluate_with`). Sessions are told their queue position ("queued (k ahead)").
* Callbacks run in the worker thread (a long job's in its driver thread, except ``on_started``,
  which runs in the worker thread that grants each turn); an exception in a simulation or in a callback is handed to
  the job's ``on_error`` and the worker goes on.
* Where the simulations run is the ``executor``'s business (:mod:`app.core.run.executors`): each
  worker thread gets a runner and calls ``runner.call(fn, *args, progress=, cancel=,
  priority=)``. By default (:class:`~app.core.run.executors.EmbeddedExecutor`, ``isolate``) each
  worker thread runs its simulations in a child process of its own
  (:class:`app.core.run.isolated.IsolatedSimulator`): the runs use every core instead of sharing
  the GIL with each other and with the server, and a crashed child costs one run (it is
  restarted); so do ``remote`` jobs (gain maps), except that a long job's call whose child dies
  mid-call runs once more on the fresh child (a gain map's one call, a tuning's generation:
  ``on_retry`` says so; a second death in that call is its error), as dask
  runs a part whose worker died again elsewhere: minutes of a map are not lost to one crash, and a
  map that kills its child is not run for ever. A worker whose child cannot start warns and
  simulates in its thread (``degraded``). With a :class:`~app.core.run.executors.DaskExecutor` the
  calls are tasks on a dask cluster, with the kind's :data:`PRIORITY`; the number of worker
  threads follows the cluster's worker threads (checked every :data:`FOLLOW` s,
  :meth:`Scheduler.resize`), so the rules above hold for the cluster's workers. ``run`` jobs
  (robustness studies, which drive dask from this process) run in the worker thread.
"""
from __future__ import annotations

import threading
import time
import traceback
import warnings
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from typing import Any, Callable

from .turns import SLICE, Lane, LaneRunner, Stopped
from ...core import (
    ChildStartError,
    EmbeddedExecutor,
    Executor,
    InThread,
    Result,
    Runner,
    Scenario,
    SimulationProcessDied,
    simulate,
)

KINDS = ("main", "compare", "predict", "sweep", "check", "check_b")  # priority order
BACKGROUND = ("sweep", "check", "check_b")  # at most workers − 1 workers run these together
MAX_LONG = 1  # long jobs (gain maps, studies) running at once across all tabs
MAX_LONG_PER_OWNER = 2  # long jobs queued or running per owner (a client address) at once
MAX_LONG_WAITING = 8  # long jobs waiting on the server at once
# dask task priority per kind (higher first): interactive, then checks, then long jobs' tasks
PRIORITY = {"main": 3, "compare": 2, "predict": 2, "check": 1, "check_b": 1, "sweep": 0}
# s a tab's pending main job must have waited unreplaced to count as its last change (a tab that is
# dragging replaces it every 0.1 s: app.ui.tab.coalesce); such jobs run first (final results first)
SETTLED = 0.25
FOLLOW = 2.0  # s between checks of an elastic executor's thread count
CLOSE_WAIT = 5.0  # s close() waits for the worker threads, all together (each ends its child first)

@dataclass(eq=False)
class Job:
    key: Any  # the session
    kind: str  # one of KINDS
    scenario: Scenario
    on_done: Callable[["Job", Result], None]
    on_progress: Callable[["Job", float, Callable[[], Result]], None] | None = None
    on_error: Callable[["Job", str], None] | None = None
    on_queued: Callable[["Job", int], None] | None = None
    on_started: Callable[["Job"], None] | None = None  # called in the worker thread as it takes the job (a long job: each turn)
    on_retry: Callable[["Job", str], None] | None = None  # a long job's child died: it runs once more (why)
    run: Callable[[Callable[[float], None], Callable[[], bool]], Any] | None = None  # (progress, cancel), in the thread
    remote: tuple[Callable[..., Any], tuple] | None = None  # (fn, args): fn(*args, progress=, cancel=) in the child
    drive: Callable[[Runner, Callable, Callable[[], bool], int], Any] | None = None  # (runner, progress, cancel, priority)
    owner: Any = None  # who asked (a client address; None: the key): long jobs are fair across owners
    cancelled: bool = field(default=False)
    started: bool = field(default=False)
    submitted: float = field(default=0.0)  # time.monotonic() of its submit
    lane: Lane | None = field(default=None)  # a long job's turns, from its first (app.ui.jobs.turns)

    @property
    def who(self) -> Any:
        return self.key if self.owner is None else self.owner


class Scheduler:
    def __init__(self, workers: int | None = None, isolate: bool = True, executor: Executor | None = None,
                 slice_s: float = SLICE):
        """``workers`` threads (default: as many as the ``executor`` runs at once; the number of
        cores for the default executor, child processes or, without ``isolate``, in-thread).
        With an elastic executor and no ``workers`` given, the count follows the executor's.
        ``slice_s``: the s a long job holds its turn while another waits (:mod:`~app.ui.jobs.turns`)."""
        self.slice = slice_s
        self.executor = executor if executor is not None else EmbeddedExecutor(workers, isolate)
        self.isolate = isolate
        self.workers = max(1, workers or self.executor.threads())
        self.degraded = False  # True if a worker could not start its child and simulates in-thread
        self._ready = 0  # workers that have started their child (or given up on it)
        self._cond = threading.Condition()
        self._queues: dict[str, OrderedDict[Any, Job]] = {kind: OrderedDict() for kind in KINDS}
        self._running: dict[tuple[Any, str], Job] = {}
        self._served: dict[Any, int] = {}  # owner -> when it last started a long job (a count)
        self._serves = 0
        self._closed = False
        self.started = self.finished = self.cancelled = self.failed = 0
        self.by_kind: Counter[tuple[str, str]] = Counter()  # (kind, "started" / "finished" / "cancelled" / "failed")
        self.peak_running = 0
        self._slots: list[threading.Thread | None] = []  # worker thread i serves while i < workers
        self._threads: list[threading.Thread] = []  # every worker thread started (for close)
        self._runners: list[Runner] = []  # their runners (close() aborts their children)
        self._drivers: list[threading.Thread] = []  # long jobs' driver threads (close waits for them too)
        with self._cond:
            self._fill()
        self._follower = None
        if workers is None and self.executor.elastic:
            self._follower = threading.Thread(target=self._follow, name="executor-follow", daemon=True)
            self._follower.start()

    # ---- API ---------------------------------------------------------------------------
    def submit(self, job: Job) -> str | None:
        """Queue ``job`` (None), or a long job refused: why (:meth:`long_refusal`)."""
        job.submitted = time.monotonic()
        with self._cond:
            if job.kind == "sweep":
                refusal = self._long_refusal(job.key, job.who)
                if refusal is not None:
                    return refusal
            if job.kind == "main":  # a new main request makes the session's check stale too
                self._drop(job.key, "check")
            queue = self._queues[job.kind]
            self._drop(job.key, job.kind, running=job.kind != "main", pending=False)
            self._stop_paused(queue.get(job.key))  # (a long job between turns: replaced, it stops)
            queue[job.key] = job  # in the pending job's place, or at the back (an OrderedDict)
            self._cond.notify_all()  # (all: lanes wait on this condition too)
        self._announce()
        return None

    def long_refusal(self, key: Any, owner: Any = None) -> str | None:
        """Why a long job of ``key`` (asked by ``owner``; None: the key) would not be queued now
        ("queue full: …", with how many are ahead), or None; its own job, which a new one
        replaces, is not counted."""
        with self._cond:
            return self._long_refusal(key, key if owner is None else owner)

    def _long_refusal(self, key: Any, who: Any) -> str | None:
        waiting = [j for j in self._queues["sweep"].values() if j.key != key]
        running = [j for (k, kind), j in self._running.items() if kind == "sweep" and k != key and not j.cancelled]
        ahead = len(waiting) + len(running)
        mine = sum(1 for j in waiting + running if j.who == who)
        if mine >= MAX_LONG_PER_OWNER:
            return (f"queue full: {ahead} long job{'s' * (ahead != 1)} ahead, {mine} of them from your address "
                    f"(at most {MAX_LONG_PER_OWNER} at once per address): cancel one in another tab, or wait")
        if len(waiting) >= MAX_LONG_WAITING:
            return (f"queue full: {ahead} long jobs ahead (at most {MAX_LONG_WAITING} wait on this server): "
                    "try again when one ends")
        return None

    def cancel(self, key: Any, kind: str | None = None) -> None:
        """Forget the pending and running jobs of ``key`` (of one ``kind``, or all: a closed session)."""
        with self._cond:
            for k in KINDS if kind is None else (kind,):
                self._drop(key, k)
        self._announce()

    def busy(self, key: Any, kind: str = "main") -> bool:
        """True while ``key`` has a job of ``kind`` pending or running (and not cancelled)."""
        with self._cond:
            running = self._running.get((key, kind))
            return key in self._queues[kind] or (running is not None and not running.cancelled)

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Wait until every worker has started its child process (≈ 0.5 s after construction:
        the child imports NumPy and Pinocchio), or the scheduler is closed; True if they all have."""
        with self._cond:
            self._cond.wait_for(lambda: self._ready >= self.workers or self._closed, timeout)
            return self._ready >= self.workers

    def resize(self, workers: int) -> None:
        """Serve with ``workers`` threads from now on: new ones start at once, surplus ones end
        after their current job (the fairness and background rules use the new count)."""
        with self._cond:
            if self._closed:
                return
            self.workers = max(1, workers)
            self._fill()
            self._cond.notify_all()  # surplus idle threads wake up and end

    def running(self) -> int:
        with self._cond:
            return len(self._running)

    def position(self, key: Any) -> int | None:
        with self._cond:
            for i, k in enumerate(self._queues["main"]):
                if k == key:
                    return i
        return None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            for kind in KINDS:
                for key in list(self._queues[kind]):
                    self._drop(key, kind)
            self._cond.notify_all()
            runners = list(self._runners)
        for runner in runners:  # a child still starting, or running a cancelled job, ends now
            runner.abort()
        end = time.monotonic() + CLOSE_WAIT  # one wait for all (one each: 5 s per worker whose child was starting)
        for t in [*self._threads, *self._drivers, *([self._follower] if self._follower is not None else [])]:
            t.join(max(0.0, end - time.monotonic()))

    # ---- internals ---------------------------------------------------------------------
    def _fill(self) -> None:
        """Start a thread for every free slot below ``workers`` (under the lock)."""
        while len(self._slots) < self.workers:
            self._slots.append(None)
        for i in range(self.workers):
            if self._slots[i] is None:
                t = threading.Thread(target=self._loop, args=(i,), name=f"sim-{i}", daemon=True)
                self._slots[i] = t
                self._threads.append(t)
                t.start()

    def _follow(self) -> None:
        """Keep ``workers`` equal to the executor's threads (e.g. dask workers joining, dying)."""
        while True:
            with self._cond:
                if self._cond.wait_for(lambda: self._closed, FOLLOW):
                    return
            try:
                threads = self.executor.threads()
            except Exception:  # the cluster is unreachable for a moment: keep the count
                continue
            if threads != self.workers:
                self.resize(threads)

    def _drop(self, key: Any, kind: str, running: bool = True, pending: bool = True) -> None:
        """Forget the pending job of (key, kind) (with ``pending``) and cancel the running one
        (with ``running``)."""
        if pending:
            self._stop_paused(self._queues[kind].pop(key, None))
        job = self._running.get((key, kind))
        if running and job is not None:
            job.cancelled = True

    def _stop_paused(self, job: Job | None) -> None:
        """``job`` left the queue: if it is a long job between turns, its driver stops (under the lock)."""
        if job is not None and job.lane is not None:
            job.cancelled = True
            self._cond.notify_all()

    def _requeue(self, job: Job) -> bool:
        """A long job yields its turn: back in the queue, unless cancelled or replaced (under the lock)."""
        queue = self._queues["sweep"]
        if job.cancelled or self._closed or job.key in queue:
            return False
        queue[job.key] = job
        self._cond.notify_all()
        return True

    def _long_order(self) -> list[Job]:
        """The waiting long jobs in the order they are to start (under the lock): round-robin
        across owners, the one served longest ago (or never) first, each owner's in queue order."""
        mine: dict[Any, list[Job]] = {}
        for job in self._queues["sweep"].values():
            mine.setdefault(job.who, []).append(job)
        owners = sorted(mine, key=lambda o: self._served.get(o, -1))  # (stable: queue order among ties)
        return [mine[o][i] for i in range(max(map(len, mine.values()), default=0)) for o in owners if i < len(mine[o])]

    def _announce(self) -> None:
        with self._cond:
            waiting = list(self._queues["main"].values()) + self._long_order()
            long_running = sum(1 for job in self._running.values() if job.kind == "sweep")
        for job in waiting:
            if job.on_queued is not None:
                same = [j for j in waiting if j.kind == job.kind]
                ahead = same.index(job) + (long_running if job.kind == "sweep" else 0)
                self._safe(job, job.on_queued, job, ahead)

    def _allowed(self, kind: str) -> bool:
        """Whether a free worker may start a job of ``kind`` now (see the module docstring)."""
        if kind not in BACKGROUND:
            return True
        running = list(self._running.values())
        if kind == "sweep" and sum(1 for j in running if j.kind == "sweep") >= MAX_LONG:
            return False
        return self.workers == 1 or sum(1 for j in running if j.kind in BACKGROUND) < self.workers - 1

    def _next(self, slot: int) -> Job | None:
        """The next job for worker ``slot``, or None when it is to end (closed, or surplus after
        :meth:`resize`; its slot is then freed under the lock, so a later resize refills it)."""
        with self._cond:
            while not self._closed:
                if slot >= self.workers:
                    self._slots[slot] = None
                    self._ready -= 1
                    return None
                for kind in KINDS:  # in priority order
                    queue = self._queues[kind]
                    order = [j.key for j in self._long_order()] if kind == "sweep" else queue  # long jobs: fair across owners
                    # the first waiting job whose session has none of this kind running
                    free = [k for k in order if (k, kind) not in self._running] if self._allowed(kind) else []
                    key = free[0] if free else None
                    if kind == "main" and len(free) > 1:  # final results first: a tab that stopped changing
                        now = time.monotonic()
                        key = next((k for k in free if now - queue[k].submitted >= SETTLED), key)
                    if key is not None:
                        job = queue.pop(key)
                        if kind == "sweep":
                            self._serves += 1
                            self._served[job.who] = self._serves
                        self._running[(job.key, job.kind)] = job
                        self.peak_running = max(self.peak_running, len(self._running))
                        job.started = True
                        return job
                self._cond.wait()
        return None

    def _count(self, job: Job, event: str) -> None:
        """Count ``job``'s ``event`` (under the lock: workers and long jobs' drivers count at once)."""
        with self._cond:
            setattr(self, event, getattr(self, event) + 1)
            self.by_kind[job.kind, event] += 1

    def _safe(self, job: Job, fn: Callable, *args) -> bool:
        try:
            fn(*args)
            return True
        except Exception:
            with self._cond:
                self.failed += 1
            if job.on_error is not None and fn is not job.on_error:
                try:
                    job.on_error(job, traceback.format_exc(limit=3))
                except Exception:
                    pass
            return False

    def _loop(self, slot: int) -> None:
        runner: Runner = self.executor.runner()
        with self._cond:
            if self._closed:
                return
            self._runners.append(runner)
        try:
            runner.start()  # a child process imports its modules now, not at the first change
        except ChildStartError as exc:  # degrade, loudly: simulate in this thread
            if self._closed:  # the app stops while its children start (their -15): nothing to degrade
                return
            warnings.warn(f"{exc}; {threading.current_thread().name} simulates in-thread", RuntimeWarning, stacklevel=1)
            runner = InThread()
            self.degraded = True
        with self._cond:
            self._ready += 1
            self._cond.notify_all()
        try:
            self._serve(runner, slot)
        finally:
            runner.close()

    def _call(self, runner: Runner, job: Job, report: Callable | None, stale: Callable[[], bool]) -> Any:
        """``job``'s simulation (or ``remote`` call) on ``runner`` (``report``: its progress, None:
        no partial results for nobody); a long job whose child dies mid-call runs once more."""
        fn, args = job.remote if job.remote is not None else (simulate, (job.scenario,))
        return self._runner_for(runner, job, stale).call(fn, *args, progress=report, cancel=stale, priority=PRIORITY[job.kind])

    def _runner_for(self, runner: Runner, job: Job, stale: Callable[[], bool]) -> Runner:
        """The runner ``job`` calls: for a long job, one whose calls run once more on the fresh
        child when the child dies mid-call (a gain map's one call; a tuning's every generation)."""
        return _OnceMore(runner, lambda why: job.on_retry is not None and self._safe(job, job.on_retry, job, why),
                         stale) if job.kind == "sweep" else runner

    def _serve(self, runner: Runner, slot: int) -> None:
        while True:
            job = self._next(slot)
            if job is None:
                return
            self._announce()
            if job.lane is None:  # (a long job's later turns are not new jobs)
                self._count(job, "started")
            if job.on_started is not None:  # a queued job says it runs now, not at its first progress
                self._safe(job, job.on_started, job)
            stale = lambda j=job: j.cancelled or self._closed  # noqa: E731
            try:
                if job.kind == "sweep":  # a long job takes turns: its body runs in its driver thread
                    self._turn(runner, job, stale)
                else:
                    self._execute(job, runner, stale)
            finally:
                with self._cond:
                    if self._running.get((job.key, job.kind)) is job:
                        del self._running[(job.key, job.kind)]
                    self._cond.notify_all()  # a background slot may have freed
                self._announce()

    def _turn(self, runner: Runner, job: Job, stale: Callable[[], bool]) -> None:
        """Give long ``job`` a turn on this worker's ``runner``: its first starts its driver
        thread; return when it yields the turn or ends (:mod:`app.ui.jobs.turns`)."""
        if job.lane is not None:
            job.lane.grant(runner)
            return
        lane = Lane(self._cond, stale, lambda: bool(self._queues["sweep"]), lambda: self._requeue(job), self.slice)
        job.lane = lane

        def drive() -> None:
            try:
                self._execute(job, None, stale)
            finally:
                lane.end()

        driver = threading.Thread(target=drive, name=f"long-{self.started}", daemon=True)
        with self._cond:
            self._drivers = [t for t in self._drivers if t.is_alive()] + [driver]
        lane.grant(runner, start=driver.start)

    def _execute(self, job: Job, runner: Runner | None, stale: Callable[[], bool]) -> None:
        """Run ``job``'s body and tell its callbacks how it ended (in the worker thread; a long
        job's in its driver thread, with ``runner`` None: the runner of each turn it holds)."""
        lane = job.lane
        try:
            def progress(f: float, snap: Callable[[], Result] | None = None, j: Job = job) -> None:
                if j.on_progress is not None and not stale():
                    self._safe(j, j.on_progress, j, f, snap)
                if lane is not None and job.run is not None:  # a study's progress is its yield point
                    lane.hold()

            if job.run is not None:
                result = job.run(progress, stale)
            elif job.drive is not None:  # drives many calls of this worker's runner from this thread
                calls = LaneRunner(lane, lambda r: self._runner_for(r, job, stale)) if lane is not None \
                    else self._runner_for(runner, job, stale)
                result = job.drive(calls, progress, stale, PRIORITY[job.kind])
            else:
                result = self._call(lane.hold() if lane is not None else runner, job,
                                    progress if job.on_progress is not None else None, stale)
            if stale() or (isinstance(result, Result) and result.status == "cancelled"):
                self._count(job, "cancelled")
            else:
                self._count(job, "finished")
                self._safe(job, job.on_done, job, result)
        except Stopped:  # cancelled (or the server stops) while it waited for its next turn
            self._count(job, "cancelled")
        except Exception:  # a failing simulation must not take the worker with it
            self._count(job, "failed")
            if job.on_error is not None and not self._closed:  # (a stopping scheduler's aborted children: no one to tell)
                self._safe(job, job.on_error, job, traceback.format_exc(limit=3))


class _OnceMore:
    """A runner whose call, if the child process dies in it, runs once more on the fresh child
    (``retried(why)`` is told first); a second death, or a death once ``stale()``, is the error."""

    def __init__(self, runner: Runner, retried: Callable[[str], Any], stale: Callable[[], bool]):
        self.runner, self.retried, self.stale = runner, retried, stale

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        try:
            return self.runner.call(fn, *args, **kwargs)
        except SimulationProcessDied as exc:
            if self.stale():
                raise
            self.retried(str(exc))
            return self.runner.call(fn, *args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # the rest of the runner's interface
        return getattr(self.runner, name)
