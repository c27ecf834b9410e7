"""Playback of the finished run in the 3D view, and the view's legend (and, below it, live mode's controls).

A small floating panel in the corner of the 3D view holds the legend (what each colour is) and
the replay controls (pause, play, from the start, ¼× / 1× speed, time; the replay loops). A thread of its own poses the arm every 1/FPS s
of wall time from the run on show (:meth:`Playback.show`). Setting the time control from Python
runs its callback in the same thread: the thread-local ``_setting`` tells the scrubber that it
was not the user.
"""
from __future__ import annotations

import contextlib
import math
import threading
import time
from typing import Any

from ..core import Result
from .scene import ArmScene
from .style import swatch

FPS = 30.0
TIME_EVERY = 0.1  # s of wall time between updates of the replay's time control (each is a message to the page)
LEGEND = " ".join((
    swatch("#e65a1e", text="tool path"), swatch("#3c8cff", text="reference"),
    '<span><span style="display:inline-block;width:0.9em;height:0.9em;background:#4d9eff59;border:1px solid #4d9eff;'
    'vertical-align:middle"></span> ghost = q_d(t)</span>',
    '<span><span style="display:inline-block;width:0.9em;height:0.9em;background:#33cc598c;vertical-align:middle">'
    "</span> arm B</span>",
))


NARROW = 600  # px: a 3D view narrower than this gets the panel minimized (:meth:`Playback.fit`)


class Playback:
    """The legend and playback panel of one tab, and its animation thread."""

    def __init__(self, gui: Any, scene: ArmScene):
        self.scene = scene
        self._setting = threading.local()
        self.panel = gui.add_panel()
        self.tab = self.panel.add_tab("3D view")  # live mode adds its controls here (app.ui.live)
        with self.tab:
            self.legend = gui.add_html(f'<div class="tsmc-legend tsmc-note">{LEGEND}</div>')
            self.buttons = gui.add_button_group("Replay", ("❚❚", "▶", "⟲", "¼×", "1×"),
                                                hint="pause, play, from the start; ¼× or 1× speed (the replay loops)")
            self.time = gui.add_slider("Time (s)", 0.0, 10.0, 0.01, 0.0)
        self.panel.float(x=10, y=-10, width=330)
        self._narrow: bool | None = None  # the last fit: minimized for a narrow 3D view
        self.touched = False  # a replay button was pressed: the panel is in use
        self.playing = True  # loops at the end
        self.suspended = False  # live mode poses the arm itself
        self.speed = 1.0
        self.buttons.on_click(lambda event: self._button(event.target.value))
        self.result: Result | None = None
        self.b: Result | None = None
        self.t = 0.0
        self.frames = 0
        self._closed = threading.Event()
        self.time.on_update(lambda _e: self._scrub())
        self.thread = threading.Thread(target=self._run, name="animate", daemon=True)
        self.thread.start()

    def fit(self, canvas: int) -> None:
        """Minimize the panel when the 3D view is narrower than NARROW px (at 1280×720 the expanded
        panel covered half the view and the arm's base), expand it when the view is wide again;
        only when the view crosses that width, so a user's own expand or minimize is kept, and never
        while the panel is in use (a replay button pressed, live mode on)."""
        narrow = 0 < canvas < NARROW
        if narrow != self._narrow:
            self._narrow = narrow
            if narrow and (self.touched or self.suspended):
                return  # in use (a replay button pressed, live mode on): never fold it under the hand
            (self.panel.minimize if narrow else self.panel.expand)()

    def show(self, res: Result | None, b: Result | None = None, restart: bool = True) -> None:
        """Play ``res`` (and arm B's ``b``) from the start (or keep the time, ``restart=False``)."""
        self.result, self.b = res, b
        if res is not None:
            with self._quietly():
                self.time.max = max(res.scenario.duration, 0.01)
        if restart:
            self.t = 0.0

    def _run(self) -> None:
        """Pose every 1/FPS s of wall time: wait for each frame's deadline, so the time a frame
        takes to send does not lower the rate (a late frame is not made up)."""
        last = time.perf_counter()
        deadline, shown = last, -math.inf
        while True:
            deadline = max(deadline + 1.0 / FPS, time.perf_counter())
            if self._closed.wait(max(0.0, deadline - time.perf_counter())):
                return
            now = time.perf_counter()
            res, wall_dt, last = self.result, now - last, now
            if res is None or len(res.t) == 0 or not self.playing or self.suspended:
                continue
            t = self.t + wall_dt * self.speed
            if not math.isfinite(t) or t > res.t_end:
                t = 0.0
            self.t = t
            try:
                self.pose(res, t)
                if now - shown >= TIME_EVERY:
                    shown = now
                    with self._quietly():
                        self.time.value = round(t, 2)
            except Exception:  # a disconnecting client must not kill the loop
                pass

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
        self.suspended = on
        self.legend.visible = self.buttons.visible = self.time.visible = not on

    def _button(self, which: str) -> None:
        self.touched = True
        if which.endswith("×"):
            self.speed = {"¼×": 0.25, "1×": 1.0}[which]
            return
        self.playing = which != "❚❚"
        if which == "⟲":
            self.t = 0.0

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
        if self.result is None or not isinstance(value, (int, float)) or not math.isfinite(value):
            return
        self.t = float(value)
        self.pose(self.result, self.t)

    def close(self) -> None:
        self._closed.set()
        self.thread.join(5.0)
