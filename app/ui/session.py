"""One browser tab: a thin composition of its views, and the wiring between them.

Where things are:

* :mod:`app.ui.controls` — the left column (header, lessons, every control ↔ the scenario);
* :mod:`app.ui.results` — the right column (status, metric row, plots, full table, long-job tabs);
* :mod:`app.ui.scene` and :mod:`app.ui.playback` — the 3D arm, its legend and the replay;
* :mod:`app.ui.lessons` — the lesson navigator; :mod:`app.ui.longjobs` — gain map and study;
* :mod:`app.ui.runs` — the runs of the tab: newest wins, and what belongs to the result on show.

A control's effect: :meth:`Session._changed` → :meth:`Runs.submit` → (worker) →
:meth:`Session.on_result` / :meth:`Session.on_extra` → :meth:`Results.show`. The page is built result
column first, so the tab shows "simulating…" at once while the first run goes.
"""
from __future__ import annotations

import contextlib
import html
import math
import threading
import time
import traceback
from typing import Any, Callable

from ..core import (
    MAX_JSON,
    Result,
    Scenario,
    decode,
    encode,
    from_preset_json,
    lessons,
    notes,
    opening_scenario,
    paper_scenario,
    robot_spec,
    switch_controller,
    to_csv,
    to_json,
    to_notebook,
    to_preset_json,
    to_script,
)
from .controls import CONTROLLER_KEYS, Controls
from .lessons import LessonsView, callout
from .links import share_link
from .live import Live
from .longjobs import LongJobs
from .playback import Playback
from .results import Results, wants_wide
from .runs import Runs
from .scene import ArmScene
from .scheduler import Scheduler
from .style import SIZES, stylesheet
from .table import describe, status_line
from .uploads import limit_uploads

EFFORTS = {"equal peak |τ|": "peak", "equal RMS τ": "rms"}
NOTES = 2  # notifications a tab keeps on screen at once
EARLY = 4.0  # s after a page's first canvas report during which its reports are taken at their narrowest
COALESCE = 0.1  # s: a tab's panel is read and submitted at most once per this, whatever its rate of changes


class Later:
    """Calls, per key, the newest of the functions handed to :meth:`call` after its delay, on one
    thread (started at the first call, ended by :meth:`close`): a burst of calls costs one thread,
    not one each (a Timer per call: 3000 refused values, 277 threads), a newer call replaces the
    one of its key still waiting, and one thread serves a tab's keys (its refusals, its changes)."""

    def __init__(self, name: str):
        self.name = name
        self._cond = threading.Condition()
        self._pending: dict[str, tuple[float, Callable[[], None]]] = {}  # key -> (when, what)
        self._thread: threading.Thread | None = None
        self._closed = False

    def call(self, delay: float, fn: Callable[[], None], key: str = "") -> None:
        """``fn()`` in ``delay`` s, unless another call of ``key`` comes first (then that one, in its delay)."""
        with self._cond:
            if self._closed:
                return
            self._pending[key] = (time.monotonic() + delay, fn)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=f"later-{self.name}", daemon=True)
                self._thread.start()
            self._cond.notify()

    def _due(self) -> str | None:
        """(Under the lock.) The key whose call is due, else None."""
        now = time.monotonic()
        return next((k for k, (when, _) in self._pending.items() if when <= now), None)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (key := self._due()) is None:
                    soonest = min((when for when, _ in self._pending.values()), default=None)
                    self._cond.wait(None if soonest is None else soonest - time.monotonic())
                if self._closed:
                    return
                fn = self._pending.pop(key)[1]
            try:
                fn()
            except Exception:  # a closing tab's handles may be gone: the thread serves on
                traceback.print_exc()

    def close(self) -> None:
        """Nothing more is called; the thread ends (joined)."""
        with self._cond:
            self._closed = True
            self._pending.clear()
            self._cond.notify()
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)


class Coalesce:
    """At most one call per ``period`` s of the newest function handed to :meth:`call`, and the
    last one always made: a call that comes within ``period`` s of the previous one (or while one
    runs) waits, replacing any that waits, until the period is over (on a :class:`Later`
    thread). So a burst of changes from one tab (a dragged slider: 20 a second; a raw client:
    hundreds) costs at most one read and submit per period, of its newest values; the first
    change of a pause is made at once, in the caller's thread. ``clock``: monotonic seconds
    (a test drives its own); ``later``: the thread that makes the calls that wait (shared with
    the tab's other waits, under the key ``name``)."""

    def __init__(self, period: float, name: str, later: Later, clock: Callable[[], float] = time.monotonic):
        self.period, self.name, self.clock = period, name, clock
        self._lock = threading.Lock()
        self._pending: Callable[[], None] | None = None
        self._busy = False  # a call is being made (by the thread that made it busy)
        self._next = float("-inf")  # no call starts before this (clock s)
        self._later = later
        self.made = 0  # calls made so far

    def call(self, fn: Callable[[], None]) -> None:
        """Make ``fn()`` now if the period allows and none runs, else as soon as it does (unless a
        newer call replaces it)."""
        with self._lock:
            self._pending = fn
            if not self._take():
                return
        self._drain()

    def _take(self) -> bool:
        """(Under the lock, a call pending.) Become the thread that makes calls, or leave it to the
        one making them, or to the Later thread at the end of the period."""
        if self._busy:
            return False
        if self.clock() < self._next:
            self._defer()
            return False
        self._busy = True
        return True

    def _defer(self) -> None:
        """(Under the lock.) The pending call at the end of the period, on the Later thread."""
        self._later.call(max(0.0, self._next - self.clock()), self._flush, self.name)

    def _flush(self) -> None:
        with self._lock:
            if self._pending is None or not self._take():
                return
        self._drain()

    def _drain(self) -> None:
        """(Busy.) Make the pending call, then any that came meanwhile, as the period allows."""
        while True:
            with self._lock:
                fn = self._pending
                if fn is None or self.clock() < self._next:
                    self._busy = False
                    if fn is not None:
                        self._defer()
                    return
                self._pending, self._next = None, self.clock() + self.period
                self.made += 1
            try:
                fn()
            except BaseException:
                with self._lock:
                    self._busy = False
                    if self._pending is not None:
                        self._defer()
                raise

    def drop(self) -> None:
        """Forget the call waiting, if any (what it would read has been replaced)."""
        with self._lock:
            self._pending = None

    def idle(self) -> bool:
        """No call waiting or being made."""
        with self._lock:
            return self._pending is None and not self._busy

    def close(self) -> None:
        """No more calls (the Later thread is its owner's to end)."""
        with self._lock:
            self._pending = None


class Session:
    def __init__(
        self,
        target: Any,
        robot: str = "planar_rr",
        scheduler: Scheduler | None = None,
        host: str = "127.0.0.1:8080",
        preset_code: str | None = None,
        study_client: Callable[[], Any] | None = None,
    ):
        """``host``: the page's address as the browser reached it (for share links);
        ``preset_code``: a code from the tab's link (see :mod:`app.ui.links`), applied instead of
        the opening case; ``study_client()``: the dask client of studies (None: in-process).
        If building the tab raises (anything), what was built is closed (its threads end) and the
        error goes on to the caller."""
        self._closed = threading.Event()
        try:
            self._build(target, robot, scheduler, host, preset_code, study_client)
        except BaseException:
            self.close()
            raise

    def _build(self, target: Any, robot: str, scheduler: Scheduler | None, host: str, preset_code: str | None,
               study_client: Callable[[], Any] | None) -> None:
        """The tab's views, its wiring and its first run (see :meth:`__init__`)."""
        self.target, self.host = target, host
        self.gui = target.gui
        self._own_scheduler = scheduler is None
        self.scheduler = scheduler if scheduler is not None else Scheduler(workers=1)
        self._quiet = threading.local()  # setting a handle from Python runs its callbacks in *this* thread
        self.lesson: int | None = None
        self.drawn = -1  # the Runs.version the results column shows
        self._canvas = 0  # the 3D canvas's last reported width (px)
        self._laid_out = False  # whether a layout has been decided from a canvas report yet
        self._first_report: float | None = None  # when the page first reported its canvas (monotonic s)
        self._layout_timer: threading.Timer | None = None
        self._invalid: tuple[Any, Any] | None = None  # (handle, value): a box left with a refused value
        self._edit_lock = threading.Lock()
        self._later = Later("tab")  # one thread for the tab's waiting calls (changes within COALESCE s), however many come
        self._changes = Coalesce(COALESCE, "changes", self._later)  # the panel read and submitted at most once per COALESCE s
        self._notice = ""  # said with the status until the next run is shown
        self._notes: list[Any] = []  # the notifications on screen, oldest first (at most NOTES)
        self.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.results = Results(self.gui)  # first: the tab shows "simulating…" at once
        self.controls = Controls(self.gui)
        self.controls.set_style(stylesheet("normal"))
        limit_uploads(self.gui, MAX_JSON, lambda name, size: self.on_error(
            "Preset not loaded", f"{name}: {size} bytes, more than the {MAX_JSON} bytes a preset may have"))
        self.gui.main_panel.dock_left()
        self.gui.main_panel.set_width(SIZES["normal"][2])
        with self.controls.lesson_slot:
            self.lessons = LessonsView(self.gui, self.start_lesson)
        self.scene = ArmScene(target)
        self.playback = Playback(self.gui, self.scene)
        self.live = Live(self.gui, target, self.results, self.scene, self.playback, lambda: self.runs.wanted,
                         lambda sc: self._submit(lambda: sc), self.on_error)
        self.runs = Runs(self.scheduler, self, self)
        self.longjobs = LongJobs(self.gui, target.scene, self.results.map_tab, self.results.study_tab, self.results.tune_tab,
                                 self.scheduler, self, self.apply, study_client or (lambda: None), self.compare_tuned)
        self.longjobs.current = lambda: self.runs.wanted
        self._wire()
        camera = getattr(target, "camera", None)
        if camera is not None:  # the canvas's size tells how wide the window is
            camera.on_update(lambda cam: self._viewport(int(getattr(cam, "image_width", 0) or 0)))
            self._viewport(int(getattr(camera, "image_width", 0) or 0))  # it may have reported already
        first, case = opening_scenario(robot), "opening"
        if preset_code:
            try:
                first, case = decode(preset_code), "link"
            except ValueError as exc:
                self.on_error("Preset link not loaded", str(exc))
        self.apply(first, case)

    # ---- wiring -----------------------------------------------------------------------------
    def _wire(self) -> None:
        c = self.controls
        c.on_change(lambda handle: self._changed(handle))
        c.robot.on_update(lambda _e: None if self._muted() else self.apply(opening_scenario(c.robot_name()), "opening"))
        c.paper_gains.on_click(lambda _e: self.apply(paper_scenario(c.robot_name()), "paper"))
        c.opening.on_click(lambda _e: self.reset())
        c.download_csv.on_click(lambda event: self.download(event, "csv"))
        c.download_json.on_click(lambda event: self.download(event, "json"))
        c.download_code.on_click(lambda event: self.download(event, "py" if event.target.value == "Python" else "ipynb"))
        c.save_preset.on_click(lambda event: self._save_preset(event))
        c.load_preset.on_upload(lambda event: self._load(from_preset_json, event.target.value.content))
        c.share.on_click(lambda _e: self._share())
        c.apply_code.on_click(lambda _e: self._load(decode, c.code.value))
        for i, button in enumerate(c.note_buttons):
            button.on_click(lambda _e, i=i: self._try_note(i))
        c.freeze_b.on_click(lambda _e: self.runs.wanted and self.start_compare(self.runs.wanted))
        c.b_controller.on_update(lambda _e: self._pick_b())
        c.effort.on_update(lambda _e: None if self._muted() else self._restart_compare())
        c.compare_off.on_click(lambda _e: self.stop_compare())
        self.results.log.on_update(lambda _e: self._rebuild())
        self.results.zoom.on_update(lambda _e: self.on_extra())  # a redraw: the same plots, a shorter axis
        c.text_size.on_click(lambda event: self._projector(event.target.value))

    def apply(self, sc: Scenario, case: str = "") -> None:
        """Show ``sc`` in the panel (without one run per control) and run it; ``case`` says where
        it comes from ("opening", "paper", "link", "" = a preset, a cell, a lesson…)."""
        robot_changed = self.scene.robot != sc.robot
        self._changes.drop()  # a change still waiting would read the panel that now shows sc
        with self._silently():
            self.controls.show(sc, self._case_line(sc, case))
        if robot_changed:
            if self.runs.b_side is not None:  # B's per-joint gains do not fit another robot
                self.stop_compare()
            self.longjobs.clear()
            self.playback.show(None)
            self.controls.show_notes([n.text for n in notes(sc.robot)])
            self.controls.paper_gains.label = ("Load the paper's own gains" if robot_spec(sc.robot).from_paper
                                               else "Load this arm's preset")
            self.results.build(sc.dof, compare=self.runs.b_side is not None)
            self.scene.load(sc.robot)
        self.longjobs.tuner.follow(sc.controller)
        self._submit(lambda: sc)

    def reset(self) -> None:
        """Back to the robot's opening case (:func:`app.core.opening_scenario`), as the tab opened
        on it: no lesson, no case B (issue 24: only a reload did this)."""
        if self.lesson is not None:
            self.lessons.stopped()
            self.start_lesson(None)
        if self.runs.b_side is not None:
            self.stop_compare()
        self.apply(opening_scenario(self.controls.robot_name()), "opening")

    def _case_line(self, sc: Scenario, case: str) -> str:
        """One visible line on the case on show (the longer reason in its tooltip)."""
        spec = robot_spec(sc.robot)
        if case == "opening" and "opening" in spec.raw:
            short, why = spec.raw["opening"]["short"], spec.raw["opening"]["why"]
            return f'<b>Opening case</b>: {short} <u title="{html.escape(why)}">why?</u>'
        if case == "paper" and "paper_why" in spec.raw:
            return f'<b>{spec.raw["paper_short"]}</b> <u title="{html.escape(spec.raw["paper_why"])}">why?</u>'
        if case == "opening":
            return "<b>This arm's preset</b>: every joint settles in about 0.2 s at u = 1 (payload + 10 % inertia)."
        if case == "link":
            return "<b>Opened from a link</b>: " + html.escape(describe(sc))
        return ""

    def _submit(self, read: Callable[[], Scenario], handle: Any = None) -> None:
        """Run the scenario ``read()`` gives (in live mode: apply it to the running arm); a bad
        value (``handle``'s, when a control changed) is refused at once (:meth:`_refuse`)."""
        before = None if handle is None else handle.value
        try:
            if self.live.on:
                self.live.submit(read())
            else:
                self.runs.submit(read)
        except ValueError as exc:  # the core (or a slider's range) names the field
            if handle is not None:
                if not _same(handle.value, before):
                    return  # typed on meanwhile: the newer value's own callback runs it (or refuses it)
                with self._edit_lock:
                    self._invalid = (handle, before)
            self._refuse(str(exc))
            return
        with self._edit_lock:
            self._invalid = None
        if self.live.on:  # the panel reads: a refusal on show is over (a batch run's "running…" replaces it)
            self.live.notice("")

    def _restore_invalid(self, handle: Any) -> None:
        """The user moved on from a box left with a refused value (``handle`` changed, not it):
        that box returns to the value on show, and the next status says so. Never the box being
        typed in: the page sends its text at every key, and a value written into it under the
        typing hand makes the next keys land in that text (issue 24: ρ "0.65" ran as 0.55)."""
        with self._edit_lock:
            invalid, self._invalid = self._invalid, None
        if invalid is None:
            return
        box, refused = invalid
        if box is handle:  # still being typed in: its own change says what happens
            with self._edit_lock:
                self._invalid = invalid
            return
        if not _same(box.value, refused):  # changed since (the page clamped it, or it was set)
            return
        good = self.live.scenario if self.live.on else self.runs.wanted  # the newest valid scenario
        shown = None if good is None else self.controls.value_in(box, good)
        if shown is None:
            return
        with self._silently():
            box.value = shown
        self.controls.notices.append(f"{box.label} back to {shown:g} ({refused:g} was not run)"
                                     if isinstance(shown, float) else f"{box.label} back to the value on show")

    def _changed(self, handle: Any) -> None:
        """A control changed (a GUI callback): the panel is read and run, at most once per
        :data:`COALESCE` s (:class:`Coalesce`: the newest values, the last change always)."""
        if self._muted():
            return
        c = self.controls
        self._restore_invalid(handle)
        if handle is c.controller:  # a controller in its textbook form (e.g. eq. 10-11: sign, k1 = 0)
            def read() -> Scenario:
                sc = switch_controller(c.read(), CONTROLLER_KEYS[c.controller.value])
                with self._silently():
                    c.show(sc)
                self.longjobs.tuner.follow(sc.controller)
                return sc

            self._changes.call(lambda: self._submit(read))
            return
        if handle in (c.control, c.switching, c.filtered, c.plant):
            c.show_relevant(_peek(c))
        self._changes.call(lambda: self._submit(self._read_and_say, handle))

    def _read_and_say(self) -> Scenario:
        sc = self.controls.read()
        self.controls.show_relevant(sc)
        return sc

    def _refuse(self, message: str) -> None:
        """A bad value is not run, and the status says why at once. The box keeps what was typed:
        the user may be typing on (ρ = 0.7 reaches the server as 0 first), and the server cannot
        tell; it returns to the value on show when another control changes
        (:meth:`_restore_invalid`), and the page itself clamps a slider's box to its range when
        the box loses the focus."""
        self.results.set_status(f"not run: {message} — the run on show is unchanged")
        if self.live.on:
            self.live.notice(f"not run: {message}")

    # ---- compare mode ------------------------------------------------------------------------
    def start_compare(self, b: Scenario) -> None:
        """Compare the panel's scenario (A) with ``b``'s controller and gains (B)."""
        self.results.build(b.dof, compare=True)
        self.scene.show_b(True)
        self.controls.compare_off.visible = True
        self.controls.b_summary.content = f"**B**: {describe(b)}"
        self.runs.set_compare(b, EFFORTS.get(self.controls.effort.value))

    def compare_tuned(self, a: Scenario, b: Scenario) -> None:
        """A = ``a`` in the panel, B = ``b``'s gains as they are (a tuning against what was there)."""
        with self._silently():
            self.controls.effort.value = "as set"
        self.apply(a)
        self.start_compare(b)

    def _restart_compare(self) -> None:
        if self.runs.b_side is not None:
            self.runs.set_compare(self.runs.b_side, EFFORTS.get(self.controls.effort.value))

    def stop_compare(self) -> None:
        self.runs.set_compare(None)
        self.scene.show_b(False)
        dof = self.runs.wanted.dof if self.runs.wanted else 2
        self.results.build(dof)
        self.controls.compare_off.visible = False
        self.controls.b_summary.content = ""
        with self._silently():
            self.controls.b_controller.value = "—"
        self.on_extra()

    def _pick_b(self) -> None:
        choice = self.controls.b_controller.value
        if self._muted() or choice == "—" or self.runs.wanted is None:
            return
        self.start_compare(switch_controller(self.runs.wanted, CONTROLLER_KEYS[choice]))

    # ---- lessons -----------------------------------------------------------------------------
    def start_lesson(self, index: int | None) -> None:
        """Set up lesson ``index`` (None: back to free tuning)."""
        self.lesson = index
        if index is None:
            self.results.set_lesson("", ())
            self.results.build(self.runs.wanted.dof if self.runs.wanted else 2, compare=self.runs.b_side is not None)
            self.on_extra()
            return
        items = lessons()
        lesson = items[index]
        self.results.set_lesson(callout(index, lesson, len(items)), lesson.highlight)
        with self._silently():
            self.results.log.value = lesson.log
            self.results.zoom.value = False  # a lesson's story runs over the whole run (β: 16 s of sliding)
            self.controls.effort.value = {"peak": "equal peak |τ|", "rms": "equal RMS τ"}.get(lesson.equal_effort or "", "as set")
        if self.runs.b_side is not None and lesson.b is None:
            self.stop_compare()
        self.apply(lesson.a)
        if lesson.b is not None:
            self.start_compare(lesson.b)
        else:
            self.results.build(lesson.a.dof)
            self.on_extra()
        self.controls.spotlight(lesson.teaches)  # the slider being taught in view, outlined

    # ---- display (called by Runs, from worker threads) -----------------------------------------
    def on_status(self, text: str) -> None:
        if self.live.on:  # live mode says its own status; batch runs wait for it to end
            return
        if self.controls.notices:
            self._notice = "; ".join(self.controls.notices)
            self.controls.notices.clear()
        self.results.set_status(text + (f" · {self._notice}" if self._notice else ""))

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
                          r.checking(), compare=compare, match=r.match_b, check_failed=r.failed.get("check"))
        if compare:
            self.playback.show(res, r.result_b, restart=False)
            if r.result_b is not None and r.match_b is not None:  # what B ran, not what was set (issue 24)
                self.controls.b_summary.content = (f"**B**: {describe(r.result_b.scenario)} — its gains × {r.match_b.c:.3g} "
                                                   f"for A's effort (as set: {describe(r.b_side)})")
        self.drawn = max(self.drawn, version)

    def on_error(self, title: str, text: str) -> None:
        """A notification in the tab; at most NOTES stay on screen (the oldest go: nine stacked over
        the results column hid it)."""
        notify = getattr(self.target, "add_notification", None)
        if notify is None:
            return
        note = notify(title, text, color="red" if "rror" in title or "Invalid" in title else "yellow", auto_close_seconds=8.0)
        with self._edit_lock:
            self._notes.append(note)
            old, self._notes = self._notes[:-NOTES], self._notes[-NOTES:]
        for gone in old:
            with contextlib.suppress(Exception):  # closed already (its 8 s are over, or by the user)
                gone.remove()

    # ---- display settings ---------------------------------------------------------------------
    def _rebuild(self) -> None:
        if self.runs.wanted is not None:
            self.results.build(self.runs.wanted.dof, compare=self.runs.b_side is not None)
            self.on_extra()

    def _viewport(self, canvas: int) -> None:
        """A wide window gets the second results column (see :mod:`app.ui.results`): the report
        is taken (:meth:`_report`) and the layout decided when it says so (debounced)."""
        if canvas <= 0 or self._closed.is_set():
            return
        settle = self._report(canvas, time.monotonic())
        if self._layout_timer is not None:
            self._layout_timer.cancel()
        self._layout_timer = threading.Timer(settle, self._relayout)
        self._layout_timer.daemon = True
        self._layout_timer.start()

    def _report(self, canvas: int, now: float) -> float:
        """Take the page's report that its 3D canvas is ``canvas`` px wide at time ``now`` (s);
        return in how many seconds the layout is to be decided. The page reports its canvas's width
        while the columns dock (the first report may be of the canvas before any panel docked, the
        whole window), so: during the first EARLY s after the page's *first report* the narrowest
        report counts (the canvas with its columns docked) and the layout is decided at the end of
        that window; later the last report counts, 0.5 s after it came. Counted from the first
        report, not from the tab's opening: on a busy machine the page may first report seconds
        after its websocket opened, and a window counted from the opening would be over by then,
        so the undocked width alone would choose two columns for a 1280 px window."""
        if self._first_report is None:
            self._first_report = now
        early = now < self._first_report + EARLY
        self._canvas = min(self._canvas, canvas) if early and self._canvas else canvas
        return max(0.5, self._first_report + EARLY - now)

    def _relayout(self) -> None:
        if self._closed.is_set():
            return
        with self.results.lock:
            changed = self.results.set_wide(wants_wide(self._canvas, self.results.wide, self.results.size))
            if not changed and not self._laid_out:  # the first layout decided is one column: make its width hold
                self.results.settle()
            elif not changed:
                self.results.confirm_width()
            self._laid_out = True
        self.playback.fit(self._canvas)
        if changed:
            self._rebuild()

    def _projector(self, size: str) -> None:
        """Text and lines for a projector (≥ 16 px) or a screen."""
        size = "projector" if size.startswith("projector") else "normal"
        self.results.size = size
        self.controls.set_style(stylesheet(size))
        self.gui.main_panel.set_width(SIZES[size][2])
        self.results.set_size(size)
        self.live.set_size(size)
        self._rebuild()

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
        """The run on show as CSV or JSON (what the panel shows: the same Result object, and in
        the JSON its accuracy check, as the table shows it: the ≈ values and the artefacts), or
        its case as a Python script (``py``) or a notebook (``ipynb``)."""
        r = self.runs
        with r.lock:  # the check and the predictions of this very result
            res, predicted, flags = r.result, r.predicted, r.flags
            accurate = r.accurate.metrics if r.accurate is not None else None
        client = getattr(event, "client", None) or self.target
        if res is None or not hasattr(client, "send_file_download"):
            return
        name = f"tsmc_{res.scenario.robot}_{res.scenario.controller}"
        if kind == "csv":
            client.send_file_download(name + ".csv", to_csv(res).encode())
        elif kind == "py":
            client.send_file_download(name + ".py", to_script(res.scenario, name + ".py").encode())
        elif kind == "ipynb":
            client.send_file_download(name + ".ipynb", to_notebook(res.scenario, name + ".ipynb").encode())
        else:
            client.send_file_download(name + ".json", to_json(res, predicted, accurate, flags).encode())

    def _save_preset(self, event: Any) -> None:
        client = getattr(event, "client", None) or self.target
        if self.runs.wanted is not None and hasattr(client, "send_file_download"):
            client.send_file_download(f"tsmc_preset_{self.runs.wanted.robot}.json", to_preset_json(self.runs.wanted).encode())

    def _load(self, parse: Callable[[Any], Scenario], payload: Any) -> None:
        """Apply the scenario ``parse(payload)``, or say why it is not a preset."""
        try:
            sc = parse(payload)
        except ValueError as exc:
            self.results.set_status(f"preset not loaded: {exc}")
            self.on_error("Preset not loaded", str(exc))
            return
        self.apply(sc)

    def _share(self) -> None:
        if self.runs.wanted is None:
            return
        code = encode(self.runs.wanted)
        self.controls.code.value = code
        link = share_link(self.host, code)
        self.controls.share_text.content = f"Open this case: [{link[:48]}…]({link})\n\nor paste the preset code below."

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
        if built.get("_layout_timer") is not None:
            steps.append(self._layout_timer.cancel)
        steps += [getattr(built[name], method) for name, method in
                  (("_changes", "close"), ("_later", "close"), ("live", "close"), ("runs", "close"), ("longjobs", "cancel"),
                                       ("results", "close")) if name in built]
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


def _same(a: Any, b: Any) -> bool:
    """``a == b``, NaN equal to NaN (a box left at NaN is still the refused value)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def _peek(controls: Controls) -> Scenario | None:
    """The panel's scenario if it reads, else None (for showing the relevant controls)."""
    try:
        return controls.read()
    except ValueError:
        return None
