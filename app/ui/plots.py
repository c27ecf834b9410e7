"""The plots of one session (uPlot): q vs q_d, e, σ, τ and a phase portrait e–ė per joint
(in compare mode with B dashed, and each case's surface σ = 0).

Every series is thinned to at most :data:`MAX_POINTS` samples (min/max-preserving would be
nicer for chattering; a uniform stride keeps the payload ≈ 8 B × points × series).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import viser.uplot as uplot

from ..core import Result
from ..core.metrics import manifold_for

MAX_POINTS = 400
COLORS = ("#e4572e", "#2e86ab", "#3bb273", "#7768ae", "#f0a202", "#17becf", "#8c564b")


def thin(k: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` samples out of ``k``, first and last included."""
    if k <= max_points:
        return np.arange(k)
    return np.unique(np.linspace(0, k - 1, max_points).astype(int))


def _on(t: np.ndarray, res: Result | None, name: str, j: int) -> np.ndarray:
    """Signal ``name`` of joint ``j`` of ``res`` at times ``t`` (held last value; 0 if no run)."""
    if res is None or len(res.t) == 0:
        return np.zeros_like(t)
    return np.interp(t, res.t, getattr(res, name)[:, j])


def _series(labels: list[str], dashed: set[int] = frozenset()) -> tuple:
    out = [uplot.Series(label="t (s)")]
    for i, label in enumerate(labels):
        s = uplot.Series(label=label, stroke=COLORS[(i // (2 if dashed else 1)) % len(COLORS)], width=1.5)
        if i in dashed:
            s["dash"] = [6, 4]
        out.append(s)
    return tuple(out)


class Plots:
    """uPlot handles in a GUI container; rebuilt when the number of joints changes."""

    def __init__(self, gui: Any):
        self.gui = gui
        self.dof = 0
        self.compare = False
        self.handles: dict[str, Any] = {}

    def build(self, dof: int, compare: bool = False) -> None:
        """Plots for ``dof`` joints; with ``compare`` every curve of case B is added, dashed."""
        for h in self.handles.values():
            h.remove()
        self.handles = {}
        self.dof, self.compare = dof, compare
        zero = np.zeros(2)
        x = {"x": uplot.Scale(time=False, auto=True)}
        axes = (uplot.Axis(), uplot.Axis(size=64))  # room for "-0.015"-wide tick labels
        joints = [str(j + 1) for j in range(dof)]
        second = "B" if compare else "ref"  # the dashed partner of each joint's curve
        pair = lambda name: [lab for j in joints for lab in (f"{name}{j}" + (" A" if compare else ""), f"{name}{j} {second}")]  # noqa: E731
        single = lambda name: pair(name) if compare else [f"{name}{j}" for j in joints]  # noqa: E731
        dashed = {2 * j + 1 for j in range(dof)}
        specs = {
            "q": ("Joint angle q (rad): " + ("A solid, B dashed" if compare else "dashed: reference q_d"), pair("q"), dashed),
            "e": ("Tracking error e = q − q_d (rad)", single("e"), dashed if compare else set()),
            "sigma": ("Sliding variable σ", single("σ"), dashed if compare else set()),
            "tau": ("Commanded torque τ (N·m)", single("τ"), dashed if compare else set()),
        }
        for key, (title, labels, dash) in specs.items():
            data = (zero,) + (zero,) * len(labels)
            self.handles[key] = self.gui.add_uplot(data, _series(labels, dash), title=title, scales=x, axes=axes, aspect=1.6)
        for j in range(dof):
            line = lambda label, color, dash=None, width=1.5: uplot.Series(  # noqa: E731
                label=label, stroke=color, width=width, points={"show": False}, **({"dash": dash} if dash else {}))
            if compare:  # A and B share the x array: concatenated, each NaN where the other is
                series = (uplot.Series(label=f"e{j + 1} (rad)"), line("A", COLORS[j]), line("B", COLORS[j], [6, 4]),
                          line("σ = 0 (A)", "#888", [2, 3], 1.0), line("σ = 0 (B)", "#bbb", [8, 4], 1.0))
            else:
                series = (uplot.Series(label=f"e{j + 1} (rad)"), line("run", COLORS[j]), line("σ = 0", "#888", [6, 4], 1.0))
            self.handles[f"phase{j}"] = self.gui.add_uplot(
                (zero,) * len(series), series, title=f"Phase portrait joint {j + 1}: ė vs e (rad/s)", scales=x,
                axes=axes, aspect=1.3, cursor={"show": False},
            )

    def update(self, res: Result, other: Result | None = None) -> None:
        """Show ``res`` (case A); in compare mode ``other`` is case B (resampled onto A's time)."""
        if len(res.t) < 2 or self.dof != res.scenario.dof:
            return
        idx = thin(len(res.t))
        t = res.t[idx]
        n = self.dof
        if self.compare:
            b = lambda name, j: _on(t, other, name, j)  # noqa: E731
            partner = {"q": b, "e": b, "sigma": b, "tau_cmd": b}
        else:
            partner = {"q": lambda name, j: res.q_ref[idx, j]}
        for key, name in (("q", "q"), ("e", "e"), ("sigma", "sigma"), ("tau", "tau_cmd")):
            series = []
            for j in range(n):
                series.append(getattr(res, name)[idx, j])
                if name in partner:
                    series.append(partner[name](name, j))
            self.handles[key].data = (t, *series)
        for j in range(self.dof):
            e, ed = res.e[idx, j], res.ed[idx, j]
            handle = self.handles[f"phase{j}"]
            if not self.compare:
                handle.data = (e, ed, manifold_for(res.scenario, j, e))
                continue
            data = phase_pair(res, other, j, idx)
            handle.scales = {"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=False, range=y_range(data[1:]))}
            handle.data = data


def phase_pair(a: Result, b: Result | None, j: int, idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """Phase-portrait data of joint ``j`` for A and B on one x array: x = (e_A, e_B), series A =
    (ė_A, NaN…), B = (NaN…, ė_B) and each surface σ = 0 over x, NaN at the junction (no chord).
    B (thinned to ≤ MAX_POINTS samples) may be None: then only A is shown."""
    e_a, ed_a = a.e[idx, j], a.ed[idx, j]
    if b is not None and len(b.t) >= 2:
        k = thin(len(b.t))
        e_b, ed_b = b.e[k, j], b.ed[k, j]
    else:
        e_b = ed_b = np.zeros(0)
    x = np.concatenate([e_a, e_b])
    gap_a, gap_b = np.full(len(e_a), np.nan), np.full(len(e_b), np.nan)
    surf_a = manifold_for(a.scenario, j, x)
    surf_b = manifold_for(b.scenario, j, x) if len(e_b) else np.full(len(x), np.nan)
    if len(e_b):
        surf_a[len(e_a)] = surf_b[len(e_a)] = np.nan
    return x, np.concatenate([ed_a, gap_b]), np.concatenate([gap_a, ed_b]), surf_a, surf_b


def y_range(series: tuple[np.ndarray, ...], pad: float = 0.05) -> tuple[float, float]:
    """(low, high) over the finite values of ``series``, padded by ``pad`` of the span: uPlot's
    automatic range fails on NaN, which the compare-mode phase portraits use as gaps."""
    values = np.concatenate([v[np.isfinite(v)] for v in series])
    if values.size == 0:
        return -1.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span
