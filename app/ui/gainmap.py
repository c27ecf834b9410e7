"""The gain-map tab of a session: sweep two gains in the background, show heat maps, load a cell.

The three maps (Σ IAE, Σ TV, slowest t_e) are GUI images; the map chosen in "Shown in 3D" is
also laid out as clickable tiles beside the arm: clicking a tile loads those gains into the
panel (and runs them). Computation is :func:`app.core.sweep.gain_map`, as a ``sweep`` job of the
shared scheduler, so it waits its turn and can be cancelled.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..core import Scenario, robot_spec
from ..core.sweep import GAINS, SUMMARY, GainMap, axis, check_axes, gain_map
from .background import BackgroundView, short

TITLES = {"iae": "Σ IAE (rad·s)", "tv": "Σ TV (N·m)", "t_e": "slowest t_e (s)"}
# a perceptual ramp (dark blue → teal → yellow), low = good
RAMP = np.array([[48, 18, 59], [70, 107, 227], [40, 187, 236], [50, 241, 152], [164, 252, 60], [251, 185, 56], [240, 93, 30]], float)
NONE = np.array([170, 170, 170], float)  # ∞: never settled or diverged
WIDTH = 240  # px, width of a heat-map image whatever the number of cells
TILE = 0.09  # m, size of a 3D tile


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


def heat_image(values: np.ndarray) -> np.ndarray:
    """A uint8 RGB image of square cells (≈ WIDTH px wide), the lowest y row at the bottom, thin grid."""
    px = max(4, WIDTH // max(values.shape[1], 1))
    rgb = colors(values)[::-1]
    img = np.repeat(np.repeat(rgb, px, axis=0), px, axis=1)
    img[::px, :, :] = 255
    img[:, ::px, :] = 255
    return img.astype(np.uint8)


def ramp_image(height: int = 12) -> np.ndarray:
    """The colour scale as a WIDTH × height strip, low (left) → high (right)."""
    x = np.linspace(0.0, 1.0, WIDTH) * (len(RAMP) - 1)
    i = np.minimum(x.astype(int), len(RAMP) - 2)
    f = (x - i)[:, None]
    row = RAMP[i] * (1 - f) + RAMP[i + 1] * f
    return np.repeat(row[None], height, axis=0).astype(np.uint8)


def legend(values: np.ndarray) -> str:
    """The ends of a map's colour scale: its lowest and highest finite value, and the ∞ count."""
    finite = values[np.isfinite(values) & (values > 0)]
    never = int((~np.isfinite(values)).sum())
    span = f"{short(finite.min())} (left of the scale) … {short(finite.max())} (right)" if finite.size else "no finite value"
    return f"{span}, log scale" + (f"; {never} grey cell{'s' * (never != 1)} = ∞" if never else "")


class GainMapView(BackgroundView):
    """Controls, images and 3D tiles of the gain map; ``load`` applies a cell's scenario."""

    def __init__(self, gui: Any, scene: Any, load: Callable[[Scenario], None]):
        self.gui, self.scene, self.load = gui, scene, load
        self.map: GainMap | None = None
        self._tiles: list[Any] = []
        fields = tuple(GAINS)
        self.x_field = gui.add_dropdown("X gain", fields, initial_value="k2")
        self.x_low = gui.add_number("X from", GAINS["k2"][0])
        self.x_high = gui.add_number("X to", GAINS["k2"][1])
        self.y_field = gui.add_dropdown("Y gain", fields, initial_value="beta")
        self.y_low = gui.add_number("Y from", GAINS["beta"][0])
        self.y_high = gui.add_number("Y to", GAINS["beta"][1])
        self.size = gui.add_slider("Cells per axis", 3, 16, 1, 12)
        self.shown = gui.add_dropdown("Shown in 3D", tuple(TITLES.values()), initial_value=TITLES["iae"])
        self._controls(
            gui,
            "Run gain map",
            "Sweeps two gains of the current scenario on a grid, all cells in one batch. "
            "Colours: log scale, dark = low (better); grey = ∞ (never settled, or diverged). "
            "Click a tile in the 3D view to load its gains.",
        )
        self.best = gui.add_button("Load the best cell (lowest Σ IAE)", visible=False)
        self.ramp = gui.add_image(ramp_image(), label="Colour scale: low → high", visible=False)
        self.images, self.legends = {}, {}
        for key in SUMMARY:
            self.images[key] = gui.add_image(np.zeros((2, 2, 3), np.uint8), label=TITLES[key], visible=False)
            self.legends[key] = gui.add_markdown("", visible=False)
        for field, low, high in ((self.x_field, self.x_low, self.x_high), (self.y_field, self.y_low, self.y_high)):
            field.on_update(lambda _e, f=field, lo=low, hi=high: self._defaults(f, lo, hi))
        self.shown.on_update(lambda _e: self.draw_tiles())
        self.best.on_click(lambda _e: self.map and self.load(self.map.scenario(*self.map.best("iae"))))

    def _defaults(self, field: Any, low: Any, high: Any) -> None:
        low.value, high.value = GAINS[field.value][0], GAINS[field.value][1]

    def job_call(self, base: Scenario) -> tuple[Callable, tuple]:
        """What the scheduler runs (in a worker's child process): :func:`gain_map` of the
        current settings around ``base``, as (function, arguments)."""
        n = int(self.size.value)
        xf, yf = self.x_field.value, self.y_field.value
        check_axes(xf, yf)  # before queueing: the user hears at once
        x = axis(xf, float(self.x_low.value), float(self.x_high.value), n)
        y = axis(yf, float(self.y_low.value), float(self.y_high.value), n)
        return gain_map, (base, xf, x, yf, y)

    def show(self, gm: GainMap) -> None:
        """Images, summary and tiles of ``gm``; ``self.map`` is set last (tests wait for it)."""
        for key, image in self.images.items():
            image.image = heat_image(gm.maps[key])
            self.legends[key].content = legend(gm.maps[key])
            image.visible = self.legends[key].visible = True
        self.ramp.visible = True
        i, j = gm.best("iae")
        best = gm.maps["iae"][i, j]
        self.stopped(
            f"**{gm.y_field}** (rows, {short(gm.y[0])} → {short(gm.y[-1])}, bottom → top) × **{gm.x_field}** "
            f"(columns, {short(gm.x[0])} → {short(gm.x[-1])}, left → right): {gm.maps['iae'].size} runs in "
            f"{gm.elapsed:.1f} s. Best Σ IAE {short(best)} at {gm.x_field} = {short(gm.x[j])}, {gm.y_field} = {short(gm.y[i])}; "
            f"{int((gm.status != 'ok').sum())} cells diverged."
        )
        self.best.visible = True
        self.draw_tiles(gm)
        self.map = gm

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
                tile.on_click(lambda _e, i=i, j=j: self.load(gm.scenario(i, j)))
                self._tiles.append(tile)
        self._tiles.append(self.scene.add_label("/gainmap/x", f"{gm.x_field} →", position=(x0 + nx * TILE / 2, 0.3, z0 - 0.08)))
        self._tiles.append(self.scene.add_label("/gainmap/y", f"{gm.y_field} ↑", position=(x0 - 0.12, 0.3, z0 + ny * TILE / 2)))
        self._tiles.append(self.scene.add_label("/gainmap/title", TITLES[key], position=(x0 + nx * TILE / 2, 0.3, z0 + ny * TILE + 0.05)))

    def clear(self) -> None:
        self.map = None
        for tile in self._tiles:
            tile.remove()
        self._tiles = []
        for key, image in self.images.items():
            image.visible = self.legends[key].visible = False
        self.ramp.visible = False
        self.best.visible = False
