"""Live mode's view in the results column: scrolling plots of e, σ and τ over the last
:data:`~app.core.sim.live.WINDOW` s with the events marked (changes grey, kicks and drags red,
target moves purple), its legend, and the rolling metric row."""
from __future__ import annotations

import html
import threading
from typing import Any

import numpy as np
import viser.uplot as uplot

from ...core import WINDOW, Event, Result
from ..views.plots import TITLES, line_series, time_axes
from ..views.series import Overlay, with_overlay
from ..views.style import BAND, COLORS, MARK, PREDICTED, plot_font, swatch

PUSH = "#c62828"  # kicks and drags on the plots, the force arrow
MARKERS = (("change", MARK), ("push", PUSH), ("target", PREDICTED))  # marker series: event kinds
MARKER_LABELS = {label for label, _ in MARKERS}
KIND_OF = {"change": "change", "kick": "push", "drag": "push", "target": "target"}  # event kind -> its marker
LIVE_KINDS = ("e", "sigma", "tau")
SIGNAL = {"e": "e", "sigma": "sigma", "tau": "tau_cmd"}


class LivePlots:
    """Scrolling uPlot charts of e, σ and τ over the last :data:`~app.core.sim.live.WINDOW` s."""

    def __init__(self, gui: Any, tab: Any, order: float):
        self.gui, self.tab, self.order = gui, tab, order
        self.handles: dict[str, Any] = {}
        self.extra: dict[str, list[str]] = {}
        self.dof = 0
        self.lock = threading.Lock()
        with tab:
            self.text = gui.add_html("", order=order, visible=False)
            self.legend = gui.add_html("", order=order + 0.001, visible=False)

    def build(self, dof: int, size: str = "normal", visible: bool = False) -> None:
        with self.lock:
            for h in self.handles.values():
                h.remove()
            self.handles, self.dof = {}, dof
            _, _, width = plot_font(size)
            markers = [(label, color, [2, 3]) for label, color in MARKERS]
            for i, kind in enumerate(LIVE_KINDS):
                title, ylabel, _ = TITLES[kind]
                name = {"e": "e", "sigma": "σ", "tau": "τ"}[kind]
                series = [uplot.Series(label="t (s)")]
                series += [line_series(f"{name}{j + 1}", COLORS[j % len(COLORS)], width) for j in range(dof)]
                extra = markers + ([("band +", BAND, [1, 3]), ("band −", BAND, [1, 3])] if kind != "tau" else [])
                for label, color, dash in extra:
                    series.append(line_series(label, color, 1.2, dash))
                    if label in MARKER_LABELS:  # markers on a scale of their own: y's stays automatic
                        series[-1]["scale"] = "mark"
                self.extra[kind] = [label for label, _, _ in extra]
                with self.tab:
                    self.handles[kind] = self.gui.add_uplot(
                        (np.zeros(2),) * len(series), tuple(series), title=f"Live · {title}, last {WINDOW:g} s",
                        scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True),
                                "mark": uplot.Scale(auto=False, range=(0.0, 1.0))}, axes=time_axes(ylabel, size),
                        height=150 if size == "normal" else 240, legend=uplot.Legend(show=False, live=False),
                        order=self.order + 0.01 + 0.001 * i, visible=visible)
            joints = " ".join(swatch(COLORS[j % len(COLORS)], text=f"joint {j + 1}") for j in range(dof))
            marks = " ".join((swatch(MARK, True, "change"), swatch(PUSH, True, "kick / drag"), swatch(PREDICTED, True, "target"),
                              swatch(BAND, True, "±band")))
            self.legend.content = f'<div class="tsmc-legend tsmc-note">{joints} {marks}</div>'

    def show(self, on: bool) -> None:
        with self.lock:
            for h in (self.text, self.legend, *self.handles.values()):
                h.visible = on

    def update(self, res: Result, events: list[Event]) -> None:
        """Draw the window ``res`` (thinned already: :meth:`app.core.sim.live.LiveRun.window`) with
        ``events`` marked."""
        with self.lock:
            if len(res.t) < 2 or res.scenario.dof != self.dof:
                return
            t = res.t
            times: dict[str, list[float]] = {label: [] for label, _ in MARKERS}
            for e in events:
                times[KIND_OF[e.kind]].append(e.t)
            for kind, handle in self.handles.items():
                curves = [getattr(res, SIGNAL[kind])[:, j] for j in range(self.dof)]
                overlay = Overlay([], [], res.scenario.band if kind != "tau" else None, [], events=times)
                data = with_overlay(t, curves, self.extra[kind], overlay, False)
                signals, extra = data[:1 + self.dof], data[1 + self.dof:]
                handle.data = signals + tuple(_full_height(d) if label in MARKER_LABELS else d
                                              for label, d in zip(self.extra[kind], extra))


def _full_height(marks: np.ndarray) -> np.ndarray:
    """A marker series of :func:`~app.ui.views.series.with_overlay` (pairs of finite samples between NaN)
    as 0 … 1 on the markers' own scale: a vertical line across the whole plot."""
    out = marks.copy()
    ends = np.flatnonzero(np.isfinite(marks))
    out[ends[0::2]], out[ends[1::2]] = 0.0, 1.0
    return out


def event_line(event: Event) -> str:
    """The newest event for the metric row: "t = 4.20 s: changed k2", "t = 6.00 s: kick joint 1 …"."""
    text = f"changed {event.text}" if event.kind == "change" else event.text
    return f"t = {event.t:.2f} s: {text}"


def metric_row(metrics: list[dict], recovery: str, note: str) -> str:
    """The rolling metric row (HTML): per joint IAE and TV over the window, |e| and |σ| now; then
    the recovery after the last disturbance and ``note`` (the newest event). Styled by the page's
    stylesheet (:func:`app.ui.views.style.stylesheet`, as the run's metric row)."""
    head = "".join(f"<th>{h}</th>" for h in ("joint", "IAE", "TV", "|e| now", "|σ| now"))
    rows = "".join(
        f"<tr><td>{j + 1}</td><td>{m['iae']:.3g}</td><td>{m['tv']:.3g}</td><td>{m['e_now']:.2e}</td><td>{m['sigma_now']:.2e}</td></tr>"
        for j, m in enumerate(metrics))
    lines = "<br>".join(html.escape(x) for x in (recovery, note) if x)
    return (f'<div class="tsmc-live"><table><tr>{head}</tr>{rows}</table>'
            f'<div class="tsmc-note">IAE (rad·s) and TV (N·m) over the last {WINDOW:g} s. {lines}</div></div>')
