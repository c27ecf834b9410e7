"""Simulations in a child process (app.core.run.isolated) equal in-process ones; cancel; start failure."""
import dataclasses
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from deadlines import DEADLINE

from app.core import paper_scenario, simulate
from app.core.model.trajectory import ExpTrajectory
from app.core.run.isolated import SNAPSHOT_PERIOD, IsolatedSimulator, Reporter, Stream

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def child():
    r = IsolatedSimulator()
    r.start()
    yield r
    r.close()


def test_a_child_run_equals_the_same_run_in_process(child):
    sc = dataclasses.replace(paper_scenario("puma560"), duration=2.0, control=200.0)
    fractions, snapshots = [], []
    res = child.run(sc, progress=lambda f, snap: (fractions.append(f), snapshots.append(snap().t_end)))
    here = simulate(sc)
    for name in ("q", "v", "sigma", "tau_cmd", "tau"):
        assert np.array_equal(getattr(res, name), getattr(here, name)), name
    assert res.metrics == here.metrics and res.status == "ok" and child.pid is not None
    assert fractions == sorted(fractions) and 0 < fractions[0] < fractions[-1] < 1
    assert 0 < snapshots[0] < sc.duration  # a partial result came with the first report


def test_cancel_reaches_the_child(child):
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=500.0)  # the budget's longest: seconds even compiled
    polls = []
    res = child.run(sc, cancel=lambda: polls.append(1) or len(polls) > 3)
    assert res.status == "cancelled" and res.t_end < sc.duration
    assert child.run(dataclasses.replace(sc, duration=0.5)).status == "ok"  # ready for the next


def test_abort_ends_a_run_at_once_and_starts_no_other_child():
    """Issue 25: a stopping server waited for children to notice a cancel or to finish importing
    (seconds each on a busy machine). abort() kills the child from another thread: the run in
    progress fails at once, and the runner starts no new child."""
    import threading

    from app.core.run.isolated import ChildStartError, SimulationProcessDied

    r = IsolatedSimulator()
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=500.0)
    running, failed = threading.Event(), []

    def run() -> None:
        try:
            r.run(sc, progress=lambda f, snap: running.set())
        except SimulationProcessDied as exc:
            failed.append(exc)

    t = threading.Thread(target=run)
    t.start()
    assert running.wait(DEADLINE)
    r.abort()  # no cancel: the child would run its 500 s
    t.join(DEADLINE)
    assert failed and not t.is_alive()
    with pytest.raises(ChildStartError):
        r.start()
    r.close()


def test_a_child_that_cannot_start_raises_child_start_error(tmp_path):
    """A main module that fails when the spawned child imports it again (as ``__mp_main__``)."""
    script = tmp_path / "main.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        if __name__ == "__mp_main__":
            raise ImportError("this main module cannot be imported twice")
        from app.core.run.isolated import ChildStartError, IsolatedSimulator
        try:
            IsolatedSimulator().start()
        except ChildStartError as exc:
            print("ChildStartError:", exc)
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert "ChildStartError: the simulation process did not start (exit code 1)" in out.stdout, out.stderr


def test_without_progress_the_child_reports_nothing(child, monkeypatch):
    """A run nobody follows (the dt/2 check) builds and sends no partial results."""

    class Counting:  # the parent's end of the pipe, counting what it receives
        def __init__(self, conn):
            self.conn, self.kinds = conn, []

        def recv(self):
            msg = self.conn.recv()
            self.kinds.append(msg[0])
            return msg

        def __getattr__(self, name):
            return getattr(self.conn, name)

    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=2.0)
    for progress, expect_reports in ((None, False), (lambda f, snap: None, True)):
        counting = Counting(child._conn)
        monkeypatch.setattr(child, "_conn", counting)
        assert child.run(sc, progress=progress).status == "ok"
        assert counting.kinds[-1] == "done" and ("progress" in counting.kinds) == expect_reports
        monkeypatch.setattr(child, "_conn", counting.conn)


def ticking(step):
    """A clock that moves on by ``step`` s at every reading."""
    now = [0.0]

    def clock():
        now[0] += step
        return now[0]
    return clock


def test_reporter_and_stream_carry_a_run_as_deltas():
    """The two ends of a stream, as the pipe and dask use them: the running end sends a delta with
    the first report and then at most every SNAPSHOT_PERIOD (fractions in between); joined, the
    deltas are prefixes of the run. With ``every`` (dask: a round trip per message), reports
    without a delta are thinned out. The reporters read a clock of the test's own, which moves on by
    a fixed step per report, so the counts are the code's rules, not the machine's speed."""
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=20.0)  # 80 reports (chunks of 250 steps)
    step = SNAPSHOT_PERIOD / 3.5  # a delta every fourth report (4 steps: 1.14 periods; 3: 0.86)
    sent = []
    res = simulate(sc, progress=Reporter(lambda f, d: sent.append((f, d)), clock=ticking(step)))
    deltas = [d for _, d in sent if d is not None]
    reports = len(sent)
    assert reports == 79  # every chunk boundary but the end: the pipe sends every fraction
    assert sent[0][1] is not None  # the first report carries a delta
    assert [i for i, (_, d) in enumerate(sent) if d is not None] == list(range(0, reports, 4))  # then one per period
    stream, seen = Stream(), []
    for f, d in sent:
        stream.relay(lambda f, snap: seen.append(snap()), f, d)
    assert len(seen) == len(sent) and all(np.array_equal(p.q, res.q[:len(p.q)]) for p in seen)
    assert len(seen[-1].q) == sum(len(d.rows["q"]) for d in deltas)
    with pytest.raises(RuntimeError, match="stream: expected rows from"):
        stream.add(deltas[0])  # a repeat
    thinned = []
    simulate(sc, progress=Reporter(lambda f, d: thinned.append(d), every=SNAPSHOT_PERIOD, clock=ticking(step)))
    assert thinned[0] is not None and len(thinned) == len(deltas)  # with ``every``: no report between the deltas


def test_a_streamed_snapshot_costs_its_new_rows_not_the_run_so_far(monkeypatch):
    """Issue 25 item 5: every snapshot rebuilt the whole partial result (the reference q_d(t)
    and the errors over every row so far, on both ends), so streaming a long run cost the server
    super-linear time and memory. Counted in rows of q_d(t) evaluated (not in seconds): streaming
    adds none where the run goes, and the following end evaluates each row once, however many
    snapshots it is asked for; the snapshots are still the run's prefixes."""
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=20.0)  # 80 reports
    evaluated = []
    reference = ExpTrajectory.__call__

    def counted(self, t):
        evaluated.append(np.size(t))
        return reference(self, t)

    monkeypatch.setattr(ExpTrajectory, "__call__", counted)
    simulate(sc)
    alone = sum(evaluated)
    evaluated.clear()
    sent = []
    res = simulate(sc, progress=Reporter(lambda f, d: sent.append((f, d)), clock=ticking(2 * SNAPSHOT_PERIOD)))
    assert sum(d is not None for _, d in sent) == len(sent) == 79  # a delta with every report
    assert sum(evaluated) == alone  # building the deltas evaluated no reference
    evaluated.clear()
    stream, seen = Stream(), []
    for f, d in sent:
        stream.relay(lambda f, snap: seen.append(snap()), f, d)
    assert sum(evaluated) == len(seen[-1].t)  # each streamed row once (before: every row at every snapshot)
    for part in seen[::10] + seen[-1:]:
        k = len(part.t)
        for name in ("t", "q", "v", "q_ref", "v_ref", "e", "ed", "sigma", "tau_cmd", "tau"):
            assert np.array_equal(getattr(part, name), getattr(res, name)[:k]), name
        assert part.status == "running" and part.reference is not None
