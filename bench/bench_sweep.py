"""Gain-map speed per executor: ``python bench/bench_sweep.py [--cells 12] [--duration 10] [--robots planar_rr,puma560,ur5] [--repeat 1]``.

Times a cells × cells gain map (k2 × β around the paper preset, 10 s each) per robot, in the same
run of this script: on the embedded executor (one batch in a child process, what ``python -m app``
does by default) with the Python kernel (``TSMC_LAB_KERNEL=python``: the NumPy batch engine, the
figure before the compiled kernel) and with the compiled one, on one thread and on two
(``threads=2``, a notebook's choice; the app keeps one), and on a LocalCluster of 1 and of 2
single-threaded dask workers, compiled (:class:`app.core.run.executors.DaskExecutor` with
``reserve=0``: the map may take every worker, so it is cut into as many row blocks as there are
workers). Reports wall times, the speed-ups over the Python kernel's embedded map, and checks
that the compiled maps are equal bit for bit (and the Python one to 1e-6 relative: another
engine). Each cluster is started (and warmed) before its clock starts. ``--repeat N`` times each
map N times and reports the median (this machine's speed drifts by ±20 % from one minute to the
next).
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import pathlib
import sys
import time
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
import numpy as np  # noqa: E402

from app.core import DaskExecutor, EmbeddedExecutor, axis, gain_map, paper_scenario  # noqa: E402
from app.core.sim.kernel import ENV  # noqa: E402
from app.core.sim.kernel.build import build  # noqa: E402


def timed(runner, base, xs, ys, repeat=1, fn=gain_map):
    """The map and its median wall time over ``repeat`` calls (s)."""
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        gm = runner.call(fn, base, "k2", xs, "beta", ys)
        walls.append(time.perf_counter() - t0)
    return gm, float(np.median(walls))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=12)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robots", default="planar_rr,puma560,ur5")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    robots = args.robots.split(",")
    maps = {}
    xs, ys = axis("k2", 1.0, 100.0, args.cells), axis("beta", 1.0, 30.0, args.cells)
    bases = {r: dataclasses.replace(paper_scenario(r), duration=args.duration) for r in robots}
    build(quiet=False)
    for kernel in ("python", "compiled"):
        os.environ[ENV] = kernel  # the child process inherits it
        embedded = EmbeddedExecutor(1).runner()
        embedded.start()
        for r in robots:
            maps[r, kernel] = timed(embedded, bases[r], xs, ys, args.repeat)
            if kernel == "compiled":
                maps[r, "threads"] = timed(embedded, bases[r], xs, ys, args.repeat, functools.partial(gain_map, threads=2))
        embedded.close()
    for workers in (1, 2):
        executor = DaskExecutor.local(workers, reserve=0)
        try:
            for r in robots:
                maps[r, workers] = timed(executor.runner(), bases[r], xs, ys, args.repeat)
        finally:
            executor.close()
    cells = args.cells ** 2
    print(f"{os.cpu_count()} cores; a {args.cells} × {args.cells} map of {args.duration:g} s runs per robot; "
          f"median of {args.repeat}\n")
    print("| robot | cells | embedded, Python kernel (s) | embedded, compiled (s) | embedded, compiled, 2 threads (s) | "
          "dask 1 worker (s) | dask 2 workers (s) | speed-up over the Python kernel: embedded / 2 threads / 2 workers | "
          "compiled maps equal | Python map agrees |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in robots:
        (gp, tp), (ref, te), (gt, tt), (g1, t1), (g2, t2) = (maps[r, k] for k in ("python", "compiled", "threads", 1, 2))
        same = all(np.array_equal(ref.maps[k], g.maps[k]) and np.array_equal(ref.status, g.status)
                   for g in (gt, g1, g2) for k in ref.maps)
        close = all(np.allclose(ref.maps[k], gp.maps[k], rtol=1e-6, atol=0.0) for k in ref.maps)
        print(f"| {r} | {cells} | {tp:.1f} | {te:.1f} | {tt:.1f} | {t1:.1f} | {t2:.1f} | "
              f"{tp / te:.1f}× / {tp / tt:.1f}× / {tp / t2:.1f}× | {'bit for bit' if same else 'NO'} | "
              f"{'1e-6' if close else 'NO'} |")


if __name__ == "__main__":  # dask's worker processes (spawn) import this module too
    main()
