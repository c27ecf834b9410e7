"""What a long job's turns cost: ``python bench/bench_turns.py [--cells 12] [--duration 10] [--robots planar_rr,puma560] [--repeat 3] [--slices 4]``.

A gain map's long job runs in :data:`app.ui.jobs.gainmap.MAP_SLICES` slices of rows, one child
call each, so that its turn can end between slices (:mod:`app.ui.jobs.turns`). A slice is a
smaller batch than the whole map, and smaller batches cost more per cell. This times, in one
child process with the compiled kernel (what ``python -m app`` runs), the default map whole and
in slices (as the app's job does, :func:`app.core.studies.sweep.map_in_slices`), interleaved
pair by pair, and reports the median ratio sliced / whole per robot and that the maps are equal
bit for bit.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
import numpy as np  # noqa: E402

from app.core import EmbeddedExecutor, axis, gain_map, map_in_slices, paper_scenario  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402
from app.ui.jobs.gainmap import MAP_SLICES  # noqa: E402


def same(a, b) -> bool:
    return all(np.array_equal(a.maps[k], b.maps[k]) for k in a.maps) and np.array_equal(a.status, b.status)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=12)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robots", default="planar_rr,puma560")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--slices", type=int, default=MAP_SLICES, help="the app's MAP_SLICES by default")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    build(quiet=True)
    xs, ys = axis("k2", 1.0, 100.0, args.cells), axis("beta", 1.0, 30.0, args.cells)
    rows = -(-args.cells // args.slices)
    runner = EmbeddedExecutor(1).runner()
    runner.start()
    print(f"a {args.cells} × {args.cells} map of {args.duration:g} s runs, whole and in {-(-args.cells // rows)} slices of {rows} rows; "
          f"median of {args.repeat} interleaved pairs\n")
    print("| robot | whole (s) | in slices (s) | sliced / whole | equal bit for bit |")
    print("|---|---|---|---|---|")
    try:
        for robot in args.robots.split(","):
            base = dataclasses.replace(paper_scenario(robot), duration=args.duration)
            whole_t, sliced_t, ok = [], [], True
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                whole = runner.call(gain_map, base, "k2", xs, "beta", ys)
                t1 = time.perf_counter()
                sliced = map_in_slices(runner.call, base, "k2", xs, "beta", ys, rows=rows)
                t2 = time.perf_counter()
                whole_t.append(t1 - t0)
                sliced_t.append(t2 - t1)
                ok = ok and same(whole, sliced)
            w, s = float(np.median(whole_t)), float(np.median(sliced_t))
            ratio = float(np.median(np.array(sliced_t) / np.array(whole_t)))
            print(f"| {robot} | {w:.2f} | {s:.2f} | {ratio:.2f} | {'yes' if ok else 'NO'} |")
    finally:
        runner.close()


if __name__ == "__main__":
    main()
