"""The plots of one session (uPlot): q vs q_d, e, σ, τ and a phase portrait e–ė per joint.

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
            series = (
                uplot.Series(label=f"e{j + 1} (rad)"),
                uplot.Series(label="run", stroke=COLORS[j], width=1.5, points={"show": False}),
                uplot.Series(label="σ = 0", stroke="#888", dash=[6, 4], width=1.0, points={"show": False}),
            )
            self.handles[f"phase{j}"] = self.gui.add_uplot(
                (zero, zero, zero), series, title=f"Phase portrait joint {j + 1}: ė vs e (rad/s)", scales=x,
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
            self.handles[f"phase{j}"].data = (e, ed, manifold_for(res.scenario, j, e))
