"""The runs of one tab: newest wins, and what belongs to the result on show.

Every change of the panel becomes a *main* job on the shared scheduler; its result, once
finished, is followed by three background jobs about that same scenario: ``predict`` (the
model's predictions, :func:`app.core.studies.theory.predict`), ``check`` (the accurate integrator's
solution, :func:`app.core.sim.accurate.simulate_accurate`, compared metric by metric) and, in
compare mode, ``compare`` (case B in A's situation, its gains scaled to A's effort if asked).

Threads: viser runs the GUI callbacks in a pool, several at once, and the scheduler's workers
call back from theirs. :meth:`Runs.submit` reads the panel and hands the job to the scheduler
under one lock, so the last change read is always the last one submitted (the old code set the
tab's newest job and submitted it in two steps: two callbacks could interleave, the scheduler
then kept the older job while the tab waited for the newer, forever). A main job that a newer
change superseded still finishes (the scheduler lets it) and is shown if it is newer than what
is on show — an *interim* result, said so in the status — so a tab that keeps dragging under
load still sees finished runs; only the newest gets predictions, a check and case B. Everything
shown is set under the same lock, then ``display`` is told what changed (outside the lock: it
talks to the browser).
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Protocol

from ...core import EffortMatch, Result, Scenario, agreement, matched, predict, same_conditions, simulate, simulate_accurate
from .scheduler import Job, Scheduler
from ..views.table import status_line

STREAM_PERIOD = 0.25  # s between streamed plot updates while a run is going
ABOUT = {"check": "accuracy check", "predict": "prediction", "check_b": "accuracy check of B"}  # the jobs about the results on show


class Display(Protocol):
    def on_status(self, text: str) -> None: ...
    def on_stream(self, part: Result) -> None: ...
    def on_progress(self, fraction: float) -> None: ...
    def on_result(self) -> None: ...
    def on_extra(self) -> None: ...
    def on_error(self, title: str, text: str) -> None: ...


def matched_run(b: Scenario, a: Scenario, kind: str, progress: Any = None, cancel: Any = None) -> tuple[Result, EffortMatch]:
    """Case B with its gains scaled to A's ``kind`` effort (:func:`app.core.matched`), then run (a
    remote job): B's result and the match (its target and the effort reached)."""
    match = matched(b, a, kind)
    return simulate(match.scenario, progress=progress, cancel=cancel), match


def predictions(sc: Scenario, progress: Any = None, cancel: Any = None) -> list[dict]:
    """:func:`app.core.studies.theory.predict` with the job signature of the scheduler (a remote job)."""
    return predict(sc)


class Runs:
    """Run state of one tab; ``display`` is told when it changes."""

    def __init__(self, scheduler: Scheduler, key: Any, display: Display):
        self.scheduler, self.key, self.display = scheduler, key, display
        self.lock = threading.RLock()
        self._said = threading.Lock()  # the run's status lines, in order; a leaf: nothing else is taken under it
        self.wanted: Scenario | None = None  # the newest scenario submitted
        self.job: Job | None = None
        self.result: Result | None = None  # the finished run on show
        self.interim = False  # the run on show is of an earlier change than the newest
        self._seq = 0  # submissions so far; each job carries its number
        self._shown_seq = -1
        self.accurate: Result | None = None  # its accurate solution (check)
        self.flags: list[dict] | None = None  # per joint and metric: does the fixed step agree?
        self.predicted: list[dict] | None = None
        self.b_side: Scenario | None = None  # compare mode: B's controller side
        self.b_effort: str | None = None  # "peak" / "rms": B scaled to A's effort
        self.match_b: EffortMatch | None = None  # how B's effort was matched (with result_b)
        self.result_b: Result | None = None
        self.accurate_b: Result | None = None  # case B's accurate solution (check_b), and its agreement
        self.flags_b: list[dict] | None = None
        self._jobs: dict[str, Job | None] = {"check": None, "predict": None, "compare": None, "check_b": None}
        self.failed: dict[str, str] = {}  # per kind of ABOUT: why that job about the result on show failed
        self._last_stream = 0.0
        self._queued_at: int | None = None
        self.streamed = 0
        self.closed = False
        self.version = 0  # bumped (under the lock) whenever what is shown changes

    # ---- submitting -------------------------------------------------------------------------
    def submit(self, read: Callable[[], Scenario]) -> Scenario:
        """Read the scenario (``read`` may raise ``ValueError``) and submit it, atomically."""
        with self.lock:
            sc = read()
            job = Job(self.key, "main", sc, self._done, self._progress, self._error, self._queued,
                      on_started=self._started, remote=(simulate, (sc,)))
            self._seq += 1
            job.seq = self._seq  # type: ignore[attr-defined]
            self.job, self.wanted = job, sc
            self._queued_at = None
            self._jobs = {"check": None, "predict": None, "compare": None, "check_b": None}
            # said before the scheduler may say "queued (k ahead)", so that a queued run never reads "running…"
            with self._said:
                self.display.on_status("running…")
            self.scheduler.submit(job)
            if self.b_side is not None:
                self.scheduler.cancel(self.key, "compare")
        return sc

    def set_compare(self, b_side: Scenario | None, effort_kind: str | None = None) -> None:
        """Compare the shown scenario (A) with ``b_side``'s controller side (None: stop)."""
        with self.lock:
            self.b_side, self.b_effort, self.result_b, self.match_b = b_side, effort_kind, None, None
            self.accurate_b = self.flags_b = None
            self.version += 1
            if b_side is None:
                self.scheduler.cancel(self.key, "compare")
                self._jobs["compare"] = None
            elif self.result is not None and self.result.scenario == self.wanted:
                self._submit_b(self.result)
        self.display.on_extra()

    def _submit_b(self, a: Result) -> None:
        """Case B in A's situation (under the lock)."""
        assert self.b_side is not None
        try:
            b = same_conditions(self.b_side, a.scenario)
        except ValueError as exc:
            self.b_side = None
            self.display.on_error("Compare stopped", str(exc))
            return
        if self.b_effort and a.status == "ok":
            remote: tuple = (matched_run, (b, a.scenario, self.b_effort))
        else:
            remote = (simulate, (b,))
        job = Job(self.key, "compare", b, self._done_b, on_error=self._error, remote=remote)
        self._jobs["compare"] = job
        self.scheduler.submit(job)

    # ---- scheduler callbacks (worker threads) ------------------------------------------------
    def _queued(self, job: Job, ahead: int) -> None:
        # under _said, as _started: a position told while the job was being taken cannot come
        # after its "running…" (job.started is set by the scheduler before _started runs). Not
        # under self.lock: another tab's submit calls this while it holds its own tab's lock
        with self._said:
            if job is self.job and not job.started and ahead != self._queued_at:
                self._queued_at = ahead
                self.display.on_status(f"queued ({ahead} ahead)" if ahead else "queued (next)")

    def _started(self, job: Job) -> None:
        with self._said:
            if job is self.job and self._queued_at is not None:  # it was said to wait
                self._queued_at = None
                self.display.on_status("running…")

    def _progress(self, job: Job, fraction: float, snapshot: Callable[[], Result] | None) -> None:
        if job is not self.job:
            return
        self.display.on_progress(fraction)
        now = time.perf_counter()
        if snapshot is not None and (now - self._last_stream >= STREAM_PERIOD or self._last_stream == 0.0):
            self._last_stream = now
            part = snapshot()
            if job is self.job:
                self.display.on_stream(part)
                self.streamed += 1

    def _done(self, job: Job, res: Result) -> None:
        with self.lock:
            seq = getattr(job, "seq", 0)
            if self.closed or seq <= self._shown_seq or res.status == "cancelled":
                return
            newest = job is self.job
            self._last_stream = 0.0 if newest else self._last_stream
            self.accurate = self.flags = self.predicted = None
            self.failed = {}
            self.result, self._shown_seq, self.interim = res, seq, not newest
            self.version += 1
            if not newest:  # an interim result: shown, nothing more is computed for it
                self.result_b = self.match_b = self.accurate_b = self.flags_b = None
            elif res.status == "ok":
                for kind, fn in (("predict", predictions), ("check", simulate_accurate)):
                    self._jobs[kind] = Job(self.key, kind, res.scenario, self._background, on_error=self._error,
                                           remote=(fn, (res.scenario,)))
                    self.scheduler.submit(self._jobs[kind])  # type: ignore[arg-type]
            if newest and self.b_side is not None:
                self.result_b = self.match_b = self.accurate_b = self.flags_b = None
                self._submit_b(res)
        self.display.on_result()
        if newest and res.status != "ok":
            self.display.on_error(f"Run {res.status}", res.message)

    def _background(self, job: Job, value: Any) -> None:
        with self.lock:
            res = self.result_b if job.kind == "check_b" else self.result
            if self.closed or res is None or job is not self._jobs.get(job.kind):
                return
            if job.kind == "check_b":  # case B's own check: its ≈ values in compare mode
                self.accurate_b = value
                self.flags_b = ([{k: False for k in m} for m in res.metrics] if value.status != "ok"
                                else agreement(res.metrics, value.metrics, res.scenario.dt))
            elif job.kind == "predict":
                self.predicted = value
            else:
                self.accurate = value
                if value.status != "ok":
                    self.flags = [{k: False for k in m} for m in res.metrics]
                else:
                    self.flags = agreement(res.metrics, value.metrics, res.scenario.dt)
            self.version += 1
        self.display.on_extra()

    def _done_b(self, job: Job, res: Result | tuple[Result, EffortMatch]) -> None:
        res, match = res if isinstance(res, tuple) else (res, None)
        with self.lock:
            if job is not self._jobs.get("compare") or self.closed:
                return
            self.result_b, self.match_b = res, match
            self.accurate_b = self.flags_b = None
            if res.status == "ok":  # its own accuracy check, at the lowest priority
                self._jobs["check_b"] = Job(self.key, "check_b", res.scenario, self._background, on_error=self._error,
                                            remote=(simulate_accurate, (res.scenario,)))
                self.scheduler.submit(self._jobs["check_b"])  # type: ignore[arg-type]
            self.version += 1
        self.display.on_extra()

    def _error(self, job: Job, text: str) -> None:
        lines = text.strip().splitlines()
        why = lines[-1] if lines else "unknown error"
        if job.kind in ABOUT:
            self._about_failed(job, why)
            return
        if job is not self.job and job is not self._jobs.get(job.kind):
            return
        self.display.on_status("error inside the simulation; see the notification")
        self.display.on_error("Simulation error", why)

    def _about_failed(self, job: Job, why: str) -> None:
        """A check or prediction of the result on show failed (its child died, say): the run itself
        is fine, so its status stays, followed by what failed; the check is no longer running."""
        with self.lock:
            res = self.result
            if self.closed or res is None or job is not self._jobs.get(job.kind):
                return
            self._jobs[job.kind] = None  # ends "checking"
            self.failed[job.kind] = why
            self.version += 1
        what = ABOUT[job.kind]
        self.display.on_extra()
        self.display.on_status(f"{status_line(res)} · {what} failed: {why}")
        self.display.on_error(f"{what.capitalize()} failed", why)

    # ---- state for tests and the session ------------------------------------------------------
    def checking(self) -> bool:
        return self.flags is None and self._jobs.get("check") is not None

    def idle(self) -> bool:
        res = self.result
        return not self.scheduler.busy(self.key) and res is not None and res.scenario == self.wanted

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the newest submitted run has finished (tests and benchmarks)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.idle():
                return True
            time.sleep(0.01)
        return False

    def wait_for(self, what: Callable[[], bool], timeout: float = 60.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.idle() and what():
                return True
            time.sleep(0.01)
        return False

    def close(self) -> None:
        with self.lock:
            self.closed = True
        self.scheduler.cancel(self.key)

