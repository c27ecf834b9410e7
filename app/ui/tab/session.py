"""One browser tab: a thin composition of its views, and the wiring between them.

Where things are:

* :mod:`app.ui.tab.controls` — the left column (header, lessons, every control ↔ the scenario);
* :mod:`app.ui.views.results` — the right column (status, metric row, plots, full table, long-job tabs);
* :mod:`app.ui.views.scene` and :mod:`app.ui.views.playback` — the 3D arm, its legend and the replay;
* :mod:`app.ui.tab.lessons` — the lesson navigator; :mod:`app.ui.jobs.longjobs` — gain map and study;
* :mod:`app.ui.jobs.runs` — the runs of the tab: newest wins, and what belongs to the result on show.

A control's effect: :meth:`Edits.changed` → :meth:`Runs.submit` → (worker) →
:meth:`Session.on_result` / :meth:`Session.on_extra` → :meth:`Results.show`. The page is built result
column first, so the tab shows "simulating…" at once while the first run goes.
"""
from __future__ import annotations

import contextlib
import threading
from typing import Any, Callable

from ...core import (
    MAX_JSON,
    Result,
    Scenario,
    decode,
    encode,
    from_preset_json,
    notes,
    opening_scenario,
    paper_scenario,
    robot_spec,
)
from .alerts import Alerts
from .coalesce import Coalesce, Later
from .controls import Controls
from .compare import CompareMode
from .edits import Edits
from .files import case_name, download, save_preset, share_text
from .layout import layout_for
from .classroom import ClassPanel
from .pins import SEP, Pins, split_code
from .lesson_mode import LessonMode
from .lessons import LessonsView
from ..live.mode import Live
from ..jobs.longjobs import LongJobs
from ..views.playback import Playback
from ..views.results import Results
from ..jobs.runs import Runs
from ..views.scene import ArmScene
from ..jobs.classroom import Classroom
from ..jobs.scheduler import Scheduler
from ..views.style import SIZES, page_stylesheet
from ..views.table import case_line, changes_line, describe, status_line
from ..web.uploads import limit_uploads
from ..views.callbacks import Guard, on

COALESCE = 0.1  # s: a tab's panel is read and submitted at most once per this, whatever its rate of changes




class Session:
    def __init__(
        self,
        target: Any,
        robot: str = "planar_rr",
        scheduler: Scheduler | None = None,
        host: str = "127.0.0.1:8080",
        preset_code: str | None = None,
        study_client: Callable[[], Any] | None = None,
        window: tuple[int, int] | None = None,
        owner: str | None = None,
        classroom: Classroom | None = None,
        teacher: bool = False,
    ):
        """``host``: the page's address as the browser reached it (for share links);
        ``window``: the page's window (CSS px, as it reported it at connect: the tab's layout,
        :mod:`app.ui.tab.layout`; None: one results column);
        ``preset_code``: a code from the tab's link (see :mod:`app.ui.web.links`), applied instead of
        the opening case; ``study_client()``: the dask client of studies (None: in-process);
        ``owner``: the tab's client address (long jobs are capped per address; None: the tab alone);
        ``classroom``: the server's class (:mod:`app.ui.tab.classroom`), ``teacher``: this tab is the teacher's.
        If building the tab raises (anything), what was built is closed (its threads end) and the
        error goes on to the caller."""
        self._closed = threading.Event()
        try:
            self.owner = owner
            self._build(target, robot, scheduler, host, preset_code, study_client, window)
            if classroom is not None:
                self.classroom = ClassPanel(self, classroom, teacher)
        except BaseException:
            self.close()
            raise

    def _build(self, target: Any, robot: str, scheduler: Scheduler | None, host: str, preset_code: str | None,
               study_client: Callable[[], Any] | None, window: tuple[int, int] | None) -> None:
        """The tab's views, its wiring and its first run (see :meth:`__init__`)."""
        self.target, self.host = target, host
        self.gui = target.gui
        self._own_scheduler = scheduler is None
        self.scheduler = scheduler if scheduler is not None else Scheduler(workers=1)
        self._quiet = threading.local()  # setting a handle from Python runs its callbacks in *this* thread
        self.lesson: int | None = None
        self.presenting = False  # presenter mode (controls folded, plots large)
        self.drawn = -1  # the Runs.version the results column shows
        self._later = Later("tab")  # one thread for the tab's waiting calls (changes within COALESCE s), however many come
        self._changes = Coalesce(COALESCE, "changes", self._later)  # the panel read and submitted at most once per COALESCE s
        self._notice = ""  # said with the status until the next run is shown
        self._status = ""  # the run's own status line (on_status), said after a refusal that stands
        self._case = ""  # the case line of the case applied last (where it came from)
        self.guard = Guard(self._refused)  # every callback of the tab runs through it, and what its page sends
        self.guard.attach(target)
        self.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.layout = layout_for(window)  # decided once, before anything is drawn
        self.results = Results(self.gui, wide=self.layout.wide, atomic=getattr(target, "atomic", None),
                               plot_height=self.layout.plot_height())  # first: the tab shows "simulating…" at once
        self.alerts = Alerts(self.results, self._later)
        self.controls = Controls(self.gui)
        self.guard.panel = {id(h) for h in self.controls.inputs()}  # the edit path checks these and puts them back
        self.controls.set_style(page_stylesheet("normal"))
        limit_uploads(self.gui, MAX_JSON, lambda name, why: self.on_error("Preset not loaded", f"{name}: {why}"))
        self.gui.main_panel.dock_left()
        self.gui.main_panel.set_width(SIZES["normal"][2])
        with self.controls.lesson_slot:
            self.lessons = LessonsView(self.gui, self.start_lesson)
        self.scene = ArmScene(target)
        self.playback = Playback(self.gui, self.scene, atomic=getattr(target, "atomic", None))
        self.playback.fit(self.layout.narrow_view("normal"))
        self.live = Live(self.gui, target, self.results, self.scene, self.playback, lambda: self.runs.wanted,
                         lambda sc: self.edits.submit(lambda: sc), self.on_error)
        self.runs = Runs(self.scheduler, self, self)
        self.longjobs = LongJobs(self.gui, target.scene, self.results.map_tab, self.results.study_tab, self.results.tune_tab,
                                 self.scheduler, self, self.apply, study_client or (lambda: None), self.compare_tuned,
                                 self.owner)
        self.longjobs.current = lambda: self.runs.wanted
        self.pins = Pins(self.gui, self.results.run_tab, 1e5 - 1, self.results.plots, self.scheduler, self.on_extra)
        self.results.extra_legend = self.pins.legend
        self.edits = Edits(self, self._changes)
        self.compare = CompareMode(self)
        self.lesson_mode = LessonMode(self)
        self._wire()
        first, case, pins = opening_scenario(robot), "opening", []
        if preset_code:
            code, pins = split_code(preset_code)
            try:
                first, case = decode(code), "link"
            except ValueError as exc:
                self.on_error("Preset link not loaded", str(exc))
                pins = []
        self.apply(first, case)
        for why in self.pins.open(pins):  # the link's pinned runs, run again
            self.on_error("A pinned run of the link not loaded", why)

    # ---- wiring -----------------------------------------------------------------------------
    def _wire(self) -> None:
        c = self.controls
        c.on_change(lambda handle: self.edits.changed(handle))
        on(c.robot, lambda _e: None if self._muted() else self.apply(opening_scenario(c.robot_name()), "opening"))
        on(c.paper_gains, lambda _e: self.apply(paper_scenario(c.robot_name()), "paper"))
        on(c.opening, lambda _e: self.reset())
        on(c.download_csv, lambda event: self.download(event, "csv"))
        on(c.download_json, lambda event: self.download(event, "json"))
        on(c.download_code, lambda event: self.download(event, "py" if event.target.value == "Python" else "ipynb"))
        on(c.save_preset, lambda event: self._save_preset(event))
        on(c.load_preset, lambda event: self._load(from_preset_json, event.target.value.content))
        on(c.share, lambda _e: self._share())
        on(c.apply_code, lambda _e: self._apply_code(c.code.value))
        on(self.pins.pin, lambda _e: self._pin())
        for i, button in enumerate(c.note_buttons):
            on(button, lambda _e, i=i: self._try_note(i))
        on(c.freeze_b, lambda _e: self.runs.wanted and self.start_compare(self.runs.wanted))
        on(c.b_controller, lambda _e: self.compare.pick_b())
        on(c.effort, lambda _e: None if self._muted() else self.compare.restart())
        on(c.compare_off, lambda _e: self.stop_compare())
        on(self.results.log, lambda _e: None if self._muted() else self._rebuild())
        on(self.results.zoom, lambda _e: None if self._muted() else self.on_extra())  # a redraw: the same plots, a shorter axis
        on(c.text_size, lambda event: self.presenter(True) if event.target.value == "present" else self._projector(event.target.value))
        on(self.results.bench, lambda _e: self.presenter(False))
        on(self.results.save_figure, lambda event: self.runs.result is not None and self.results.export(
            event.target.value, case_name(self.runs.result.scenario) + "_plots"))

    def apply(self, sc: Scenario, case: str = "") -> None:
        """Show ``sc`` in the panel (without one run per control) and run it; ``case`` says where
        it comes from ("opening", "paper", "link", "" = a preset, a cell, a lesson…)."""
        robot_changed = self.scene.robot != sc.robot
        self._changes.drop()  # a change still waiting would read the panel that now shows sc
        self._case = case_line(sc, case, self.lesson)
        self.results.new_case()  # its ▼▲ compare with nothing of the case before
        with self._silently():
            self.controls.show(sc, self._case)
        if robot_changed:
            if self.runs.b_side is not None:  # B's per-joint gains do not fit another robot
                self.stop_compare(rebuild=False)  # (rebuilt once, below)
            self.longjobs.clear()
            if self.pins.runs:
                self.pins.drop(None)  # (another arm's joints)
            self.playback.show(None)
            self.controls.show_notes([n.text for n in notes(sc.robot)])
            self.controls.paper_gains.label = ("Load the paper's own gains" if robot_spec(sc.robot).from_paper
                                               else "Load this arm's preset")
            self.results.build(sc.dof, compare=self.runs.b_side is not None)
            self.scene.load(sc.robot)
            self.longjobs.tuner.for_arm(sc.robot)
        self.longjobs.tuner.follow(sc.controller)
        self.edits.submit(lambda: sc)

    def reset(self) -> None:
        """Back to the robot's opening case (:func:`app.core.opening_scenario`), as the tab opened
        on it: no lesson, no case B (issue 24: only a reload did this)."""
        if self.lesson is not None:
            self.lessons.stopped()
            self.lesson = None
            self.results.set_lesson("", ())
        if self.runs.b_side is not None:
            self.stop_compare(rebuild=False)
        sc = opening_scenario(self.controls.robot_name())
        self.apply(sc, "opening")
        self.results.build(sc.dof)  # once (see stop_compare)
        self.on_extra()

    def case_changed(self, fields: set[str]) -> None:
        """The case line after an edit: where the case came from, and what the user changed since."""
        line = self._case + changes_line(fields)
        self.controls.case_line.content = f'<div class="tsmc-note">{line}</div>'

    # ---- compare mode (app.ui.tab.compare) -----------------------------------------------------
    def start_compare(self, b: Scenario) -> None:
        self.compare.start(b)

    def stop_compare(self, rebuild: bool = True) -> None:
        self.compare.stop(rebuild)

    def compare_tuned(self, a: Scenario, b: Scenario) -> None:
        self.compare.tuned(a, b)

    # ---- lessons -----------------------------------------------------------------------------
    def start_lesson(self, index: int | None) -> None:
        """Lesson ``index`` (None: back to free tuning): :class:`~app.ui.tab.lesson_mode.LessonMode`."""
        self.lesson_mode.start(index)

    # ---- display (called by Runs, from worker threads) -----------------------------------------
    def on_status(self, text: str) -> None:
        """The status line: ``text`` (the run's), after a refusal that stands (issue 35: a refusal
        stays until a newer valid value runs; the result or the check of older work cannot hide it)."""
        self._status = text
        if self.live.on:  # live mode says its own status; batch runs wait for it to end
            return
        if self.controls.notices:
            self._notice = "; ".join(self.controls.notices)
            self.controls.notices.clear()
        refusal = self.edits.refusal if "edits" in self.__dict__ else ""
        said = f"{refusal} · on show: {text}" if refusal else text
        self.results.set_status(said + (f" · {self._notice}" if self._notice else ""))

    def on_progress(self, fraction: float) -> None:
        self.results.progress.value = 100.0 * fraction

    def on_stream(self, part: Result) -> None:
        if not self.live.on:
            self.results.stream(part)

    def on_result(self) -> None:
        res = self.runs.result
        if res is None or self._closed.is_set() or self.live.on:
            return
        self.on_extra()
        if self.runs.interim:
            self.on_status(f"{status_line(res)} — an earlier setting; the newest change is on its way")
            return
        self.on_status(status_line(res))
        self._notice = ""
        self.scene.trails(res)
        self.playback.show(res, self.runs.result_b)

    def on_extra(self) -> None:
        """Redraw the results column from the run state (a new check, prediction or case B)."""
        r = self.runs
        version = r.version
        res = r.result
        if res is None or self._closed.is_set() or res.scenario.robot != self.scene.robot or self.live.on:
            return
        compare = r.b_side is not None
        if compare and self.results.plots.compare is False:
            self.results.build(res.scenario.dof, compare=True)
        self.results.show(res, r.result_b, r.accurate.metrics if r.accurate else None, r.flags, r.predicted,
                          r.checking(), compare=compare, match=r.match_b, check_failed=r.failed.get("check"),
                          effort=r.b_effort, b_accurate=r.accurate_b.metrics if r.accurate_b else None, b_flags=r.flags_b)
        if compare:
            self.playback.show(res, r.result_b, restart=False)
            if r.result_b is not None and r.match_b is not None:  # what B ran, not what was set (issue 24)
                self.controls.b_summary.content = (f"**B**: {describe(r.result_b.scenario)} — its gains × {r.match_b.c:.3g} "
                                                   f"for A's effort (as set: {describe(r.b_side)})")
        self.lesson_mode.cost(r)  # (nothing when no lesson is open)
        self.drawn = max(self.drawn, version)

    def on_error(self, title: str, text: str) -> None:
        """Say an error or a refusal in the results column, under the status line, for a few
        seconds (:class:`~app.ui.tab.alerts.Alerts`)."""
        self.alerts.say(title, text)

    def _refused(self, handle: Any, message: str) -> None:
        """What the tab's guard refused or caught ("<field>: <why>", :mod:`app.ui.views.callbacks`),
        said where the control is: a long-job tab's in its status, the panel's in the status line
        (standing until a valid value runs, the panel put back to the scenario in force), any
        other's as an alert."""
        view = self.longjobs.view_of(handle) if "longjobs" in self.__dict__ else None
        if view is not None:
            view.refuse(message)
        elif id(handle) in self.guard.panel and "edits" in self.__dict__:
            self.edits.refuse(message, self.edits.back_to_in_force())
        else:
            self.on_error("Not run", message)

    # ---- display settings ---------------------------------------------------------------------
    def set_hidden(self, hidden: bool) -> None:
        """The page is hidden (a background tab): replay and live frames stop until it is shown
        again (on viser's event loop, :mod:`app.ui.web.page`: flags and a wake-up only)."""
        self.playback.set_hidden(hidden)
        self.live.set_hidden(hidden)

    def _rebuild(self) -> None:
        if self.runs.wanted is not None:
            self.results.build(self.runs.wanted.dof, compare=self.runs.b_side is not None)
            self.on_extra()

    def _projector(self, size: str) -> None:
        """Text and lines for a projector (≥ 16 px) or a screen."""
        size = "projector" if size.startswith("projector") else "normal"
        self.results.size = size
        self.controls.set_style(page_stylesheet(size))
        self.gui.main_panel.set_width(SIZES[size][2])
        self.results.set_size(size)
        self.playback.fit(self.layout.narrow_view(size))
        self.live.set_size(size)
        self._rebuild()

    def presenter(self, on: bool) -> None:
        """Presenter mode (issue 34): the controls fold to their rail, projector text, the 3D panel
        folded so the arm is unobstructed, the results column shows its status, metric row and two
        plots large (:meth:`Results.set_presenter`); off: the lab bench again, in the text size it
        had before."""
        if on and not self.presenting:
            self._size_before = self.results.size
        self.presenting = on
        if on:
            self._projector("projector")
            self.gui.main_panel.minimize()
            self.playback.panel.minimize()
        else:
            if getattr(self, "_size_before", "projector") == "normal":
                self._projector("screen")
            self.gui.main_panel.expand()
            self.playback.fit(self.layout.narrow_view(self.results.size))
        self.results.set_presenter(on)

    # ---- helpers ------------------------------------------------------------------------------
    @contextlib.contextmanager
    def _silently(self):
        """Set controls from Python without their callbacks starting runs (this thread only)."""
        self._quiet.depth = getattr(self._quiet, "depth", 0) + 1
        try:
            yield
        finally:
            self._quiet.depth -= 1

    def _muted(self) -> bool:
        return getattr(self._quiet, "depth", 0) > 0

    def download(self, event: Any, kind: str) -> None:
        """The run on show, or its case as code, as a file (:func:`app.ui.tab.files.download`)."""
        download(self.runs, getattr(event, "client", None) or self.target, kind)

    def _save_preset(self, event: Any) -> None:
        save_preset(self.runs.wanted, getattr(event, "client", None) or self.target)

    def _load(self, parse: Callable[[Any], Scenario], payload: Any) -> None:
        """Apply the scenario ``parse(payload)``, or say why it is not a preset."""
        try:
            sc = parse(payload)
        except ValueError as exc:
            self.results.set_status(f"preset not loaded: {exc}")
            self.on_error("Preset not loaded", str(exc))
            return
        self.apply(sc)

    def _pin(self) -> None:
        said = self.pins.add(self.runs.result)
        if said:
            self.on_error("Not pinned", said)

    def _apply_code(self, code: str) -> None:
        """A pasted code: the case, and the pinned cases after it (as a share link carries them)."""
        first, pins = split_code(code.strip())
        self._load(decode, first)
        for why in self.pins.open(pins):
            self.on_error("A pinned run of the code not loaded", why)

    def _share(self) -> None:
        if self.runs.wanted is None:
            return
        code = SEP.join([encode(self.runs.wanted)] + self.pins.codes())  # (the pinned cases after the case)
        self.controls.code.value = code
        self.controls.share_text.content = share_text(self.host, code)

    def _try_note(self, index: int) -> None:
        items = notes(self.scene.robot or "planar_rr")
        if index < len(items):
            self.apply(items[index].tried)

    # ---- for tests and benchmarks -------------------------------------------------------------
    @property
    def result(self) -> Result | None:
        return self.runs.result

    @property
    def result_b(self) -> Result | None:
        return self.runs.result_b

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Until the newest change is submitted, its run has finished and the results column shows it."""
        return self.runs.wait_for(lambda: self._changes.idle() and self.runs.idle() and self.drawn >= self.runs.version,
                                  timeout)

    def wait_checked(self, timeout: float = 60.0) -> bool:
        """Until the newest result's accuracy check and predictions are in, and shown."""
        return self.runs.wait_for(lambda: self._changes.idle() and self.runs.idle() and self.runs.flags is not None
                                  and self.runs.predicted is not None
                                  and self.drawn >= self.runs.version, timeout)

    def close(self) -> None:
        """End the tab: its timers, live loop, runs, long jobs, own scheduler, animation and scene.
        Also of a half-built tab (its constructor raised): what exists is closed. Every part is
        closed even if one raises (the first error goes on)."""
        self._closed.set()
        built = self.__dict__
        steps: list[Callable[[], Any]] = []
        steps += [getattr(built[name], method) for name, method in
                  (("_changes", "close"), ("_later", "close"), ("live", "close"), ("runs", "close"), ("longjobs", "cancel"),
                                       ("results", "close"), ("pins", "cancel"), ("classroom", "close")) if name in built]
        if built.get("_own_scheduler") and "scheduler" in built:
            steps.append(self.scheduler.close)
        if "playback" in built:
            steps.append(self.playback.close)
        failed: BaseException | None = None
        for step in steps:
            try:
                step()
            except Exception as exc:
                failed = failed or exc
        if "scene" in built:
            with contextlib.suppress(Exception):  # the client may already be gone
                self.scene.clear()
        if failed is not None:
            raise failed
