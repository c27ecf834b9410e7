"""The gain-map tab: sweep two gains in the background, show readable heat maps, load a cell.

Each map (Σ IAE, Σ TV, slowest t_e) is an HTML table (:func:`heat_html`): both axes ticked in
gain units, a colour bar with its range, every cell's value on hover, the current gains
outlined, the best cell starred and a warning when it lies on the grid's edge ("extend the
range"). Under them, the trade-off between accuracy and effort: Σ TV against Σ IAE for every
cell with its Pareto front (uPlot), which also loads a front cell. The map chosen in "Shown in
3D" is laid out as clickable tiles beside the arm: clicking a tile loads those gains. Computation
is :func:`app.core.studies.sweep.gain_map` as a long job of the shared scheduler, in slices of rows
(:func:`~app.core.studies.sweep.map_in_slices`: it takes turns with other long jobs, and can be cancelled).
"""
from __future__ import annotations

import html
import math
from typing import Any, Callable

import numpy as np
import viser.uplot as uplot

from ...core import (GAINS, MAP_SUMMARY, MAX_CELLS, GainMap, Scenario, axis, check_axes, check_map, gain_map,
                     map_in_slices, robot_spec)
from .background import BackgroundView, short
from ..views.callbacks import on

SYMBOLS = {"beta": "β", "gamma": "γ", "rho": "ρ", "lam": "λ", "boundary": "Δ", "sta_alpha": "STA α",
           "sta_beta": "STA β"}  # a gain as the panel names it


def symbol(field: str) -> str:
    """The gain ``field`` as the panel names it ("beta" → "β")."""
    return SYMBOLS.get(field, field)


FIELD_OF = {symbol(field): field for field in GAINS}  # the gain-map dropdowns' options -> fields

TITLES = {"iae": "Σ IAE (rad·s)", "tv": "Σ TV (N·m)", "t_e": "slowest t_e (s)"}
# a perceptual ramp (dark blue → teal → yellow), low = good
RAMP = np.array([[48, 18, 59], [70, 107, 227], [40, 187, 236], [50, 241, 152], [164, 252, 60], [251, 185, 56], [240, 93, 30]], float)
NONE = np.array([170, 170, 170], float)  # ∞: never settled or diverged
TILE = 0.09  # m, size of a 3D tile
# slices of rows a map runs in (a long job's turn ends between slices: app.ui.jobs.turns); few, because
# a slice is one batch and the Python kernel's smaller batches cost more per cell (app.core.studies.sweep);
# with the compiled kernel four slices, or twelve, cost what the whole map costs (bench/bench_turns.py)
MAP_SLICES = 4


def colors(values: np.ndarray) -> np.ndarray:
    """RGB (0-255) per value on a log scale from the map's min to max; grey where not finite."""
    finite = np.isfinite(values) & (values > 0)
    out = np.tile(NONE, values.shape + (1,))
    if finite.any():
        logs = np.log10(values[finite])
        lo, hi = logs.min(), logs.max()
        x = (logs - lo) / (hi - lo) if hi > lo else np.zeros_like(logs)
        pos = x * (len(RAMP) - 1)
        i = np.minimum(pos.astype(int), len(RAMP) - 2)
        f = (pos - i)[:, None]
        out[finite] = RAMP[i] * (1 - f) + RAMP[i + 1] * f
    return out


def _hex(rgb: np.ndarray) -> str:
    return "#" + "".join(f"{int(c):02x}" for c in rgb)


def heat_html(gm: GainMap, key: str, current: tuple[float, float] | None) -> str:
    """The heat map of ``key`` as an HTML table: rows = y gain (top = largest), columns = x gain,
    ticks in gain units, hover values, ``current`` = (x, y) gains outlined, the best cell ★."""
    values = gm.maps[key]
    rgb = colors(values)
    ny, nx = values.shape
    bi, bj = gm.best(key)
    ci = cj = None
    if current is not None:
        cj = int(np.argmin(np.abs(np.log(gm.x) - np.log(current[0])))) if GAINS[gm.x_field][2] else int(np.argmin(np.abs(gm.x - current[0])))
        ci = int(np.argmin(np.abs(np.log(gm.y) - np.log(current[1])))) if GAINS[gm.y_field][2] else int(np.argmin(np.abs(gm.y - current[1])))
    size = f"{max(1.5, min(3.0, 18.0 / nx)):.2f}em"  # cells: large for a coarse grid, ≥ 1.5 em
    rows = []
    for i in range(ny - 1, -1, -1):
        cells = [f"<th>{short(gm.y[i])}</th>"]
        for j in range(nx):
            classes = [c for c, on in (("cur", (i, j) == (ci, cj)), ("best", (i, j) == (bi, bj))) if on]
            tip = f"{symbol(gm.x_field)} = {short(gm.x[j])}, {symbol(gm.y_field)} = {short(gm.y[i])}: {TITLES[key]} = {short(values[i, j])}"
            if gm.status[i, j] != "ok":
                tip += f" ({gm.status[i, j]})"
            mark = "★" if (i, j) == (bi, bj) else ""
            cells.append(f'<td class="{" ".join(classes)}" style="background:{_hex(rgb[i, j])};width:{size};height:{size}" '
                         f'title="{html.escape(tip)}">{mark}</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    ticks = "<tr><th></th>" + "".join(f"<th>{short(x)}</th>" for x in gm.x) + "</tr>"
    finite = values[np.isfinite(values) & (values > 0)]
    span = f"{short(finite.min())} … {short(finite.max())}" if finite.size else "no finite value"
    bar = ("linear-gradient(to right, " + ", ".join(_hex(c) for c in RAMP) + ")")
    edge = ""
    if gm.on_edge(key):
        edge = '<div class="tsmc-note bad">★ is on the edge of the grid: the best gains may lie outside — extend the range.</div>'
    return (f'<div class="tsmc-heat"><b>{TITLES[key]}</b> — rows: {symbol(gm.y_field)} ↑, columns: {symbol(gm.x_field)} →'
            f"<table>{''.join(rows)}{ticks}</table>"
            f'<div class="tsmc-note"><span style="display:inline-block;width:8em;height:0.7em;background:{bar}"></span> '
            f"low (better) → high, log scale: {span}; grey = ∞ (never settled or diverged); ★ best; outlined: the current gains</div>"
            f"{edge}</div>")


class GainMapView(BackgroundView):
    """Controls, heat maps, Pareto front and 3D tiles of the gain map; ``load`` applies a cell."""

    RETRIED = "a slice of rows ran again"  # (its process died mid-slice: the map goes on)

    def __init__(self, gui: Any, scene: Any, load: Callable[[Scenario], None]):
        self.gui, self.scene, self.load = gui, scene, load
        self.map: GainMap | None = None
        self.current: Scenario | None = None  # the scenario the map was made around
        self._tiles: list[Any] = []
        fields = tuple(symbol(f) for f in GAINS)
        self.x_field = gui.add_dropdown("X gain", fields, initial_value="k2")
        self.x_low = gui.add_number("X from", GAINS["k2"][0])
        self.x_high = gui.add_number("X to", GAINS["k2"][1])
        self.y_field = gui.add_dropdown("Y gain", fields, initial_value=symbol("beta"))
        self.y_low = gui.add_number("Y from", GAINS["beta"][0])
        self.y_high = gui.add_number("Y to", GAINS["beta"][1])
        self.size = gui.add_slider("Cells per axis", 3, MAX_CELLS, 1, 12)
        self.shown = gui.add_dropdown("Shown in 3D", tuple(TITLES.values()), initial_value=TITLES["iae"])
        self._controls(
            gui,
            "Run gain map",
            "Sweeps two gains of the current scenario on a grid (all cells in one batch, the current control "
            "mode; in continuous mode Σ TV is the fixed-step value, see the accuracy check). Hover a cell for its "
            "value; click a tile in the 3D view, or a front point below, to load its gains.",
        )
        self.best = gui.add_button("Load the best cell (lowest Σ IAE)", visible=False)
        self.heat = {key: gui.add_html("", visible=False) for key in MAP_SUMMARY}
        self.front_box = gui.add_folder("Accuracy against effort (Pareto front)", visible=False)
        self.front_plot: Any = None
        with self.front_box:
            self.front_pick = gui.add_dropdown("Load a front cell", ("—",), initial_value="—",
                                               hint="the cells no other cell beats on both Σ IAE and Σ TV")
        self.front: list[tuple[int, int]] = []
        for field, low, high in ((self.x_field, self.x_low, self.x_high), (self.y_field, self.y_low, self.y_high)):
            on(field, lambda _e, f=field, lo=low, hi=high: self._defaults(f, lo, hi))
        on(self.shown, lambda _e: self.draw_tiles())
        on(self.best, lambda _e: self.map and self.load(self.map.scenario(*self.map.best("iae"))))
        on(self.front_pick, lambda _e: self._load_front())

    def _defaults(self, field: Any, low: Any, high: Any) -> None:
        low.value, high.value = GAINS[FIELD_OF[field.value]][0], GAINS[FIELD_OF[field.value]][1]

    def job_call(self, base: Scenario) -> tuple[Callable, tuple]:
        """What the scheduler runs (in a worker's child process): :func:`gain_map` of the
        current settings around ``base``, as (function, arguments). ``ValueError`` at once for a
        grid the core refuses (the user hears before anything is queued)."""
        n = int(self.size.value)
        xf, yf = FIELD_OF[self.x_field.value], FIELD_OF[self.y_field.value]
        check_axes(xf, yf)
        x = axis(xf, float(self.x_low.value), float(self.x_high.value), n)
        y = axis(yf, float(self.y_low.value), float(self.y_high.value), n)
        check_map(base, x, y)
        self.current = base
        return gain_map, (base, xf, x, yf, y)

    def driver(self, base: Scenario) -> Callable[[Any, Callable, Callable[[], bool], int], GainMap | None]:
        """The long job: ``drive(runner, progress, cancel, priority)`` computes :meth:`job_call`'s
        map in :data:`MAP_SLICES` slices of rows (at least as many rows per slice as the runner
        runs parts at once), one runner call each: the map's turns end between slices
        (:mod:`app.ui.jobs.turns`). Checked at once, as :meth:`job_call`."""
        _fn, (_base, xf, x, yf, y) = self.job_call(base)

        def drive(runner: Any, progress: Callable, cancel: Callable[[], bool], priority: int) -> GainMap | None:
            rows = max(runner.parts(), math.ceil(len(y) / MAP_SLICES))
            call = lambda fn, *a, **kw: runner.call(fn, *a, priority=priority, **kw)  # noqa: E731
            return map_in_slices(call, base, xf, x, yf, y, rows=rows, progress=progress, cancel=cancel)

        return drive

    def show(self, gm: GainMap) -> None:
        """Heat maps, front, summary and tiles of ``gm``; ``self.map`` is set last (tests wait for it)."""
        base = self.current or gm.base
        current = (_gain(base, gm.x_field), _gain(base, gm.y_field))
        for key, handle in self.heat.items():
            handle.content = heat_html(gm, key, current)
            handle.visible = True
        self._draw_front(gm)
        i, j = gm.best("iae")
        self.stopped(
            f"**{symbol(gm.y_field)}** (rows, {short(gm.y[0])} → {short(gm.y[-1])}) × **{symbol(gm.x_field)}** "
            f"(columns, {short(gm.x[0])} → {short(gm.x[-1])}): {gm.maps['iae'].size} runs in {gm.elapsed:.1f} s. "
            f"Best Σ IAE {short(gm.maps['iae'][i, j])} at {symbol(gm.x_field)} = {short(gm.x[j])}, {symbol(gm.y_field)} = {short(gm.y[i])}"
            + (" — on the edge of the grid: extend the range" if gm.on_edge("iae") else "")
            + f"; {int((gm.status != 'ok').sum())} cells diverged."
        )
        self.best.visible = True
        self.draw_tiles(gm)
        self.map = gm

    def _draw_front(self, gm: GainMap) -> None:
        """Σ TV against Σ IAE for every finite cell (points) and the Pareto front (a line)."""
        if self.front_plot is not None:
            self.front_plot.remove()
            self.front_plot = None
        cells = [(float(gm.maps["iae"][i, j]), float(gm.maps["tv"][i, j]), i, j) for i in range(gm.maps["iae"].shape[0])
                 for j in range(gm.maps["iae"].shape[1]) if np.isfinite(gm.maps["iae"][i, j]) and np.isfinite(gm.maps["tv"][i, j])]
        self.front = gm.pareto("iae", "tv")
        if len(cells) < 2:
            self.front_box.visible = False
            return
        cells.sort()
        on_front = {(i, j) for i, j in self.front}
        data = front_series(np.array([c[0] for c in cells]), np.array([c[1] for c in cells]),
                            np.array([(c[2], c[3]) in on_front for c in cells]))
        dots = {"show": True, "size": 5, "stroke": "#888", "fill": "#fff"}
        series = (uplot.Series(label="Σ IAE (rad·s)"),  # width 0: points only, no line between the cells
                  uplot.Series(label="cells: Σ TV (N·m)", stroke="#888", width=0, points=dots),
                  uplot.Series(label="Pareto front", stroke="#e4572e", width=2, points={"show": False}),
                  uplot.Series(label="front cells", stroke="#e4572e", width=0, points={**dots, "size": 7, "stroke": "#e4572e"}))
        with self.front_box:  # this runs in a worker thread: say where the plot goes
            self.front_plot = self.gui.add_uplot(
                data, series, title="Σ TV against Σ IAE (log scales; lower left is better)",
                scales={"x": uplot.Scale(time=False, distr=3, log=10), "y": uplot.Scale(distr=3, log=10)},
                axes=(uplot.Axis(label="Σ IAE (rad·s)"), uplot.Axis(label="Σ TV (N·m)", size=70)), aspect=1.3,
                legend=uplot.Legend(live=False),  # names only: no "--" value placeholders
                order=self.front_pick.order - 0.5,
            )
        labels = [f"Σ IAE {short(gm.maps['iae'][i, j])}, Σ TV {short(gm.maps['tv'][i, j])}: "
                  f"{symbol(gm.x_field)} = {short(gm.x[j])}, {symbol(gm.y_field)} = {short(gm.y[i])}" for i, j in self.front]
        self.front_pick.options = ("—", *labels)
        self.front_pick.value = "—"
        self.front_box.visible = True

    def _load_front(self) -> None:
        value, gm = self.front_pick.value, self.map
        if value == "—" or gm is None or value not in self.front_pick.options:
            return
        i, j = self.front[list(self.front_pick.options).index(value) - 1]
        self.load(gm.scenario(i, j))

    def draw_tiles(self, gm: GainMap | None = None) -> None:
        """Lay the chosen map out as clickable tiles in the x-z plane, left of the robot."""
        for tile in self._tiles:
            tile.remove()
        self._tiles = []
        gm = gm if gm is not None else self.map
        if gm is None:
            return
        key = {v: k for k, v in TITLES.items()}[self.shown.value]
        rgb = colors(gm.maps[key])
        ny, nx = rgb.shape[:2]
        x0, z0 = -0.6 - nx * TILE, robot_spec(gm.base.robot).floor_z + 0.1
        for i in range(ny):
            for j in range(nx):
                tile = self.scene.add_box(
                    f"/gainmap/c{i}_{j}", dimensions=(TILE * 0.92, 0.02, TILE * 0.92),
                    color=tuple(int(c) for c in rgb[i, j]), position=(x0 + j * TILE, 0.3, z0 + i * TILE),
                )
                on(tile, lambda _e, i=i, j=j: self.load(gm.scenario(i, j)))
                self._tiles.append(tile)
        self._tiles.append(self.scene.add_label("/gainmap/x", f"{symbol(gm.x_field)} →", position=(x0 + nx * TILE / 2, 0.3, z0 - 0.08)))
        self._tiles.append(self.scene.add_label("/gainmap/y", f"{symbol(gm.y_field)} ↑", position=(x0 - 0.12, 0.3, z0 + ny * TILE / 2)))
        self._tiles.append(self.scene.add_label("/gainmap/title", TITLES[key], position=(x0 + nx * TILE / 2, 0.3, z0 + ny * TILE + 0.05)))

    def clear(self) -> None:
        """No map on show (another robot: its maps do not apply)."""
        self.forget()
        self.map = None
        for tile in self._tiles:
            tile.remove()
        self._tiles = []
        for handle in self.heat.values():
            handle.visible = False
        if self.front_plot is not None:
            self.front_plot.remove()
            self.front_plot = None
        self.front_box.visible = False
        self.best.visible = False


def front_series(x: np.ndarray, tv: np.ndarray, on_front: np.ndarray) -> tuple[np.ndarray, ...]:
    """The front plot's data over the cells' Σ IAE ``x`` (sorted): every cell's Σ TV, the front's
    line and the front's cells. On a log scale uPlot draws a NaN at the axis, so a line series
    has none: the front's line is interpolated (log-log) between its cells at the other cells' x,
    and held at its last cell's Σ TV beyond it (the edge of what the front dominates); the
    series of points alone (width 0) keep their NaN where they have no point."""
    fx, fy = np.log10(x[on_front]), np.log10(tv[on_front])
    line = 10 ** np.interp(np.log10(x), fx, fy)  # (np.interp holds the end values outside fx)
    return x, tv, line, np.where(on_front, tv, np.nan)


def _gain(sc: Scenario, field: str) -> float:
    value = getattr(sc, field)
    return float(value[0]) if isinstance(value, tuple) else float(value)

