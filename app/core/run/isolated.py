"""Simulations in a child process: :meth:`IsolatedSimulator.run` has the signature of
:func:`app.core.sim.simulate` and runs it in a process of its own; :meth:`IsolatedSimulator.call`
does the same for any module-level ``fn(*args, progress=, cancel=)`` (e.g. a gain map).

Why: the simulator is CPU-bound Python holding the GIL (Pinocchio's Python calls do not release
it), so worker *threads* share one core and slow the server's own threads (websocket, animation).
One child process per worker uses every core, and a crash inside the child (even a segfault in
C++) costs one run, not the server.

Protocol on a duplex pipe (pickled tuples):
parent → child: ``("run", fn, args, report)``, ``("cancel",)``, ``("stop",)`` (``report``: whether
the parent wants progress; if not, ``fn`` gets ``progress=None`` and builds no partial results);
child → parent: ``("progress", fraction, delta or None)``, ``("done", value)``,
``("error", traceback text)``.
When ``fn`` reports progress with a snapshot function (as :func:`~app.core.sim.simulate` does), the
child sends, with the first report and then at most every :data:`SNAPSHOT_PERIOD` seconds, a
*delta*: the samples recorded since its last one (:class:`Delta`), so streaming a run costs
O(new samples) on both sides, not O(run so far). The parent joins the deltas
(:class:`Stream`); ``progress``'s ``snapshot()`` there returns the partial :class:`Result` so far
(``progress(fraction, None)`` for functions that report a fraction only).
The child polls for ``cancel`` between chunks of steps (every ``CHUNK`` steps, a few ms).

The two ends of a stream, :class:`Reporter` (where ``fn`` runs) and :meth:`Stream.relay` (where
the caller follows), do not depend on the pipe: :mod:`app.core.run.executors` streams the same deltas
from a dask worker through a distributed ``Queue``.
"""
from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import threading
import time
import traceback
from typing import Any, Callable

import numpy as np

from ..model.trajectory import ExpTrajectory
from ..scenario.definition import Scenario
from ..sim.result import STREAMED, Result, Snapshot
from ..sim.simulate import simulate

SNAPSHOT_PERIOD = 0.1  # s between partial results sent by the child
POLL = 0.05  # s between the parent's checks of cancel() and of the child's health
START_TIMEOUT = 60.0  # s for a new child to import its modules and say it is ready


class ChildStartError(RuntimeError):
    """The child process could not be started (or did not say it was ready in time)."""


class SimulationProcessDied(RuntimeError):
    """The child process ended in the middle of a run (killed, out of memory, crashed)."""


class Delta:
    """The rows ``start`` … of a partial result's :data:`~app.core.sim.result.STREAMED` arrays, with
    the run's reference q_d(t) (a few numbers) so that the receiving end rebuilds the errors."""

    def __init__(self, scenario: Scenario, reference: ExpTrajectory, start: int, rows: dict[str, np.ndarray],
                 elapsed: float):
        self.scenario, self.reference, self.start, self.rows, self.elapsed = scenario, reference, start, rows, elapsed

    @classmethod
    def since(cls, res: Result, start: int) -> "Delta":
        if res.reference is None:
            raise ValueError("delta: a streamed result must carry its reference")
        rows = {name: np.array(getattr(res, name)[start:]) for name in STREAMED}
        return cls(res.scenario, res.reference, start, rows, res.elapsed)

    @classmethod
    def of(cls, snapshot: Callable[[], Result], start: int) -> "Delta":
        """The rows ``start`` … of a run's ``snapshot``: only those rows are built if it can
        (a :class:`~app.core.sim.result.Snapshot`), else from the whole partial result."""
        if not isinstance(snapshot, Snapshot):
            return cls.since(snapshot(), start)
        return cls(snapshot.scenario, snapshot.reference, start, snapshot.rows(start), snapshot.elapsed)


class Stream:
    """The parent's copy of a streamed run: deltas joined in order (a gap or a repeat raises).

    Each delta costs its own rows: they go into arrays that grow by doubling, with their
    reference rows and errors computed once, so a snapshot (:meth:`result`, views of the rows so
    far) costs the same at any length of the run."""

    def __init__(self) -> None:
        self.count = 0
        self.scenario: Scenario | None = None
        self.reference: ExpTrajectory | None = None
        self.elapsed = 0.0
        self._data: dict[str, np.ndarray] = {}  # STREAMED, t, q_ref, v_ref, e, ed: room for some rows each
        self._cached: Result | None = None

    def add(self, delta: Delta) -> None:
        if delta.start != self.count:
            raise RuntimeError(f"stream: expected rows from {self.count}, got {delta.start}")
        new = len(delta.rows["q"])
        t = np.arange(self.count, self.count + new) * delta.scenario.dt
        qd, vd, _ = delta.reference(t)
        rows = dict(delta.rows, t=t, q_ref=qd, v_ref=vd, e=delta.rows["q"] - qd, ed=delta.rows["v"] - vd)
        self._grow(self.count + new, rows)
        for name, block in rows.items():
            self._data[name][self.count:self.count + new] = block
        self.count += new
        self.scenario, self.reference, self.elapsed, self._cached = delta.scenario, delta.reference, delta.elapsed, None

    def _grow(self, rows: int, like: dict[str, np.ndarray]) -> None:
        """Room for ``rows`` rows in every array (doubling: each row is copied O(1) times)."""
        held = len(self._data["q"]) if self._data else 0
        if rows <= held:
            return
        size = max(rows, 2 * held, 64)
        for name, block in like.items():
            grown = np.empty((size, *block.shape[1:]), dtype=block.dtype)
            if name in self._data:
                grown[:self.count] = self._data[name][:self.count]
            self._data[name] = grown

    def result(self) -> Result | None:
        """The partial result so far (views of the rows joined; made once per new delta)."""
        if self.scenario is None:
            return None
        if self._cached is None:
            a = {name: block[:self.count] for name, block in self._data.items()}
            self._cached = Result(self.scenario, a["t"], a["q"], a["v"], a["q_ref"], a["v_ref"], a["e"], a["ed"], a["sigma"],
                                  a["tau_cmd"], a["tau"], "running", "", self.elapsed, reference=self.reference)
        return self._cached

    def relay(self, progress: Callable | None, fraction: float, delta: Delta | None) -> None:
        """Join ``delta`` (if any) and tell ``progress`` (if any): ``progress(fraction, snapshot)``
        with ``snapshot`` giving the partial result so far, or None before the first delta."""
        if delta is not None:
            self.add(delta)
        if progress is not None:
            progress(fraction, None if self.scenario is None else self.result)


class Reporter:
    """The running end of a stream: ``fn``'s ``progress(fraction, snapshot=None)`` callback.

    Each call becomes ``send(fraction, delta or None)``: a :class:`Delta` with the first report
    that has a snapshot and then at most every :data:`SNAPSHOT_PERIOD` s (the samples since the
    last delta). With ``every`` > 0 a report without a delta is sent at most every ``every`` s
    and dropped otherwise: on a pipe a message is cheap (``every`` = 0, every fraction is sent),
    on dask each one is a round trip to the scheduler. ``clock`` (s) is the wall clock (a test gives
    its own).
    """

    def __init__(self, send: Callable[[float, Delta | None], None], every: float = 0.0,
                 clock: Callable[[], float] = time.perf_counter):
        self.send, self.every, self.clock = send, every, clock
        self._last_delta = self._last_sent = -math.inf
        self._rows = 0  # rows of the partial result already sent

    def __call__(self, fraction: float, snapshot: Callable[[], Any] | None = None) -> None:
        now = self.clock()
        part = None
        if snapshot is not None and now - self._last_delta >= SNAPSHOT_PERIOD:
            self._last_delta = now
            part = Delta.of(snapshot, self._rows)
            self._rows = part.start + len(part.rows["q"])
        elif now - self._last_sent < self.every:
            return
        self._last_sent = now
        self.send(fraction, part)


def _child(conn: Any) -> None:
    """The child's loop: say ``ready``, then run scenarios until told to stop or the parent goes away."""
    conn.send(("ready",))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if msg[0] == "stop":
            return
        if msg[0] != "run":  # a late "cancel" of a run that already ended
            continue
        stop = _serve(conn, msg[1], msg[2], msg[3])
        if stop:
            return


def _serve(conn: Any, fn: Callable, args: tuple, report: bool) -> bool:
    """Run ``fn(*args)``, reporting to the parent; True if the parent asked the child to stop."""
    flags = {"cancel": False, "stop": False}

    def cancel() -> bool:
        while conn.poll():
            kind = conn.recv()[0]
            flags["cancel"] = True
            flags["stop"] = flags["stop"] or kind == "stop"
        return flags["cancel"]

    progress = Reporter(lambda fraction, part: conn.send(("progress", fraction, part))) if report else None
    try:
        conn.send(("done", fn(*args, progress=progress, cancel=cancel)))
    except (EOFError, OSError, BrokenPipeError):
        return True
    except Exception:
        conn.send(("error", traceback.format_exc(limit=5)))
    return flags["stop"]


class IsolatedSimulator:
    """One child process that runs one simulation at a time (not shared between threads).

    The child is started on first use (≈ 0.5 s: it imports NumPy and Pinocchio) and restarted
    after it dies. :meth:`close` stops it.
    """

    def __init__(self) -> None:
        self._ctx = mp.get_context("spawn")  # fork is unsafe in a process with threads
        self._proc: Any = None
        self._conn: Any = None
        self._lock = threading.Lock()
        self._aborted = False  # abort() was called: no child is started any more

    def start(self) -> None:
        """Start the child now (else the first :meth:`run` does); :class:`ChildStartError` if it
        cannot start (e.g. the main module cannot be imported again, as with ``python -`` < file)."""
        with self._lock:
            self._ensure()

    def abort(self) -> None:
        """From any thread: the child is killed now and no other is started, so that a
        :meth:`start` or :meth:`call` in progress fails at once (ChildStartError,
        SimulationProcessDied): a stopping server does not wait for a child to import its modules
        or to notice a cancel (on a busy machine each took seconds, and held the stop)."""
        self._aborted = True
        proc = self._proc
        if proc is not None and proc.pid is not None:  # (a child not started yet: _ensure sees _aborted)
            with contextlib.suppress(OSError, ValueError, AttributeError):  # it may end or be discarded meanwhile
                proc.kill()

    def _ensure(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            return
        self._discard()
        parent, child = self._ctx.Pipe(duplex=True)
        self._proc = self._ctx.Process(target=_child, args=(child,), name="tsmc-sim", daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent
        # the child says "ready" once it has imported NumPy and Pinocchio (abort() may end the wait)
        try:
            ok = not self._aborted and parent.poll(START_TIMEOUT) and parent.recv() == ("ready",)
        except (EOFError, OSError):
            ok = False
        if not ok:
            self._proc.terminate()
            self._proc.join(1.0)
            code = self._proc.exitcode
            self._discard()
            raise ChildStartError(f"the simulation process did not start (exit code {code})")

    def _discard(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._proc is not None:
            self._proc.join(0.1)
        self._proc = self._conn = None

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def run(
        self,
        sc: Scenario,
        progress: Callable[[float, Callable[[], Result]], None] | None = None,
        cancel: Callable[[], bool] | None = None,
    ) -> Result:
        """:func:`app.core.sim.simulate` ``(sc, progress, cancel)`` in the child (see :meth:`call`)."""
        return self.call(simulate, sc, progress=progress, cancel=cancel)

    def call(self, fn: Callable, *args: Any, progress: Callable | None = None, cancel: Callable[[], bool] | None = None,
             priority: int = 0) -> Any:
        """``fn(*args, progress=…, cancel=…)`` in the child (``fn`` and ``args`` must pickle:
        a module-level function). Raises :class:`SimulationProcessDied` if the child ends
        mid-run, ``RuntimeError`` with the child's traceback if ``fn`` raised there.
        ``priority`` is part of the runner contract (:class:`app.core.run.executors.Runner`) and
        means nothing here: the child runs one call at a time, in the order it gets them."""
        with self._lock:
            self._ensure()
            self._conn.send(("run", fn, args, progress is not None))
            try:
                return self._follow(progress, cancel)
            except SimulationProcessDied:
                raise
            except BaseException:  # e.g. progress() raised: end the child's run before the next one
                self._abandon()
                raise

    def _follow(self, progress: Callable | None, cancel: Callable[[], bool] | None) -> Any:
        conn, proc = self._conn, self._proc
        stream = Stream()
        told = False
        while True:
            if not told and cancel is not None and cancel():
                conn.send(("cancel",))
                told = True
            try:
                msg = conn.recv() if conn.poll(POLL) else None
            except (EOFError, OSError):
                msg = ("died",)
            if msg is None and proc.is_alive():
                continue
            if msg is None or msg[0] == "died":
                proc.join(1.0)
                code = proc.exitcode
                self._discard()
                raise SimulationProcessDied(f"the simulation process ended mid-run (exit code {code}); it is restarted for the next run")
            if msg[0] == "progress":
                stream.relay(progress, msg[1], msg[2])
            elif msg[0] == "done":
                return msg[1]
            else:
                raise RuntimeError("simulation failed in the child process:\n" + msg[1])

    def _abandon(self) -> None:
        """Cancel the child's current run and wait for its end (or restart the child)."""
        try:
            self._conn.send(("cancel",))
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                if self._conn.poll(POLL) and self._conn.recv()[0] in ("done", "error"):
                    return
        except (EOFError, OSError):
            pass
        self._proc.terminate()
        self._discard()

    def parts(self) -> int:
        """One: a split call runs as one batch in the child."""
        return 1

    def close(self) -> None:
        """Stop the child (politely, then by force)."""
        with self._lock:
            if self._proc is None:
                return
            try:
                self._conn.send(("stop",))
            except (OSError, ValueError):
                pass
            self._proc.join(2.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(2.0)
            self._discard()
