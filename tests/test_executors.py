"""Executors (app.core.run.executors): a split gain map equals the whole batch bit for bit; the dask
runner on a LocalCluster keeps the runner contract of the child processes (streamed partial
results, cancel of a running and of a waiting task, errors); the scheduler follows the
cluster's threads."""
import dataclasses
import threading

import numpy as np
import pytest
from deadlines import DEADLINE, wait

from app.core import paper_scenario, simulate
from app.core.run.cluster import local_client
from app.core.run.executors import DaskExecutor, EmbeddedExecutor, make_executor, parse_workers
from app.core.sim.batch import simulate_batch
from app.core.run.executors import InThread
from app.core.studies.sweep import axis, gain_map, map_in_slices, split_map

SHORT = dataclasses.replace(paper_scenario("planar_rr"), duration=0.5)


def same_map(a, b) -> bool:
    return all(np.array_equal(a.maps[k], b.maps[k]) for k in a.maps) and np.array_equal(a.status, b.status) \
        and np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)


@pytest.mark.parametrize("robot, control", [("planar_rr", "continuous"), ("puma560", 200.0), ("ur5", "continuous")])
def test_a_split_map_equals_the_whole_batch_bit_for_bit(robot, control):
    """Every cell's floats are independent of the other cells in its batch (the planar arm calls
    ABA run by run, the others go through abaInParallel; sampled control holds τ per run)."""
    base = dataclasses.replace(paper_scenario(robot), duration=0.3, control=control)
    x, y = axis("k2", 1.0, 100.0, 3), axis("beta", 1.0, 30.0, 5)
    whole = gain_map(base, "k2", x, "beta", y)
    for parts in (2, 3, 5):
        split = split_map(base, "k2", x, "beta", y, parts=parts)
        assert len(split.parts) == parts and sum(w for *_, w in split.parts) == 15
        joined = split.join([fn(*args) for fn, args, _ in split.parts], 0.0)
        assert same_map(joined, whole), (robot, parts)


def test_a_map_in_slices_of_rows_equals_the_whole_batch_and_reports_the_whole_maps_progress():
    """What a gain map's long job runs (issue 35: its turns end between slices): slices of rows,
    one runner call each, joined: the map of one batch, bit for bit; progress rises to 1 over the
    whole map; a cancel between slices gives None."""
    base = dataclasses.replace(paper_scenario("planar_rr"), duration=0.3)
    x, y = axis("k2", 1.0, 100.0, 3), axis("beta", 1.0, 30.0, 5)
    whole = gain_map(base, "k2", x, "beta", y)
    calls = []

    def call(fn, *args, **kw):
        calls.append(len(args[4]))  # the rows of the slice
        return InThread().call(fn, *args, **kw)

    for rows in (1, 2, 5):
        calls.clear()
        sliced = map_in_slices(call, base, "k2", x, "beta", y, rows=rows)
        assert same_map(sliced, whole) and calls == [min(rows, 5 - a) for a in range(0, 5, rows)]
    ends = []
    map_in_slices(lambda fn, *a, progress, cancel: (progress(1.0), fn(*a, cancel=cancel))[1], base, "k2", x, "beta", y,
                  rows=2, progress=ends.append)
    assert ends == [0.4, 0.8, 1.0]
    stops = iter([False, True])
    assert map_in_slices(call, base, "k2", x, "beta", y, rows=2, cancel=lambda: next(stops, True)) is None


def test_split_map_checks_the_whole_map_first():
    x = axis("k2", 1.0, 100.0, 3)
    with pytest.raises(ValueError, match="two axes must be different"):
        split_map(SHORT, "k2", x, "k2", x, parts=2)
    assert len(split_map(SHORT, "k2", x, "beta", x, parts=99).parts) == 3  # at most one row per part


def test_workers_option():
    assert parse_workers("3") == ("embedded", 3) and parse_workers("local:2") == ("local", 2)
    for bad in ("0", "local:", "remote:2", "two", "local:2000"):
        with pytest.raises(ValueError, match="workers: expected N or local:N"):
            parse_workers(bad)
    assert make_executor(workers="3").threads() == 3 and not make_executor().elastic
    with pytest.raises(ValueError, match="exclude each other"):
        make_executor("tcp://127.0.0.1:1", "local:2")


def test_the_embedded_executor_runs_in_thread_without_isolation():
    runner = EmbeddedExecutor(1, isolate=False).runner()
    got = runner.call(simulate, SHORT, progress=None, cancel=None, priority=3)
    assert got.metrics == simulate(SHORT).metrics


# ---- on a LocalCluster of two single-threaded workers ------------------------------------------

@pytest.fixture(scope="module")
def dask2():
    client = local_client(workers=2)
    executor = DaskExecutor(client, own=True)
    yield executor
    executor.close()


@pytest.mark.slow
def test_a_run_on_dask_streams_prefixes_of_the_result_and_equals_the_run_in_process(dask2):
    sc = dataclasses.replace(paper_scenario("puma560"), duration=200.0)  # ≈ 2 s compiled: several deltas
    fractions, parts = [], []
    res = dask2.runner().call(simulate, sc, progress=lambda f, snap: (fractions.append(f), parts.append(snap and snap())),
                              priority=3)
    here = simulate(sc)
    for name in ("q", "v", "sigma", "tau_cmd", "tau"):
        assert np.array_equal(getattr(res, name), getattr(here, name)), name
    assert res.metrics == here.metrics and fractions == sorted(fractions) and len(parts) >= 3
    partial = [p for p in parts if p is not None]
    assert partial and all(np.array_equal(p.q, here.q[:len(p.q)]) for p in partial)  # the deltas joined in order
    assert len(partial[-1].q) > len(partial[0].q)


@pytest.mark.slow
def test_cancel_stops_a_running_task_on_the_worker(dask2):
    before = dask2.counts["stopped"]
    polls = []
    sc = dataclasses.replace(SHORT, duration=500.0)  # the budget's longest: seconds even compiled
    res = dask2.runner().call(simulate, sc, cancel=lambda: polls.append(1) or len(polls) > 8)
    assert res.status == "cancelled" and res.t_end < sc.duration
    assert dask2.counts["stopped"] == before + 1  # the task saw its flag and ended early
    assert dask2.runner().call(simulate, SHORT).status == "ok"


@pytest.mark.slow
def test_a_call_cancelled_before_its_task_starts_is_dropped_by_the_cluster(dask2):
    """Both workers busy: the third task waits on the cluster; cancelling it removes it there."""
    long = dataclasses.replace(SHORT, duration=300.0)
    stop = threading.Event()
    blockers = [threading.Thread(target=dask2.runner().call, args=(simulate, long), kwargs={"cancel": stop.is_set})
                for _ in range(2)]
    started = dask2.counts["started"]
    for t in blockers:
        t.start()
    assert wait(lambda: dask2.counts["started"] >= started + 2)
    dropped = dask2.counts["dropped"]
    tasks = lambda: set(dask2.client.run_on_scheduler(lambda dask_scheduler: [str(k) for k in dask_scheduler.tasks]))  # noqa: E731
    blocking = tasks()
    polls = []
    assert dask2.runner().call(simulate, SHORT, cancel=lambda: polls.append(1) or len(polls) > 3) is None
    assert dask2.counts["dropped"] == dropped + 1 and dask2.counts["started"] == started + 2
    assert tasks() <= blocking  # the scheduler has forgotten the dropped task
    stop.set()
    for t in blockers:
        t.join(DEADLINE)
    assert not any(t.is_alive() for t in blockers)  # the cancelled runs free both workers for the next test


@pytest.mark.slow
def test_an_error_on_the_worker_reaches_the_caller(dask2):
    with pytest.raises(ValueError, match="scenarios: at least one is needed"):
        dask2.runner().call(simulate_batch, [])


@pytest.mark.slow
def test_a_gain_map_splits_over_the_free_workers_and_equals_the_whole_batch(dask2):
    base = dataclasses.replace(paper_scenario("planar_rr"), duration=1.0)
    x, y = axis("k2", 1.0, 100.0, 4), axis("beta", 1.0, 30.0, 4)
    whole = gain_map(base, "k2", x, "beta", y)
    kept = DaskExecutor(dask2.client, reserve=1, own=False, warm=False)  # the app's rule: one worker left free
    all_of_it = DaskExecutor(dask2.client, reserve=0, own=False, warm=False)
    for executor, parts in ((kept, 1), (all_of_it, 2)):
        seen = []
        gm = executor.runner().call(gain_map, base, "k2", x, "beta", y, progress=lambda f, s: seen.append(f))
        assert same_map(gm, whole) and executor.counts["submitted"] == parts
        assert seen == sorted(seen) and seen[-1] == 1.0


@pytest.mark.slow
def test_the_scheduler_follows_the_clusters_threads(dask2):
    from app.ui.jobs.scheduler import Job, Scheduler

    sched = Scheduler(executor=dask2)
    try:
        assert sched.workers == 2 and sched.wait_ready(DEADLINE)
        done = threading.Event()
        got, errors = [], []
        sched.submit(Job("tab", "main", SHORT, lambda j, r: (got.append(r), done.set()),
                         on_error=lambda j, text: (errors.append(text), done.set())))
        assert done.wait(DEADLINE) and not errors and got[0].metrics == simulate(SHORT).metrics
        dask2.client.cluster.scale(3)
        assert wait(lambda: sched.workers == 3) and sched.wait_ready(DEADLINE)
        assert sum(t.is_alive() for t in sched._slots if t is not None) == 3
        dask2.client.cluster.scale(2)
        assert wait(lambda: sched.workers == 2)
    finally:
        sched.close()
