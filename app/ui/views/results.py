"""The right column of a tab: what the last run did, where a student looks while moving a gain.

Top to bottom: the status line and progress, the lesson's callout (when a lesson is open), the
compact metric row (per joint IAE, t_e, TV, peak |τ|, with the change since the previous run),
the log-scale toggle and the plots' legend, the plots (e and σ first, then τ, q and the phase
portraits; :mod:`app.ui.views.plots`) and the full table (every metric, the accurate values, the
predictions; :mod:`app.ui.views.table`). The column is a viser panel docked right, its tabs "Run",
"Gain map" and "Study" (the long jobs get the column's width).

On a wide window (the tab's layout, :mod:`app.ui.tab.layout`) a second column docks beside it,
decided before anything is drawn: the phase portraits above the full table, so that everything is
visible at once; on a narrower one they follow in the first column (scroll). The columns are
built once and never docked or undocked later; their widths follow the text size.
"""
from __future__ import annotations

import html
import math
import time
from typing import Any

from ...core import EffortMatch, Result, joint_limits
from .export import FIGURES, export_html
from .plots import KINDS, Plots, legend_html
from .series import Overlay
from .style import SIZES
from .table import compare_table, full_table, metric_row_html

ZOOM = 2.0  # s: what "first 2 s" shows of the time plots
SETTLED = 1.0  # s a run must have been on show to become the ▼▲ baseline (not a keystroke's or a drag's step)
LIVE_NOTE = "*These are the last batch run's numbers: live mode's own are in the Run column.*"


class Results:
    """The handles of the results column and what they show."""

    def __init__(self, gui: Any, wide: bool = False, atomic: Any = None, plot_height: int | None = None):
        """``wide``: the tab has the second column (phase portraits, the full table); ``atomic()``:
        a block of messages the page applies as one (the tab's ``client.atomic``); ``plot_height``:
        the time plots' height at screen size (px, :meth:`app.ui.tab.layout.Layout.plot_height`)."""
        self.plot_height = plot_height
        self.gui = gui
        self.wide = wide
        self.panel = gui.add_panel()
        self.run_tab = self.panel.add_tab("Run")
        self.map_tab = self.panel.add_tab("Gain map")
        self.study_tab = self.panel.add_tab("Study")
        self.tune_tab = self.panel.add_tab("Tune")
        self.panel.dock_right()
        self.more: Any = None  # the second column: phase portraits (and, below it, the full table)
        self.numbers: Any = None
        if wide:
            self._dock_second_column()
        else:
            self.panel.set_width(SIZES["normal"][1])
        with self.run_tab:
            self.bench = gui.add_button("Back to the lab bench (controls)", visible=False,
                                        hint="presenter mode off: the controls, every plot and the toggles come back")
            self.status = gui.add_markdown("**Status:** simulating the first run…")
            self.alerts = gui.add_html("", visible=False)  # errors and refusals, for a few seconds (the tab's on_error)
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.lesson = gui.add_html("", visible=False)
            self.metrics = gui.add_html('<div class="tsmc-note">simulating…</div>')
            self.log = gui.add_checkbox("log |e|, |σ|", False, hint="finite time shows as a plunge, exponential decay as a straight slope")
            # on at first: the opening case's transient lasts 0.3 s of its 10 s (the lessons, whose
            # stories run over the whole run, switch it off)
            self.zoom = gui.add_checkbox(f"first {ZOOM:g} s", True, hint=f"the e, σ, τ and q plots show the first {ZOOM:g} s, "
                                         "where the finite-time transient is, with every sample there")
            self.legend = gui.add_html("")
        with self.run_tab:
            with gui.add_folder("Save the plots for slides (PNG, SVG)", expand_by_default=False, order=1e5):
                self.figure = gui.add_dropdown("Plots", tuple(FIGURES), initial_value=tuple(FIGURES)[0])
                self.save_figure = gui.add_button_group("Save as", ("PNG", "SVG"), hint="one file, each plot under its title, "
                                                        "as the page draws it (SVG: vectors a slide tool scales)")
            self.actions = gui.add_html("", order=1e5 + 1)  # what the page is asked to do (export: a script each time)
        self._nonce = 0
        self._table_box: Any = None
        self.closed = False
        self._live = False
        self.table: Any = None
        self._place_table()
        self.plots = Plots(gui, atomic)
        self.lock = self.plots.lock  # layout changes and redraws do not overlap
        self.highlight: tuple[str, ...] = ()
        self._callout = ""  # the lesson's callout as set (set_lesson_cost appends to it)
        self.extra_legend: Any = lambda: []  # more lines of the plots' legend (the tab's pinned runs)
        self.size = "normal"  # or "projector"
        self._previous: Result | None = None  # the baseline of the ▼▲ deltas: the last run on show ≥ SETTLED s
        self._shown: Result | None = None
        self._shown_check: tuple[list[dict] | None, list[dict] | None] = (None, None)  # its accurate metrics, flags
        self._previous_check: tuple[list[dict] | None, list[dict] | None] = (None, None)  # the baseline's
        self._shown_at = 0.0  # when the run on show was first drawn (time.monotonic)

    # ---- layout -------------------------------------------------------------------------
    def build(self, dof: int, compare: bool = False) -> None:
        """(Re)build the plots for ``dof`` joints, the lesson's plots first."""
        with self.lock:
            self._build(dof, compare)

    def _build(self, dof: int, compare: bool) -> None:
        order = tuple(k for k in KINDS if k in self.highlight) + tuple(k for k in KINDS if k not in self.highlight)
        second = {"phase"} if self.wide else set()
        where = lambda name: self.more_tab if name in second else self.run_tab  # noqa: E731
        self.plots.build(dof, compare, log=self.log.value, size=self.size, order=order, highlight=self.highlight,
                         first=self.legend.order + 1, where=where, height=self.plot_height if self.size == "normal" else None)
        self.legend.content = legend_html(dof, compare, self.plots.variant.limits, self.extra_legend())

    def _dock_second_column(self) -> None:
        """Dock the phase portraits' column beside this one and the full table below them, in the
        tab's first messages. The page gives a column it docks beside another a default 300 px and
        sets a width sent for a docked panel as the width of its whole edge, shared by its columns
        in proportion: so this column is sent 300 px, the second joins at 300, and the table,
        docked below the second (the page applies it only once the second is docked, in a later
        pass of its own), sends the edge's width, which the two columns then share equally. No
        timer: the order is the page's own (checked in Chromium: tests/test_browser.py)."""
        self.panel.set_width(300)
        self.more = self.gui.add_panel()
        self.more_tab = self.more.add_tab("Phase portraits")
        self.more.dock_right()
        self.numbers = self.gui.add_panel()
        self.numbers_tab = self.numbers.add_tab("All numbers: metrics, accuracy, predictions")
        self.numbers.dock_below(self.more)
        self.numbers.set_width(2 * SIZES["normal"][1])

    def _place_table(self) -> None:
        """The full table: in the second column's lower panel, else in a folder at the end of the first."""
        if self.wide:
            with self.numbers_tab:
                self._table_box = self.gui.add_folder("All metrics, accuracy, predictions", order=-1)
        else:
            with self.run_tab:
                self._table_box = self.gui.add_folder("All metrics, accuracy, predictions", expand_by_default=False, order=1e6)
        with self._table_box:
            self.table_note = self.gui.add_markdown(LIVE_NOTE, visible=self._live)
            self.table = self.gui.add_markdown("")

    def set_live(self, on: bool) -> None:
        """Live mode (:mod:`app.ui.live.mode`) shows its own metric row and plots in this column, in
        place of the run's metric row, progress, log toggle, legend and plots (the table stays)."""
        with self.lock:
            self._live = on
            for handle in (self.metrics, self.progress, self.log, self.zoom, self.legend):
                handle.visible = not on
            self.plots.set_hidden(on)
            self.table_note.visible = on

    def export(self, kind: str, name: str) -> None:
        """Save the plots chosen in the Plots menu as ``kind`` ("PNG" or "SVG") in a file named
        ``name`` (the page makes it: :mod:`app.ui.views.export`)."""
        self._nonce += 1
        self.actions.content = export_html(self.figure.value, kind.lower(), name, self._nonce)

    def set_presenter(self, on: bool) -> None:
        """Presenter mode: the status, the metric row and the first two plots (the lesson's first),
        large; the progress bar, the toggles and the other plots go (and come back when off)."""
        with self.lock:
            self.bench.visible = on
            for handle in (self.progress, self.log, self.zoom):
                handle.visible = not on and not self._live
            self.plots.set_only(self.plots.order[:2] if on else None)
            if self.wide:  # the second column (phase portraits, all numbers) to its rail: its width to the plots
                for panel in (self.more, self.numbers):
                    panel.minimize() if on else panel.expand()

    def set_size(self, size: str) -> None:
        """The column widths for ``size`` (the right edge holds one or two columns: the width sent
        is the edge's, shared by its columns in proportion)."""
        (self.numbers if self.wide else self.panel).set_width(SIZES[size][1] * (2 if self.wide else 1))

    def close(self) -> None:
        """The tab closed."""
        self.closed = True

    def set_lesson(self, html_text: str, highlight: tuple[str, ...]) -> None:
        """Show a lesson's callout (empty: none) and remember what it highlights."""
        self._callout = html_text
        self.lesson.content = html_text
        self.lesson.visible = bool(html_text)
        self.highlight = highlight

    def set_lesson_cost(self, text: str) -> None:
        """The lesson's cost sentence (computed from its runs) under its callout ("": computing)."""
        said = text or "computing what the win cost (it needs the runs' accuracy checks)…"
        content = self._callout + f'<div class="tsmc-note"><b>What it cost</b>: {html.escape(said)}</div>'
        if self._callout and content != self.lesson.content:
            self.lesson.content = content

    # ---- content ------------------------------------------------------------------------
    def set_status(self, text: str) -> None:
        self.status.content = f"**Status:** {text}"

    def set_alerts(self, alerts: list[tuple[str, str]]) -> None:
        """Show ``alerts`` (title, text), newest last, under the status line (none: hidden)."""
        self.alerts.content = "".join(f'<div class="tsmc-alert"><b>{html.escape(t)}</b>: {html.escape(x)}</div>' for t, x in alerts)
        self.alerts.visible = bool(alerts)

    def _sync_zoom(self) -> None:
        self.plots.zoom = ZOOM if self.zoom.value else None

    def stream(self, part: Result) -> None:
        """A partial result while a run goes."""
        self._sync_zoom()
        self.plots.update(part)
        self.set_status(f"running: t = {part.t_end:.2f} s of {part.scenario.duration:g} s")

    def show(self, res: Result, b: Result | None = None, accurate: list[dict] | None = None,
             flags: list[dict] | None = None, predictions: list[dict] | None = None, checking: bool = False,
             compare: bool = False, match: EffortMatch | None = None, check_failed: str | None = None,
             effort: str | None = None, b_accurate: list[dict] | None = None, b_flags: list[dict] | None = None) -> None:
        """A finished run (and B in compare mode, ``match``: how B's effort was matched to A's, on
        the ``effort`` of app.core's EFFORTS; ``b_accurate``, ``b_flags``: B's own accuracy check):
        metric row, plots with their overlays, table (``check_failed``: why its accuracy check failed)."""
        with self.lock:
            self._show(res, b, accurate, flags, predictions, checking, compare, match, check_failed, effort, b_accurate, b_flags)

    def new_case(self) -> None:
        """The next run is of another case (a lesson, a preset, a link, the opening case): its ▼▲
        compare with nothing (a lesson's run against the previous lesson's meant nothing, issue 32)."""
        with self.lock:
            self._shown = self._previous = None
            self._shown_check = self._previous_check = (None, None)

    def _show(self, res: Result, b: Result | None, accurate: list[dict] | None, flags: list[dict] | None,
              predictions: list[dict] | None, checking: bool, compare: bool, match: EffortMatch | None = None,
              check_failed: str | None = None, effort: str | None = None, b_accurate: list[dict] | None = None,
              b_flags: list[dict] | None = None) -> None:
        if res is not self._shown:  # a new run (a check or case B re-shows the same one)
            now = time.monotonic()
            if self._shown is not None and (self._previous is None or now - self._shown_at >= SETTLED):
                self._previous, self._previous_check = self._shown, self._shown_check
            self._shown, self._shown_at = res, now
        self._shown_check = (accurate, flags)  # the deltas of the next run compare with what was on show
        self._sync_zoom()
        self.metrics.content = metric_row_html(res, self._previous, accurate, flags, checking, self.highlight,
                                               b if compare else None, b_pending=compare and b is None,
                                               previous_accurate=self._previous_check[0], previous_flags=self._previous_check[1],
                                               effort=effort if compare else None, b_accurate=b_accurate, b_flags=b_flags)
        self.plots.update(res, b, overlays(res, predictions))
        legend = legend_html(res.scenario.dof, compare, self.plots.variant.limits, self.extra_legend())
        if legend != self.legend.content:  # (the plots' variant or the pinned runs may have changed)
            self.legend.content = legend
        self.table.content = (compare_table(res, b, match, accurate, flags, b_accurate, b_flags) if compare
                              else full_table(res, accurate, flags, predictions, checking, check_failed))
        self.progress.value = 100.0


def overlays(res: Result, predictions: list[dict] | None) -> dict[str, Overlay]:
    """The markers and levels of each plot for ``res`` and its predictions."""
    sc, m = res.scenario, res.metrics
    pred = predictions or [{} for _ in m]
    limits = list(joint_limits(sc.robot).effort) if sc.saturate else None
    return {
        "e": Overlay([r["t_e"] for r in m], [p.get("t_e", float("nan")) for p in pred], sc.band,
                     [p.get("bound", float("nan")) for p in pred]),
        "sigma": Overlay([r["t_sigma"] for r in m], [p.get("t_sigma", float("nan")) for p in pred], sc.band,
                         [p.get("bound", float("nan")) for p in pred]),
        "tau": Overlay([r.get("t_peak_transient", math.nan) for r in m], [], None, [], limits),  # the peak after the initial step
    }
