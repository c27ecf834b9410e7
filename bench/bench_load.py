"""Classroom load: ``python bench/bench_load.py [--sessions 30] [--seconds 20] [--period 0.05] [--long]``.

One App (shared scheduler, one simulation per core) with N browserless sessions; each one
changes k1 every ``--period`` s for ``--seconds`` s from its own thread, all at once (a class
dragging sliders), while a client loads the page every 0.1 s. With ``--long`` two more tabs
run a 12 × 12 gain map and a 200-case robustness study meanwhile. A monitor polls every tab's
result on show. Reports per tab: the *first-result* latency (first change → first finished
result shown) and the *final-result* latency (last change → the result of that change shown),
median / p95 / max; whether every tab settled on its last change (and its panel agrees); runs
started / cancelled; page-load latency.

Works against this checkout or, for a before/after comparison, another one:
``PYTHONPATH=/path/to/other/checkout python bench/bench_load.py`` (the old Session had
``panel`` where this one has ``controls``).
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import threading
import time
import urllib.request
import warnings

if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.ui.server import App  # noqa: E402
from app.ui.session import Session  # noqa: E402


def controls(s: Session):
    return getattr(s, "controls", None) or s.panel


def pct(values: list[float], p: float) -> float:
    xs = sorted(values)
    return xs[min(len(xs) - 1, int(round(p * (len(xs) - 1))))]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--period", type=float, default=0.05)
    parser.add_argument("--long", action="store_true", help="a gain map and a study run meanwhile")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    app = App(port=0)
    sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(args.sessions)]
    for s in sessions:
        s.wait_idle(120)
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
            time.sleep(args.period)

    deadline = [float("inf")]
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
    settled = [j in final_result and controls(s).k1[0].value == s.result.scenario.k1[0] for j, s in enumerate(sessions)]
    print(f"tabs: {args.sessions}, a change every {args.period * 1e3:.0f} ms for {args.seconds:g} s, workers: "
          f"{app.scheduler.workers}, long jobs meanwhile: {'a 12x12 gain map + a 200-case study' if args.long else 'none'}")
    print(f"tabs settled on their last change (panel = result): {sum(settled)} of {len(sessions)}")
    fr = list(first_result.values())
    fin = list(final_result.values())
    if fr:
        print(f"first-result latency: median {statistics.median(fr):.2f} s, p95 {pct(fr, 0.95):.2f} s, max {max(fr):.2f} s")
    if fin:
        print(f"final-result latency: median {statistics.median(fin):.2f} s, p95 {pct(fin, 0.95):.2f} s, max {max(fin):.2f} s")
    print(f"runs started {app.scheduler.started}, finished {app.scheduler.finished}, cancelled {app.scheduler.cancelled}, "
          f"peak running {app.scheduler.peak_running}")
    print(f"page loads: {len(latencies)}, median {1e3 * statistics.median(latencies):.0f} ms, max {1e3 * max(latencies):.0f} ms")
    for s in sessions:
        s.close()
    app.stop()


if __name__ == "__main__":  # child processes (spawn) import this module too
    main()
