"""Where simulations run: one interface, two implementations.

A :class:`Runner` runs one call at a time for one worker thread of the server's scheduler
(:mod:`app.ui.jobs.scheduler`)::

    runner.call(fn, *args, progress=None, cancel=None, priority=0) -> fn's value

``fn`` is a module-level ``fn(*args, progress=, cancel=)`` (it and its arguments must pickle);
``progress(fraction, snapshot)`` is told as it goes (``snapshot()`` the partial
:class:`~app.core.sim.simulate.Result` of a streamed run, else None); ``cancel()`` is polled and,
once True, the call stops ``fn`` early: it returns what ``fn`` returned when told to stop, or
None if ``fn`` never started (or for a split job, below). ``fn``'s exceptions are raised.

An :class:`Executor` makes one runner per worker thread and says how many threads it wants:

* :class:`EmbeddedExecutor` (the default): each runner is a child process of the server
  (:class:`~app.core.run.isolated.IsolatedSimulator`; ``isolate=False``: the worker thread itself),
  one per core.
* :class:`DaskExecutor`: a dask.distributed cluster (``python -m app --scheduler tcp://…`` or
  ``--workers local:N``). A call is a task on a worker: progress and the streamed *deltas* of
  :mod:`app.core.run.isolated` (the same :class:`~app.core.run.isolated.Reporter` and
  :class:`~app.core.run.isolated.Stream`) come back through a distributed ``Queue``; ``cancel()``
  sets a distributed ``Event`` the task polls (at most every :data:`POLL` s, between chunks of
  steps: a poll is a round trip to the dask scheduler), and a task that has not started is
  cancelled on the cluster. The server's thread count follows the cluster's worker threads
  (``elastic``). Tasks carry the scheduler's priority (interactive runs before checks before
  long jobs), so a worker that frees up takes an interactive run first.

Split jobs: a function may carry a ``split`` attribute (:func:`splittable`):
``fn.split(*args, parts=n)`` gives a :class:`Split`, independent parts and how to join their
values. The dask runner runs the parts as tasks of their own, on up to ``threads − reserve −
(other calls' tasks)`` workers at once (``reserve`` = 1: like the scheduler's rule that
background jobs never take the last worker, a gain map leaves one for interactive runs), and
reports progress summed over the parts (each weighted). The embedded runner calls ``fn`` itself
(one batch in one child): the two give the same value, bit for bit, for gain maps
(:func:`app.core.studies.sweep.split_map`). A part whose worker dies is run again on another worker by
dask (its streamed progress restarts: every attempt announces itself).

Decisions (dask): ``fn`` and its arguments travel pickled by us, as one bytes argument, so dask
never walks them (a tuple whose first item is callable would read as a task, and large arrays
would be tokenised). The caller reads its queue without waiting (``batch=True``) and waits on
the futures instead: a ``Queue.get`` timeout logs an error on the dask scheduler every time. A
stop flag is removed once every task of its call has ended; when a task was dropped before it
said it started, the flag stays (a few hundred bytes on the scheduler), so that a task that did
start after all still sees it. Studies keep their own ``client.map`` (priority 0, as long jobs'
parts), so on a shared cluster an interactive run waits at most for the case in progress.
"""
from __future__ import annotations

import math
import os
import pickle
import threading
import time
import uuid
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, Protocol, TypeVar

from distributed.diagnostics.plugin import WorkerPlugin  # distributed is imported once per process (≈ 0.5 s)

from .isolated import SNAPSHOT_PERIOD, IsolatedSimulator, Reporter, Stream

POLL = 0.05  # s: how often a dask task polls its stop flag, and the caller its queue
REFRESH = 1.0  # s a cached count of the cluster's threads is trusted
F = TypeVar("F", bound=Callable[..., Any])


@dataclass
class Split:
    """A job cut into independent parts, ``(fn, args, weight)`` each (run anywhere, in any
    order); ``join(values, elapsed)`` (values in part order, ``elapsed`` the wall time of the
    whole) gives the job's value."""

    parts: list[tuple[Callable[..., Any], tuple, float]]
    join: Callable[[list[Any], float], Any]


def splittable(split: Callable[..., Split]) -> Callable[[F], F]:
    """Mark ``fn`` as splittable: ``split(*args, parts=n)`` cuts a call into at most ``n`` parts."""
    def mark(fn: F) -> F:
        fn.split = split  # type: ignore[attr-defined]
        return fn

    return mark


class Runner(Protocol):
    """Runs calls for one worker thread (see the module docstring)."""

    def start(self) -> None: ...
    def call(self, fn: Callable[..., Any], *args: Any, progress: Callable | None = None,
             cancel: Callable[[], bool] | None = None, priority: int = 0) -> Any: ...
    def abort(self) -> None: ...  # from another thread: what runs now fails at once (a stopping server)
    def close(self) -> None: ...
    def parts(self) -> int: ...  # how many parts of a split call run at once (1: a call runs as one)


class Executor(Protocol):
    """Makes the runners of the scheduler's worker threads."""

    elastic: bool  # whether threads() may change while the server runs

    def threads(self) -> int: ...
    def runner(self) -> Runner: ...
    def study_client(self) -> Any: ...
    def close(self) -> None: ...


class InThread:
    """A runner that calls ``fn`` in the calling thread (no isolation: for tests, and for a
    worker whose child process cannot start)."""

    def start(self) -> None:
        pass

    def call(self, fn: Callable[..., Any], *args: Any, progress: Callable | None = None,
             cancel: Callable[[], bool] | None = None, priority: int = 0) -> Any:
        return fn(*args, progress=progress, cancel=cancel)

    def parts(self) -> int:
        return 1

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass


class EmbeddedExecutor:
    """Child processes of the server, one per worker thread (``isolate=False``: in-thread)."""

    elastic = False

    def __init__(self, workers: int | None = None, isolate: bool = True):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.isolate = isolate

    def threads(self) -> int:
        return self.workers

    def runner(self) -> Runner:
        return IsolatedSimulator() if self.isolate else InThread()

    def study_client(self) -> Any:
        """None: studies get their own LocalCluster from the server (:mod:`app.ui.server.app`)."""
        return None

    def close(self) -> None:
        pass


class DaskExecutor:
    """A dask.distributed cluster behind ``client``; ``own``: close the client (and its
    LocalCluster, if it has one) in :meth:`close`. ``counts``: tasks ``submitted``,
    ``started`` (attempts that announced themselves), ``dropped`` (cancelled before they
    started), ``stopped`` (told to stop while running, and did), ``retried`` (ran again after
    their worker died), ``finished``, ``abandoned`` (cancelled because another part of their
    call failed)."""

    elastic = True

    def __init__(self, client: Any, reserve: int = 1, own: bool = True, warm: bool = True):
        self.client, self.reserve, self._own = client, max(0, reserve), own
        self.counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._in_flight = 0  # tasks of every runner on the cluster now
        self._threads = (0, -math.inf)  # (count, when counted)
        if warm:  # every worker, now and when it joins, imports the core and runs a tiny simulation
            client.register_plugin(Warm(), name="tsmc-lab-warm")

    @classmethod
    def local(cls, workers: int, local_directory: str | None = None, reserve: int = 1) -> "DaskExecutor":
        """A LocalCluster of ``workers`` single-threaded processes on loopback (no dashboard)."""
        from .cluster import local_client

        return cls(local_client(workers, local_directory=local_directory), reserve)

    @classmethod
    def connect(cls, address: str, reserve: int = 1) -> "DaskExecutor":
        """The cluster whose scheduler is at ``address`` (``tcp://host:8786``, ``tls://…``)."""
        from .cluster import connect

        return cls(connect(address), reserve)

    def threads(self) -> int:
        """The cluster's worker threads (at least 1; counted at most every :data:`REFRESH` s)."""
        count, when = self._threads
        now = time.monotonic()
        if now - when >= REFRESH:
            count = sum(self.client.nthreads().values())
            self._threads = (count, now)
        return max(1, count)

    def runner(self) -> Runner:
        return DaskRunner(self)

    def study_client(self) -> Any:
        return self.client

    def parts(self) -> int:
        """How many parts a split job is cut into: the workers it may use."""
        return max(1, self.threads() - self.reserve)

    def room(self, mine: int) -> int:
        """How many tasks a split call that has ``mine`` running may have: the threads the
        reserve and the other calls' tasks leave (at least 1)."""
        with self._lock:
            others = self._in_flight - mine
        return max(1, self.threads() - self.reserve - others)

    def _count(self, key: str, in_flight: int = 0) -> None:
        with self._lock:
            self.counts[key] += 1
            self._in_flight += in_flight

    def close(self) -> None:
        if not self._own:
            return
        cluster = getattr(self.client, "cluster", None)
        try:
            self.client.close()
        finally:
            if cluster is not None:
                cluster.close()


class Warm(WorkerPlugin):
    """Imports the core and runs a 10 ms simulation on every worker, now and whenever one joins,
    so that the first run a student asks for does not pay for it (≈ 1 s)."""

    name = "tsmc-lab-warm"

    def setup(self, worker: Any) -> None:
        import dataclasses

        from ..scenario.cases import paper_scenario
        from ..sim.simulate import simulate

        simulate(dataclasses.replace(paper_scenario("planar_rr"), duration=0.01))


def _task(payload: bytes, queue_name: str, stop_name: str, part: int, report: bool) -> tuple[bool, Any]:
    """What a dask worker runs: ``fn(*args)`` from ``payload``, announcing itself and streaming its
    progress to the queue, stopping when the flag is set. Returns (whether it saw
    the flag, ``fn``'s value)."""
    from distributed import Event, Queue

    fn, args = pickle.loads(payload)
    queue, stop = Queue(queue_name), Event(stop_name)
    attempt = uuid.uuid4().hex
    seen, polled = False, -math.inf

    def cancel() -> bool:
        nonlocal seen, polled
        now = time.monotonic()
        if not seen and now - polled >= POLL:
            polled, seen = now, stop.is_set()
        return seen

    def send(fraction: float, delta: Any) -> None:
        queue.put(("progress", part, attempt, fraction, None if delta is None else pickle.dumps(delta)))

    queue.put(("started", part, attempt))
    try:
        value = fn(*args, progress=Reporter(send, every=SNAPSHOT_PERIOD) if report else None, cancel=cancel)
        return seen, value
    finally:
        queue.close()


class DaskRunner:
    """Runs calls as tasks on the cluster of a :class:`DaskExecutor` (see the module docstring)."""

    def __init__(self, executor: DaskExecutor):
        self.x = executor

    def start(self) -> None:
        pass

    def parts(self) -> int:
        return self.x.parts()

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass

    def call(self, fn: Callable[..., Any], *args: Any, progress: Callable | None = None,
             cancel: Callable[[], bool] | None = None, priority: int = 0) -> Any:
        split = getattr(fn, "split", None)
        if split is None:
            values, _, _ = self._run([(fn, args, 1.0)], progress, cancel, priority, stream=True)
            return values[0]
        job = split(*args, parts=self.x.parts())
        values, told, elapsed = self._run(job.parts, progress, cancel, priority, stream=False)
        return None if told else job.join(values, elapsed)

    def _run(self, parts: list[tuple[Callable, tuple, float]], progress: Callable | None, cancel: Callable[[], bool] | None,
             priority: int, stream: bool) -> tuple[list[Any], bool, float]:
        """Run ``parts`` on the cluster: (their values, whether cancel() was seen, wall time).
        ``stream``: one part whose progress carries deltas (else fractions, summed by weight)."""
        from distributed import Event, Queue, wait

        client, x = self.x.client, self.x
        token = uuid.uuid4().hex[:16]
        queue, stop = Queue(f"tsmc-q-{token}", client=client), Event(f"tsmc-stop-{token}", client=client)
        start = time.perf_counter()
        weights = [w for _, _, w in parts]
        total = sum(weights) or 1.0
        fractions = [0.0] * len(parts)
        values: list[Any] = [None] * len(parts)
        attempts: list[str | None] = [None] * len(parts)  # the attempt running each part, once it said so
        todo = list(range(len(parts)))
        running: dict[Any, int] = {}  # future -> part
        joined = Stream()
        told = dropped = False

        def handle(msg: tuple) -> None:
            nonlocal joined
            kind, i, attempt = msg[0], msg[1], msg[2]
            if kind == "started":
                x._count("started")
                if attempts[i] is not None and attempts[i] != attempt:
                    x._count("retried")
                    joined, fractions[i] = Stream(), 0.0
                attempts[i] = attempt
            elif kind == "progress" and attempt == attempts[i] and progress is not None:
                # a part's last progress message may be read after its result (fraction 1): the
                # fraction never goes back within an attempt (the sum would: 0.52 then 0.42)
                fractions[i] = max(fractions[i], msg[3])
                if stream:
                    joined.relay(progress, msg[3], None if msg[4] is None else pickle.loads(msg[4]))
                else:
                    progress(sum(w * f for w, f in zip(weights, fractions)) / total, None)

        try:
            while todo or running:
                for msg in queue.get(batch=True):  # what is there, without waiting (a timeout would log an error on the scheduler)
                    handle(msg)
                if not told and cancel is not None and cancel():
                    told = True
                    stop.set()
                    todo.clear()
                    for fut, i in list(running.items()):
                        if attempts[i] is None:  # not started: the cluster drops it
                            fut.cancel()
                            del running[fut]
                            x._count("dropped", -1)
                            dropped = True
                while todo and (not running or len(running) < x.room(len(running))):
                    i = todo.pop(0)
                    fn, args, _ = parts[i]
                    fut = client.submit(_task, pickle.dumps((fn, args)), queue.name, stop.name, i, progress is not None,
                                        key=f"{getattr(fn, '__name__', 'call')}-{token}-{i}", priority=priority, pure=False)
                    running[fut] = i
                    x._count("submitted", +1)
                if running and not any(f.done() for f in running):
                    try:  # until a task ends, or POLL s for the next messages and cancel()
                        wait(list(running), timeout=POLL, return_when="FIRST_COMPLETED")
                    except TimeoutError:
                        pass
                for fut in [f for f in running if f.done()]:
                    i = running.pop(fut)
                    x._count("finished", -1)
                    if fut.status == "cancelled":
                        raise RuntimeError(f"dask: the task of part {i} was cancelled on the cluster")
                    saw, values[i] = fut.result()
                    fractions[i] = 1.0
                    if saw:
                        x._count("stopped")
                    elif progress is not None and not stream:
                        progress(sum(w * f for w, f in zip(weights, fractions)) / total, None)
            for msg in queue.get(batch=True):  # what came after the last look (a short task's start)
                if msg[0] == "started":
                    handle(msg)
        finally:
            if running:  # an error (a part raised, or the caller's progress did): stop what still runs
                stop.set()
                told = dropped = True  # the flag stays set: they may not have seen it yet
                for fut in running:
                    fut.cancel()
                    x._count("abandoned", -1)
            queue.close()
            if told and not dropped:  # every task of this call has ended: the flag can go
                stop.clear()
        return values, told, time.perf_counter() - start


def parse_workers(text: str) -> tuple[str, int]:
    """``--workers``: ``N`` (N child processes of the server) or ``local:N`` (a LocalCluster of
    N single-threaded dask workers); ("embedded" | "local", N). ValueError otherwise."""
    kind, _, count = text.rpartition(":")
    if kind not in ("", "local") or not count.isdigit() or not 1 <= int(count) <= 1024:
        raise ValueError(f"workers: expected N or local:N with N from 1 to 1024, got {text!r}")
    return ("local" if kind else "embedded"), int(count)


def make_executor(scheduler: str | None = None, workers: str | None = None,
                  local_directory: str | None = None) -> EmbeddedExecutor | DaskExecutor:
    """The executor of ``python -m app``: the dask cluster at ``scheduler``, else per
    ``workers`` (:func:`parse_workers`; ``local:N`` keeps its workers' scratch files under
    ``local_directory``), else one child process per core. ValueError for both at once."""
    if scheduler and workers:
        raise ValueError("workers: --workers and --scheduler exclude each other (the cluster has its own workers)")
    if scheduler:
        return DaskExecutor.connect(scheduler)
    if workers:
        kind, count = parse_workers(workers)
        return DaskExecutor.local(count, local_directory) if kind == "local" else EmbeddedExecutor(count)
    return EmbeddedExecutor()
