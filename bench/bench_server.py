"""The web server's CPU per GUI change and per streamed snapshot: ``python bench/bench_server.py
[--changes 400] [--rate 20] [--flood 500] [--seconds 8]``.

One App in this process and one real websocket tab (a browserless viser client in another
process, tests/serving.py, reading everything the server sends). All CPU figures are this
process's (the web server; the simulations run in child processes of their own and are not
counted), ``psutil`` user + system time:

* *idle*: the tab open, replaying its opening run (the baseline, per second);
* *drag*: the client sends ``--changes`` changes of k1 at ``--rate`` per second (a slider being
  dragged); per change: (server CPU during the drag and until its last result is shown − the
  idle baseline over the same time) / changes. Also: the CPU of the callbacks themselves
  (``Session._changed`` in viser's thread pool, thread time) per change, and how many reads and
  submits the changes became;
* *flood*: the client sends ``--flood`` changes as fast as it can (a raw client; a browser sends
  at most one per frame), the same figures;
* *snapshot*: a 200 s run streamed to the tab; per streamed snapshot the thread time of drawing it
  (``Session.on_stream``) and the server's CPU over the run per snapshot (its relay, the progress
  bar and the final result included).

No asserts: it prints a Markdown table. Works against another checkout through ``PYTHONPATH``.
"""
from __future__ import annotations

import argparse
import asyncio
import dataclasses
import multiprocessing as mp
import os
import pathlib
import sys
import threading
import time
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[1]
if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import psutil  # noqa: E402

from app.ui.server.app import App  # noqa: E402


def client(url: str, conn) -> None:
    """One tab: connects, reads everything, and sends the GUI changes it is told to:
    ``(uuid, values, period)`` (period 0: as fast as it can); answers "sent" after each batch."""
    import msgspec.msgpack
    import serving
    from viser._messages import GuiUpdateMessage
    from websockets.asyncio.client import connect

    async def tab() -> None:
        async with connect(url, subprotocols=[serving.subprotocol()], open_timeout=30, max_size=None) as ws:
            await ws.send(serving.camera_message())

            async def drain() -> None:
                async for _ in ws:
                    pass

            reader = asyncio.create_task(drain())
            while True:
                order = await asyncio.to_thread(conn.recv)
                if order is None:
                    break
                uuid, values, period = order
                for v in values:
                    await ws.send(msgspec.msgpack.encode(GuiUpdateMessage(uuid, {"value": v}).as_serializable_dict()))
                    await asyncio.sleep(period)
                conn.send("sent")
            reader.cancel()

    asyncio.run(tab())


def cpu() -> float:
    t = psutil.Process().cpu_times()
    return t.user + t.system


def wait(cond, timeout: float = 300.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise RuntimeError("timed out")
        time.sleep(0.02)


class Counted:
    """Counts (and times, in thread time) the calls of one bound method of an object."""

    def __init__(self, obj, name: str):
        self.calls, self.seconds, self.lock = 0, 0.0, threading.Lock()
        inner = getattr(obj, name)

        def counted(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return inner(*args, **kwargs)
            finally:
                with self.lock:
                    self.calls += 1
                    self.seconds += time.thread_time() - t0

        setattr(obj, name, counted)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--changes", type=int, default=400)
    parser.add_argument("--rate", type=float, default=20.0, help="changes per second of the drag")
    parser.add_argument("--flood", type=int, default=500, help="changes sent at once")
    parser.add_argument("--seconds", type=float, default=8.0, help="of the idle baseline")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    app = App(port=0)
    app.warmup.join(120)
    ours, theirs = mp.Pipe()
    proc = mp.get_context("spawn").Process(target=client, args=(app.url.replace("http://", "ws://"), theirs), daemon=True)
    proc.start()
    wait(lambda: len(app.sessions) == 1)
    s = next(iter(app.sessions.values()))
    assert s.wait_idle(300)
    time.sleep(2.0)
    c0, t0 = cpu(), time.perf_counter()
    time.sleep(args.seconds)
    idle = (cpu() - c0) / (time.perf_counter() - t0)
    changed = Counted(s, "_changed")
    submits = Counted(s.runs, "submit")
    uuid = s.controls.k1[0]._impl.uuid
    rows = [("idle tab (replaying its run)", f"{idle:.3f} core", "", "")]
    for name, count, period in (("drag", args.changes, 1.0 / args.rate), ("flood", args.flood, 0.0)):
        base = 5.0 + (1.0 if name == "flood" else 0.0)
        values = [round(base + 0.001 * (i + 1), 6) for i in range(count)]
        calls0, cb0, sub0 = changed.calls, changed.seconds, submits.calls
        c0, t0 = cpu(), time.perf_counter()
        ours.send((uuid, values, period))
        assert ours.recv() == "sent"
        wait(lambda: changed.calls - calls0 >= count or s.controls.k1[0].value == values[-1])
        wait(lambda: s.wait_idle(0.05) and s.result.scenario.k1[0] == values[-1])
        wall = time.perf_counter() - t0
        used = cpu() - c0 - idle * wall
        n = changed.calls - calls0
        rows.append((f"{name}: {count} changes" + (f" at {args.rate:g}/s" if period else " at once"),
                     f"{1e3 * used / count:.2f} ms", f"{1e3 * (changed.seconds - cb0) / max(n, 1):.2f} ms",
                     f"{n} callbacks, {submits.calls - sub0} submits, {wall:.1f} s to the last result"))
    streamed = Counted(s, "on_stream")
    sc = dataclasses.replace(s.result.scenario, duration=200.0)
    k0, n0, c0, t0 = streamed.seconds, streamed.calls, cpu(), time.perf_counter()
    s.apply(sc)
    assert s.wait_idle(600) and s.result.scenario == sc
    wall = time.perf_counter() - t0
    n = streamed.calls - n0
    used = cpu() - c0 - idle * wall
    rows.append((f"streamed run of {sc.duration:g} s: {n} snapshots", f"{1e3 * used / max(n, 1):.2f} ms",
                 f"{1e3 * (streamed.seconds - k0) / max(n, 1):.2f} ms", f"{wall:.1f} s"))
    print("| what | server CPU per change / snapshot (above idle) | of it in the callback / drawing (thread time) | notes |")
    print("|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    ours.send(None)
    proc.join(10)
    app.stop()


if __name__ == "__main__":  # the client process (spawn) imports this module too
    main()
