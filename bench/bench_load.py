"""Classroom load: ``python bench/bench_load.py [--sessions 20] [--changes 10]``.

One App (shared scheduler, one simulation per core) with N browserless sessions; every session
changes k1 ``--changes`` times from its own thread, all at once. Reports: whether every session
got the result of its last change, the time until the last one did, the peak number of
simulations running at once, and the latency of page loads (HTTP GET /) made throughout.
``--in-thread`` runs the simulations in the worker threads instead of child processes (the
scheduler's ``isolate=False``), for comparison.
"""
from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import threading
import time
import urllib.request
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.ui.scheduler import Scheduler  # noqa: E402
from app.ui.server import App  # noqa: E402
from app.ui.session import Session  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sessions", type=int, default=20)
    parser.add_argument("--changes", type=int, default=10)
    parser.add_argument("--in-thread", action="store_true", help="simulate in the worker threads, not in child processes")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    app = App(port=0)
    if args.in_thread:
        app.scheduler.close()
        app.scheduler = Scheduler(isolate=False)
    sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(args.sessions)]
    for s in sessions:
        s.wait_idle(120)
    latencies: list[float] = []
    stop = threading.Event()

    def poll() -> None:
        while not stop.is_set():
            t0 = time.perf_counter()
            urllib.request.urlopen(app.url + "/", timeout=10).read()
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.1)

    def drag(s: Session, j: int) -> None:
        for i in range(args.changes):
            s.panel.k1[0].value = 2.0 + j * 0.1 + i * 0.01
            time.sleep(0.02)

    poller = threading.Thread(target=poll)
    poller.start()
    t0 = time.perf_counter()
    threads = [threading.Thread(target=drag, args=(s, j)) for j, s in enumerate(sessions)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    done = [s.wait_idle(600) for s in sessions]
    total = time.perf_counter() - t0
    stop.set()
    poller.join()
    last_ok = all(s.result.scenario.k1[0] == 2.0 + j * 0.1 + (args.changes - 1) * 0.01 for j, s in enumerate(sessions))
    mode = "threads" if args.in_thread else "child processes"
    print(f"sessions: {args.sessions}, changes each: {args.changes}, workers: {app.scheduler.workers} ({mode})")
    print(f"every session got its final result: {all(done) and last_ok} (after {total:.1f} s)")
    print(f"runs started {app.scheduler.started}, finished {app.scheduler.finished}, cancelled {app.scheduler.cancelled}, peak running {app.scheduler.peak_running}")
    print(f"page loads: {len(latencies)}, median {1e3 * statistics.median(latencies):.0f} ms, max {1e3 * max(latencies):.0f} ms")
    for s in sessions:
        s.close()
    app.stop()


if __name__ == "__main__":
    main()
