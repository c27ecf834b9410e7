"""Live mode of a tab: the arm runs in real time; push it, move its target, retune it mid-motion.

Shows, in the 3D view's floating panel: the **Live** switch and, while it is on (the replay
controls and their legend hide), the speed (0.1–1× real time), one kick button per joint, the
target-handle switch, Restart and, folded, the settings: kick size (N·m) and duration (s), the
drag spring's stiffness K (N/m).
In the 3D view: a handle on the tool — drag it and the spring pulls the tool with
F = K·(handle − tool) (the red arrow, from the tool to the handle: F/K); let go and F = 0 — a
kick's mark (a red arc arrow from the tool along the circle the kicked joint turns it on, the
way the kick turns it) while the kick acts and at least :data:`KICK_SHOWN` s, and,
when switched on, a target handle: the reference follows it (inverse kinematics, then the
prefilter). In the results column, in place of the run's metric row and plots: the live status,
a rolling metric row (IAE and TV over the last 10 s, |e| and |σ| now, the recovery after the
last disturbance) and plots of e, σ and τ scrolling over the last 10 s, with the changes (grey),
the kicks and drags (red) and the target moves (purple) marked on the time axis.

Calls :class:`app.core.sim.live.LiveRun` (the arm: the batch runs' plant, controller and kernel) and
:class:`app.core.sim.live.Pacer` (real time); it computes nothing itself.

Threads and cost: each live tab has one thread of its own (``live-…``) in the server process.
Every 1/:data:`FPS` s it runs the steps the clock owes, poses the arm, and every few frames
redraws the plots (10 Hz) and the metric row (≈ 4 Hz). GUI callbacks only record, under the
tab's lock: a change, a kick, the newest handle position (the handles' callbacks are ``async``:
they run in order on the event loop). Live loops share the server process's GIL with the web
server, while batch runs go to child processes (one per core), so the live arms of all tabs
together may use :data:`LIVE_BUDGET` of a core (:class:`Budget`, each arm its :func:`live_cost`,
measured in bench/bench_live.py); a loop that cannot keep real
time says so and runs slower (the clock drops its backlog) instead of queueing work. Switching
Live off or closing the tab ends the thread at once (joined).
"""
from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from typing import Any, Callable

import numpy as np

from ...core import DRAG_STIFFNESS, FIXED, KICK_TIME, LiveRun, Pacer, Scenario, default_kick, load_arm
from ..views.scene import ArmScene
from .budget import BUDGET, live_cost
from .handles import KICK_SHOWN, KickMark, LiveScene
from .plots import LivePlots, event_line, metric_row
from ..views.callbacks import on, why

LOG = logging.getLogger("tsmc-lab")
SPEEDS = (0.1, 1.0)  # the speeds (× real time) the pacer takes: the slider's range

FPS = 30.0
PLOT_EVERY = 3  # frames between plot updates (10 Hz)
TEXT_EVERY = 10  # frames between metric-row and status updates (3 Hz)
PLOT_POINTS = 400
NOTICE = 6.0  # s a notice stays in the live status
JOIN = 5.0  # s stop() waits for the loop thread to end before it goes on (its writes are ordered anyway: _writes)


class LiveControls:
    """The live switch and the controls it shows, in the 3D view's floating panel."""

    def __init__(self, gui: Any, tab: Any):
        with tab:
            self.switch = gui.add_checkbox("Live: the arm runs in real time", False,
                                           hint="changes apply mid-motion; kick a joint, drag the tool, move the target")
            self.speed = gui.add_slider("Speed (× real time)", 0.1, 1.0, 0.05, 1.0, visible=False)
            self.kick = gui.add_button_group("Kick joint", ("1", "2"), visible=False,
                                             hint="a torque pulse on that joint (size and duration in the settings below)")
            self.target = gui.add_checkbox("Move the target (handle)", False, visible=False,
                                           hint="the reference follows the handle: inverse kinematics, then a smooth prefilter")
            self.restart = gui.add_button("Restart from t = 0", visible=False)
            self.settings = gui.add_folder("Kick and drag settings", expand_by_default=False, visible=False)
            with self.settings:
                self.kick_size = gui.add_slider("Kick size (N·m)", 0.0, 1400.0, 1.0, 140.0)
                self.kick_time = gui.add_slider("Kick duration (s)", 0.005, 0.5, 0.005, KICK_TIME)
                self.stiffness = gui.add_slider("Drag spring K (N/m)", 0.0, 1000.0, 10.0, DRAG_STIFFNESS,
                                                hint="drag the handle on the tool: F = K·(handle − tool); let go: F = 0")
        self.shown = (self.speed, self.kick, self.target, self.restart, self.settings)

    def show(self, on: bool) -> None:
        for handle in self.shown:
            handle.visible = on

    def fit(self, sc: Scenario) -> None:
        """Kick buttons for the arm's joints, a kick size that suits it."""
        self.kick.options = tuple(str(j + 1) for j in range(sc.dof))
        size = default_kick(load_arm(sc.robot))
        self.kick_size.max, self.kick_size.step = 10.0 * size, max(size / 100.0, 0.01)
        self.kick_size.value = size


class Live:
    """Live mode of one tab (see the module docstring). ``current()`` is the scenario on show
    (the one live mode starts from), ``ended(sc)`` is told the live scenario when live mode ends
    (the tab runs it as a batch run again), ``notify(title, text)`` shows a notification."""

    def __init__(self, gui: Any, target: Any, results: Any, scene: ArmScene, playback: Any,
                 current: Callable[[], Scenario | None], ended: Callable[[Scenario], None],
                 notify: Callable[[str, str], None]):
        self.target, self.results, self.scene, self.playback = target, results, scene, playback
        self.current, self.ended, self.notify = current, ended, notify
        self.controls = LiveControls(gui, playback.tab)
        self.plots = LivePlots(gui, results.run_tab, results.legend.order + 0.1)
        self.lock = threading.RLock()  # the run: the loop's steps and the callbacks' inputs
        self.run: LiveRun | None = None
        self.view: LiveScene | None = None
        self.pacer: Pacer | None = None
        self.thread: threading.Thread | None = None
        self._stop = threading.Event()  # the current loop thread's (each thread has its own: a late one cannot be revived)
        self._writes = threading.Lock()  # a frame's messages, and stop()'s: a stopped loop's frame never lands after them
        self.hidden = False  # the page is hidden: the loop rests (set_hidden)
        self._shown = threading.Condition()  # wakes a resting loop: shown again, or stopped
        self.atomic = getattr(target, "atomic", contextlib.nullcontext)  # a frame's messages as one block
        self._switching = threading.RLock()  # start, stop, restart: one at a time (callbacks run in parallel)
        self.frames = 0
        self.cpu = {"sim": 0.0, "draw": 0.0}  # thread CPU seconds of the loop: stepping, drawing
        self.target_status = ""
        self._size = "normal"
        self._started = 0.0
        self._notice: tuple[str, float] = ("", 0.0)  # (text, until) said with the status
        self._quiet = threading.local()  # the switch set from Python: not a user's click
        c = self.controls
        on(c.switch, lambda _e: self._switched())
        on(c.speed, lambda _e: self._speed())
        on(c.kick, lambda event: self.kick(int(event.target.value) - 1))
        on(c.target, lambda _e: self._target_mode())
        on(c.restart, lambda _e: self.run is not None and self.restart(self.run.sc))

    @property
    def on(self) -> bool:
        return self.thread is not None

    @property
    def scenario(self) -> Scenario | None:
        return self.run.sc if self.run is not None else None

    # ---- switching ----------------------------------------------------------------------------
    def _set_switch(self, on: bool) -> None:
        if bool(self.controls.switch.value) != on:
            self._quiet.on = True
            try:
                self.controls.switch.value = on
            finally:
                self._quiet.on = False

    def _switched(self) -> None:
        """A click on the switch. Clicks arrive as parallel callbacks: each reads the switch's
        newest value under the switching lock, so the last one leaves the tab as the switch says."""
        if getattr(self._quiet, "on", False):
            return
        with self._switching:
            want = bool(self.controls.switch.value)
            if want and not self.on:
                sc = self.current()
                if sc is not None:
                    self.start(sc)
            elif not want and self.on:
                self.stop()

    def start(self, sc: Scenario) -> bool:
        """Live mode on ``sc`` (False, said, if the server's live budget has no room for its arm)."""
        with self._switching:
            if self.on:
                return True
            if not self._take(sc):
                self._set_switch(False)
                return False
            self._set_switch(True)
            self.playback.suspend(True)
            self.scene.show_trails(False)
            self.results.set_live(True)
            self.controls.show(True)
            self._begin(sc)
            return True

    def _begin(self, sc: Scenario) -> None:
        """A new run of ``sc`` from t = 0 and its thread."""
        speed = self._checked_speed()
        with self.lock:
            rebuild = self.run is None or self.run.sc.robot != sc.robot
            self.run = LiveRun(sc)
            self.pacer = Pacer(sc.dt, speed)
            if rebuild:
                if self.view is not None:
                    self.view.remove()
                self.view = LiveScene(self.target, self.run.kinematics, self.run.q)
                self.controls.fit(sc)
                self.plots.build(sc.dof, self._size, visible=True)
            self.controls.target.value = False
            self.target_status = ""
            self.view.kicks = {}  # the last run's (their times are that run's)
        self.plots.show(True)
        self._stop = stop = threading.Event()  # (a new one: the old thread, if it is still alive, stays stopped)
        self.cpu, self.frames, self._started = {"sim": 0.0, "draw": 0.0}, 0, time.perf_counter()
        self.thread = threading.Thread(target=self._loop, args=(stop,), name=f"live-{id(self):x}", daemon=True)
        self.thread.start()

    def _end_thread(self) -> None:
        thread, self.thread = self.thread, None
        self._stop.set()
        with self._shown:
            self._shown.notify_all()
        if thread is not None and thread is not threading.current_thread():
            thread.join(JOIN)

    def stop(self, resume: bool = True) -> None:
        """Live mode off: the loop ends now; the tab shows batch runs again (of the live scenario).
        Again (or when off): nothing more is given back."""
        with self._switching:
            self._end_thread()
            BUDGET.give(self)
            sc = self.scenario
            # (after a frame in progress: under load a frame may outlast the join; its status is older)
            with self._writes, contextlib.suppress(Exception):  # the client may be gone (close)
                self._set_switch(False)
                self.controls.show(False)
                self.plots.show(False)
                self.results.set_live(False)
                self.scene.show_trails(True)
                self.playback.suspend(False)
                if self.view is not None:
                    self.view.remove()
            self.view, self.run = None, None
            if resume and sc is not None:
                self.ended(sc)

    def _take(self, sc: Scenario) -> bool:
        """This tab's share of the live budget: ``sc``'s arm's (False, said, if there is no room;
        the share held stays as it was)."""
        cost = live_cost(sc.dof)
        if not BUDGET.take(self, cost):
            self.notify("Live mode is busy", f"the live arms on this server use {BUDGET.used:.2f} of the "
                        f"{BUDGET.limit:g} core they may (the most it keeps in real time); a {sc.dof}-joint arm "
                        f"needs {cost:.2f}: try again when one stops, or a smaller arm")
            return False
        return True

    def restart(self, sc: Scenario) -> None:
        """Start over from t = 0 with ``sc`` (also another robot: its share of the budget is
        taken anew; if there is no room, live mode ends and says so). Nothing if live mode is off."""
        with self._switching:
            if not self.on:
                return
            self._end_thread()
            if self.run is not None and sc.dof != self.run.sc.dof and not self._take(sc):
                self.stop(resume=False)
                self.ended(sc)  # the new arm as a batch run
                return
            self._begin(sc)

    def close(self) -> None:
        self.stop(resume=False)

    # ---- inputs (GUI threads) -----------------------------------------------------------------------
    def submit(self, sc: Scenario) -> None:
        """The panel's scenario: applied at the next step, or a restart for what a running arm
        cannot change (robot, dt, initial state). ``ValueError`` as the core says."""
        with self.lock:
            run = self.run
            if run is None:
                return
            if any(getattr(sc, name) != getattr(run.sc, name) for name in FIXED):
                restart = True
            else:
                run.change(sc)
                restart = False
        if restart:
            self.restart(sc)

    def notice(self, text: str) -> None:
        """Say ``text`` with the live status for :data:`NOTICE` s (e.g. a refused value); ``""``
        ends the notice on show (the value was corrected: issue 24's stale refusal)."""
        self._notice = (text, time.monotonic() + NOTICE)
        if text:
            self.results.set_status(text)

    def kick(self, joint: int) -> None:
        """Kick ``joint`` (0-based) with the settings' size and duration, and mark it on the arm."""
        with self.lock:
            run, view = self.run, self.view
            if run is not None and run.running:
                size = float(self.controls.kick_size.value)
                run.kick(joint, size, float(self.controls.kick_time.value))
                if view is not None and size != 0.0:
                    view.mark_kick(KickMark(joint, float(np.sign(size)), run.kicks[-1].end * run.h, time.monotonic() + KICK_SHOWN))

    def _speed(self) -> None:
        speed = self._checked_speed()
        with self.lock:
            if self.run is not None and self.pacer is not None:
                self.pacer.set_speed(speed, time.perf_counter(), self.run.t)

    def _checked_speed(self) -> float:
        """The speed slider's value where it is used (issue 35: a refused 50× stayed in the slider
        and Restart ran the arm at 50× real time; NaN killed the loop): one in :data:`SPEEDS`, or
        the slider back to 1× and the refusal said (called outside the run's lock: setting the
        slider runs :meth:`_speed` again)."""
        value = self.controls.speed.value
        try:
            speed = float(value)
        except (TypeError, ValueError, OverflowError):
            speed = math.nan
        if math.isfinite(speed) and SPEEDS[0] <= speed <= SPEEDS[1]:
            return speed
        self.controls.speed.value = 1.0
        self.notify("Not run", f"Speed (× real time): {value!r:.20} is not in [{SPEEDS[0]:g}, {SPEEDS[1]:g}]; back to 1×")
        return 1.0

    def _target_mode(self) -> None:
        with self.lock:
            if self.view is None or self.run is None:
                return
            on = bool(self.controls.target.value)
            self.view.target.visible = on
            if on:
                self.view.target.position = self.run.kinematics.position(self.run.last_ref[0]) + self.view.grip

    def set_hidden(self, hidden: bool) -> None:
        """The page is hidden: the loop rests (no steps, no frames); shown again, it goes on from
        where the arm was (the clock starts again: no backlog is run)."""
        with self._shown:
            self.hidden = hidden
            self._shown.notify_all()

    def _rest_while_hidden(self, stop: threading.Event) -> bool:
        """Wait while the page is hidden; False if the loop is to end meanwhile."""
        with self._shown:
            self._shown.wait_for(lambda: not self.hidden or stop.is_set())
        with self.lock:
            if self.pacer is not None:
                self.pacer.reset()
        return not stop.is_set()

    # ---- the loop (its own thread) ------------------------------------------------------------------
    def _loop(self, stop: threading.Event) -> None:
        """The frames until live mode stops; an exception ends live mode (issue 35: a NaN speed
        killed the thread while the tab kept its share of the live budget): the budget share is
        given back, the run shown as a batch run, and the tab told why."""
        try:
            self._frames(stop)
        except Exception as exc:
            LOG.warning("tsmc-lab: live mode stopped: %s", why(exc))
            me = threading.current_thread()
            threading.Thread(target=self._died, args=(me, exc), name="live-ended", daemon=True).start()

    def _died(self, thread: threading.Thread, exc: BaseException) -> None:
        """Live mode off after its loop ``thread`` raised ``exc`` (unless it was stopped or restarted since)."""
        with self._switching:
            if self.thread is not thread:
                return
            self.stop()
        self.notify("Live mode stopped", f"the live run failed ({why(exc)}); the arm is shown as a batch run")

    def _frames(self, stop: threading.Event) -> None:
        period = 1.0 / FPS
        deadline = time.perf_counter()
        frame = 0
        while not stop.is_set():
            if self.hidden:
                if not self._rest_while_hidden(stop):
                    return
                deadline = time.perf_counter()
            c0 = time.thread_time()
            with self.lock:
                run, pacer, view = self.run, self.pacer, self.view
                if run is None or pacer is None or view is None:
                    return
                self._take_inputs(run, view)
                if run.running:
                    run.advance(pacer.due(time.perf_counter(), run.t))
                    pacer.mark(time.perf_counter(), run.t)
                q, qd = run.q, run.last_ref[0].copy()
                tool, force = run.kinematics.position(q), run.drag_force()
                kicks = [(m, *run.kinematics.joint_axis(q, m.joint), tool) for m in view.kicks_due(run.t, time.monotonic())]
                stiffness = float(self.controls.stiffness.value)
                plot = run.window(points=PLOT_POINTS) if frame % PLOT_EVERY == 0 else None
                events = run.recent_events() if plot is not None else []
                text = (run.metrics(), run.recovery.text(run.t) if run.recovery else "") if frame % TEXT_EVERY == 0 else None
                status = self._status(run, pacer) if text is not None else ""
            c1 = time.thread_time()
            busy = plot is not None or text is not None or view.dragging or bool(kicks) or self.scene.due(q, qd)
            try:
                with self._writes, self.atomic() if busy else contextlib.nullcontext():  # the frame's messages: one wake-up of the event loop
                    if stop.is_set():  # stopped meanwhile: stop() has said (or is about to say) what the tab shows
                        return
                    self.scene.pose(q, qd)
                    view.follow(tool, force, stiffness)
                    view.show_kicks(kicks)
                    if plot is not None:
                        self.plots.update(plot, events)
                    if text is not None:
                        note = event_line(events[-1]) if events else ""
                        self.plots.text.content = metric_row(text[0], text[1], note)
                        self.results.set_status(status)
            except Exception:  # a disconnecting client must not kill the loop
                pass
            self.cpu["sim"] += c1 - c0
            self.cpu["draw"] += time.thread_time() - c1
            self.frames += 1
            frame += 1
            deadline = max(deadline + period, time.perf_counter())  # a late frame is not made up
            if stop.wait(max(0.0, deadline - time.perf_counter())):
                return

    def _take_inputs(self, run: LiveRun, view: LiveScene) -> None:
        """The handles' newest positions, into the run (under the lock)."""
        if view.dragging and view.handle is not None:
            run.drag(view.handle, float(self.controls.stiffness.value))
        elif run.spring is not None:
            run.drag(None)
        goal = view.goal
        if goal is not None and self.controls.target.value:
            view.goal = None
            result = run.set_target(goal, mark=view.goal_started)
            view.goal_started = False
            self.target_status = result.status

    def _status(self, run: LiveRun, pacer: Pacer) -> str:
        if not run.running:
            return f"live run {run.message} — press Restart (after changing what made it diverge)"
        speed = pacer.speed
        head = f"live · t = {run.t:.1f} s"
        if pacer.behind or (pacer.rate and pacer.rate < 0.9 * speed):
            pace = f"**falling behind real time: running at {pacer.rate:.2f}× instead of {speed:g}×** (the server is busy)"
        else:
            pace = f"{pacer.rate:.2f}× real time"
        target = f" · {self.target_status}" if self.controls.target.value and self.target_status else ""
        notice, until = self._notice
        said = f" · {notice}" if notice and time.monotonic() < until else ""
        return f"{head} · {pace}{target}{said}"

    def set_size(self, size: str) -> None:
        """Plots for a projector or a screen (rebuilt)."""
        self._size = size
        if self.run is not None:
            self.plots.build(self.run.sc.dof, size, visible=self.on)

    def load(self) -> dict[str, float]:
        """The loop thread's CPU seconds per wall second since the run began: stepping (``sim``,
        with the window copies and metrics) and drawing (``draw``: poses, plots, text)."""
        wall = max(time.perf_counter() - self._started, 1e-9)
        return {name: value / wall for name, value in self.cpu.items()}
