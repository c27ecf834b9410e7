"""Classroom load: ``python bench/bench_load.py [--sessions 30] [--seconds 20] [--period 0.05] [--long]
[--executor embedded|dask] [--workers N]``, and two measurements for capacity planning:
``--cost`` (CPU seconds per run, check and prediction, per robot) and ``--serve 10,30`` (what the
web server costs per open tab).

The load: one App (shared scheduler) with N browserless sessions; each one changes k1 every
``--period`` s for ``--seconds`` s from its own thread, all at once (a class dragging sliders),
while a client loads the page every 0.1 s. ``--executor dask`` runs the simulations on a
LocalCluster of ``--workers`` single-threaded dask workers (``python -m app --workers local:N``)
instead of the server's child processes. With ``--long`` two more tabs run a 12 × 12 gain map and
a 200-case robustness study meanwhile. A monitor polls every tab's result on show. Reports per
tab: the *first-result* latency (first change → first finished result shown) and the
*final-result* latency (last change → the result of that change shown), median / p95 / max;
whether every tab settled on its last change (and its panel agrees); the changes made and what
became of them (main runs started: the others were superseded while queued; per kind started /
finished / cancelled); CPU seconds of the server process and of the simulation processes; page
loads.

``--cost``: per robot, the opening case's run (10 s), its accuracy check and its predictions in
this process, CPU seconds (``time.process_time``, best of 3; the check once).

``--serve 10,30``: that many real websocket tabs (a browserless viser client in another process,
tests/serving.py, reading everything the server sends) connect to one App and replay their
opening run in the 3D view, as an open, idle tab does; after each count, over ``--seconds`` s:
the server process's memory (RSS), its CPU (its own threads only: the simulations are other
processes) and the animation frames/s per tab. ``--settle S`` waits S s after the tabs' first
runs are shown before measuring: with the default 12 s (the opening run is 10 s long) the tabs are
at rest, as a class's idle tabs are (since issue 37 a replay plays once and rests; before, it
looped at 30 frames/s for ever); ``--settle 0`` measures the first replays.

Works against this checkout or, for a before/after comparison, another one:
``PYTHONPATH=/path/to/other/checkout python bench/bench_load.py``.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import pathlib
import statistics
import sys
import threading
import time
import urllib.request
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[1]
if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(ROOT))
import psutil  # noqa: E402

from app.ui.server.app import App  # noqa: E402
from app.ui.tab.session import Session  # noqa: E402

ROBOTS = ("planar_rr", "puma560", "ur5", "panda")


def controls(s: Session):
    return getattr(s, "controls", None) or s.panel


def pct(values: list[float], p: float) -> float:
    xs = sorted(values)
    return xs[min(len(xs) - 1, int(round(p * (len(xs) - 1))))]


def cpu_seconds() -> tuple[float, float]:
    """CPU seconds so far of this process (the server: web, sessions, scheduler threads) and of
    its live child processes (the simulations: child processes or LocalCluster workers)."""
    me = psutil.Process()
    own = sum(me.cpu_times()[:2])
    kids = 0.0
    for child in me.children(recursive=True):
        try:
            kids += sum(child.cpu_times()[:2])
        except psutil.NoSuchProcess:
            pass
    return own, kids


def make_app(args: argparse.Namespace) -> App:
    workers = args.workers or os.cpu_count() or 1
    return App(port=0, workers=f"local:{workers}" if args.executor == "dask" else str(workers))


def load(args: argparse.Namespace) -> None:
    app = make_app(args)
    sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(args.sessions)]
    for s in sessions:  # the opening runs, their checks and predictions are not part of the load
        s.wait_idle(120)
        s.runs.wait_for(lambda s=s: not s.runs.checking(), 120)
    if args.long:
        mapper, student = Session(app.server, scheduler=app.scheduler), Session(app.server, scheduler=app.scheduler,
                                                                                study_client=app.study_client)
        mapper.wait_idle(120)
        student.wait_idle(120)
        gm = getattr(getattr(mapper, "longjobs", None), "gainmap", None) or mapper.gainmap
        rb = getattr(getattr(student, "longjobs", None), "robust", None) or student.robust
        rb.count.value = 200
        gm.run.value = True
        rb.run.value = True
    latencies: list[float] = []
    stop = threading.Event()
    first_change: dict[int, float] = {}
    last_change: dict[int, tuple[float, float]] = {}  # tab -> (time, k1)
    changes = [0] * len(sessions)
    first_result: dict[int, float] = {}
    final_result: dict[int, float] = {}
    shown = {j: s.result for j, s in enumerate(sessions)}

    def poll_page() -> None:
        while not stop.is_set():
            t0 = time.perf_counter()
            urllib.request.urlopen(app.url + "/", timeout=10).read()
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.1)

    def monitor() -> None:
        while not stop.is_set() or len(final_result) < len(sessions):
            now = time.perf_counter()
            for j, s in enumerate(sessions):
                res = s.result
                if res is not shown[j] and res is not None and j in first_change:
                    shown[j] = res
                    first_result.setdefault(j, now - first_change[j])
                    if j in last_change and res.scenario.k1[0] == last_change[j][1] and stop.is_set():
                        final_result.setdefault(j, now - last_change[j][0])
                elif stop.is_set() and j not in final_result and j in last_change and res is not None \
                        and res.scenario.k1[0] == last_change[j][1]:
                    final_result[j] = now - last_change[j][0]  # already shown when the changes stopped
            if stop.is_set() and time.perf_counter() > deadline[0]:
                return
            time.sleep(0.01)

    def drag(j: int, s: Session) -> None:
        t_end = time.perf_counter() + args.seconds
        i = 0
        while time.perf_counter() < t_end:
            value = round(2.0 + 0.1 * ((i * 7 + j) % 97), 3)
            t = time.perf_counter()
            first_change.setdefault(j, t)
            controls(s).k1[0].value = value
            last_change[j] = (t, value)
            i += 1
            changes[j] = i
            time.sleep(args.period)

    deadline = [float("inf")]
    sched = app.scheduler
    kinds_before = dict(sched.by_kind)
    cpu_before, t_before = cpu_seconds(), time.perf_counter()
    threads = [threading.Thread(target=poll_page), threading.Thread(target=monitor)]
    threads += [threading.Thread(target=drag, args=(j, s)) for j, s in enumerate(sessions)]
    for t in threads:
        t.start()
    for t in threads[2:]:
        t.join()
    deadline[0] = time.perf_counter() + 120.0
    stop.set()
    for t in threads[:2]:
        t.join()
    for s in sessions:  # until the last change's check is in (or cancelled): the whole cost of the load
        s.runs.wait_for(lambda s=s: not s.runs.checking(), 120)
    cpu_after, t_after = cpu_seconds(), time.perf_counter()
    settled = [j in final_result and controls(s).k1[0].value == s.result.scenario.k1[0] for j, s in enumerate(sessions)]
    print(f"tabs: {args.sessions}, a change every {args.period * 1e3:.0f} ms for {args.seconds:g} s, executor: {args.executor} "
          f"({sched.workers} workers), long jobs meanwhile: {'a 12x12 gain map + a 200-case study' if args.long else 'none'}")
    print(f"tabs settled on their last change (panel = result): {sum(settled)} of {len(sessions)}")
    fr = list(first_result.values())
    fin = list(final_result.values())
    if fr:
        print(f"first-result latency: median {statistics.median(fr):.2f} s, p95 {pct(fr, 0.95):.2f} s, max {max(fr):.2f} s")
    if fin:
        print(f"final-result latency: median {statistics.median(fin):.2f} s, p95 {pct(fin, 0.95):.2f} s, max {max(fin):.2f} s")
    kinds = {k: v - kinds_before.get(k, 0) for k, v in sched.by_kind.items()}
    made, mains = sum(changes), kinds.get(("main", "started"), 0)
    print(f"changes made {made}; main runs started {mains} ({100 * (1 - mains / made):.1f} % of the changes superseded "
          f"while queued), finished {kinds.get(('main', 'finished'), 0)}")
    for kind in ("main", "predict", "check", "compare", "sweep"):
        row = [kinds.get((kind, e), 0) for e in ("started", "finished", "cancelled", "failed")]
        if any(row):
            print(f"  {kind}: started {row[0]}, finished {row[1]}, cancelled {row[2]}, failed {row[3]}")
    counts = getattr(app.executor, "counts", None)
    if counts is not None:
        print(f"dask tasks: {dict(counts)}")
    own, kids = cpu_after[0] - cpu_before[0], cpu_after[1] - cpu_before[1]
    wall = t_after - t_before
    print(f"CPU over {wall:.1f} s (load and the last checks): server process {own:.1f} s ({own / wall:.2f} cores), "
          f"simulation processes {kids:.1f} s ({kids / wall:.2f} cores); per main run started "
          f"{kids / max(1, mains):.2f} s of simulation CPU (its share of predictions and checks included)")
    print(f"peak running {sched.peak_running}")
    print(f"page loads: {len(latencies)}, median {1e3 * statistics.median(latencies):.0f} ms, max {1e3 * max(latencies):.0f} ms")
    for s in sessions:
        s.close()
    app.stop()


def cost() -> None:
    """CPU seconds of the opening case's run, check and predictions per robot, in this process."""
    from app.core import opening_scenario, predict, simulate, simulate_accurate

    def cpu(fn, *args, repeat: int = 3) -> float:
        best = float("inf")
        for _ in range(repeat):
            t0 = time.process_time()
            fn(*args)
            best = min(best, time.process_time() - t0)
        return best

    print("| robot | joints | run (CPU s) | check (CPU s) | predictions (CPU s) | run + check + predictions |")
    print("|---|---|---|---|---|---|")
    for robot in ROBOTS:
        sc = opening_scenario(robot)
        simulate(sc)  # models and generated kernels are built once per process
        run, check, pred = cpu(simulate, sc), cpu(simulate_accurate, sc, repeat=1), cpu(predict, sc)
        print(f"| {robot} | {sc.dof} | {run:.3f} | {check:.2f} | {pred:.3f} | {run + check + pred:.2f} |")
    overhead(opening_scenario("planar_rr"))


def overhead(sc) -> None:
    """Wall time of one streamed run through each executor's runner (what a tab waits for when
    nothing else runs), median of 10, and the same run in this process."""
    from app.core import DaskExecutor, EmbeddedExecutor, simulate

    def wall(call) -> float:
        times = []
        for _ in range(10):
            t0 = time.perf_counter()
            call(simulate, sc, progress=lambda f, snap: None)
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    here = wall(lambda fn, *a, progress: fn(*a, progress=progress))
    child = EmbeddedExecutor(1).runner()
    child.start()
    embedded = wall(child.call)
    child.close()
    cluster = DaskExecutor.local(1)
    dask = wall(cluster.runner().call)
    cluster.close()
    print(f"\none streamed {sc.robot} run ({sc.duration:g} s), wall time, median of 10: in this process {1e3 * here:.0f} ms, "
          f"in a child process (embedded) {1e3 * embedded:.0f} ms, as a dask task (LocalCluster) {1e3 * dask:.0f} ms")


def serve(counts: list[int], seconds: float, settle: float = 0.0) -> None:
    """Per open websocket tab: the server's memory, CPU and animation frames/s (see the docstring)."""
    sys.path.insert(0, str(ROOT / "tests"))
    import serving

    app = App(port=0)
    url = app.url.replace("http://", "ws://")
    ctx = mp.get_context("spawn")
    clients = []
    me = psutil.Process()
    app.warmup.join(60)
    print("| open tabs | server RSS (MB) | server CPU (cores, its own threads) | CPU per tab (% of a core) | "
          "animation frames/s per tab |")
    print("|---|---|---|---|---|")
    rss0 = me.memory_info().rss / 2**20
    print(f"| 0 | {rss0:.0f} | — | — | — |")
    opened = 0
    for count in counts:
        proc = ctx.Process(target=serving.open_tabs, args=(url, count - opened, 10 * seconds * len(counts) + 120), daemon=True)
        proc.start()
        clients.append(proc)
        opened = count
        end = time.monotonic() + 120
        while len(app.sessions) < count and time.monotonic() < end:
            time.sleep(0.1)
        for s in list(app.sessions.values()):
            s.wait_idle(120)
        time.sleep(settle)
        frames0 = sum(s.playback.frames for s in app.sessions.values())
        cpu0, t0 = sum(me.cpu_times()[:2]), time.perf_counter()
        time.sleep(seconds)
        frames1 = sum(s.playback.frames for s in app.sessions.values())
        cpu1, t1 = sum(me.cpu_times()[:2]), time.perf_counter()
        cores = (cpu1 - cpu0) / (t1 - t0)
        print(f"| {len(app.sessions)} | {me.memory_info().rss / 2**20:.0f} | {cores:.3f} | {100 * cores / count:.2f} | "
              f"{(frames1 - frames0) / (t1 - t0) / count:.1f} |")
    for proc in clients:
        proc.terminate()
    app.stop()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--period", type=float, default=0.05)
    parser.add_argument("--long", action="store_true", help="a gain map and a study run meanwhile")
    parser.add_argument("--executor", choices=("embedded", "dask"), default="embedded")
    parser.add_argument("--workers", type=int, default=None, help="simulation workers (default: one per core)")
    parser.add_argument("--cost", action="store_true", help="only: CPU seconds per run, check and prediction per robot")
    parser.add_argument("--serve", metavar="N,N", help="only: the web server's cost per open websocket tab, at these counts")
    parser.add_argument("--settle", type=float, default=12.0, help="with --serve: s to wait after the first runs")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    if args.cost:
        cost()
    elif args.serve:
        serve([int(n) for n in args.serve.split(",")], args.seconds, args.settle)
    else:
        load(args)


if __name__ == "__main__":  # child processes (spawn) import this module too
    main()
