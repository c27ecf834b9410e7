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
        self.handles: dict[str, Any] = {}

    def build(self, dof: int) -> None:
        for h in self.handles.values():
            h.remove()
        self.handles = {}
        self.dof = dof
        zero = np.zeros(2)
        x = {"x": uplot.Scale(time=False, auto=True)}
        axes = (uplot.Axis(), uplot.Axis(size=64))  # room for "-0.015"-wide tick labels
        joints = [str(j + 1) for j in range(dof)]
        q_labels = [lab for j in joints for lab in (f"q{j}", f"q{j} ref")]
        specs = {
            "q": ("Joint angle q vs reference q_d (rad)", q_labels, {2 * j + 1 for j in range(dof)}),
            "e": ("Tracking error e = q − q_d (rad)", [f"e{j}" for j in joints], set()),
            "sigma": ("Sliding variable σ", [f"σ{j}" for j in joints], set()),
            "tau": ("Commanded torque τ (N·m)", [f"τ{j}" for j in joints], set()),
        }
        for key, (title, labels, dashed) in specs.items():
            data = (zero,) + (zero,) * len(labels)
            self.handles[key] = self.gui.add_uplot(data, _series(labels, dashed), title=title, scales=x, axes=axes, aspect=1.6)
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

    def update(self, res: Result) -> None:
        if len(res.t) < 2 or self.dof != res.scenario.dof:
            return
        idx = thin(len(res.t))
        t = res.t[idx]
        q = []
        for j in range(self.dof):
            q += [res.q[idx, j], res.q_ref[idx, j]]
        self.handles["q"].data = (t, *q)
        self.handles["e"].data = (t, *(res.e[idx, j] for j in range(self.dof)))
        self.handles["sigma"].data = (t, *(res.sigma[idx, j] for j in range(self.dof)))
        self.handles["tau"].data = (t, *(res.tau_cmd[idx, j] for j in range(self.dof)))
        for j in range(self.dof):
            e, ed = res.e[idx, j], res.ed[idx, j]
            self.handles[f"phase{j}"].data = (e, ed, manifold_for(res.scenario, j, e))
