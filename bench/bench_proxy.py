"""A class through the proxy: ``python bench/bench_proxy.py [--tabs 60] [--apps 2] [--seconds 10]
[--period 0.25]``.

``--apps`` app processes (with ``--workers`` simulation processes each, by default two in all:
the machine's cores run the simulations, however many apps) behind Debian's nginx on the project's deploy/nginx.conf (as
tests/test_proxy.py starts them), and ``--tabs`` browserless pages through the proxy (one event
loop per page, reading everything the server sends, tests/serving.py ``RawPage``). Every tab
changes k1 joint 1 every ``--period`` s for ``--seconds`` s, all at once (a class dragging
sliders); then, per tab, the *final-result* latency: from its last change sent to the page
showing that change's run (its status "ok" after the last change and the run's IAE, computed
here, in the metric row); whether it settled within 120 s; the tabs per app process.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
import statistics
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from serving import Proxy, RawPage, established, free_port, nginx_config, share, start_app  # noqa: E402

from app.core import decode, simulate  # noqa: E402
from app.ui.views.table import fmt  # noqa: E402

TOKEN = "bench-proxy-token-0123"


def pct(values: list[float], p: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--tabs", type=int, default=60)
    parser.add_argument("--apps", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--period", type=float, default=0.25)
    parser.add_argument("--workers", type=int, default=None, help="simulation processes per app (default: 2 in all, split)")
    args = parser.parse_args()
    workers = args.workers or max(1, 2 // args.apps)
    ports = [free_port() for _ in range(args.apps)]
    apps = [start_app(["--token", TOKEN, "--trusted-proxy", "127.0.0.1", "--workers", "1"], port=p) for p in ports]
    listen = free_port()
    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench-proxy-"))
    proxy = Proxy(nginx_config(listen, ports, scratch), scratch)
    pages: list[RawPage] = []
    try:
        time.sleep(1.0)
        t0 = time.perf_counter()
        for _ in range(args.tabs):
            pages.append(RawPage(f"ws://127.0.0.1:{listen}/?token={TOKEN}"))
        end = time.monotonic() + 300
        while not all(p.markdown("**Status:** ok") for p in pages) and time.monotonic() < end:
            time.sleep(0.1)
        print(f"{args.tabs} tabs opened and shown their first run in {time.perf_counter() - t0:.1f} s; "
              f"tabs per app process: {[established(a.proc.pid, port) for a, port in zip(apps, ports)]}")
        base = [decode(share(p)[0]) for p in pages]
        last: dict[int, float] = {}
        sent: dict[int, float] = {}
        marks: dict[int, int] = {}

        def drag(i: int, page: RawPage) -> None:
            stop = time.monotonic() + args.seconds
            k = 0
            while True:
                value = round(2.0 + 0.1 * (k % 40) + 0.001 * i, 3)
                final = time.monotonic() + args.period >= stop
                if final:
                    marks[i] = len(page.history)
                page.set("k1 joint 1", value)
                last[i] = value
                k += 1
                if final:
                    sent[i] = time.perf_counter()
                    return
                time.sleep(args.period)

        threads = [threading.Thread(target=drag, args=(i, p)) for i, p in enumerate(pages)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        rows = {}
        for i in range(len(pages)):
            want = dataclasses.replace(base[i], k1=(last[i],) + tuple(base[i].k1[1:]))
            rows[i] = f"<td>joint 1</td><td>{fmt(simulate(want).metrics[0]['iae'])}"
        settled: dict[int, float] = {}  # the time the final "ok" came (the page's own clock of arrivals)
        end = time.monotonic() + 120
        while len(settled) < len(pages) and time.monotonic() < end:
            for i, page in enumerate(pages):
                if i not in settled:
                    after = page.history[marks[i]:]
                    if after and after[-1].startswith("**Status:** ok") and page.contains(rows[i]):
                        settled[i] = page.times[len(page.history) - 1] - sent[i]
            time.sleep(0.05)
        lat = list(settled.values())
        print(f"settled on the last change: {len(settled)}/{len(pages)}; final-result latency median "
              f"{statistics.median(lat):.2f} s, p95 {pct(lat, 95):.2f} s, max {max(lat):.2f} s "
              f"({args.apps} app processes × {workers} simulation processes, k1 changed every {args.period} s for {args.seconds} s)")
    finally:
        for p in pages:
            try:
                p.close()
            except Exception:  # noqa: BLE001
                pass
        proxy.stop()
        for a in apps:
            a.stop()


if __name__ == "__main__":
    main()
