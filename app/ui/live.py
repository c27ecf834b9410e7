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
import html
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import viser.transforms as tf
import viser.uplot as uplot

from ..core import (
    DRAG_STIFFNESS,
    FIXED,
    KICK_TIME,
    WINDOW,
    Event,
    LiveRun,
    Pacer,
    Result,
    Scenario,
    ToolKinematics,
    default_kick,
    load_arm,
)
from .plots import TITLES, Overlay, line_series, time_axes, with_overlay
from .scene import ArmScene, _segments
from .style import BAND, COLORS, MARK, PREDICTED, plot_font, swatch

FPS = 30.0
PLOT_EVERY = 3  # frames between plot updates (10 Hz)
TEXT_EVERY = 8  # frames between metric-row and status updates
PLOT_POINTS = 400
NOTICE = 6.0  # s a notice stays in the live status
GRIP = 0.6  # the target handle's grip from the target, × the arm's reach: clear of the drag handle's gizmo (0.25 × reach)
PUSH = "#c62828"  # kicks and drags on the plots, the force arrow
PUSH_RGB = (198, 40, 40)  # the same red in the 3D view: the force arrow, a kick's mark
KICK_SHOWN = 0.6  # s (wall clock): a kick's mark stays at least this long, however short the kick (50 ms: 1½ frames)
KICK_ARC = 0.35  # × the arm's reach: the length of a kick's mark (at most a quarter circle)
MARKERS = (("change", MARK), ("push", PUSH), ("target", PREDICTED))  # marker series: event kinds
MARKER_LABELS = {label for label, _ in MARKERS}
KIND_OF = {"change": "change", "kick": "push", "drag": "push", "target": "target"}  # event kind -> its marker
LIVE_KINDS = ("e", "sigma", "tau")
SIGNAL = {"e": "e", "sigma": "sigma", "tau": "tau_cmd"}


def live_cost(dof: int) -> float:
    """The server-process CPU share (cores) of one live arm with ``dof`` joints: a fit of
    bench/bench_live.py's browserless figures (planar 0.13, PUMA 0.19, Panda 0.32 of a core)."""
    return 0.06 + 0.035 * dof


class Budget:
    """The share of the server process that live arms may use together: one share per owner (a
    tab), under a lock. Live loops are threads of the web server's process and share its one
    GIL: bench_live holds real time up to ≈ 0.8 of a core (16 planar tabs); :data:`LIVE_BUDGET`
    keeps the rest of the process for the websocket, the page and the batch results.

    Idempotent per owner: :meth:`take` sets the owner's share (again: replaces it), :meth:`give`
    frees it (again: nothing), so no sequence of a tab's calls can count its arm twice."""

    def __init__(self, limit: float):
        self.limit = limit
        self._shares: dict[int, float] = {}
        self._lock = threading.Lock()

    @property
    def used(self) -> float:
        """The cores the owners hold together."""
        with self._lock:
            return sum(self._shares.values())

    def take(self, owner: object, cost: float) -> bool:
        """``owner``'s share becomes ``cost`` if the others leave room for it (else False, and
        its share stays what it was)."""
        with self._lock:
            others = sum(c for o, c in self._shares.items() if o != id(owner))
            if others + cost > self.limit + 1e-9:
                return False
            self._shares[id(owner)] = cost
            return True

    def give(self, owner: object) -> None:
        """``owner`` holds nothing any more."""
        with self._lock:
            self._shares.pop(id(owner), None)

    def held(self, owner: object) -> float:
        """``owner``'s share (0 if none)."""
        with self._lock:
            return self._shares.get(id(owner), 0.0)


LIVE_BUDGET = 0.6  # cores: 4 planar arms, 3 PUMA, 1 Panda (+ a planar one) at once
BUDGET = Budget(LIVE_BUDGET)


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


@dataclass(frozen=True)
class KickMark:
    """A kick to mark in the 3D view: on ``joint`` (0-based), the sign of its torque, shown until
    the run's time ``end`` (s, when the kick stops acting) and at least until ``until``
    (``time.monotonic()``, :data:`KICK_SHOWN` after the click)."""

    joint: int
    sign: float
    end: float
    until: float


@dataclass(frozen=True)
class _KickNodes:
    sign: float
    radius: float  # m: the arc's, the tool's distance from the joint's axis when the mark appeared
    frame: Any  # on the joint's axis, its z along it, its x towards the tool: the others are its children
    arc: Any
    head: Any


class LiveScene:
    """The drag handle on the tool, the force arrow, the kicks' marks and the target handle (3D
    nodes of one tab)."""

    def __init__(self, target: Any, kinematics: ToolKinematics, q: np.ndarray):
        scene = target.scene
        tool = kinematics.position(q)
        reach = max(float(np.linalg.norm(tool)), 0.3)
        axes = _moving_axes(kinematics)
        common = dict(scale=0.25 * reach, disable_rotations=True, active_axes=axes, depth_test=False)
        # the target's grip sits beside the target (the dot), off the drag handle on the tool: on it,
        # the drag handle took every grab (issue 24) and the target could not be moved
        self.grip = _grip_offset(axes, GRIP * reach)
        self.drag = scene.add_transform_controls("/live/drag", position=tool, **common)
        self.target = scene.add_transform_controls("/live/target", position=tool + self.grip, visible=False, **common)
        self.dot = scene.add_icosphere("/live/target/dot", radius=0.02 * reach, color=(119, 104, 174), position=-self.grip)
        self.stem = scene.add_line_segments("/live/target/stem", np.array([[np.zeros(3), -self.grip]]), (119, 104, 174),
                                            thickness=2.0, thickness_units="screen")
        self.arrow = scene.add_arrows("/live/force", np.zeros((1, 2, 3)), colors=PUSH_RGB, shaft_radius=0.008 * reach,
                                      head_radius=0.02 * reach, head_length=0.05 * reach, visible=False)
        self.scene, self.reach = scene, reach
        self.kicks: dict[int, KickMark] = {}  # the kicks to mark, per joint (a new kick replaces its joint's): the tab's lock
        self.kick_nodes: dict[int, _KickNodes] = {}  # their nodes: the loop's thread only
        self.dragging = False
        self.handle: np.ndarray | None = None  # where the drag handle is while dragged
        self.goal: np.ndarray | None = None  # a new target position, not yet taken
        self.goal_started = False  # the goal starts a target drag (marked on the plots)
        self.drag.on_update(self._dragged)
        self.target.on_update(self._targeted)

    async def _dragged(self, event: Any) -> None:  # on the event loop, in order: record only
        self.dragging = event.phase != "end"
        self.handle = np.array(event.target.position, dtype=float) if self.dragging else None

    async def _targeted(self, event: Any) -> None:
        self.goal = np.array(event.target.position, dtype=float) - self.grip  # the dot, not the grip
        self.goal_started = self.goal_started or event.phase == "start"

    def follow(self, tool: np.ndarray, force: np.ndarray, stiffness: float) -> None:
        """Keep the drag handle on the tool (unless dragged); the arrow shows F/K from the tool."""
        if not self.dragging:
            self.drag.position = tool
            if self.arrow.visible:
                self.arrow.visible = False
            return
        if stiffness > 0:
            self.arrow.points = np.array([[tool, tool + force / stiffness]])
            self.arrow.visible = True

    def mark_kick(self, mark: KickMark) -> None:
        """Mark ``mark``'s kick (under the tab's lock), in place of an earlier one on its joint."""
        self.kicks[mark.joint] = mark

    def kicks_due(self, t: float, now: float) -> list[KickMark]:
        """The marks to show at the run's time ``t`` and the wall time ``now`` (under the tab's
        lock): a kick's mark stays while the kick acts and until its ``until``; the others go."""
        self.kicks = {j: m for j, m in self.kicks.items() if t < m.end or now < m.until}
        return list(self.kicks.values())

    def show_kicks(self, marks: list[tuple[KickMark, np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Draw each (mark, joint origin, joint axis, tool position): an arc arrow from the tool
        along its circle about the joint's axis, the way the torque turns the arm (on the
        outside of the arm, where a mark at the joint would hide in its links); a tool on the
        axis gets a small circle about the joint. Remove the marks no longer due."""
        due = {mark.joint for mark, *_ in marks}
        for joint in [j for j in self.kick_nodes if j not in due]:
            self._remove_kick(joint)
        for mark, origin, axis, tool in marks:
            center = origin + axis * float(axis @ (tool - origin))  # the point of the axis nearest the tool
            radius = float(np.linalg.norm(tool - center))
            if radius < 0.05 * self.reach:
                center, radius = origin, 0.15 * self.reach
            nodes = self.kick_nodes.get(mark.joint)
            fresh = nodes is None or nodes.sign != mark.sign
            if fresh:
                self._remove_kick(mark.joint)
                nodes = self._kick_nodes(mark.joint, mark.sign, radius)
            nodes.frame.position, nodes.frame.wxyz = center, _joint_frame(axis, tool - center)
            if fresh:  # listed once placed (a reader of the list never sees a mark at the origin)
                self.kick_nodes[mark.joint] = nodes

    def _kick_nodes(self, joint: int, sign: float, r: float) -> _KickNodes:
        """A kick's mark of radius ``r`` in its frame (z: the joint's axis, x: towards the tool)."""
        name = f"/live/kick/{joint}"
        angle = sign * np.linspace(0.0, min(0.5 * np.pi, KICK_ARC * self.reach / r), 17)
        arc = r * np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
        tangent = sign * np.array([-np.sin(angle[-1]), np.cos(angle[-1]), 0.0])
        h = 0.08 * self.reach  # the head's length
        frame = self.scene.add_frame(name, show_axes=False)
        return _KickNodes(
            sign, r, frame,
            self.scene.add_line_segments(f"{name}/arc", _segments(arc), PUSH_RGB, thickness=4.0, thickness_units="screen"),
            self.scene.add_arrows(f"{name}/head", np.array([[arc[-1], arc[-1] + h * tangent]]), colors=PUSH_RGB,
                                  shaft_radius=0.1 * h, head_radius=0.4 * h, head_length=0.8 * h))

    def _remove_kick(self, joint: int) -> None:
        nodes = self.kick_nodes.pop(joint, None)
        if nodes is not None and not nodes.frame._impl.removed:
            with contextlib.suppress(Exception):
                nodes.frame.remove()  # and its children

    def remove(self) -> None:
        for joint in list(self.kick_nodes):
            self._remove_kick(joint)
        for node in (self.dot, self.stem, self.target, self.drag, self.arrow):
            if not node._impl.removed:  # (scenes sharing one scene API replace each other's nodes)
                with contextlib.suppress(Exception):
                    node.remove()


def _joint_frame(axis: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """The wxyz of a frame whose z is ``axis`` (unit) and whose x points along ``towards``
    (projected off the axis; any perpendicular if it lies on the axis)."""
    x = towards - axis * float(axis @ towards)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(axis, np.eye(3)[int(np.argmin(np.abs(axis)))])
    x /= np.linalg.norm(x)
    return tf.SO3.from_matrix(np.stack([x, np.cross(axis, x), axis], axis=1)).wxyz


def _grip_offset(axes: tuple[bool, bool, bool], length: float) -> np.ndarray:
    """From the target to its grip: ``length`` along the highest world axis the tool moves along
    (up, for an arm that moves in z), so the grip stays in the plane of a planar arm."""
    offset = np.zeros(3)
    offset[max(i for i, moving in enumerate(axes) if moving)] = length
    return offset


def _moving_axes(kin: ToolKinematics) -> tuple[bool, bool, bool]:
    """The world axes the tool can move along (the 2-link arm: its plane), from J at a few poses."""
    rng = np.random.default_rng(0)
    reach = np.zeros(3)
    for _ in range(4):
        q = rng.uniform(np.maximum(kin.lower, -np.pi), np.minimum(kin.upper, np.pi))
        reach += np.abs(kin.jacobian(q)).sum(axis=1)
    return tuple(bool(r > 1e-9) for r in reach)  # type: ignore[return-value]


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
    """A marker series of :func:`~app.ui.plots.with_overlay` (pairs of finite samples between NaN)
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
    stylesheet (:func:`app.ui.style.stylesheet`, as the run's metric row)."""
    head = "".join(f"<th>{h}</th>" for h in ("joint", "IAE", "TV", "|e| now", "|σ| now"))
    rows = "".join(
        f"<tr><td>{j + 1}</td><td>{m['iae']:.3g}</td><td>{m['tv']:.3g}</td><td>{m['e_now']:.2e}</td><td>{m['sigma_now']:.2e}</td></tr>"
        for j, m in enumerate(metrics))
    lines = "<br>".join(html.escape(x) for x in (recovery, note) if x)
    return (f'<div class="tsmc-live"><table><tr>{head}</tr>{rows}</table>'
            f'<div class="tsmc-note">IAE (rad·s) and TV (N·m) over the last {WINDOW:g} s. {lines}</div></div>')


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
        self._stop = threading.Event()
        self._switching = threading.RLock()  # start, stop, restart: one at a time (callbacks run in parallel)
        self.frames = 0
        self.cpu = {"sim": 0.0, "draw": 0.0}  # thread CPU seconds of the loop: stepping, drawing
        self.target_status = ""
        self._size = "normal"
        self._started = 0.0
        self._notice: tuple[str, float] = ("", 0.0)  # (text, until) said with the status
        self._quiet = threading.local()  # the switch set from Python: not a user's click
        c = self.controls
        c.switch.on_update(lambda _e: self._switched())
        c.speed.on_update(lambda _e: self._speed())
        c.kick.on_click(lambda event: self.kick(int(event.target.value) - 1))
        c.target.on_update(lambda _e: self._target_mode())
        c.restart.on_click(lambda _e: self.run is not None and self.restart(self.run.sc))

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
        with self.lock:
            rebuild = self.run is None or self.run.sc.robot != sc.robot
            self.run = LiveRun(sc)
            self.pacer = Pacer(sc.dt, float(self.controls.speed.value))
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
        self._stop.clear()
        self.cpu, self.frames, self._started = {"sim": 0.0, "draw": 0.0}, 0, time.perf_counter()
        self.thread = threading.Thread(target=self._loop, name=f"live-{id(self):x}", daemon=True)
        self.thread.start()

    def _end_thread(self) -> None:
        thread, self.thread = self.thread, None
        self._stop.set()
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)

    def stop(self, resume: bool = True) -> None:
        """Live mode off: the loop ends now; the tab shows batch runs again (of the live scenario).
        Again (or when off): nothing more is given back."""
        with self._switching:
            self._end_thread()
            BUDGET.give(self)
            sc = self.scenario
            with contextlib.suppress(Exception):  # the client may be gone (close)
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
        with self.lock:
            if self.run is not None and self.pacer is not None:
                self.pacer.set_speed(float(self.controls.speed.value), time.perf_counter(), self.run.t)

    def _target_mode(self) -> None:
        with self.lock:
            if self.view is None or self.run is None:
                return
            on = bool(self.controls.target.value)
            self.view.target.visible = on
            if on:
                self.view.target.position = self.run.kinematics.position(self.run.last_ref[0]) + self.view.grip

    # ---- the loop (its own thread) ------------------------------------------------------------------
    def _loop(self) -> None:
        period = 1.0 / FPS
        deadline = time.perf_counter()
        frame = 0
        while not self._stop.is_set():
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
            try:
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
            if self._stop.wait(max(0.0, deadline - time.perf_counter())):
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
