"""The right column of a tab: what the last run did, where a student looks while moving a gain.

Top to bottom: the status line and progress, the lesson's callout (when a lesson is open), the
compact metric row (per joint IAE, t_e, TV, peak |τ|, with the change since the previous run),
the log-scale toggle and the plots' legend, the plots (e and σ first, then τ, q and the phase
portraits; :mod:`app.ui.plots`) and the full table (every metric, the accurate values, the
predictions; :mod:`app.ui.table`). The column is a viser panel docked right, its tabs "Run",
"Gain map" and "Study" (the long jobs get the column's width).

On a wide window a second column ("More") docks beside it with the full table and the phase
portraits, so that everything is visible at once; on a narrower one they follow in the first
column (scroll). The page tells the server only its 3D canvas's width, so the choice is made on
that width in the layout it was measured in (:func:`wants_wide`).
"""
from __future__ import annotations

import threading
import time
from typing import Any

from ..core import EffortMatch, Result, joint_limits
from .plots import KINDS, Overlay, Plots, legend_html
from .style import SIZES
from .table import compare_table, full_table, metric_row_html

MIN_VIEW = 400  # px: the narrowest 3D view the two-column layout may leave
HYSTERESIS = 100  # px: going wide needs this much more than staying wide
ZOOM = 2.0  # s: what "first 2 s" shows of the time plots
SETTLED = 1.0  # s a run must have been on show to become the ▼▲ baseline (not a keystroke's or a drag's step)
LIVE_NOTE = "*These are the last batch run's numbers: live mode's own are in the Run column.*"
RESEND = 10.0  # s after a layout change during which the columns' width is sent again on each canvas report
RESENDS = (1.0, 3.0, 6.0)  # s after a layout change at which the columns' width is sent again, reports or not


def wants_wide(canvas: int, wide: bool, size: str = "normal") -> bool:
    """Whether a tab should show two results columns, from its 3D canvas's width ``canvas`` (px)
    as measured in the current layout (``wide``: two columns docked now).

    In the one-column layout the second column would take ``SIZES[size][1]`` px from the canvas:
    go wide when at least ``MIN_VIEW + HYSTERESIS`` px would remain (normal size: a 1800 px window).
    In the two-column layout stay wide while the canvas keeps ``MIN_VIEW`` px (a 1700 px window).
    The page shrinks docked columns rather than the canvas below ~300 px, so a squeezed canvas is
    itself the sign that two columns do not fit: a window sum (canvas + the widths asked for)
    would overestimate such a window and keep a wrong two-column layout for good."""
    if wide:
        return canvas >= MIN_VIEW
    return canvas - SIZES[size][1] >= MIN_VIEW + HYSTERESIS


class Results:
    """The handles of the results column and what they show."""

    def __init__(self, gui: Any):
        self.gui = gui
        self.panel = gui.add_panel()
        self.run_tab = self.panel.add_tab("Run")
        self.map_tab = self.panel.add_tab("Gain map")
        self.study_tab = self.panel.add_tab("Study")
        self.tune_tab = self.panel.add_tab("Tune")
        self.panel.dock_right()
        self.panel.set_width(SIZES["normal"][1])
        with self.run_tab:
            self.status = gui.add_markdown("**Status:** simulating the first run…")
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.lesson = gui.add_html("", visible=False)
            self.metrics = gui.add_html('<div class="tsmc-note">simulating…</div>')
            self.log = gui.add_checkbox("log |e|, |σ|", False, hint="finite time shows as a plunge, exponential decay as a straight slope")
            # on at first: the opening case's transient lasts 0.3 s of its 10 s (the lessons, whose
            # stories run over the whole run, switch it off)
            self.zoom = gui.add_checkbox(f"first {ZOOM:g} s", True, hint=f"the e, σ, τ and q plots show the first {ZOOM:g} s, "
                                         "where the finite-time transient is, with every sample there")
            self.legend = gui.add_html("")
        self.more: Any = None  # the second column on wide windows
        self.wide = False
        self._table_box: Any = None
        self._changed_at = 0.0
        self.closed = False
        self._live = False
        self.table: Any = None
        self._place_table()
        self.plots = Plots(gui)
        self.lock = self.plots.lock  # layout changes and redraws do not overlap
        self.highlight: tuple[str, ...] = ()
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
                         first=self.legend.order + 1, where=where, height=125 if self.wide else None)
        self.legend.content = legend_html(dof, compare)

    def set_wide(self, wide: bool) -> bool:
        """Use the second column (or not); True if the layout changed (the caller rebuilds)."""
        if wide == self.wide:
            return False
        self.wide = wide
        self.settle()
        if wide and self.more is None:
            self.more = self.gui.add_panel()
            self.more_tab = self.more.add_tab("More: phase portraits, all numbers")
            # viser: set_width of a docked panel sets its edge region's width, shared by the
            # region's columns in proportion to their widths, and a column the server docks joins
            # at 300 px. So: region 300 (one column), dock the second (300 + 300), then both widths
            # — once the page has docked it (a width sent with the dock is applied before it).
            self.panel.set_width(300)
            self.more.dock_right()
            threading.Timer(0.5, lambda: self.more is not None and self.more.set_width(2 * SIZES[self.size][1])).start()
        self._place_table()
        if not wide and self.more is not None:  # after the table moved out of it
            self.more.remove()
            self.more = None
            self.panel.set_width(SIZES[self.size][1])
        return True

    def _place_table(self) -> None:
        """The full table: at the top of the second column, else in a folder at the end of the first."""
        content = self.table.content if self.table is not None else ""
        if self._table_box is not None and not self._table_box._impl.removed:
            self._table_box.remove()
        if self.wide:
            with self.more_tab:
                self._table_box = self.gui.add_folder("All metrics, accuracy, predictions", order=-1)
        else:
            with self.run_tab:
                self._table_box = self.gui.add_folder("All metrics, accuracy, predictions", expand_by_default=False, order=1e6)
        with self._table_box:
            self.table_note = self.gui.add_markdown(LIVE_NOTE, visible=self._live)
            self.table = self.gui.add_markdown(content)

    def set_live(self, on: bool) -> None:
        """Live mode (:mod:`app.ui.live`) shows its own metric row and plots in this column, in
        place of the run's metric row, progress, log toggle, legend and plots (the table stays)."""
        with self.lock:
            self._live = on
            for handle in (self.metrics, self.progress, self.log, self.zoom, self.legend):
                handle.visible = not on
            self.plots.set_hidden(on)
            self.table_note.visible = on

    def set_size(self, size: str) -> None:
        """The column widths for ``size`` (the right region holds one or two columns)."""
        self.panel.set_width(SIZES[size][1] * (2 if self.more is not None else 1))

    def settle(self) -> None:
        """A layout was decided (the first, or a change): send the columns' width again on the
        canvas reports of the next :data:`RESEND` s and, for one column, whether the page reports or
        not, at :data:`RESENDS` after it (unless the layout changed again meanwhile). Without the
        timed resends, seen in Chromium on a busy machine: the column left at the ~240 px share
        it had beside a second column removed at the tab's start, for good — the page had
        reported its canvas before it applied the width, and had no reason to report again."""
        self._changed_at = when = time.monotonic()
        if self.wide:  # two columns: their widths are set once both are docked (set_wide); a region width sent
            return     # before the page docks the second would keep an uneven share for good
        for delay in RESENDS:
            timer = threading.Timer(delay, lambda: self._changed_at == when and not self.closed and self.set_size(self.size))
            timer.daemon = True
            timer.start()

    def close(self) -> None:
        """The tab closed: no more widths (a pending resend would queue to a closed connection)."""
        self.closed = True

    def confirm_width(self) -> None:
        """Send the columns' width again while the layout is new (:data:`RESEND` s). The page
        applies a width that arrives before it has docked (or removed) the second column to the
        old layout: seen in Chromium, two columns left at 300 px each, or one column left at the
        ~240 px share it had beside the removed one. Later reports come from the user resizing a
        column, which this leaves alone."""
        if time.monotonic() - self._changed_at < RESEND:
            self.set_size(self.size)

    def set_lesson(self, html_text: str, highlight: tuple[str, ...]) -> None:
        """Show a lesson's callout (empty: none) and remember what it highlights."""
        self.lesson.content = html_text
        self.lesson.visible = bool(html_text)
        self.highlight = highlight

    # ---- content ------------------------------------------------------------------------
    def set_status(self, text: str) -> None:
        self.status.content = f"**Status:** {text}"

    def _sync_zoom(self) -> None:
        self.plots.zoom = ZOOM if self.zoom.value else None

    def stream(self, part: Result) -> None:
        """A partial result while a run goes."""
        self._sync_zoom()
        self.plots.update(part)
        self.set_status(f"running: t = {part.t_end:.2f} s of {part.scenario.duration:g} s")

    def show(self, res: Result, b: Result | None = None, accurate: list[dict] | None = None,
             flags: list[dict] | None = None, predictions: list[dict] | None = None, checking: bool = False,
             compare: bool = False, match: EffortMatch | None = None, check_failed: str | None = None) -> None:
        """A finished run (and B in compare mode, ``match``: how B's effort was matched to A's):
        metric row, plots with their overlays, table (``check_failed``: why its accuracy check failed)."""
        with self.lock:
            self._show(res, b, accurate, flags, predictions, checking, compare, match, check_failed)

    def _show(self, res: Result, b: Result | None, accurate: list[dict] | None, flags: list[dict] | None,
              predictions: list[dict] | None, checking: bool, compare: bool, match: EffortMatch | None = None,
              check_failed: str | None = None) -> None:
        if res is not self._shown:  # a new run (a check or case B re-shows the same one)
            now = time.monotonic()
            if self._shown is not None and (self._previous is None or now - self._shown_at >= SETTLED):
                self._previous, self._previous_check = self._shown, self._shown_check
            self._shown, self._shown_at = res, now
        self._shown_check = (accurate, flags)  # the deltas of the next run compare with what was on show
        self._sync_zoom()
        self.metrics.content = metric_row_html(res, self._previous, accurate, flags, checking, self.highlight,
                                               b if compare else None, b_pending=compare and b is None,
                                               previous_accurate=self._previous_check[0], previous_flags=self._previous_check[1])
        self.plots.update(res, b, overlays(res, predictions))
        self.table.content = compare_table(res, b, match) if compare else full_table(res, accurate, flags, predictions, checking, check_failed)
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
        "tau": Overlay([], [], None, [], limits),
    }
