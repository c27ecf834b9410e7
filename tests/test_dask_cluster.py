"""The app on a real dask cluster, started the way compose.yaml starts it.

No Docker engine runs here, so the services' own commands (parsed from compose.yaml) run as
subprocesses with the installed package: ``dask scheduler`` and two ``dask worker``, on
127.0.0.1 and without a dashboard (only the addresses differ from the containers'). A browserless
Session of an App that uses the cluster (``--scheduler``) makes changes, a gain map and a study;
each result equals the embedded executor's bit for bit; a superseded check is stopped on the
cluster; a worker killed mid-map costs no result (dask runs its block again); and the app's own
compose command serves from the cluster and stops cleanly.
"""
import os
import pathlib
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import psutil
import pytest
import yaml
from deadlines import DEADLINE
from serving import READY, ROOT, Served, free_port

from app.core.run.isolated import IsolatedSimulator
from app.ui.jobs.runs import predictions
from app.ui.server.app import App
from app.ui.tab.session import Session

COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())
BIN = pathlib.Path(sys.executable).parent


def command(service: str, swap: dict[str, str], extra: tuple[str, ...] = ()) -> list[str]:
    """The service's command with the words in ``swap`` replaced (addresses), the ``dask`` and
    ``python`` of this environment, and ``extra`` arguments appended."""
    words = [swap.get(w, w) for w in COMPOSE["services"][service]["command"]]
    first = {"dask": str(BIN / "dask"), "python": sys.executable}.get(words[0], words[0])
    return [first, *words[1:], *extra]


def test_compose_runs_the_app_a_scheduler_and_workers_from_the_projects_image():
    services = COMPOSE["services"]
    assert set(services) == {"scheduler", "worker", "app", "proxy"}
    for name in ("scheduler", "worker", "app"):
        assert services[name]["build"] == "." and services[name]["image"] == "tsmc-lab", name  # the Dockerfile's image
    published = {name: service.get("ports", []) for name, service in services.items()}
    assert published == {"scheduler": [], "worker": [], "app": [], "proxy": ["8080:8080"]}  # only the proxy's port (test_proxy.py)
    scheduler, worker, app = (services[n]["command"] for n in ("scheduler", "worker", "app"))
    assert scheduler[:2] == ["dask", "scheduler"] and "--no-dashboard" in scheduler
    assert scheduler[scheduler.index("--port") + 1] == "8786"
    assert worker[:3] == ["dask", "worker", "tcp://scheduler:8786"] and worker[worker.index("--nthreads") + 1] == "1"
    assert app == ["python", "-m", "app", "--host", "0.0.0.0", "--port", "8080", "--scheduler", "tcp://scheduler:8786",
                   "--trusted-proxy", services["proxy"]["networks"]["default"]["ipv4_address"]]
    assert services["worker"]["deploy"]["replicas"] >= 2
    assert "TSMC_LAB_TOKEN" in services["app"]["environment"]


class Cluster:
    """compose.yaml's scheduler and two workers on 127.0.0.1 (each in a process group of its own)."""

    def __init__(self, scratch: pathlib.Path):
        port = free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        loopback = {"0.0.0.0": "127.0.0.1", "8786": str(port), "127.0.0.1:8787": "127.0.0.1:0"}
        self.procs = [subprocess.Popen(command("scheduler", loopback), start_new_session=True,
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        from distributed import Client

        self.client = Client(self.address, timeout=60)
        swap = {"tcp://scheduler:8786": self.address, "/tmp/dask-worker": str(scratch)}
        for _ in range(2):
            self.procs.append(subprocess.Popen(command("worker", swap, ("--host", "127.0.0.1")), start_new_session=True,
                                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        self.client.wait_for_workers(2, timeout=90)

    def close(self) -> None:
        self.client.close()
        for proc in reversed(self.procs):  # workers first, while the scheduler can still say goodbye
            os.killpg(proc.pid, signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask-worker"))
    yield c
    c.close()


def same_map(a, b) -> bool:
    return all(np.array_equal(a.maps[k], b.maps[k]) for k in a.maps) and np.array_equal(a.status, b.status)


def cluster_state(cluster, s, x) -> str:
    """What a failed wait on the cluster prints: the tab's status, the executor's counts, the
    tasks each worker holds and whether each process of the cluster is alive."""
    try:
        processing = cluster.client.processing()
    except Exception as exc:  # noqa: BLE001 (a diagnostic: the scheduler itself may be the trouble)
        processing = repr(exc)
    alive = [proc.poll() is None for proc in cluster.procs]
    return (f"status {s.results.status.content!r}, counts {dict(x.counts)}, in flight {x._in_flight}, "
            f"processing {processing}, alive {alive}, scheduler failed {s.scheduler.failed}")


def until(cond, timeout=DEADLINE, what=""):
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.02)


@pytest.mark.slow
def test_the_cluster_listens_on_loopback_only_without_a_dashboard(cluster):
    listening = set()
    for proc in cluster.procs:
        for p in [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]:
            listening |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
    assert listening and all(ip == "127.0.0.1" for ip, _ in listening), listening
    assert 8787 not in {port for _, port in listening}
    assert sum(cluster.client.nthreads().values()) == 2


@pytest.mark.slow
def test_runs_maps_and_studies_on_the_cluster_equal_the_embedded_ones(cluster):
    app = App(port=0, scheduler_address=cluster.address)
    embedded = IsolatedSimulator()  # what the default executor runs a call in
    s = None
    try:
        x = app.executor
        assert app.scheduler.workers == 2 and app.study_client() is x.client  # threads follow the cluster's
        s = Session(app.server, scheduler=app.scheduler, study_client=app.study_client)
        assert s.wait_idle(DEADLINE), cluster_state(cluster, s, x)

        # a change: the run, its check and its predictions come from the cluster
        s.controls.k2[0].value = 30.0
        assert s.wait_checked(DEADLINE)
        sc = s.result.scenario
        ref = embedded.run(sc)
        assert sc.k2[0] == 30.0 and s.result.metrics == ref.metrics
        for name in ("q", "v", "sigma", "tau_cmd", "tau"):
            assert np.array_equal(getattr(s.result, name), getattr(ref, name)), name
        assert s.runs.predicted == predictions(sc) and s.runs.flags is not None

        # a superseded check is stopped on its worker
        before = x.counts.copy()
        s.controls.k2[0].value = 40.0
        until(lambda: s.result.scenario.k2[0] == 40.0 and x.counts["started"] >= before["started"] + 3
              and s.runs.checking(), what="the check of k2 = 40 to start")
        s.controls.k2[0].value = 50.0
        until(lambda: x.counts["stopped"] > before["stopped"], what="the check to stop")
        assert s.wait_checked(DEADLINE) and s.result.scenario.k2[0] == 50.0 and app.scheduler.cancelled >= 1

        # a gain map split over both workers; one worker is killed mid-map
        gm = s.longjobs.gainmap
        gm.size.value = 6
        x.reserve = 0  # nobody else is running: the map may take both workers (the app keeps one free)
        fn, args = gm.job_call(s.runs.wanted)  # what the click runs
        started, retried = x.counts["started"], x.counts["retried"]
        gm.run.value = True  # a click
        until(lambda: x.counts["started"] >= started + 2, what="both blocks to start")
        busy = [addr for addr, keys in cluster.client.processing().items() if any("map_cells" in str(k) for k in keys)]
        pids = cluster.client.run(os.getpid)
        os.kill(pids[busy[0]], signal.SIGKILL)  # the worker process, in the middle of its block
        until(lambda: gm.map is not None, 180, "the map")
        x.reserve = 1
        assert x.counts["retried"] >= retried + 1  # the block ran again elsewhere
        assert same_map(gm.map, embedded.call(fn, *args)) and gm.map.maps["iae"].shape == (6, 6)

        # a robustness study
        rb = s.longjobs.robust
        rb.count.value = 10
        here = rb.runner(s.runs.wanted, lambda: None)  # the same study, in this process
        rb.run.value = True
        until(lambda: rb.study is not None, 180, "the study")
        assert rb.study.rows == here(lambda f: None, lambda: False).rows
    finally:
        try:
            if s is not None:  # also when an assertion failed: its threads are not the next test's
                s.close()
        finally:
            embedded.close()
            app.stop()


@pytest.mark.slow
def test_the_apps_compose_command_serves_from_the_cluster(cluster):
    port = free_port()
    cmd = command("app", {"0.0.0.0": "127.0.0.1", "8080": str(port), "tcp://scheduler:8786": cluster.address})
    clients = lambda: cluster.client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.clients))  # noqa: E731
    before = clients()
    served = Served(cmd, cwd=ROOT, env={**os.environ, "TSMC_LAB_TOKEN": ""})
    try:
        served.wait_for(READY)
        assert urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=10).status == 200
        assert clients() == before + 1  # the app is a client of the cluster
    finally:
        code = served.stop(signal.SIGTERM)
    assert code == 0 and "Traceback" not in served.stderr, served.stderr


@pytest.mark.slow
def test_a_tuning_on_the_cluster_splits_its_generations_and_gives_the_embedded_answer(cluster):
    """Tune for me through the cluster (each call's population split across both workers: a
    generation, or one case of a racing generation) = through an embedded child process = in
    this process, for the same seed (issue 20), racing included (issue 33): the same runs stopped
    at the same steps, the same history, the same steps in all."""
    import dataclasses
    import math

    from app.core import Constraints, DaskExecutor, Objective, opening_scenario, tune
    from app.core.studies.tune import evaluate_with

    base = dataclasses.replace(opening_scenario("planar_rr"), duration=2.0)
    cases = [{"uncertainty": 1.0, "seed": 0}, {"uncertainty": 1.0, "seed": 1}]
    x = DaskExecutor(cluster.client, reserve=0, own=False, warm=False)
    embedded = IsolatedSimulator()
    try:
        kwargs = dict(objective=Objective("iae"), constraints=Constraints(peak=150.0), cases=cases, free=("k1", "k2", "beta"),
                      budget=30, seed=5)
        before, calls, on_cluster = x.counts["submitted"], [], evaluate_with(x.runner())
        there = tune(base, evaluate=lambda groups, *a: calls.append([len(g) for g in groups]) or on_cluster(groups, *a), **kwargs)
        here = tune(base, evaluate=evaluate_with(embedded), **kwargs)
    finally:
        embedded.close()
    local = tune(base, **kwargs)
    parts = sum(min(math.ceil(2 / len(call)), runs) for call in calls for runs in call)  # 2 workers: each group in up to 2 parts
    assert len(calls) >= 4 and x.counts["submitted"] - before == parts
    assert any(len(call) == 1 and call[0] >= 2 for call in calls)  # a racing call (one case) split across both workers
    assert there.history["bound"].any() and there.feasible and there.evaluations == 30
    for r in (there, here):
        assert r.chosen == local.chosen and r.steps == local.steps
        for key, values in local.history.items():
            assert np.array_equal(r.history[key], values), key
