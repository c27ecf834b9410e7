"""Playback of the finished run in the 3D view, and the view's legend (and, below it, live mode's controls).

A small floating panel in the corner of the 3D view holds the legend (what each colour is) and
the replay controls (pause, play, from the start, ¼× / 1× speed, time). A new result plays
**once** and then rests on its last pose; ▶ or ⟲ plays it again, the time control shows any
instant. A tab whose replay rests costs the server nothing: its thread of its own
(:meth:`Playback.show`) waits on a condition until there is something to draw, and while it
plays it poses the arm every 1/FPS s of wall time, each frame one atomic block of messages (one
wake-up of the event loop, not one per link), and the scene sends only the joints that moved by a
visible amount (:data:`app.ui.views.scene.POSE_STEP`). A tab its page reports hidden
(:meth:`set_hidden`, :mod:`app.ui.web.page`) stops replaying and goes on where it was when it is
shown again. Before issue 37 the replay looped for ever at 30 frames/s: an open tab that nobody
looked at cost the web server 4-8 % of a core (bench/bench_load.py ``--serve``).

Setting the time control from Python runs its callback in the same thread: the thread-local
``_setting`` tells the scrubber that it was not the user.
"""
from __future__ import annotations

import contextlib
import math
import threading
import time
from typing import Any

from ...core import Result
from .scene import ArmScene
from .style import swatch
from .callbacks import on

FPS = 30.0
TIME_EVERY = 0.1  # s of wall time between updates of the replay's time control (each is a message to the page)
LEGEND = " ".join((
    swatch("#e65a1e", text="tool path"), swatch("#3c8cff", text="reference"),
    '<span><span style="display:inline-block;width:0.9em;height:0.9em;background:#4d9eff59;border:1px solid #4d9eff;'
    'vertical-align:middle"></span> ghost = q_d(t)</span>',
    '<span><span style="display:inline-block;width:0.9em;height:0.9em;background:#33cc598c;vertical-align:middle">'
    "</span> arm B</span>",
))


class Playback:
    """The legend and playback panel of one tab, and its animation thread (see the module docstring)."""

    def __init__(self, gui: Any, scene: ArmScene, atomic: Any = None):
        """``atomic()``: a context in which the page gets a frame's messages as one block (the
        tab's ``client.atomic``; default: none)."""
        self.scene = scene
        self.atomic = atomic or contextlib.nullcontext
        self._setting = threading.local()
        self.panel = gui.add_panel()
        self.tab = self.panel.add_tab("3D view")  # live mode adds its controls here (app.ui.live.mode)
        with self.tab:
            self.legend = gui.add_html(f'<div class="tsmc-legend tsmc-note">{LEGEND}</div>')
            self.buttons = gui.add_button_group("Replay", ("❚❚", "▶", "⟲", "¼×", "1×"),
                                                hint="pause, play, from the start; ¼× or 1× speed (a new result plays once)")
            self.time = gui.add_slider("Time (s)", 0.0, 10.0, 0.01, 0.0)
        self.panel.float(x=10, y=-10, width=330)
        self._narrow: bool | None = None  # the last fit: minimized for a narrow 3D view
        self.touched = False  # a replay button was pressed: the panel is in use
        self.speed = 1.0
        self.result: Result | None = None
        self.b: Result | None = None
        self.t = 0.0
        self.frames = 0  # frames drawn (each poses the arm; the scene sends what moved)
        # the thread's state, under _wake: what to draw and whether to
        self._wake = threading.Condition()
        self.playing = False  # plays to the end of the run, then rests
        self.suspended = False  # live mode poses the arm itself
        self.hidden = False  # the page is hidden (a background browser tab)
        self._dirty = False  # one frame is owed at self.t (a new result or B, shown again)
        self._closed = False
        on(self.buttons, lambda event: self._button(event.target.value))
        on(self.time, lambda _e: self._scrub())
        self.thread = threading.Thread(target=self._run, name="animate", daemon=True)
        self.thread.start()

    def fit(self, narrow: bool) -> None:
        """Minimize the panel when the 3D view is ``narrow`` (:meth:`app.ui.tab.layout.Layout.narrow_view`:
        at 1280×720 the expanded panel covered half the view and the arm's base), expand it when the
        view is wide again; only when that changes, so a user's own expand or minimize is kept, and
        never while the panel is in use (a replay button pressed, live mode on)."""
        if narrow != self._narrow:
            self._narrow = narrow
            if narrow and (self.touched or self.suspended):
                return  # in use (a replay button pressed, live mode on): never fold it under the hand
            (self.panel.minimize if narrow else self.panel.expand)()

    def show(self, res: Result | None, b: Result | None = None, restart: bool = True) -> None:
        """Play ``res`` (and arm B's ``b``) once from the start; ``restart=False``: keep the time and
        whether it plays (a new B beside the same A), posed once at that time."""
        if res is not None:
            with self._quietly():
                self.time.max = max(res.scenario.duration, 0.01)
        with self._wake:
            self.result, self.b = res, b
            if restart:
                self.t, self.playing = 0.0, res is not None
            self._dirty = True
            self._wake.notify_all()

    def set_hidden(self, hidden: bool) -> None:
        """The page is hidden (nothing is drawn) or shown again (the frame owed, then on as it was)."""
        with self._wake:
            self.hidden = hidden
            self._dirty = self._dirty or not hidden
            self._wake.notify_all()

    def _due(self) -> bool:
        """Whether there is a frame to draw now (under ``_wake``)."""
        res = self.result
        return (self._closed or (res is not None and len(res.t) > 0 and not self.suspended and not self.hidden
                                 and (self.playing or self._dirty)))

    def _run(self) -> None:
        """Wait until a frame is due; while playing, a frame every 1/FPS s of wall time (each
        frame's deadline, so the time a frame takes to send does not lower the rate; a late frame
        is not made up), up to the end of the run, where the replay rests."""
        last: float | None = None  # wall time of the last frame while playing (None: from a rest)
        deadline = shown = -math.inf
        while True:
            with self._wake:
                while not self._due():
                    last = None
                    self._wake.wait()
                if self._closed:
                    return
                res, playing, self._dirty = self.result, self.playing, False
                now = time.perf_counter()
                t = self.t + ((now - last) * self.speed if playing and last is not None else 0.0)
                t = min(t, res.t_end) if math.isfinite(t) else 0.0
                end = playing and t >= res.t_end
                self.t, last = t, now if playing else None
                if end:
                    self.playing = False  # rests on the last pose
            try:
                with self.atomic():
                    self.pose(res, t)
                    if not playing or end or now - shown >= TIME_EVERY:
                        shown = now
                        with self._quietly():
                            self.time.value = round(t, 2)
            except Exception:  # a disconnecting client must not kill the loop
                pass
            if playing and not end:
                deadline = max(deadline + 1.0 / FPS, time.perf_counter())
                with self._wake:  # a pause, a new result or a close wakes it early
                    self._wake.wait(max(0.0, deadline - time.perf_counter()))

    def pose(self, res: Result, t: float) -> None:
        if res.scenario.robot != self.scene.robot:
            return
        k = min(int(round(t / res.scenario.dt)), len(res.t) - 1)
        b = self.b
        q_b = b.q[min(k, len(b.t) - 1)] if b is not None and len(b.t) and b.scenario.robot == res.scenario.robot else None
        self.scene.pose(res.q[k], res.q_ref[k], q_b)
        self.frames += 1

    def suspend(self, on: bool) -> None:
        """Stop replaying (live mode poses the arm; the replay controls and their legend hide) or go on."""
        with self._wake:
            self.suspended = on
            self._dirty = self._dirty or not on
            self._wake.notify_all()
        self.legend.visible = self.buttons.visible = self.time.visible = not on

    def _button(self, which: str) -> None:
        self.touched = True
        with self._wake:
            if which.endswith("×"):
                self.speed = {"¼×": 0.25, "1×": 1.0}[which]
                return
            res = self.result
            if which == "⟲" or (which == "▶" and res is not None and self.t >= res.t_end):
                self.t = 0.0
            self.playing = which != "❚❚"
            self._wake.notify_all()

    @contextlib.contextmanager
    def _quietly(self):
        self._setting.on = True
        try:
            yield
        finally:
            self._setting.on = False

    def _scrub(self) -> None:
        if getattr(self._setting, "on", False):
            return
        value = self.time.value
        res = self.result
        if res is None or not isinstance(value, (int, float)) or not math.isfinite(value):
            return
        with self._wake:
            self.t = float(value)
        with self.atomic():
            self.pose(res, self.t)

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify_all()
        self.thread.join(5.0)
