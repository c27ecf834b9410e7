"""UI latency: ``python bench/bench_ui.py [--changes N]``.

A browserless session (the server's own GUI and scene, so the same code path as a tab minus
the websocket) per robot: for N parameter changes (β1 alternating), the time from setting the
handle to the first streamed plot update and to the finished result in the results column
(metric row, plots, table); then the frames per second the animation loop actually sends over
3 s. Medians are reported. Each robot opens on its opening case (app.core.scenario.definition).
"""
from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from app.ui.server.app import App  # noqa: E402
from app.ui.tab.session import Session  # noqa: E402


def measure(robot: str, changes: int) -> dict:
    app = App(port=0)
    s = Session(app.server, robot=robot)
    assert s.wait_idle(60)
    marks: dict[str, float] = {}
    stream, show = s.results.stream, s.results.show

    def timed_stream(part):
        stream(part)
        marks.setdefault("first", time.perf_counter())

    def timed_show(res, *args, **kwargs):
        show(res, *args, **kwargs)
        marks.setdefault("done", time.perf_counter())

    s.results.stream, s.results.show = timed_stream, timed_show
    first, done = [], []
    for i in range(changes):
        marks.clear()
        t0 = time.perf_counter()
        s.controls.beta[0].value = 5.0 + (i % 2)
        assert s.wait_idle(60)
        done.append(marks["done"] - t0)
        first.append(marks.get("first", marks["done"]) - t0)
    frames = s.playback.frames
    time.sleep(3.0)
    fps = (s.playback.frames - frames) / 3.0
    s.close()
    app.stop()
    return {"robot": robot, "first_plot_ms": 1e3 * statistics.median(first), "result_ms": 1e3 * statistics.median(done), "fps": fps}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--changes", type=int, default=10)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    rows = [measure(r, args.changes) for r in ("planar_rr", "puma560")]
    print("| robot | change → first streamed plot (ms) | change → finished result (ms) | animation frames/s |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['robot']} | {r['first_plot_ms']:.0f} | {r['result_ms']:.0f} | {r['fps']:.1f} |")


if __name__ == "__main__":  # child processes (spawn) import this module too
    main()
