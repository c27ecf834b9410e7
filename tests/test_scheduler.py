"""The shared scheduler: capacity, fairness, queue positions, faults, cancellation."""
import dataclasses
import multiprocessing
import os
import signal
import threading
import time

import pytest
from deadlines import DEADLINE, wait

import app.ui.jobs.scheduler as scheduler_mod
from app.core import paper_scenario
from app.core.run.isolated import IsolatedSimulator
from app.ui.jobs.scheduler import Job, Scheduler

SHORT = dataclasses.replace(paper_scenario("planar_rr"), duration=0.5)


class Client:
    """A fake session: remembers what it asked for last and what it got."""

    def __init__(self, sched, name):
        self.sched, self.name = sched, name
        self.done, self.errors, self.queued = [], [], []
        self.last = None
        self.event = threading.Event()

    def ask(self, sc):
        self.last = sc
        self.event.clear()
        self.sched.submit(Job(self, "main", sc, self.on_done, on_error=self.on_error, on_queued=self.on_queued))

    def on_done(self, job, res):
        self.done.append(res)
        if res.scenario == self.last:
            self.event.set()

    def on_error(self, job, text):
        self.errors.append(text)
        self.event.set()

    def on_queued(self, job, ahead):
        self.queued.append(ahead)


@pytest.fixture()
def sched():
    s = Scheduler(workers=2)
    assert s.wait_ready(DEADLINE)
    yield s
    s.close()


def wait_running(sched, n=1):
    """Until ``n`` jobs run (a worker picks a job within milliseconds once its child is ready)."""
    assert wait(lambda: sched.running() >= n)


def test_twenty_sessions_share_two_workers_fairly(sched):
    clients = [Client(sched, i) for i in range(20)]
    for round_ in range(5):
        for c in clients:
            c.ask(dataclasses.replace(SHORT, seed=100 * c.name + round_))
    for c in clients:
        assert c.event.wait(DEADLINE), f"session {c.name} starved"
        assert c.done[-1].scenario == c.last  # its final parameters
    assert sched.peak_running <= 2
    assert sched.failed == 0
    assert any(ahead > 0 for c in clients for ahead in c.queued)  # they were told their place


def test_queue_positions():
    sched = Scheduler(workers=1)
    try:
        long = dataclasses.replace(SHORT, duration=300.0)  # running for seconds (compiled), cancelled
        a, b, c = (Client(sched, n) for n in "abc")
        a.ask(long)
        wait_running(sched)  # a is running
        b.ask(SHORT)
        c.ask(SHORT)
        assert sched.position(b) == 0 and sched.position(c) == 1
        assert c.queued[-1] == 1
        b.ask(dataclasses.replace(SHORT, seed=3))  # newest wins, and b keeps its turn
        assert sched.position(b) == 0 and sched.position(c) == 1
        sched.cancel(a)
        assert c.event.wait(DEADLINE) and b.event.wait(DEADLINE)
        assert len(b.done) == 1 and b.done[0].scenario.seed == 3
    finally:
        sched.close()


def test_a_newer_main_request_lets_the_running_one_finish_and_waits_its_turn():
    """A running main job is not cancelled by a newer request of its session (its result is the
    newest finished one while the newer waits), and the newer never runs beside it."""
    sched = Scheduler(workers=2)
    try:
        assert sched.wait_ready(DEADLINE)
        a = Client(sched, "a")
        a.ask(dataclasses.replace(SHORT, duration=400.0))  # ≈ 3 s of work compiled, ≈ 15 s in Python
        wait_running(sched)
        a.ask(dataclasses.replace(SHORT, seed=5))
        time.sleep(0.2)
        assert sched.running() == 1  # the second worker is free, but a already has a run
        assert a.event.wait(DEADLINE)
        assert [r.scenario.seed for r in a.done] == [0, 5] and a.done[0].status == "ok"
    finally:
        sched.close()


def test_cancel_mid_run_frees_the_worker(sched):
    a = Client(sched, "a")
    a.ask(dataclasses.replace(SHORT, duration=300.0))
    wait_running(sched)
    assert sched.busy(a)
    sched.cancel(a)
    assert not sched.busy(a)  # nothing of a's will be delivered any more
    assert wait(lambda: sched.running() == 0)
    assert sched.cancelled == 1 and not a.done  # the worker is free


def test_a_simulation_that_raises_does_not_hurt_others(monkeypatch):
    sched = Scheduler(workers=2, isolate=False)  # in-thread, so that the patched simulate is used
    real = scheduler_mod.simulate

    def flaky(sc, **kw):
        if sc.seed == 666:
            raise RuntimeError("boom inside the simulation")
        return real(sc, **kw)

    monkeypatch.setattr(scheduler_mod, "simulate", flaky)
    bad, good = Client(sched, "bad"), Client(sched, "good")
    bad.ask(dataclasses.replace(SHORT, seed=666))
    good.ask(SHORT)
    assert bad.event.wait(DEADLINE) and good.event.wait(DEADLINE)
    assert "boom inside the simulation" in bad.errors[0] and good.done
    bad.ask(SHORT)  # the affected session can start a new run
    assert bad.event.wait(DEADLINE) and bad.done[-1].scenario == SHORT
    assert all(t.is_alive() for t in sched._threads)
    sched.close()


def test_runs_go_to_child_processes_and_a_killed_one_costs_one_run(sched):
    """Isolation: a simulation's process dies mid-run (SIGKILL); its session gets an error, the
    other session its result, and the next run works (the child was restarted)."""
    long = dataclasses.replace(paper_scenario("puma560"), duration=300.0)  # seconds of work even compiled
    victim, other = Client(sched, "victim"), Client(sched, "other")
    started = threading.Event()
    sched.submit(Job(victim, "main", long, victim.on_done, on_progress=lambda *a: started.set(), on_error=victim.on_error))
    assert started.wait(DEADLINE)
    children = {c.pid for c in multiprocessing.active_children() if c.name == "tsmc-sim"}
    assert len(children) == 2 and os.getpid() not in children  # one per worker, not this process
    killed = _busy_child(children)
    os.kill(killed, signal.SIGKILL)
    other.ask(SHORT)
    assert victim.event.wait(DEADLINE) and other.event.wait(DEADLINE)
    assert "simulation process ended mid-run (exit code -9)" in victim.errors[0] and other.done
    victim.ask(SHORT)
    assert victim.event.wait(DEADLINE) and victim.done[-1].scenario == SHORT and victim.done[-1].status == "ok"
    assert killed not in {c.pid for c in multiprocessing.active_children()}


def test_a_worker_whose_child_cannot_start_warns_and_simulates_in_thread(monkeypatch):
    def cannot(self):
        raise scheduler_mod.ChildStartError("the simulation process did not start (exit code 1)")

    monkeypatch.setattr(IsolatedSimulator, "start", cannot)
    with pytest.warns(RuntimeWarning, match="simulates in-thread"):
        sched = Scheduler(workers=1)
        c = Client(sched, "c")
        c.ask(SHORT)
        assert c.event.wait(DEADLINE)
    assert sched.degraded and c.done[-1].status == "ok" and not c.errors
    sched.close()


def whose_process(tag, progress=None, cancel=None):
    """A remote job's function: reports progress, returns where it ran."""
    progress(0.5)
    return tag, os.getpid()


def test_remote_jobs_run_in_a_child_with_their_arguments(sched):
    got, fractions = [], []
    done = threading.Event()
    job = Job("gm", "sweep", SHORT, lambda j, r: (got.append(r), done.set()), on_progress=lambda j, f, s: fractions.append(f), remote=(whose_process, ("grid",)))
    sched.submit(job)
    assert done.wait(DEADLINE)
    tag, pid = got[0]
    assert tag == "grid" and pid != os.getpid() and pid in {c.pid for c in multiprocessing.active_children()}
    assert fractions == [0.5]


def _busy_child(pids):
    """The child whose CPU time grows (the one running the long simulation)."""
    def cpu(pid):
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])
    before = {p: cpu(p) for p in pids}
    time.sleep(0.5)
    return max(pids, key=lambda p: cpu(p) - before[p])


def test_a_callback_that_raises_is_reported_and_the_worker_survives(sched):
    errors = []

    def broken(job, res):
        raise ConnectionError("client went away")

    sched.submit(Job("gone", "main", SHORT, broken, on_error=lambda j, t: errors.append(t)))
    ok = Client(sched, "ok")
    ok.ask(SHORT)
    assert ok.event.wait(DEADLINE)
    assert wait(lambda: bool(errors))
    assert "client went away" in errors[0]
    assert all(t.is_alive() for t in sched._threads)


def test_main_jobs_go_before_checks_and_replace_them():
    sched = Scheduler(workers=1)
    try:
        a, b = Client(sched, "a"), Client(sched, "b")
        gate = threading.Event()  # the worker is busy until the three jobs below are queued
        sched.submit(Job("busy", "main", SHORT, lambda j, r: None, run=lambda progress, cancel: gate.wait(DEADLINE)))
        wait_running(sched)
        order = []
        sched.submit(Job(b, "check", SHORT, lambda j, r: order.append("check")))
        sched.submit(Job(a, "main", SHORT, lambda j, r: order.append("main")))
        sched.submit(Job(b, "check", SHORT, lambda j, r: order.append("check2")))  # replaces the first
        gate.set()
        assert wait(lambda: len(order) >= 2)
        assert order == ["main", "check2"]
    finally:
        sched.close()


class Recording:
    """An executor whose runners record what the scheduler asks of them (in-thread)."""

    elastic = False

    def __init__(self, threads):
        self.calls, self._threads = [], threads

    def threads(self):
        return self._threads

    def runner(self):
        executor = self

        class Runner:
            def start(self):
                pass

            def call(self, fn, *args, progress=None, cancel=None, priority=0):
                executor.calls.append((fn.__name__, priority, progress is not None))
                return fn(*args, progress=progress, cancel=cancel)

            def abort(self):
                pass

            def close(self):
                pass

        return Runner()

    def study_client(self):
        return None

    def close(self):
        pass


def test_every_job_goes_through_the_executors_runner_with_its_kinds_priority():
    executor = Recording(threads=1)
    sched = Scheduler(executor=executor)
    try:
        assert sched.workers == 1  # as many threads as the executor runs at once
        done = []
        sched.submit(Job("c", "check", SHORT, lambda j, r: done.append(j)))
        sched.submit(Job("a", "main", SHORT, lambda j, r: done.append(j), on_progress=lambda *a: None))
        sched.submit(Job("b", "sweep", SHORT, lambda j, r: done.append(j), on_progress=lambda *a: None,
                         remote=(whose_process, ("grid",))))
        assert wait(lambda: len(done) >= 3)
        kinds = set(executor.calls)
        assert ("simulate", scheduler_mod.PRIORITY["main"], True) in kinds  # a tab's run streams
        assert ("simulate", scheduler_mod.PRIORITY["check"], False) in kinds  # a check does not
        assert ("whose_process", scheduler_mod.PRIORITY["sweep"], True) in kinds
        assert scheduler_mod.PRIORITY["main"] > scheduler_mod.PRIORITY["check"] > scheduler_mod.PRIORITY["sweep"]
        assert {k: n for k, n in sched.by_kind.items()} == {(kind, event): 1 for kind in ("main", "check", "sweep")
                                                           for event in ("started", "finished")}
    finally:
        sched.close()


def live_workers(sched):
    return sorted(t.name for t in threading.enumerate() if t.name.startswith("sim-") and t in sched._threads)


def test_resize_adds_workers_at_once_and_retires_surplus_ones_after_their_job():
    sched = Scheduler(workers=2, isolate=False)
    try:
        assert live_workers(sched) == ["sim-0", "sim-1"]
        sched.resize(3)
        assert sched.wait_ready(DEADLINE) and live_workers(sched) == ["sim-0", "sim-1", "sim-2"]
        gate, ended = threading.Event(), []
        for i in range(3):  # jobs that run until the gate opens (a short run may end before the third starts)
            sched.submit(Job(i, "main", SHORT, lambda j, r: ended.append(j.key), run=lambda progress, cancel: gate.wait(DEADLINE)))
        wait_running(sched, 3)  # three at once now
        sched.resize(1)
        gate.set()
        assert wait(lambda: sorted(ended) == [0, 1, 2])  # the running jobs finish
        assert wait(lambda: len(live_workers(sched)) <= 1)
        assert live_workers(sched) == ["sim-0"] and sched.peak_running == 3
        clients = [Client(sched, 0)]
        clients[0].ask(SHORT)
        assert clients[0].event.wait(DEADLINE)
        sched.resize(2)  # a retired slot is filled again
        assert sched.wait_ready(DEADLINE) and live_workers(sched) == ["sim-0", "sim-1"]
    finally:
        sched.close()


class Recorder:
    """A fake tab display for app.ui.jobs.runs.Runs: every status and progress call, in order."""

    def __init__(self, cost=0.0):
        self.events, self.lock, self.done, self.cost = [], threading.Lock(), threading.Event(), cost

    def on_status(self, text):
        time.sleep(self.cost)  # what a tab's status line costs (a message to the page)
        with self.lock:
            self.events.append(("status", text))

    def on_progress(self, fraction):
        with self.lock:
            self.events.append(("progress", fraction))

    def on_stream(self, part):
        with self.lock:
            self.events.append(("stream", part.t_end))

    def on_result(self):
        self.done.set()

    def on_extra(self):
        pass

    def on_error(self, title, text):
        with self.lock:
            self.events.append(("error", text))


def test_a_queued_run_says_it_runs_as_soon_as_a_worker_takes_it():
    """Issue 10: a started run said "queued (next)" until its first progress (or its end)."""
    from app.ui.jobs.runs import Runs

    sched = Scheduler(workers=1)
    release = threading.Event()
    try:
        assert sched.wait_ready(DEADLINE)
        blocker = Job("other tab", "main", SHORT, lambda job, res: None, run=lambda progress, cancel: release.wait(DEADLINE))
        sched.submit(blocker)
        wait_running(sched)
        display = Recorder()
        Runs(sched, "tab", display).submit(lambda: SHORT)
        time.sleep(0.5)  # the worker is busy: the run waits, and says so last
        with display.lock:
            assert display.events[-1] == ("status", "queued (next)"), display.events
        release.set()
        assert display.done.wait(DEADLINE)
        with display.lock:
            events = list(display.events)
        last_queued = max(i for i, e in enumerate(events) if e[1] == "queued (next)")
        assert events[last_queued + 1] == ("status", "running…"), events
    finally:
        release.set()
        sched.close()


def test_tabs_submitting_at_once_never_deadlock_and_each_gets_its_last_change():
    """Real parallel threads, one per tab, on one worker (so that every submit tells the other
    tabs their queue positions): each submit thread ends, and each tab gets its last change."""
    from app.ui.jobs.runs import Runs

    sched = Scheduler(workers=1)
    try:
        assert sched.wait_ready(DEADLINE)
        tabs = [(Runs(sched, f"tab {i}", Recorder(cost=0.001)), i) for i in range(6)]

        def drag(runs, i):
            for k in range(200):
                sc = dataclasses.replace(SHORT, duration=0.05, k1=(2.0 + 0.01 * k + i, 5.0))
                runs.submit(lambda sc=sc: sc)
                time.sleep(0.002)

        threads = [threading.Thread(target=drag, args=tab, daemon=True) for tab in tabs]
        for t in threads:
            t.start()
        deadline = time.monotonic() + DEADLINE
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()))
        assert not any(t.is_alive() for t in threads), "a tab's submit never returned (deadlock)"
        for runs, _ in tabs:
            assert runs.wait_for(lambda runs=runs: runs.result is not None and runs.result.scenario == runs.wanted, DEADLINE)
    finally:
        sched.close()


def test_a_tab_that_stopped_changing_runs_before_tabs_still_dragging():
    """Final results first (issue 37): with the one worker busy, tab A keeps replacing its pending
    run (a drag) and B's last change waits unreplaced: B's runs next, though A is ahead in the queue."""
    s = Scheduler(workers=1, isolate=False)
    try:
        assert s.wait_ready(DEADLINE)
        release, started = threading.Event(), []

        def job(key, run=lambda progress, cancel: None):
            return Job(key, "main", SHORT, lambda j, r: None, run=run, on_started=lambda j: started.append(j.key))

        s.submit(job("blocker", lambda progress, cancel: release.wait(DEADLINE)))
        wait_running(s)
        s.submit(job("A"))
        s.submit(job("B"))
        end = time.monotonic() + 2 * scheduler_mod.SETTLED
        while time.monotonic() < end:  # A drags: a new change every 50 ms
            s.submit(job("A"))
            time.sleep(0.05)
        release.set()
        assert wait(lambda: len(started) == 3)
        assert started == ["blocker", "B", "A"]
    finally:
        s.close()


def test_long_jobs_are_capped_per_address_and_fair_across_them():
    """Issue 35: one long job runs at a time server-wide, with no cap per tab or client: five tabs
    of one person clicking "Run tuning" made a sixth person's gain map wait 4 × 5 min. Now one
    address has at most MAX_LONG_PER_OWNER long jobs queued or running (the next is told "queue
    full" and how many are ahead), the server queue is bounded, and waiting long jobs start
    round-robin across addresses, the one served longest ago first: a newcomer waits for the
    running job, not for another person's queue."""
    sched = Scheduler(workers=2, isolate=False)
    release = threading.Event()
    started, queued = [], {}

    def job(key, owner):
        def run(progress, cancel):
            started.append(key)
            wait(lambda: release.is_set() or cancel(), DEADLINE)
        return Job(key, "sweep", SHORT, lambda j, r: None, on_queued=lambda j, ahead: queued.__setitem__(key, ahead),
                   run=run, owner=owner)

    try:
        assert sched.submit(job("a0", "10.0.0.1")) is None
        assert wait(lambda: started == ["a0"])
        assert sched.submit(job("a1", "10.0.0.1")) is None  # a second tab of the same person: queued
        refusal = sched.submit(job("a2", "10.0.0.1"))  # a third: refused, and told where it stands
        assert refusal is not None and refusal.startswith("queue full: 2 long jobs ahead, 2 of them from your address")
        assert sched.long_refusal("a2", "10.0.0.1") == refusal and sched.long_refusal("a0", "10.0.0.1") is None
        for i in range(2, 6):  # four more people: six tabs with a long job
            assert sched.submit(job(f"p{i}", f"10.0.1.{i}")) is None
        assert queued["p5"] == 4 and queued["a1"] == 5  # the sixth is told its place; a1 waits last (a0 runs)
        assert sched.submit(job("b0", "10.0.0.2")) is None  # a seventh person's gain map
        assert queued["b0"] == 5 and queued["a1"] == 6
        release.set()
        assert wait(lambda: len(started) == 7)
        assert started == ["a0", "p2", "p3", "p4", "p5", "b0", "a1"]
        assert wait(lambda: sched.running() == 0)
        release.clear()  # the server's queue is bounded
        assert sched.submit(job("q0", "10.0.2.0")) is None and wait(lambda: started[-1] == "q0")
        for i in range(1, scheduler_mod.MAX_LONG_WAITING + 1):
            assert sched.submit(job(f"q{i}", f"10.0.2.{i}")) is None
        last = sched.submit(job("q9", "10.0.2.9"))
        assert last == "queue full: 9 long jobs ahead (at most 8 wait on this server): try again when one ends"
    finally:
        release.set()
        sched.close()


def logged_step(log, tag, k, progress=None, cancel=None):
    """A long job's call (in-thread): records who ran, then takes a little time."""
    log.append(tag)
    time.sleep(0.03)
    return 10 * k + len(tag)


def test_long_jobs_take_turns_so_a_newcomer_waits_one_slice_not_the_queue():
    """Issue 35: one long job at a time, each to its end, made a seventh person's gain map wait for
    every long job queued before it (five tunings: 5 × 5 min). Now long jobs take turns
    (app.ui.jobs.turns): with a slice of 0 s a job yields at every call while another waits, the
    newcomer goes next (its owner was never served) and the others resume where they paused, to
    the values they would have had alone. Fails on the old scheduler: the newcomer's first call
    came after all of the others' 5 × 12 calls."""
    sched = Scheduler(workers=2, isolate=False, slice_s=0.0)
    log, results, queued = [], {}, {}

    def job(tag, calls):
        def drive(runner, progress, cancel, priority):
            return [runner.call(logged_step, log, tag, k, priority=priority) for k in range(calls)]
        return Job(tag, "sweep", SHORT, lambda j, r: results.__setitem__(tag, r), drive=drive, owner=f"10.0.0.{len(tag)}{tag}",
                   on_queued=lambda j, ahead: queued.setdefault(tag, []).append((j.started, ahead)))

    try:
        for tag in ("p1", "p2", "p3", "p4", "p5"):
            assert sched.submit(job(tag, 12)) is None
        assert wait(lambda: {"p1", "p2", "p3", "p4", "p5"} <= set(log))  # every one has had a turn
        assert len(log) < 5 * 12 and sched.running() <= 2
        assert any(started for tag in ("p1", "p2") for started, _ in queued.get(tag, []))  # paused ones are told too
        before = len(log)
        assert sched.submit(job("gm", 3)) is None  # the seventh person's gain map
        assert queued["gm"][0] == (False, 1)  # told: one long job (the turn in progress) ahead
        assert wait(lambda: "gm" in log)
        others = [t for t in log[before:log.index("gm")]]
        assert len(others) <= 1, f"the newcomer waited for {len(others)} calls of others: {others}"
        assert wait(lambda: len(results) == 6)
        for tag, calls in [(f"p{i}", 12) for i in range(1, 6)] + [("gm", 3)]:
            assert results[tag] == [10 * k + len(tag) for k in range(calls)]  # what it gives alone
        assert sched.by_kind["sweep", "started"] == 6 and sched.by_kind["sweep", "finished"] == 6
        turns = [b for a, b in zip(log, log[1:]) if a != b]
        assert len(turns) > 20  # they took turns (alone, each would have run its calls in one go)
    finally:
        sched.close()


def test_a_long_job_cancelled_between_its_turns_stops_and_the_others_go_on():
    sched = Scheduler(workers=2, isolate=False, slice_s=0.0)
    log, results = [], {}

    def job(tag):
        def drive(runner, progress, cancel, priority):
            return [runner.call(logged_step, log, tag, k) for k in range(15)]
        return Job(tag, "sweep", SHORT, lambda j, r: results.__setitem__(tag, r), drive=drive, owner=tag)

    try:
        for tag in ("a", "b"):
            sched.submit(job(tag))
        assert wait(lambda: log.count("a") >= 2 and log.count("b") >= 2)
        sched.cancel("a", "sweep")
        assert wait(lambda: "b" in results)
        assert "a" not in results and log.count("a") < 15
        assert wait(lambda: sched.by_kind["sweep", "cancelled"] == 1)
        assert wait(lambda: not sched.busy("a", "sweep") and not sched.busy("b", "sweep"))  # (b's worker lets go after on_done)
        assert wait(lambda: not any(t.is_alive() for t in sched._drivers))  # no driver thread left behind
    finally:
        sched.close()


def test_a_study_yields_its_turn_at_its_progress_reports():
    """A ``run`` long job (a study, which drives dask itself) has its yield points at its progress
    reports: two of them interleave; alone (the old scheduler) the second started after the first."""
    sched = Scheduler(workers=2, isolate=False, slice_s=0.0)
    log, done = [], []

    def job(tag):
        def run(progress, cancel):
            for k in range(8):
                log.append(tag)
                time.sleep(0.02)
                progress((k + 1) / 8)
            return tag
        return Job(tag, "sweep", SHORT, lambda j, r: done.append(r), run=run, owner=tag)

    try:
        sched.submit(job("a"))
        sched.submit(job("b"))
        assert wait(lambda: len(done) == 2)
        assert sorted(done) == ["a", "b"] and log.count("a") == log.count("b") == 8
        assert sum(1 for x, y in zip(log, log[1:]) if x != y) >= 6  # turns, not one after the other
    finally:
        sched.close()


@pytest.mark.parametrize("how", ["replaced", "cancelled"])
def test_a_paused_long_job_cancelled_as_a_worker_takes_it_leaves_no_worker_behind(how):
    """Found in review: a paused job that a worker has taken off the queue but not yet granted its
    turn (the worker runs ``on_started`` in between: in the app, a message to the page) and that
    is cancelled there, or replaced by a new long job of its tab. Its driver saw it stale and
    ended, then the grant waited for ever for a turn nobody would give back: the long-job place
    stayed taken, no long job ran again, close() left the worker behind. And a cancel there made
    one more call of the cancelled job. Now the grant of an ended job is no turn, and a turn
    granted to a stale job ends at once."""
    sched = Scheduler(workers=2, isolate=False, slice_s=0.0)
    log, done, turns, window = [], [], [0], threading.Event()

    def step(tag, k, progress=None, cancel=None):
        log.append((tag, cancel()))
        time.sleep(0.02)
        return k

    def job(tag, calls, on_started=None):
        def drive(runner, progress, cancel, priority):
            return [runner.call(step, tag, k, cancel=cancel) for k in range(calls)]
        return Job(tag, "sweep", SHORT, lambda j, r: done.append(tag), drive=drive, owner=tag, on_started=on_started)

    def slow_started(j):  # slow on its second turn: the window between the queue and the grant
        turns[0] += 1
        if turns[0] == 2:
            window.set()
            time.sleep(0.3)

    try:
        sched.submit(job("a", 20, slow_started))
        sched.submit(job("b", 20))
        assert window.wait(DEADLINE)
        if how == "replaced":
            sched.cancel("a", "sweep")  # as LongJobs._start does before it submits the tab's new job
            sched.submit(job("a", 3))
        else:
            sched.cancel("a", "sweep")
        assert wait(lambda: "b" in done and (how == "cancelled" or done.count("a") == 1)), (done, dict(sched.by_kind))
        assert wait(lambda: sched.running() == 0)
        assert not any(t == "a" and cancelled for t, cancelled in log)  # no call of a cancelled job
        assert sched.by_kind["sweep", "cancelled"] == 1
    finally:
        t0 = time.monotonic()
        sched.close()
        closing = time.monotonic() - t0
    assert closing < scheduler_mod.CLOSE_WAIT and not any(t.is_alive() for t in sched._threads + sched._drivers)
