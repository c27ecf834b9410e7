"""Live mode's cost: ``python bench/bench_live.py [--seconds S] [--tabs 1,2,4,6,8] [--websocket]``.

Part 1, per robot (planar_rr, puma560, panda): one browserless tab (the server's own GUI and
scene: the tab's code path minus the websocket) in live mode for S seconds at 1× speed. Reported:
the live thread's CPU share (CPU s per wall s: stepping, drawing), the whole server process's CPU
share over the same seconds, and the achieved rate (simulated s per wall s; 1.00 = real time).

Part 2, planar_rr: N tabs live at once (the live-slot limit lifted for the measurement); for each
N the slowest tab's achieved rate and the process's CPU share. A tab holds real time while its
rate is ≥ 0.95; the largest N where every tab does is what one server process holds on this
machine (live loops run as threads of the web server's process, so they share one GIL: the
figure does not grow with cores).

Browserless tabs share the server's one scene: each tab's arm replaces the one before of the same
name, and posing a replaced node fails (the loop goes on), so all tabs but the last one skip most
of their drawing, and nothing is serialized for a page. ``--websocket`` measures part 2 as it is
served instead: N real websocket tabs (a browserless viser client in another process,
tests/serving.py, reading everything the server sends), each its own scene, the messages encoded
and sent by the server's event loop; the process CPU is then the whole web server's. "Per arm at
1×": the process's CPU over the arms' summed rates (simulated s per s), the core share one arm at
real time costs; "arms per core": its inverse, what one process holds at real time if nothing
else bounds it (on a shared machine the rates fall with the CPU the process is given, this
figure far less)."""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import pathlib
import resource
import sys
import time
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[1]
if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from app.ui.live import budget as live_budget  # noqa: E402
from app.ui.server.app import App  # noqa: E402
from app.ui.tab.session import Session  # noqa: E402

REAL_TIME = 0.95  # a tab at ≥ 95 % of real time keeps up


def process_cpu() -> float:
    """CPU seconds of this process so far (user + system, all threads)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def live_for(sessions: list[Session], seconds: float) -> dict:
    """Turn live mode on in ``sessions``, let them run ``seconds``, measure, turn them off."""
    for s in sessions:
        s.live.controls.switch.value = True
    end = time.monotonic() + 10.0
    while time.monotonic() < end and not all(s.live.on and s.live.frames > 5 for s in sessions):
        time.sleep(0.05)
    assert all(s.live.on for s in sessions), "live mode did not start"
    t0 = [s.live.run.t for s in sessions]
    cpu0 = [dict(s.live.cpu) for s in sessions]
    wall0, proc0 = time.monotonic(), process_cpu()
    time.sleep(seconds)
    wall, proc = time.monotonic() - wall0, process_cpu() - proc0
    rates = [(s.live.run.t - t) / wall for s, t in zip(sessions, t0)]
    threads = [{k: (s.live.cpu[k] - c[k]) / wall for k in c} for s, c in zip(sessions, cpu0)]
    behind = sum("falling behind" in s.results.status.content for s in sessions)
    for s in sessions:
        s.live.controls.switch.value = False
    return {"rates": rates, "threads": threads, "process": proc / wall, "behind": behind}


def per_robot(robot: str, seconds: float) -> dict:
    app = App(port=0)
    s = Session(app.server, robot=robot, scheduler=app.scheduler)
    try:
        assert s.wait_idle(120)
        out = live_for([s], seconds)
    finally:
        s.close()
        app.stop()
    th = out["threads"][0]
    return {"robot": robot, "sim": th["sim"], "draw": th["draw"], "process": out["process"], "rate": out["rates"][0]}


def tabs(n: int, seconds: float, websocket: bool = False) -> dict:
    app = App(port=0)
    client = None
    if websocket:  # real tabs, in another process: the sessions are the App's own
        import serving

        url = app.url.replace("http://", "ws://")
        client = mp.get_context("spawn").Process(target=serving.open_tabs, args=(url, n, seconds + 600), daemon=True)
        client.start()
        end = time.monotonic() + 300
        while len(app.sessions) < n and time.monotonic() < end:
            time.sleep(0.1)
        sessions = list(app.sessions.values())
        assert len(sessions) == n, f"{len(sessions)} of {n} tabs connected"
    else:
        sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(n)]
    try:
        for s in sessions:
            assert s.wait_idle(120)
        out = live_for(sessions, seconds)
    finally:
        if websocket:
            client.terminate()
        else:
            for s in sessions:
                s.close()
        app.stop()
    return {"tabs": n, "slowest": min(out["rates"]), "process": out["process"], "behind": out["behind"],
            "per_arm": out["process"] / max(sum(out["rates"]), 1e-9)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--tabs", default="1,2,4,6,8")
    parser.add_argument("--websocket", action="store_true", help="part 2 with real websocket tabs (see the docstring)")
    parser.add_argument("--no-robots", action="store_true", help="skip part 1")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    live_budget.BUDGET.limit = 10 ** 6  # measure beyond the app's limit
    if not args.no_robots:
        print("| robot | live thread CPU: stepping | drawing | server process CPU | achieved rate |")
        print("|---|---|---|---|---|")
        for robot in ("planar_rr", "puma560", "panda"):
            r = per_robot(robot, args.seconds)
            print(f"| {r['robot']} | {100 * r['sim']:.1f} % | {100 * r['draw']:.1f} % | {100 * r['process']:.1f} % | "
                  f"{r['rate']:.2f}× |", flush=True)
        print()
    print(f"| live tabs (planar_rr, {'websocket' if args.websocket else 'browserless'}) | slowest tab's rate | "
          "tabs saying 'falling behind' | server process CPU | per arm at 1× | arms per core at 1× |")
    print("|---|---|---|---|---|---|")
    held, keeping = 0, True
    for n in (int(x) for x in args.tabs.split(",")):
        r = tabs(n, args.seconds, args.websocket)
        keeping = keeping and r["slowest"] >= REAL_TIME
        held = n if keeping else held
        print(f"| {n} | {r['slowest']:.2f}× | {r['behind']} | {100 * r['process']:.0f} % | "
              f"{100 * r['per_arm']:.2f} % | {1 / max(r['per_arm'], 1e-9):.0f} |", flush=True)
    print(f"\nlargest tested number of live tabs all at ≥ {REAL_TIME:g}× real time: {held}")


if __name__ == "__main__":
    main()
