"""Gain maps: sweep two gains over a grid, all cells in one batch (:mod:`app.core.sim.batch`).

A gain is a scenario field: the per-joint ``beta``, ``k1``, ``k2``, ``lam``, ``kp``, ``kd`` (the
value is set for every joint) or the scalar ``gamma``, ``rho``, ``boundary``. Axes are spaced
logarithmically for the positive per-joint gains and linearly for γ, ρ. Each cell is summarised
over the joints: ``iae`` and ``tv`` summed, ``t_e`` the slowest joint (∞ if any never settles);
diverged cells are NaN-free: their metrics are ∞.

A map can also run as blocks of rows (:func:`split_map`, what an executor with many workers does,
:mod:`app.core.run.executors`): each block is one batch of its cells (:func:`map_cells`), the rows
are joined in order. The result is the same bit for bit: the batch engine treats every run on
its own (element-wise array arithmetic; Pinocchio's parallel calls run each row independently),
so a cell's floats do not depend on which other cells share its batch (tests/test_executors.py
compares a split map with the whole batch). Blocks cost more per cell than one batch (the
per-step NumPy overhead is shared by fewer runs: 12-cell blocks cost 1.8–2.6× per cell of a 144-cell
batch, measured with the NumPy engine; the compiled kernel's cost per cell does not depend on the
batch: bench/bench_turns.py), so a map is cut into as few blocks as there are workers to run them.
A long job of the app runs a map in slices of rows, one call each (:func:`map_in_slices`), so
that it can yield its turn between slices: the same map.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..run.executors import Split, splittable
from ..scenario.definition import Scenario
from ..scenario.rules import finite
from ..sim.batch import simulate_batch
from ..sim.metrics import over_joints

GAINS: dict[str, tuple[float, float, bool]] = {  # field: (default low, default high, log axis)
    "beta": (0.5, 50.0, True),
    "k1": (0.5, 100.0, True),
    "k2": (0.5, 400.0, True),
    "gamma": (1.05, 1.95, False),
    "rho": (0.05, 0.95, False),
    "lam": (0.5, 50.0, True),
    "kp": (1.0, 1000.0, True),
    "kd": (1.0, 100.0, True),
    "boundary": (0.001, 1.0, True),
    "sta_alpha": (1.0, 100.0, True),
    "sta_beta": (1.0, 1000.0, True),
}
MAP_SUMMARY = ("iae", "tv", "t_e")
MAX_CELLS = 16  # per axis
MAX_MAP_WORK = 40_000_000  # cells × joint-steps of one map (144 cells × 10 s at 1 ms on 7 joints = 1e7)


def axis(field: str, low: float, high: float, count: int) -> np.ndarray:
    """``count`` values of ``field`` from ``low`` to ``high`` (log or linear per :data:`GAINS`)."""
    if field not in GAINS:
        raise ValueError(f"gain: must be one of {', '.join(GAINS)}; got {field!r}")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not (2 <= count <= MAX_CELLS):
        raise ValueError(f"grid: must have 2 to {MAX_CELLS} cells per axis, got {count!r}")
    low, high = finite(f"{field} from", low), finite(f"{field} to", high)  # (∞: a map of NaN gains)
    if GAINS[field][2]:
        if not 0 < low < high:
            raise ValueError(f"{field}: the range must satisfy 0 < low < high, got {low:g}, {high:g}")
        return np.geomspace(low, high, count)
    if not low < high:
        raise ValueError(f"{field}: the range must satisfy low < high, got {low:g}, {high:g}")
    return np.linspace(low, high, count)


@dataclass
class GainMap:
    x_field: str
    y_field: str
    x: np.ndarray  # (nx,)
    y: np.ndarray  # (ny,)
    maps: dict[str, np.ndarray]  # MAP_SUMMARY key -> (ny, nx)
    status: np.ndarray  # (ny, nx) of "ok" / "diverged" / "cancelled"
    base: Scenario
    elapsed: float

    def scenario(self, i: int, j: int) -> Scenario:
        """The scenario of row ``i`` (y) and column ``j`` (x)."""
        return with_gains(self.base, self.x_field, float(self.x[j]), self.y_field, float(self.y[i]))

    def best(self, key: str = "iae") -> tuple[int, int]:
        """(row, column) of the lowest value of ``key``."""
        values = np.where(np.isfinite(self.maps[key]), self.maps[key], np.inf)
        i, j = np.unravel_index(int(np.argmin(values)), values.shape)
        return int(i), int(j)

    def on_edge(self, key: str = "iae") -> bool:
        """Whether the best cell of ``key`` lies on the grid's border (the optimum may lie outside:
        extend the range)."""
        i, j = self.best(key)
        ny, nx = self.maps[key].shape
        return i in (0, ny - 1) or j in (0, nx - 1)

    def pareto(self, x_key: str = "iae", y_key: str = "tv") -> list[tuple[int, int]]:
        """The cells no other cell beats on both ``x_key`` and ``y_key`` (lower is better; ∞ cells
        excluded), sorted by ``x_key``: the trade-off front between accuracy and effort."""
        a, b = self.maps[x_key], self.maps[y_key]
        front = pareto_front(a.ravel(), b.ravel())
        return [divmod(int(k), a.shape[1]) for k in front]


def pareto_front(a: np.ndarray, b: np.ndarray) -> list[int]:
    """Indices of the points no other point beats on both ``a`` and ``b`` (lower is better;
    points with a value not finite excluded), sorted by ``a`` (ties: by ``b``, then index)."""
    points = sorted((float(x), float(y), k) for k, (x, y) in enumerate(zip(a, b)) if math.isfinite(x) and math.isfinite(y))
    front, best_b = [], math.inf
    for _, y, k in points:
        if y < best_b:
            front.append(k)
            best_b = y
    return front


def check_axes(x_field: str, y_field: str) -> None:
    """A map needs two different gains."""
    if x_field == y_field:
        raise ValueError("gain: the two axes must be different gains")


def check_map(base: Scenario, x_values, y_values) -> None:
    """``ValueError`` unless a map of these axes around ``base`` fits the budget (cells per axis,
    cells × joint-steps) and the batch engine (no measurement noise)."""
    from ..sim.batch import check_batch

    for name, values in (("x", x_values), ("y", y_values)):
        if not 2 <= len(values) <= MAX_CELLS:
            raise ValueError(f"grid: must have 2 to {MAX_CELLS} cells per axis, got {len(values)} on {name}")
    work = len(x_values) * len(y_values) * base.duration / base.dt * base.dof
    if work > MAX_MAP_WORK:
        raise ValueError(f"grid: cells × duration/dt × joints = {work:.3g} exceeds the gain-map budget of {MAX_MAP_WORK:.0e}; "
                         "use fewer cells or a shorter run")
    check_batch([base])


def with_gains(sc: Scenario, x_field: str, x: float, y_field: str, y: float) -> Scenario:
    return dataclasses.replace(sc, **{x_field: x, y_field: y})


@dataclass
class MapBlock:
    """Some rows of a map: the :data:`MAP_SUMMARY` arrays and the status, (rows, columns) each."""

    maps: dict[str, np.ndarray]
    status: np.ndarray
    elapsed: float


def map_cells(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
              progress: Callable[[float], None] | None = None, cancel: Callable[[], bool] | None = None,
              threads: int = 1) -> MapBlock:
    """The cells of rows ``y_values`` × columns ``x_values`` as one batch, summarised per cell
    (no budget check: :func:`gain_map` and :func:`split_map` check the whole map); ``threads``:
    see :func:`~app.core.sim.batch.simulate_batch`."""
    scenarios = [with_gains(base, x_field, float(x), y_field, float(y)) for y in y_values for x in x_values]
    res = simulate_batch(scenarios, progress=progress, cancel=cancel, threads=threads)
    shape = (len(y_values), len(x_values))
    maps = {key: np.empty(shape) for key in MAP_SUMMARY}
    for cell, (metrics, status) in enumerate(zip(res.metrics, res.status)):
        i, j = divmod(cell, len(x_values))
        summary = over_joints(metrics, status)
        for key in MAP_SUMMARY:
            maps[key][i, j] = summary[key]
    return MapBlock(maps, np.array(res.status).reshape(shape), res.elapsed)


def split_map(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
              parts: int) -> Split:
    """:func:`gain_map` as at most ``parts`` blocks of consecutive rows (as even as can be), each
    weighted by its cells; joined, they give what :func:`gain_map` gives (``elapsed``: the wall
    time of the whole)."""
    check_axes(x_field, y_field)
    check_map(base, x_values, y_values)
    return Split(_row_blocks(base, x_field, x_values, y_field, y_values, parts),
                 functools.partial(_join_rows, base, x_field, x_values, y_field, y_values))


def _row_blocks(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
                parts: int) -> list[tuple[Callable, tuple, float]]:
    """At most ``parts`` :func:`map_cells` calls of consecutive rows (as even as can be), each
    weighted by its cells."""
    bounds = np.linspace(0, len(y_values), min(max(1, parts), len(y_values)) + 1).round().astype(int)
    return [(map_cells, (base, x_field, x_values, y_field, y_values[a:b]), float((b - a) * len(x_values)))
            for a, b in zip(bounds[:-1], bounds[1:])]


def _split_rows(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
                parts: int) -> Split:
    """:func:`map_rows` as at most ``parts`` blocks of its rows, joined into one block."""
    return Split(_row_blocks(base, x_field, x_values, y_field, y_values, parts), _stack_blocks)


def _stack_blocks(blocks: list[MapBlock], elapsed: float) -> MapBlock:
    return MapBlock({key: np.vstack([b.maps[key] for b in blocks]) for key in MAP_SUMMARY},
                    np.vstack([b.status for b in blocks]), elapsed)


@splittable(_split_rows)
def map_rows(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
             progress: Callable[[float], None] | None = None, cancel: Callable[[], bool] | None = None) -> MapBlock:
    """Some rows of a map (a slice of :func:`map_in_slices`, checked with the whole map): one
    batch, or, on an executor with many workers, :func:`_split_rows`'s blocks (the same block)."""
    return map_cells(base, x_field, x_values, y_field, y_values, progress, cancel)


def _join_rows(base: Scenario, x_field: str, x_values: np.ndarray, y_field: str, y_values: np.ndarray,
               blocks: list[MapBlock], elapsed: float) -> GainMap:
    """The :class:`GainMap` of row blocks in order."""
    rows = _stack_blocks(blocks, elapsed)
    return GainMap(x_field, y_field, np.asarray(x_values), np.asarray(y_values), rows.maps, rows.status, base, elapsed)


def map_in_slices(call: Callable[..., object], base: Scenario, x_field: str, x_values: np.ndarray, y_field: str,
                  y_values: np.ndarray, rows: int, progress: Callable[[float], None] | None = None,
                  cancel: Callable[[], bool] | None = None) -> GainMap | None:
    """:func:`gain_map` as consecutive slices of at most ``rows`` rows, one
    ``call(map_rows, base, …, progress=, cancel=)`` each (a runner's call, so that a long job can
    yield its turn between slices: :mod:`app.ui.jobs.turns`), joined in order: the same map bit
    for bit (as :func:`split_map`'s blocks; ``elapsed`` the slices' own times summed: a long job's
    waits between its turns are not the map's). ``progress``
    is told the fraction of the whole map; None if cancelled."""
    check_axes(x_field, y_field)
    check_map(base, x_values, y_values)
    n, step, blocks = len(y_values), max(1, rows), []
    for a in range(0, n, step):
        b = min(n, a + step)
        tell = None if progress is None else (lambda f, *_s, a=a, b=b: progress((a + f * (b - a)) / n))
        part = call(map_rows, base, x_field, x_values, y_field, y_values[a:b], progress=tell, cancel=cancel)
        if part is None or (cancel is not None and cancel()):
            return None
        blocks.append(part)
    return _join_rows(base, x_field, x_values, y_field, y_values, blocks, sum(b.elapsed for b in blocks))


@splittable(split_map)
def gain_map(
    base: Scenario,
    x_field: str,
    x_values: np.ndarray,
    y_field: str,
    y_values: np.ndarray,
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    threads: int = 1,
) -> GainMap:
    """Run the grid (rows: y values, columns: x values) as one batch (an executor with several
    workers runs :func:`split_map`'s blocks instead: the same map). ``threads`` > 1 runs the cells
    on as many threads where the compiled kernel serves (a notebook's choice: the app keeps 1, so
    that a map in the background leaves the other cores to the interactive runs)."""
    check_axes(x_field, y_field)
    check_map(base, x_values, y_values)
    block = map_cells(base, x_field, x_values, y_field, y_values, progress, cancel, threads)
    return _join_rows(base, x_field, x_values, y_field, y_values, [block], block.elapsed)
