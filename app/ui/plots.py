"""The plots of one tab (uPlot): e, σ, τ and q against time, and a phase portrait e–ė per joint.

What each plot carries, so that it teaches (issue "plots that teach"): axis labels with units;
the ±band of t_σ and t_e (grey, dotted); vertical markers at the measured t_σ / t_e (grey) and the
predicted ones (purple, :mod:`app.core.studies.theory`); each joint's predicted ultimate bound (its colour,
dashed, from where the run has entered it for good);
the effort limits on τ when the arm saturates; in compare mode case B dashed. The log view plots
log₁₀|e| and log₁₀|σ| on a linear axis (finite time shows as a plunge, exponential decay as a
straight slope; uPlot's own log axis labels small values "0").

uPlot draws every series over one shared x array, so a vertical marker at time m is two extra
samples at x = m (the other series interpolated there) holding (y_min, y_max) in the marker
series and NaN elsewhere; NaN also separates the markers of several joints in one series.
Every series is thinned to at most :data:`MAX_POINTS` samples (≈ 8 bytes × points × series).
"""
from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import viser.uplot as uplot

from ..core import Result, manifold_for
from ..core import thin as thin_indices
from .style import BAND, COLORS, MARK, PREDICTED, plot_font, swatch

MAX_POINTS = 400
LOG_FLOOR = 1e-10  # |e|, |σ| below this are drawn at it on the log scale
KINDS = ("e", "sigma", "tau", "q")
TITLES = {
    "e": ("Tracking error e = q − q_d", "e (rad)", "log₁₀ |e| (rad)"),
    "sigma": ("Sliding variable σ", "σ (rad)", "log₁₀ |σ| (rad)"),
    "tau": ("Torque τ of the actuators", "τ (N·m)", "τ (N·m)"),
    "q": ("Joint angle q and reference q_d (dashed)", "q (rad)", "q (rad)"),
}


def thin(k: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` (default :data:`MAX_POINTS`) samples out of ``k``
    (:func:`app.core.sim.simulate.thin`)."""
    return thin_indices(k, max_points)


@dataclass
class Overlay:
    """What a plot draws besides the signals: marker times per joint, horizontal levels."""

    measured: list[float]  # measured t_σ or t_e per joint (∞ = none)
    predicted: list[float]  # predicted ones (∞ or NaN = none)
    band: float | None
    bound: list[float]  # predicted |e| bound per joint (∞ / NaN = none)
    limits: list[float] | None = None  # effort limits (τ plot, when saturating)
    events: dict[str, list[float]] = field(default_factory=dict)  # marker label -> its times (live mode)


def line_series(label: str, color: str, width: float, dash: list[int] | None = None) -> uplot.Series:
    s = uplot.Series(label=label, stroke=color, width=width, points={"show": False})
    if dash:
        s["dash"] = dash
    return s


def time_axes(ylabel: str, size: str) -> tuple[uplot.Axis, uplot.Axis]:
    font, label_font, _ = plot_font(size)
    return (uplot.Axis(label="t (s)", font=font, labelFont=label_font, labelSize=22),
            uplot.Axis(label=ylabel, font=font, labelFont=label_font, size=70, labelSize=22,
                       space=18 if size == "normal" else 26))  # px between y ticks: 3 or more on a 125 px plot


def legend_html(dof: int, compare: bool) -> str:
    """One legend for the e, σ and τ plots (their own legends would take two lines each)."""
    joints = " ".join(swatch(COLORS[j % len(COLORS)], text=f"joint {j + 1}") for j in range(dof))
    if compare:
        joints += " " + swatch("#666", text="A") + " " + swatch("#666", dashed=True, text="B")
    marks = " ".join((swatch(MARK, True, "t measured"), swatch(PREDICTED, True, "predicted"),
                      swatch(BAND, True, "±band"), swatch("#777", True, "±bound (per joint, once reached)"), swatch("#b00020", True, "τ limit")))
    return f'<div class="tsmc-legend tsmc-note">{joints} {marks}</div>'


def signal_labels(kind: str, dof: int, compare: bool) -> list[str]:
    """The legend of a signal plot's curves (no "--" placeholders: every label names a curve)."""
    name = {"e": "e", "sigma": "σ", "tau": "τ", "q": "q"}[kind]
    out = []
    for j in range(dof):
        out.append(f"{name}{j + 1}" + (" A" if compare else ""))
        if compare:
            out.append(f"{name}{j + 1} B")
        elif kind == "q":
            out.append(f"q_d{j + 1}")
    return out


class Plots:
    """uPlot handles in a GUI container; rebuilt when the joints, compare mode, log scale or
    size change (:meth:`build`), refreshed with :meth:`update`."""

    def __init__(self, gui: Any):
        self.gui = gui
        self.dof = 0
        self.compare = False
        self.log = False
        self.size = "normal"
        self.handles: dict[str, Any] = {}
        self.extra: dict[str, list[str]] = {}  # plot -> the labels of its overlay series
        self.order: tuple[str, ...] = KINDS
        self.height: int | None = None
        self.hidden = False  # live mode shows its own plots in their place
        self.zoom: float | None = None  # s: the time plots show [0, zoom] only (every sample there), None: the run
        self.lock = threading.RLock()  # builds (GUI threads) and updates (workers) do not overlap

    def set_hidden(self, hidden: bool) -> None:
        """Hide the plots (live mode) or show them again; a rebuild keeps the setting."""
        with self.lock:
            self.hidden = hidden
            for h in self.handles.values():
                if not h._impl.removed:
                    h.visible = not hidden

    def build(self, dof: int, compare: bool = False, log: bool | None = None, size: str | None = None,
              order: tuple[str, ...] | None = None, highlight: tuple[str, ...] = (), first: float = 0.0,
              where: Callable[[str], Any] | None = None, height: int | None = None) -> None:
        """Plots for ``dof`` joints; with ``compare`` every curve of case B is added, dashed;
        ``order`` puts some plots first; ``highlight`` marks a lesson's plots in their title;
        ``first`` is the GUI order of the first plot (the others follow); ``where(name)`` is the
        container a plot goes in (a context manager; default: the caller's); ``height`` (px) that of
        every plot (default: by size)."""
        with self.lock:
            self.height = height
            self._build(dof, compare, log, size, order, highlight, first, where or (lambda _name: contextlib.nullcontext()))

    def _build(self, dof: int, compare: bool, log: bool | None, size: str | None, order: tuple[str, ...] | None,
               highlight: tuple[str, ...], first: float, place: Callable[[str], Any]) -> None:
        for h in self.handles.values():
            if not h._impl.removed:  # the second results column may have taken it along
                h.remove()
        self.handles, self.extra = {}, {}
        self.dof, self.compare = dof, compare
        self.log = self.log if log is None else log
        self.size = self.size if size is None else size
        self.order = order or KINDS
        _, _, width = plot_font(self.size)
        for kind in self.order:
            title, ylabel, log_label = TITLES[kind]
            logged = self.log and kind in ("e", "sigma")
            labels = signal_labels(kind, dof, compare)
            series = [uplot.Series(label="t (s)")]
            for i, label in enumerate(labels):
                j = i // 2 if (compare or kind == "q") else i
                dashed = (compare or kind == "q") and i % 2 == 1
                series.append(line_series(label, COLORS[j % len(COLORS)], width, [6, 4] if dashed else None))
            extra = self._overlay_labels(kind, logged, dof)
            for label, color, dash in extra:
                series.append(line_series(label, color, 1.2, dash))
            self.extra[kind] = [label for label, _, _ in extra]
            scales = {"x": uplot.Scale(time=False, auto=True)}
            zero = np.zeros(2)
            mark = "▶ " if kind in highlight else ""
            with place(kind):
                self.handles[kind] = self.gui.add_uplot(
                    (zero,) * len(series), tuple(series), title=mark + title + (" — log scale" if logged else ""),
                    scales=scales, axes=time_axes(log_label if logged else ylabel, self.size), height=self.height or (140 if self.size == "normal" else 240),
                    legend=uplot.Legend(show=kind == "q" or compare, live=False),  # the others: one HTML legend (legend_html)
                    order=first + len(self.handles), visible=not self.hidden,
                )
        for j in range(dof):
            line = lambda label, color, dash=None, w=width: line_series(label, color, w, dash)  # noqa: E731
            if compare:  # A and B share the x array: concatenated, each NaN where the other is
                series = (uplot.Series(label="e (rad)"), line("ė A", COLORS[j]), line("ė B", COLORS[j], [6, 4]),
                          line("σ = 0 (A)", "#888", [2, 3], 1.0), line("σ = 0 (B)", "#bbb", [8, 4], 1.0))
            else:
                series = (uplot.Series(label="e (rad)"), line("ė", COLORS[j]), line("σ = 0", "#888", [6, 4], 1.0))
            font, label_font, _ = plot_font(self.size)
            axes = (uplot.Axis(label="e (rad)", font=font, labelFont=label_font, labelSize=22),
                    uplot.Axis(label="ė (rad/s)", font=font, labelFont=label_font, size=70, labelSize=22))
            with place("phase"):
                self.handles[f"phase{j}"] = self.gui.add_uplot(
                    (np.zeros(2),) * len(series), series, title=f"Phase portrait, joint {j + 1}: ė against e",
                    scales={"x": uplot.Scale(time=False, auto=True)}, axes=axes, height=self.height or (170 if self.size == "normal" else 240),
                    cursor={"show": False}, legend=uplot.Legend(live=False), order=first + len(self.handles),
                    visible=not self.hidden,
                )

    def _overlay_labels(self, kind: str, logged: bool, dof: int) -> list[tuple[str, str, list[int] | None]]:
        if kind == "e" or kind == "sigma":
            name = "t_e" if kind == "e" else "t_σ"
            out = [(f"{name} measured", MARK, [2, 3]), (f"{name} predicted", PREDICTED, [2, 3])]
            out += [("band", BAND, [1, 3])] if logged else [("band +", BAND, [1, 3]), ("band −", BAND, [1, 3])]
            for j in range(dof):  # each joint's own bound, in its colour (one line at the largest of them drew the PUMA's 0.0006 rad at 0.046)
                color = COLORS[j % len(COLORS)]
                out += [(f"bound {j + 1}", color, [8, 4])] if logged else [(f"bound {j + 1} +", color, [8, 4]),
                                                                         (f"bound {j + 1} −", color, [8, 4])]
            return out
        if kind == "tau":
            return [("limit +", "#b00020", [4, 4]), ("limit −", "#b00020", [4, 4])]
        return []

    def update(self, res: Result, other: Result | None = None, overlays: dict[str, Overlay] | None = None) -> None:
        """Show ``res`` (case A); in compare mode ``other`` is case B (resampled onto A's time);
        ``overlays`` (per plot kind) the markers and levels to draw."""
        with self.lock:
            self._update(res, other, overlays)

    def _update(self, res: Result, other: Result | None, overlays: dict[str, Overlay] | None) -> None:
        if len(res.t) < 2 or self.dof != res.scenario.dof or not self.handles:
            return
        full = thin(len(res.t))  # the phase portraits show the whole run
        idx = full
        if self.zoom is not None and res.t[-1] > self.zoom:  # the first seconds, at full resolution
            idx = thin(int(np.searchsorted(res.t, self.zoom, side="right")))  # (t is sorted: no pass over the run)
        t = res.t[idx]
        overlays = overlays or {}
        for kind in self.order:
            name = {"e": "e", "sigma": "sigma", "tau": "tau_cmd", "q": "q"}[kind]
            logged = self.log and kind in ("e", "sigma")
            curves = []
            for j in range(self.dof):
                curves.append(getattr(res, name)[idx, j])
                if self.compare:
                    curves.append(_on(t, other, name, j))
                elif kind == "q":
                    curves.append(res.q_ref[idx, j])
            if logged:
                curves = [np.log10(np.maximum(np.abs(c), LOG_FLOOR)) for c in curves]
            data = with_overlay(t, curves, self.extra.get(kind, []), overlays.get(kind), logged,
                                per_joint=len(curves) // self.dof)
            # uPlot's automatic range breaks on NaN (the markers' gaps): set it from the data
            y = uplot.Scale(auto=False, range=y_range(data[1:]))
            handle = self.handles[kind]
            end = max(float(t[-1]), res.scenario.duration if res.status == "running" else float(t[-1]))
            if self.zoom is not None:
                end = min(end, self.zoom)
            handle.scales = {"x": uplot.Scale(time=False, auto=False, range=(0.0, end)), "y": y}
            handle.data = data
        for j in range(self.dof):
            handle = self.handles[f"phase{j}"]
            if not self.compare:
                e, ed = res.e[full, j], res.ed[full, j]
                handle.data = (e, ed, manifold_for(res.scenario, j, e))
                continue
            data = phase_pair(res, other, j, full)
            handle.scales = {"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=False, range=y_range(data[1:]))}
            handle.data = data


def _on(t: np.ndarray, res: Result | None, name: str, j: int) -> np.ndarray:
    """Signal ``name`` of joint ``j`` of ``res`` at times ``t`` (NaN where B has no sample)."""
    if res is None or len(res.t) == 0:
        return np.full_like(t, np.nan)
    values = np.interp(t, res.t, getattr(res, name)[:, j])
    return np.where(t <= res.t[-1], values, np.nan)


def with_overlay(t: np.ndarray, curves: list[np.ndarray], labels: list[str], overlay: Overlay | None,
                 logged: bool, per_joint: int = 1) -> tuple[np.ndarray, ...]:
    """The data tuple of a plot: x, the curves (``per_joint`` per joint, joint by joint: A's and
    B's in compare mode), then one array per overlay series of ``labels`` (markers as duplicated
    x samples holding (y_min, y_max), levels as constant series)."""
    finite = np.concatenate([c[np.isfinite(c)] for c in curves]) if curves else np.zeros(0)
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    times: list[tuple[str, float]] = []
    if overlay is not None:
        for label in labels:
            if label.endswith("measured"):
                times += [(label, m) for m in overlay.measured if math.isfinite(m) and t[0] <= m <= t[-1]]
            elif label.endswith("predicted"):
                times += [(label, m) for m in overlay.predicted if math.isfinite(m) and t[0] <= m <= t[-1]]
            elif label in overlay.events:
                times += [(label, m) for m in overlay.events[label] if math.isfinite(m) and t[0] <= m <= t[-1]]
    x, ys, marks = _merge_markers(t, curves, labels, times, lo, hi)
    out = [x, *ys]
    for label in labels:
        if label.endswith("measured") or label.endswith("predicted") or (overlay is not None and label in overlay.events):
            out.append(marks[label])
        elif label.startswith("band"):
            level = overlay.band if overlay is not None and overlay.band else np.nan
            out.append(np.full(len(x), math.log10(level) if logged else (-level if label.endswith("−") else level)))
        elif label.startswith("bound"):
            out.append(_bound_line(label, x, ys[::per_joint], overlay, logged))
        elif label.startswith("limit"):
            lim = max(overlay.limits) if overlay is not None and overlay.limits else np.nan
            out.append(np.full(len(x), -lim if label.endswith("−") else lim))
    return tuple(np.asarray(a, dtype=float) for a in out)


def _bound_line(label: str, x: np.ndarray, ys: list[np.ndarray], overlay: Overlay | None, logged: bool) -> np.ndarray:
    """The predicted bound of joint j (``label`` "bound j", "bound j +" or "bound j −") as a level
    drawn from where the run's curve of joint j enters it for good (NaN before, and everywhere if
    it never does or there is no finite bound): a bound is what the error settles into, not a
    line across a transient or a run that never gets there. ``ys``: each joint's curve (A's)."""
    j = int(label.split()[1]) - 1
    bound = overlay.bound[j] if overlay is not None and j < len(overlay.bound) else math.nan
    line = np.full(len(x), np.nan)
    if not (math.isfinite(bound) and bound > 0.0) or j >= len(ys):
        return line
    curve = ys[j]
    level = math.log10(max(bound, LOG_FLOOR)) if logged else bound
    outside = np.flatnonzero(~((curve <= level) if logged else (np.abs(curve) <= level)))
    start = outside[-1] + 1 if outside.size else 0
    if start < len(x):
        line[start:] = level if logged or not label.endswith("−") else -level
    return line


def _merge_markers(t: np.ndarray, curves: list[np.ndarray], labels: list[str], times: list[tuple[str, float]],
                   lo: float, hi: float) -> tuple[np.ndarray, list[np.ndarray], dict[str, np.ndarray]]:
    """x and the curves with two samples per marker of ``times`` (label, time) merged in, in time
    order (a marker after the samples at its time, ties in their order), and per label its marker
    series: (lo, hi) at its markers' samples, NaN elsewhere (a lone vertical segment each). One
    pass for all markers (a drag while live marks hundreds): each array is written once. A
    marker's curve samples lie on the curve, interpolated between its neighbours."""
    order = sorted(range(len(times)), key=lambda i: times[i][1])
    m = np.array([times[i][1] for i in order], dtype=float)
    n, count = len(t), len(m)
    after = np.searchsorted(t, m, side="right")  # original samples at or before each marker
    at = after + 2 * np.arange(count)  # each marker's first sample in the merged arrays
    keep = np.arange(n) + 2 * np.searchsorted(m, t, side="left")  # the original samples' places
    x = np.empty(n + 2 * count)
    x[keep], x[at], x[at + 1] = t, m, m
    inside = after < n  # a marker at the last sample takes its value
    left, right = np.maximum(after - 1, 0), np.minimum(after, n - 1)
    span = t[right] - t[left]
    frac = np.where(inside & (span > 0), (m - t[left]) / np.where(span > 0, span, 1.0), 0.0)
    ys = []
    for c in curves:
        y = np.empty(n + 2 * count)
        value = np.where(inside, c[left] + (c[right] - c[left]) * frac, c[-1])
        y[keep], y[at], y[at + 1] = c, value, value
        ys.append(y)
    marks = {label: np.full(n + 2 * count, np.nan) for label in labels}
    for j, i in enumerate(order):
        marks[times[i][0]][at[j]], marks[times[i][0]][at[j] + 1] = lo, hi
    return x, ys, marks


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
    automatic range fails on NaN, which the markers and the compare-mode phase portraits use as
    gaps."""
    values = np.concatenate([v[np.isfinite(v)] for v in series])
    if values.size == 0:
        return -1.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span
