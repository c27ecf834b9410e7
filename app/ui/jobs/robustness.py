"""The robustness tab: Monte Carlo over the uncertainty and noise seeds, per controller.

Shows, per chosen controller, the distribution of Σ IAE and of the slowest t_e over the same
random cases (:mod:`app.core.studies.montecarlo`) as a table (median, quartiles, 95th percentile, max,
share of runs that settle) and as histograms (stepped outlines, lightly filled, on log-spaced bins). The runs
go to dask (a LocalCluster, or the ``--scheduler`` the server was started with).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import viser.uplot as uplot

from ...core import CONTROLLERS, Scenario, Study, check_study, equal_effort, study, switch_controller
from .background import BackgroundView, short
from ..views.boxes import add_whole, whole
from ..views.style import COLORS

BINS = 24


def histogram(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Counts of the finite ``values`` in the bins between ``edges``."""
    return np.histogram(values[np.isfinite(values)], bins=edges)[0].astype(float)


def steps(edges: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outline of a histogram as a line: x = e0, e0, e1, e1, …, eN, eN and y = 0, c0, c0, c1,
    …, c_{N−1}, 0 (x never decreases, so every controller's outline shares one x array)."""
    return np.repeat(edges, 2), np.concatenate([[0.0], np.repeat(counts, 2), [0.0]])


def log_edges(studies: Study, key: str) -> np.ndarray:
    allv = np.concatenate([studies.values(label, key) for label in studies.labels])
    fin = allv[np.isfinite(allv) & (allv > 0)]
    if fin.size == 0:
        return np.geomspace(1e-3, 1.0, BINS + 1)
    lo, hi = fin.min(), fin.max()
    return np.geomspace(lo, hi * 1.0001 if hi > lo else lo * 10, BINS + 1)


class RobustnessView(BackgroundView):
    def __init__(self, gui: Any):
        self.gui = gui
        self.study: Study | None = None
        self.pick = {key: gui.add_checkbox(title, key in ("tsm", "smc")) for key, title in CONTROLLERS.items()}
        self.count = gui.add_slider("Cases", 10, 2000, 10, 100)
        self.u_max = gui.add_slider("u up to", 0.0, 2.0, 0.1, 2.0)
        self.seed = add_whole(gui, "Study seed")
        self._controls(
            gui,
            "Run study",
            "Each case draws u in [0, u_max], which bounds of eq. (17)/(19) are hit and a noise seed; "
            "every chosen controller runs on the same cases (its gains from the panel). Runs go to dask.",
        )
        self.equal = gui.add_dropdown("Controllers' effort", ("as set", "equal peak |τ|", "equal RMS τ"), initial_value="as set",
                                      hint="scale every controller's gains to the first one's torque on the base case before the study")
        self.table = gui.add_markdown("")
        self.box = gui.add_folder("Distributions", visible=False)  # the histograms (added from a worker thread)
        self.plots: list[Any] = []

    def runner(self, base: Scenario, client: Callable[[], Any]) -> Callable:
        chosen = {CONTROLLERS[k]: switch_controller(base, k) for k, box in self.pick.items() if box.value}
        if not chosen:
            raise ValueError("controllers: tick at least one")
        count, u_max, seed = int(self.count.value), float(self.u_max.value), whole(self.seed.value, "study seed")
        effort = {"equal peak |τ|": "peak", "equal RMS τ": "rms"}.get(self.equal.value)
        check_study(base, chosen, count)  # the budget, before anything is queued

        def run(progress: Callable[[float], None], cancel: Callable[[], bool]) -> Study:
            matched = equal_effort(chosen, effort) if effort else chosen
            return study(base, matched, count, seed, u_max, client=client(), progress=progress, cancel=cancel)

        return run

    def clear(self) -> None:
        """No study on show (another robot: its studies do not apply)."""
        self.forget()
        self.study = None
        self.table.content = ""
        self._remove_plots()
        self.box.visible = False

    def _remove_plots(self) -> None:
        for p in self.plots:
            p.remove()
        self.plots = []

    def show(self, st: Study) -> None:
        """Table and histograms of ``st``; ``self.study`` is set last (tests wait for it)."""
        lines = ["| controller | Σ IAE median [q1, q3] | IAE p95 | IAE max | t_e median | settled |", "|---|---|---|---|---|---|"]
        for label in st.labels:
            a, t = st.stats(label, "iae"), st.stats(label, "t_e")
            lines.append(f"| {label} | {short(a['median'])} [{short(a['q1'])}, {short(a['q3'])}] | {short(a['p95'])} | "
                         f"{short(a['max'])} | {short(t['median'])} | {100 * t['finite']:.0f} % |")
        self.table.content = "\n".join(lines)
        self._remove_plots()
        for key, title in (("iae", "Σ IAE (rad·s), log bins: how many cases"), ("t_e", "slowest t_e (s), log bins (∞ not shown)")):
            edges = log_edges(st, key)
            series = [uplot.Series(label=key)] + [
                uplot.Series(label=label, stroke=COLORS[i % len(COLORS)], fill=COLORS[i % len(COLORS)] + "26", width=2,
                             points={"show": False})
                for i, label in enumerate(st.labels)
            ]
            outlines = [steps(edges, histogram(st.values(label, key), edges)) for label in st.labels]
            data = (outlines[0][0], *(y for _, y in outlines))
            with self.box:  # this runs in a worker thread: say where the plot goes
                self.plots.append(self.gui.add_uplot(data, tuple(series), title=title, aspect=1.5,
                                                     scales={"x": uplot.Scale(time=False, distr=3)}))
        self.box.visible = True
        self.stopped(f"{len(st.cases)} cases × {len(st.labels)} controllers done.")
        self.study = st
