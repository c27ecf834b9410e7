"""The plots of one tab (uPlot): e, σ, τ and q against time, and a phase portrait e–ė per joint.

What each plot carries, so that it teaches (issue "plots that teach"): axis labels with units;
the ±band of t_σ and t_e (grey, dotted); vertical markers at the measured t_σ / t_e (grey) and the
predicted ones (purple, :mod:`app.core.studies.theory`); each joint's predicted ultimate bound (its colour,
dashed, from where the run has entered it for good);
the effort limits on τ when the arm saturates; in compare mode case B dashed. The log view plots
log₁₀|e| and log₁₀|σ| on a linear axis (finite time shows as a plunge, exponential decay as a
straight slope; uPlot's own log axis labels small values "0"). Pinned runs (up to
:data:`MAX_PINS`) are drawn over every time plot, thin, in their joint's colour, a dash each. The
arrays each plot gets (markers, levels, bounds, B and the pins on A's time) are made by
:mod:`app.ui.views.series`.
"""
from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import viser.uplot as uplot

from ...core import Result, manifold_for
from .series import LOG_FLOOR, Overlay, _on, phase_pair, thin, with_overlay, y_range
from .style import BAND, COLORS, MARK, PREDICTED, plot_font, swatch

KINDS = ("e", "sigma", "tau", "q")
TITLES = {
    "e": ("Tracking error e = q − q_d", "e (rad)", "log₁₀|e|"),
    "sigma": ("Sliding variable σ", "σ (rad)", "log₁₀|σ|"),
    "tau": ("Torque τ of the actuators", "τ (N·m)", "τ (N·m)"),
    "q": ("Joint angle q and reference q_d (dashed)", "q (rad)", "q (rad)"),
}
# Each controller's sliding variable, in its own units (the SMC's and the STA's s = ė + λe is in
# rad/s, the TSM's σ in rad: issue 31 found them drawn on one "σ (rad)" axis): symbol, units, formula
SURFACES = {"tsm": ("σ", "rad", "σ = e + β⁻¹·sig(ė)^γ"), "tsm_discontinuous": ("σ", "rad", "σ = e + β⁻¹·sig(ė)^γ"),
            "smc": ("s", "rad/s", "s = ė + λe"), "sta": ("s", "rad/s", "s = ė + λe"), "ctc": ("s", "rad/s", "s = ė + (kp/kd)·e")}
PRINTED = "σ = e + β·sig(ė)^γ"  # the TSM's surface read as printed (``surface="printed"``)
PADDING = (10, 16, 0, 0)  # px (top, right, bottom, left): room above the top tick's label
PEAK = "#6d2e46"  # the transient peak's marker on the τ plot
MAX_PINS = 6
PIN_DASH = ([1, 2], [5, 2], [8, 3, 2, 3], [2, 4], [10, 2], [4, 2, 1, 2])  # a pinned run's dash, by its place


def pin_label(k: int) -> str:
    """The k-th pinned run's name on the plots and in their legend ("pin 1", …)."""
    return f"pin {k + 1}"




def line_series(label: str, color: str, width: float, dash: list[int] | None = None) -> uplot.Series:
    s = uplot.Series(label=label, stroke=color, width=width, points={"show": False})
    if dash:
        s["dash"] = dash
    return s


def time_axes(ylabel: str, size: str, right: str | None = None) -> tuple[uplot.Axis, ...]:
    """The axes of a plot against time: a compact t axis (its ticks and "t (s)" take ≈ 44 px, not 72,
    so a 140 px plot keeps ≈ 96 px to draw in) and a y axis labelled ``ylabel`` whose ticks are at
    least 3 on the plot's height; ``right``: the label of a second y axis on the right (scale "y2")."""
    font, label_font, _ = plot_font(size)
    space = 16 if size == "normal" else 24  # px between y ticks
    axes = [uplot.Axis(label="t (s)", font=font, labelFont=label_font, size=28, labelSize=16, labelGap=0),
            uplot.Axis(label=ylabel, font=font, labelFont=label_font, size=60, labelSize=20, space=space)]
    if right is not None:
        axes.append(uplot.Axis(scale="y2", side=1, label=right, font=font, labelFont=label_font, size=60, labelSize=20,
                               space=space, grid={"show": False}))
    return tuple(axes)


def surface(controller: str, reading: str = "inverse") -> tuple[str, str, str]:
    """(symbol, units, formula) of ``controller``'s sliding variable (:data:`SURFACES`)."""
    symbol, units, formula = SURFACES[controller]
    return symbol, units, (PRINTED if reading == "printed" and symbol == "σ" else formula)


def legend_html(dof: int, compare: bool, limits: bool = False, more: list[str] | None = None) -> str:
    """One legend for the e, σ and τ plots (their own legends would take two lines each); the τ
    limit only when one is drawn (``limits``: the run saturates at the effort limits); ``more``:
    its further entries (HTML: the pinned runs), each on a line."""
    joints = " ".join(swatch(COLORS[j % len(COLORS)], text=f"joint {j + 1}") for j in range(dof))
    if compare:
        joints += " " + swatch("#666", text="A") + " " + swatch("#666", dashed=True, text="B")
    marks = [swatch(MARK, True, "t measured"), swatch(PREDICTED, True, "predicted"), swatch(BAND, True, "±band"),
             swatch("#777", True, "±bound", "the predicted bound of each joint, from where the run has entered it for good"),
             swatch(PEAK, True, "τ peak", "the peak |τ| after the initial error step (the t = 0 step is in the full table)")]
    if limits:
        marks.append(swatch("#b00020", True, "τ limit"))
    lines = "".join(f"<br>{line}" for line in more or [])
    return f'<div class="tsmc-legend tsmc-note">{joints} {" ".join(marks)}{lines}</div>'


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


@dataclass(frozen=True)
class Variant:
    """What a set of plots is built for besides its joints and mode: whether the τ plot draws the
    effort limits, and the sliding variable of A and (in compare mode) B, each (symbol, units,
    formula) from :func:`surface`. A run of another variant rebuilds the plots (:meth:`Plots.update`)."""

    limits: bool = False
    surface_a: tuple[str, str, str] = SURFACES["tsm"]
    surface_b: tuple[str, str, str] | None = None

    @classmethod
    def of(cls, res: Result, other: Result | None, compare: bool) -> "Variant":
        sa = res.scenario
        b = other.scenario if other is not None else None
        return cls(bool(sa.saturate), surface(sa.controller, sa.surface),
                   surface(b.controller, b.surface) if compare and b is not None else None)

    def two_scales(self) -> bool:
        """A's and B's sliding variables have other units: B's go on a second axis, on the right."""
        return self.surface_b is not None and self.surface_b[1] != self.surface_a[1]


class Plots:
    """uPlot handles in a GUI container; rebuilt when the joints, compare mode, log scale, size or
    variant change (:meth:`build`; :meth:`update` rebuilds for a run of another :class:`Variant`),
    refreshed with :meth:`update`."""

    def __init__(self, gui: Any, atomic: Callable[[], Any] | None = None):
        """``atomic()``: a context in which the page gets the messages as one (a tab's
        ``client.atomic``; default: none)."""
        self.gui = gui
        self.dof = 0
        self.compare = False
        self.log = False
        self.size = "normal"
        self.handles: dict[str, Any] = {}
        self.extra: dict[str, list[str]] = {}  # plot -> the labels of its overlay series
        self.order: tuple[str, ...] = KINDS
        self.height: int | None = None
        self.variant = Variant()
        self.hidden = False  # live mode shows its own plots in their place
        self.only: tuple[str, ...] | None = None  # presenter mode: the kinds on show (None: every plot)
        self.pins: list[Result] = []  # pinned runs, drawn over every time plot (each in a style of its own)
        self.zoom: float | None = None  # s: the time plots show [0, zoom] only (every sample there), None: the run
        self.lock = threading.RLock()  # builds (GUI threads) and updates (workers) do not overlap
        self._where: tuple[tuple[str, ...], float, Callable[[str], Any]] = ((), 0.0, lambda _name: contextlib.nullcontext())
        self.atomic: Callable[[], Any] = atomic or contextlib.nullcontext  # a block of messages the page applies together

    def set_hidden(self, hidden: bool) -> None:
        """Hide the plots (live mode) or show them again; a rebuild keeps the setting."""
        with self.lock:
            self.hidden = hidden
            self._show()

    def set_pins(self, pins: list[Result]) -> None:
        """The pinned runs to draw over every time plot (at most :data:`MAX_PINS`; of this arm's
        joints); the plots are rebuilt for them (in place) at the next :meth:`update`."""
        with self.lock:
            self.pins = [p for p in pins if p.scenario.dof == self.dof][:MAX_PINS]
            if self.handles:  # (before the first build there is nothing to redraw)
                self._build(self.dof, self.compare)

    def set_only(self, kinds: tuple[str, ...] | None) -> None:
        """Show only the plots of ``kinds`` (presenter mode; None: every plot); a rebuild keeps it."""
        with self.lock:
            self.only = kinds
            self._show()

    def _shown(self, name: str) -> bool:
        """Whether the plot ``name`` ("e", …, "phase0", …) is on show."""
        kind = "phase" if name.startswith("phase") else name
        return not self.hidden and (self.only is None or kind in self.only)

    def _show(self) -> None:
        for name, h in self.handles.items():
            if not h._impl.removed and h.visible != self._shown(name):
                h.visible = self._shown(name)

    def build(self, dof: int, compare: bool = False, log: bool | None = None, size: str | None = None,
              order: tuple[str, ...] | None = None, highlight: tuple[str, ...] = (), first: float = 0.0,
              where: Callable[[str], Any] | None = None, height: int | None = None, variant: Variant | None = None) -> None:
        """Plots for ``dof`` joints; with ``compare`` every curve of case B is added, dashed;
        ``order`` puts some plots first; ``highlight`` marks a lesson's plots in their title;
        ``first`` is the GUI order of the first plot (the others follow); ``where(name)`` is the
        container a plot goes in (a context manager; default: the caller's); ``height`` (px) that of
        every plot (default: by size); ``variant``: what the run on show needs (default: as before)."""
        with self.lock:
            self.height = height
            self._where = (highlight, first, where or (lambda _name: contextlib.nullcontext()))
            self.variant = variant or self.variant
            self._build(dof, compare, log, size, order)

    def _build(self, dof: int, compare: bool, log: bool | None = None, size: str | None = None,
               order: tuple[str, ...] | None = None) -> None:
        """The plots' configuration for the new settings. A plot that exists is given its new props
        in place (one atomic block), not removed and added again: a plot made and removed before
        the page had it left its updates in viser's buffer ("Tried to update non-existent
        component"), and a new plot is drawn before its box has its width (issue 31)."""
        highlight, first, place = self._where
        old = self.handles
        self.handles, self.extra = {}, {}
        self.dof, self.compare = dof, compare
        self.log = self.log if log is None else log
        self.size = self.size if size is None else size
        self.order = order or self.order or KINDS
        _, _, width = plot_font(self.size)
        v = self.variant
        with self.atomic():
            for kind in self.order:
                title, ylabel, log_label = TITLES[kind]
                logged = self.log and kind in ("e", "sigma")
                right = None
                if kind == "sigma":
                    title, ylabel, log_label, right = self._surface_labels(compare)
                labels = signal_labels(kind, dof, compare)
                series = [uplot.Series(label="t (s)")]
                for i, label in enumerate(labels):
                    j = i // 2 if (compare or kind == "q") else i
                    dashed = (compare or kind == "q") and i % 2 == 1
                    series.append(line_series(label, COLORS[j % len(COLORS)], width, [6, 4] if dashed else None))
                    if right is not None and dashed:
                        series[-1]["scale"] = "y2"
                for k in range(len(self.pins)):  # pinned runs: thin, in their joint's colour, a dash each
                    for j in range(dof):
                        series.append(line_series(f"{pin_label(k)} {signal_labels(kind, dof, False)[j * (2 if kind == 'q' else 1)]}",
                                                  COLORS[j % len(COLORS)] + "cc", 1.8, PIN_DASH[k % len(PIN_DASH)]))
                extra = self._overlay_labels(kind, logged, dof)
                for label, color, dash in extra:
                    series.append(line_series(label, color, 1.2, dash))
                self.extra[kind] = [label for label, _, _ in extra]
                mark = "▶ " if kind in highlight else ""
                self.handles[kind] = self._plot(
                    old.pop(kind, None), place(kind), self._shown(kind), series=tuple(series),
                    title=mark + title + (" — log scale" if logged else ""),
                    scales={"x": uplot.Scale(time=False, auto=True)}, padding=PADDING,
                    axes=time_axes(log_label if logged else ylabel, self.size, (f"log₁₀|{right}|" if logged else right) if right else None),
                    height=self.height or (140 if self.size == "normal" else 240),
                    legend=uplot.Legend(show=kind == "q", live=False),  # the others: one HTML legend (legend_html; A solid, B dashed)
                    order=first + len(self.handles))
            symbol_a = v.surface_a[0]
            for j in range(dof):
                line = lambda label, color, dash=None, w=width: line_series(label, color, w, dash)  # noqa: E731
                if compare:  # A and B share the x array: concatenated, each NaN where the other is
                    symbol_b = v.surface_b[0] if v.surface_b else symbol_a
                    series = (uplot.Series(label="e (rad)"), line("ė A", COLORS[j]), line("ė B", COLORS[j], [6, 4]),
                              line(f"{symbol_a} = 0 (A)", "#888", [2, 3], 1.0), line(f"{symbol_b} = 0 (B)", "#bbb", [8, 4], 1.0))
                else:
                    series = (uplot.Series(label="e (rad)"), line("ė", COLORS[j]), line(f"{symbol_a} = 0", "#888", [6, 4], 1.0))
                font, label_font, _ = plot_font(self.size)
                axes = (uplot.Axis(label="e (rad)", font=font, labelFont=label_font, size=28, labelSize=16, labelGap=0),
                        uplot.Axis(label="ė (rad/s)", font=font, labelFont=label_font, size=60, labelSize=20,
                                   space=16 if self.size == "normal" else 24))
                self.handles[f"phase{j}"] = self._plot(
                    old.pop(f"phase{j}", None), place("phase"), self._shown("phase"), series=series,
                    title=f"Phase portrait, joint {j + 1}: ė against e" + ("" if compare else f" (grey: {symbol_a} = 0)"),
                    scales={"x": uplot.Scale(time=False, auto=True)}, axes=axes, padding=PADDING,
                    height=self.height or (170 if self.size == "normal" else 240),  # (comparing: a legend of A's and B's surfaces)
                    cursor={"show": False}, legend=uplot.Legend(show=compare, live=False), order=first + len(self.handles))
            for h in old.values():  # a joint fewer
                if not h._impl.removed:
                    h.remove()

    def _plot(self, handle: Any, container: Any, visible: bool, series: tuple[Any, ...], **props: Any) -> Any:
        """``handle`` (a plot of the last build) given ``props`` and ``series`` (its data reset to
        their count), or a new plot in ``container`` when there is none."""
        empty = (np.zeros(2),) * len(series)
        if handle is None or handle._impl.removed:
            with container:
                return self.gui.add_uplot(empty, series, visible=visible, **props)
        for name, value in props.items():
            if getattr(handle, name) != value:
                setattr(handle, name, value)
        handle.data = empty  # (with the series' count: the page gets both in this atomic block)
        handle.series = series
        if handle.visible != visible:
            handle.visible = visible
        return handle

    def _surface_labels(self, compare: bool) -> tuple[str, str, str, str | None]:
        """(title, y label, log label, right axis label or None) of the sliding-variable plot."""
        (sa, ua, fa), b = self.variant.surface_a, self.variant.surface_b
        if not compare or b is None or b == (sa, ua, fa):
            return f"Sliding variable {fa}", f"{sa} ({ua})", f"log₁₀|{sa}|", None
        if self.variant.two_scales():
            return (f"Sliding variables: A's {fa} ({ua}, left), B's {b[2]} ({b[1]}, right)", f"{sa} A ({ua})",
                    f"log₁₀|{sa}| A", f"{b[0]} B ({b[1]})")
        return f"Sliding variables: A's {fa}, B's {b[2]}", f"{sa}, {b[0]} ({ua})", f"log₁₀|{sa}|, |{b[0]}|", None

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
            out = [("peak measured", PEAK, [2, 3])]  # the transient peak, after the initial step (app.core's peak_transient)
            if self.variant.limits:
                out += [("limit +", "#b00020", [4, 4]), ("limit −", "#b00020", [4, 4])]
            return out
        return []

    def update(self, res: Result, other: Result | None = None, overlays: dict[str, Overlay] | None = None) -> None:
        """Show ``res`` (case A); in compare mode ``other`` is case B (resampled onto A's time);
        ``overlays`` (per plot kind) the markers and levels to draw."""
        with self.lock:
            self._update(res, other, overlays)

    def _update(self, res: Result, other: Result | None, overlays: dict[str, Overlay] | None) -> None:
        if len(res.t) < 2 or self.dof != res.scenario.dof or not self.handles:
            return
        want = Variant.of(res, other, self.compare)
        if want != self.variant and (other is not None or not self.compare or want.limits != self.variant.limits
                                     or want.surface_a != self.variant.surface_a):
            self.variant = want  # (B still running keeps B's labels of the last B)
            self._build(self.dof, self.compare)
        full = thin(len(res.t))  # the phase portraits show the whole run
        idx = full
        if self.zoom is not None and res.t[-1] > self.zoom:  # the first seconds, at full resolution
            idx = thin(int(np.searchsorted(res.t, self.zoom, side="right")))  # (t is sorted: no pass over the run)
        t = res.t[idx]
        overlays = overlays or {}
        two = self.variant.two_scales()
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
            per_joint = len(curves) // self.dof
            for pin in self.pins:  # (after every curve of A and B: the bounds read A's curves first)
                curves += [_on(t, pin, name, j) for j in range(self.dof)]
            if logged:
                curves = [np.log10(np.maximum(np.abs(c), LOG_FLOOR)) for c in curves]
            data = with_overlay(t, curves, self.extra.get(kind, []), overlays.get(kind), logged, per_joint=per_joint)
            # uPlot's automatic range breaks on NaN (the markers' gaps): set it from the data
            scales = {}
            if kind == "sigma" and two:  # A's curves, the pins and the overlays on the left, B's on the right
                main = per_joint * self.dof
                left = tuple(data[1 + i] for i in range(0, main, 2)) + tuple(data[1 + main:])
                scales["y"] = uplot.Scale(auto=False, range=y_range(left))
                scales["y2"] = uplot.Scale(auto=False, range=y_range(tuple(data[1 + i] for i in range(1, main, 2))))
            else:
                scales["y"] = uplot.Scale(auto=False, range=y_range(data[1:]))
            handle = self.handles[kind]
            end = max(float(t[-1]), res.scenario.duration if res.status == "running" else float(t[-1]))
            if self.zoom is not None:
                end = min(end, self.zoom)
            _set(handle, "scales", {"x": uplot.Scale(time=False, auto=False, range=(0.0, end)), **scales})
            handle.data = data
        for j in range(self.dof):
            handle = self.handles[f"phase{j}"]
            if not self.compare:
                e, ed = res.e[full, j], res.ed[full, j]
                data = (e, ed, manifold_for(res.scenario, j, e))
            else:
                data = phase_pair(res, other, j, full)
            # both axes from the data on show (uPlot takes an x range from the first and last x, and a
            # phase portrait's x is not sorted: its e axis ran 0–100 rad in compare, curves flat)
            _set(handle, "scales", {"x": uplot.Scale(time=False, auto=False, range=y_range(data[:1])),
                                    "y": uplot.Scale(auto=False, range=y_range(data[1:3] if self.compare else data[1:2]))})
            handle.data = data


def _set(handle: Any, name: str, value: Any) -> None:
    """Set a plot's prop only when it changes (the page rebuilds a chart whose options change)."""
    if getattr(handle, name) != value:
        setattr(handle, name, value)
