"""Live mode in a tab (app.ui.live.mode): browserless sessions on the server's own GUI and scene, and
one test in Debian's chromium (marked ``browser``)."""
import asyncio
import dataclasses
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import viser.transforms as tf
from deadlines import DEADLINE, wait  # (the browserless tab, `session`, is a fixture of conftest.py)
from test_browser import app_page, box_of, browser, row, settled, shot, wait_for  # noqa: F401 (the browser test's fixtures and helpers)

from app.core.sim.live import LiveRun
from app.ui.live import budget as live_budget
from app.ui.live import handles as live_handles
from app.ui.live import mode as live_view
from app.ui.live import plots as live_plots
from app.ui.tab.controls import ROBOT_MENU
from app.ui.views.series import Overlay, with_overlay
from app.ui.server.app import App
from app.ui.tab.session import Session
from app.ui.views.style import SIZES


def live_threads():
    return [t for t in threading.enumerate() if t.name.startswith("live-")]


def arm_pose(s):
    return np.array([np.concatenate([f.wxyz, f.position]) for f in s.scene._arm._joint_frames])


def handle_event(view_handle, phase, position):
    """What viser hands a transform-control callback (its callbacks are async)."""
    return SimpleNamespace(phase=phase, target=SimpleNamespace(position=np.asarray(position, dtype=float)))


def turn_on(s):
    s.live.controls.switch.value = True
    assert wait(lambda: s.live.on and s.live.frames > 5)


def test_live_mode_streams_the_arm_plots_and_metrics_and_turns_off(session):
    s = session
    started = s.scheduler.by_kind[("main", "started")]
    turn_on(s)
    assert len(live_threads()) == 1
    assert not any(h.visible for h in s.results.plots.handles.values()) and not s.results.metrics.visible
    pose = arm_pose(s)
    assert wait(lambda: s.live.run.t > 1.5)
    assert not np.allclose(arm_pose(s), pose)  # the arm moves (the reference of eq. 16 is moving)
    e = s.live.plots.handles["e"]
    assert e.visible and np.isfinite(e.data[1]).sum() > 100 and e.data[0][-1] > 1.0
    assert "over the last 10 s" in s.live.plots.text.content and "|σ| now" in s.live.plots.text.content
    assert s.results.status.content.startswith("**Status:** live · t = ")
    assert not s.playback.buttons.visible  # the replay controls give way to the live ones
    assert s.results.table_note.visible  # the full table is the last batch run's, and says so
    assert s.scheduler.by_kind[("main", "started")] == started  # no batch run while live
    s.live.controls.switch.value = False
    assert not s.live.on and live_threads() == []
    assert s.wait_idle(DEADLINE) and s.result.scenario == s.runs.wanted
    assert s.results.metrics.visible and all(h.visible for h in s.results.plots.handles.values())
    assert not s.results.table_note.visible


def test_the_plots_scroll_over_the_last_ten_seconds(session, monkeypatch):
    s = session
    turn_on(s)
    with s.live.lock:  # ten and a half seconds later, at once (as if the loop had been running)
        s.live.run.advance(10500)
    assert wait(lambda: s.live.plots.handles["e"].data[0][0] > 0.4)
    x = s.live.plots.handles["e"].data[0]  # the x axis follows its data: the last 10 s
    assert x[-1] - x[0] == pytest.approx(10.0 - s.live.run.h) and x[-1] > 10.4


def test_a_gain_change_applies_to_the_running_arm_and_is_marked(session):
    s = session
    turn_on(s)
    assert wait(lambda: s.live.run.t > 0.5)
    s.controls.k1[0].value = 40.0
    run = s.live.run
    assert run.sc.k1[0] == 40.0 and run.t > 0.5  # no restart: the same run, later
    change = [e for e in run.recent_events() if e.kind == "change"]
    assert len(change) == 1 and change[0].text == "k1"
    assert run.scenario_at(int(round(change[0].t / run.h))).k1[0] == 40.0
    assert wait(lambda: f"t = {change[0].t:.2f} s: changed k1" in s.live.plots.text.content)  # the row says what changed
    assert wait(lambda: np.isfinite(s.live.plots.handles["e"].data[1 + 2]).sum() == 2)  # the marker on the e plot
    s.controls.beta[0].value = 999.0  # a bad value is refused as in batch mode, and the live status says so
    assert wait(lambda: "live · t =" in s.results.status.content and "not run: β1 is at most 50 (got 999)" in s.results.status.content)
    assert s.live.run is run and run.sc.beta[0] == 15.0 and s.controls.beta[0].value == 15.0  # the box put back to what runs


def test_a_refusal_ends_when_the_value_is_corrected(session, monkeypatch):
    """Issue 24: a refusal stayed in the live status for its 6 s after the corrected value ran
    (here the notice would stay for good: it must end with the valid value, not with time)."""
    monkeypatch.setattr(live_view, "NOTICE", 3600.0)
    s = session
    turn_on(s)
    s.controls.rho.value = 0.0
    assert wait(lambda: "not run: ρ" in s.results.status.content)
    s.controls.rho.value = 0.5
    assert wait(lambda: s.live.run.sc.rho == 0.5)
    assert s.live._notice[0] == ""
    assert wait(lambda: "live · t =" in s.results.status.content and "not run" not in s.results.status.content)


def test_kick_buttons_push_the_joint_and_the_row_says_when_it_is_back(session):
    s = session
    turn_on(s)
    assert wait(lambda: s.live.run.t > 2.5)
    s.live.controls.kick_size.value = 200.0
    s.live.controls.kick.value = "1"
    run = s.live.run
    kick = [e for e in run.recent_events() if e.kind == "kick"]
    assert kick and kick[0].text == "kick joint 1: 200 N·m for 0.05 s"
    assert wait(lambda: run.recovery.recovered is not None, 10)
    assert wait(lambda: "back within ±band" in s.live.plots.text.content, 2)


def test_a_kick_is_marked_from_the_tool_along_its_circle_about_the_joint_and_the_mark_goes(session):
    """The mark: a frame on the kicked joint's axis (z: the axis), an arc arrow from the tool
    about z, turning with the torque's sign, removed once the kick is over and KICK_SHOWN has
    passed; a kick the other way turns the other way."""
    s = session
    turn_on(s)
    assert wait(lambda: s.live.run.t > 1.0)
    view, run = s.live.view, s.live.run
    s.live.controls.speed.value = 0.1  # slow motion: the arm hardly moves between a frame and this test's look
    for size, joint in ((200.0, 2), (-200.0, 1)):
        s.live.controls.kick_size.value = size
        clicked = time.monotonic()
        s.live.controls.kick.value = str(joint)
        assert wait(lambda: joint - 1 in view.kick_nodes)
        nodes = view.kick_nodes[joint - 1]
        with s.live.lock:
            origin, axis = run.kinematics.joint_axis(run.q, joint - 1)
            tool = run.kinematics.position(run.q)
            kick_end = run.kicks[-1].end * run.h
        assert nodes.sign == np.sign(size) and nodes.frame.visible
        rotation = tf.SO3(np.asarray(nodes.frame.wxyz)).as_matrix()
        assert abs(float(rotation[:, 2] @ axis)) == pytest.approx(1.0, abs=0.02)  # about the joint's axis
        assert np.linalg.norm(np.cross(np.asarray(nodes.frame.position) - origin, axis)) < 0.02  # on it
        start = rotation @ nodes.arc._impl.props.points[0][0] + np.asarray(nodes.frame.position)
        assert np.linalg.norm(start - tool) < 0.05  # the arc starts at the tool (it moves a little between frames)
        tail, tip = nodes.head._impl.props.points[0]  # the arrow's head, at the arc's end, tangent to it
        assert np.sign(np.cross(tail, tip - tail)[2]) == np.sign(size)  # counter-clockwise about z for a positive torque
        assert wait(lambda: joint - 1 not in view.kick_nodes)
        assert time.monotonic() - clicked >= live_handles.KICK_SHOWN and run.t >= kick_end
        assert nodes.frame._impl.removed and nodes.arc._impl.removed and nodes.head._impl.removed  # gone from the scene
    s.live.controls.switch.value = False
    assert not s.live.on and not view.kick_nodes


def test_dragging_the_tool_handle_pulls_with_k_times_the_stretch_and_release_stops(session):
    s = session
    turn_on(s)
    view, run = s.live.view, s.live.run
    with s.live.lock:
        tool = run.kinematics.position(run.q)
    pulled = tool + np.array([0.3, 0.0, 0.0])
    asyncio.run(view._dragged(handle_event(view.drag, "start", tool)))
    asyncio.run(view._dragged(handle_event(view.drag, "update", pulled)))
    assert wait(lambda: run.spring is not None and view.arrow.visible)
    with s.live.lock:  # F = K·(handle − tool) and τ_ext = Jᵀ·F at the present state
        force, stretch = run.drag_force(), pulled - run.kinematics.position(run.q)
        torque, jacobian = run.kinematics.external_torque(run.q, force), run.kinematics.jacobian(run.q)
    assert np.allclose(force, 200.0 * stretch) and np.allclose(torque, jacobian.T @ force)
    assert wait(lambda: np.abs(s.live.run.external()[-1]).max() > 1.0)
    asyncio.run(view._dragged(handle_event(view.drag, "end", pulled)))
    assert wait(lambda: run.spring is None and not view.arrow.visible)
    assert wait(lambda: np.all(run.external()[-20:] == 0.0))
    assert [e.text for e in run.recent_events() if e.kind == "drag"] == ["drag, K = 200 N/m", "drag released"]


def test_the_target_handle_moves_the_reference_and_says_when_it_is_out_of_reach(session):
    s = session
    turn_on(s)
    s.live.controls.target.value = True
    view, run = s.live.view, s.live.run
    assert view.target.visible
    with s.live.lock:
        tool = run.kinematics.position(run.q)
        target = run.kinematics.position(run.last_ref[0])
    grip = np.asarray(view.target.position, dtype=float)  # where the page shows the target's handle
    # not on the drag handle (issue 24: it took every grab), which rides on the tool near the target: two gizmos apart
    assert np.linalg.norm(grip - target) >= 2 * view.drag.scale
    assert np.allclose(grip + np.asarray(view.dot.position, dtype=float), target)  # its dot on the present target
    goal = tool + np.array([0.2, 0.0, -0.2])
    asyncio.run(view._targeted(handle_event(view.target, "start", grip + (goal - target))))  # the grip moved by goal - target
    assert wait(lambda: run.target_q is not None and "target reached" in s.results.status.content)
    assert wait(lambda: np.linalg.norm(run.kinematics.position(run.q) - goal) < 5e-3, 15)
    asyncio.run(view._targeted(handle_event(view.target, "update", view.grip + (5.0, 0.0, 0.0))))
    assert wait(lambda: "target out of reach" in s.results.status.content)
    assert [e.kind for e in run.recent_events()].count("target") == 1  # a drag of the handle is one mark


def test_a_loop_that_falls_behind_real_time_says_so_and_slows_down(session, monkeypatch):
    s = session
    slow = LiveRun.advance

    def advance(self, steps):
        time.sleep(0.002 * steps)  # each step costs twice its simulated time: the loop cannot keep up
        slow(self, steps)

    monkeypatch.setattr(LiveRun, "advance", advance)
    turn_on(s)
    assert wait(lambda: "falling behind real time" in s.results.status.content, 10)
    wall = time.monotonic()
    t0 = s.live.run.t
    time.sleep(1.5)
    rate = (s.live.run.t - t0) / (time.monotonic() - wall)
    assert rate < 0.9  # slower than real time, not catching up with a pile of steps
    with s.live.lock:  # a backlog never grows beyond max_lag (0.1 s of simulated time)
        assert s.live.pacer.due(time.perf_counter() + 5.0, s.live.run.t) <= 100


def test_a_diverging_live_run_stops_with_its_status(session):
    s = session
    turn_on(s)
    s.live.submit(dataclasses.replace(s.live.run.sc, controller="ctc", kp=1e6, kd=5e3))
    assert wait(lambda: s.live.run.status == "diverged")
    assert wait(lambda: "live run diverged at t = " in s.results.status.content)
    t = s.live.run.t
    time.sleep(0.3)
    assert s.live.run.t == t


def test_a_robot_change_restarts_the_live_arm(session):
    s = session
    turn_on(s)
    s.controls.robot.value = ROBOT_MENU["puma560"]
    assert wait(lambda: s.live.run.sc.robot == "puma560" and s.live.frames > 5)
    assert s.live.controls.kick.options == ("1", "2", "3") and len(live_threads()) == 1
    assert wait(lambda: s.live.plots.handles["e"].data[0][-1] > 0.3)


def test_closing_the_tab_ends_its_loop_and_frees_its_slot():
    app = App(port=0)
    try:
        before = {t.ident for t in threading.enumerate()}
        s = Session(app.server, scheduler=app.scheduler)
        assert s.wait_idle(DEADLINE)
        used = live_budget.BUDGET.used
        turn_on(s)
        assert len(live_threads()) == 1 and live_budget.BUDGET.used == pytest.approx(used + live_budget.live_cost(2))
        s.close()
        assert live_threads() == [] and live_budget.BUDGET.used == pytest.approx(used)
        assert wait(lambda: {t.ident for t in threading.enumerate()} <= before, 10)  # the thread count is back
    finally:
        app.stop()


def test_live_arms_share_a_budget_and_a_bigger_arm_needs_more_of_it():
    app = App(port=0)
    fits = int(live_budget.LIVE_BUDGET // live_budget.live_cost(2))  # planar arms that fit at once
    sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(fits + 1)]
    try:
        for s in sessions:
            assert s.wait_idle(DEADLINE)
        for s in sessions[:-1]:
            turn_on(s)
        last = sessions[-1]
        last.live.controls.switch.value = True
        assert not last.live.on and last.live.controls.switch.value is False  # refused, said
        sessions[0].live.controls.switch.value = False  # one stops: its share is free again
        turn_on(last)
        # the last one switches to the Panda (7 joints): no room, so live mode ends and the Panda runs as a batch run
        last.controls.robot.value = ROBOT_MENU["panda"]
        assert wait(lambda: not last.live.on)
        assert last.wait_idle(DEADLINE) and last.result.scenario.robot == "panda"
        assert live_budget.BUDGET.used == pytest.approx((fits - 1) * live_budget.live_cost(2))
    finally:
        for s in sessions:
            s.close()
        app.stop()


@pytest.mark.browser
@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_live_mode_in_the_page(app_page):
    """Live on, a kick: the e plot scrolls and the arm moves (two screenshots differ); Live off."""
    app, page, session = app_page
    # at 1280x720 the 3D panel starts minimized to its title bar (it would cover the arm): open it, as a user does
    expand = page.locator('[data-dock-bar="true"]', has=page.get_by_text("3D view", exact=True)).get_by_role(
        "button", name="Expand panel")
    wait_for(lambda: expand.count() == 1 and expand.is_visible(), what="the 3D panel minimized at its first layout")
    expand.click()
    wait_for(lambda: page.get_by_text("Live: the arm runs in real time", exact=True).is_visible(), what="the 3D panel open")
    page.get_by_text("Live: the arm runs in real time", exact=True).click()
    wait_for(lambda: session.live.on and "live · t =" in page.inner_text("body"), what="live mode")
    wait_for(lambda: session.live.run.t > 2.5, what="2.5 s of live motion")
    plot = page.locator(".uplot", has=page.get_by_text("Live · Tracking error", exact=False))
    canvas = page.locator("canvas").first

    boxes = {}
    wait_for(lambda: boxes.setdefault("plot", box_of(page, plot))["width"] > 0 or boxes.pop("plot") is None,
             what="the live e plot laid out")  # (uPlot redraws 10 times a second: keep one box)

    def pictures():
        return page.screenshot(clip=boxes["plot"]), page.screenshot(clip=box_of(page, canvas))

    before_plot, before_canvas = pictures()
    shot(page, "live_before_kick.png", settle=0.0)
    row(page, "Kick joint").get_by_role("button", name="1", exact=True).click()
    kicks: list = []  # (kept: on a busy machine the screenshots below may outlast the event's window)
    wait_for(lambda: kicks.extend(e for e in session.live.run.recent_events() if e.kind == "kick") or kicks, what="the kick")
    time.sleep(0.6)
    after_plot, after_canvas = pictures()
    shot(page, "live_after_kick.png", settle=0.0)
    assert before_plot != after_plot, "the live e plot did not change"
    assert before_canvas != after_canvas, "the 3D view did not change"
    assert session.live.plots.handles["e"].data[0][-1] > kicks[0].t  # the plot has scrolled past the kick
    view, run = session.live.view, session.live.run  # a drag of the tool handle, as the page's gizmo sends it
    with session.live.lock:
        tool = run.kinematics.position(run.q)
    def send(phase, where):  # (Playwright's loop runs in this thread: the callback's coroutine runs in a thread of its own)
        caller = threading.Thread(target=asyncio.run, args=(view._dragged(handle_event(view.drag, phase, where)),))
        caller.start()
        caller.join()

    pulled = tool + np.array([0.2, 0.0, 0.0])
    send("start", tool)
    send("update", pulled)
    wait_for(lambda: run.spring is not None, what="the drag's spring")
    time.sleep(0.5)  # half a second of pulling
    send("end", pulled)
    wait_for(lambda: run.spring is None, what="the drag released")
    page.get_by_text("Live: the arm runs in real time", exact=True).click()
    wait_for(lambda: not session.live.on, what="live mode off")
    assert session.wait_idle(DEADLINE)
    wait_for(lambda: page.locator(".tsmc-metrics table").count() >= 1, what="the batch metric row")
    # issue 22: the results column keeps its width through the mode changes (it was left at ~235 px:
    # the metric row clipped, the plots thumbnails; the layout's width is sent again 1, 3 and 6 s after a change)
    wide = lambda: results_width(page) >= 0.9 * SIZES["normal"][1] - 30  # noqa: E731 (the plot inside the column's padding)
    settled(wide)
    assert wide(), f"the results column is {results_width(page):.0f} px wide"
    clipped = page.locator(".tsmc-metrics").first.evaluate("e => e.scrollWidth > e.clientWidth + 1")
    assert not clipped, "the metric row is clipped"
    shot(page, "live_off.png", settle=1.0)


def results_width(page) -> float:
    """The widest plot of the results column (px): the column's usable width."""
    return page.evaluate("() => Math.max(0, ...[...document.querySelectorAll('.uplot')].map(e => e.getBoundingClientRect().width))")


def test_a_fast_on_off_on_of_the_switch_from_parallel_callbacks_leaves_the_budget_whole(session):
    """The page's clicks arrive as parallel callbacks (viser's thread pool): many threads toggle
    the switch at once; afterwards the tab holds its share once while on, and none when off."""
    s = session
    used = live_budget.BUDGET.used
    cost = live_budget.live_cost(2)
    go = threading.Barrier(4)

    def toggle(first: bool) -> None:
        go.wait()
        for i in range(12):
            s.live.controls.switch.value = (i % 2 == 0) == first

    threads = [threading.Thread(target=toggle, args=(k % 2 == 0,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(DEADLINE)
    s.live.controls.switch.value = True
    assert wait(lambda: s.live.on)
    assert live_budget.BUDGET.used == pytest.approx(used + cost) and len(live_threads()) == 1
    s.live.controls.switch.value = False
    assert not s.live.on and live_threads() == []
    assert live_budget.BUDGET.used == pytest.approx(used)
    s.live.stop(resume=False)  # a second stop gives nothing back twice
    assert live_budget.BUDGET.used == pytest.approx(used)


def test_a_frame_that_outlasts_the_stop_does_not_leave_its_live_status(session):
    """Issue 35 (low): "live · t = 0.0 s · 1.00× real time" stayed in tabs after fast toggles under
    load. A frame whose messages wait longer than stop() waits for the loop (JOIN s: the event loop
    is busy) wrote its live status after the batch run's, and stayed. Now a frame's messages and
    stop()'s are ordered (one lock), and a stopped loop writes nothing: the batch run's status is
    the last word. Fails on the old code (the frame's status lands after the batch run's)."""
    s = session
    turn_on(s)
    real, stalled, armed = s.results.set_status, threading.Event(), threading.Event()

    def slow(text):  # the next frame's status waits longer than stop() waits for the loop
        if armed.is_set() and text.startswith("live"):
            armed.clear()
            stalled.set()
            time.sleep(live_view.JOIN + 3.0)
        real(text)

    s.results.set_status = slow
    armed.set()
    assert stalled.wait(DEADLINE)
    s.live.controls.switch.value = False  # stop(): waits JOIN s for the loop, then shows the batch run
    assert s.wait_idle(DEADLINE) and s.result.scenario == s.runs.wanted
    assert wait(lambda: live_threads() == [])  # the stalled frame has ended
    time.sleep(0.2)
    assert s.results.status.content.startswith("**Status:** ok"), s.results.status.content
    assert s.results.metrics.visible and not s.live.on


def _overlay_one_marker_at_a_time(t, curves, labels, events):
    """The oracle: each marker inserted on its own in time order (with_overlay before it was
    linear), three samples each: its low end, its high end, and a NaN that cuts it from the next."""
    finite = np.concatenate([c[np.isfinite(c)] for c in curves])
    lo, hi = float(finite.min()), float(finite.max())
    times = sorted(((label, m) for label in labels for m in events.get(label, []) if t[0] <= m <= t[-1]),
                   key=lambda p: p[1])
    x, ys = t.copy(), [c.copy() for c in curves]
    marks = {label: np.full(len(t), np.nan) for label in labels}
    for label, m in times:
        k = int(np.searchsorted(x, m, side="right"))
        vals = [y[-1] if k >= len(y) else y[k - 1] + (y[k] - y[k - 1]) * (m - x[k - 1]) / (x[k] - x[k - 1]) for y in ys]
        x = np.insert(x, k, [m, m, m])
        ys = [np.insert(y, k, [v, v, v]) for y, v in zip(ys, vals)]
        for name in marks:
            marks[name] = np.insert(marks[name], k, [np.nan, np.nan, np.nan])
        marks[label][k], marks[label][k + 1] = lo, hi
    return (x, *ys, *(marks[label] for label in labels))


def test_many_live_markers_are_merged_in_one_pass(monkeypatch):
    """A drag while live marks every change: 300 markers (ties, one at each end, a NaN in a curve)
    give the arrays of inserting them one by one, built in one merge (no copy per marker)."""
    rng = np.random.default_rng(3)
    t = np.linspace(5.0, 15.0, 400)
    curves = [np.sin(t), np.cos(3 * t)]
    curves[1][17] = np.nan
    labels = [label for label, _ in live_plots.MARKERS]
    events = {label: list(rng.uniform(5.0, 15.0, 100)) for label in labels}
    events["change"] += [5.0, 15.0, events["push"][0], 20.0]  # the window's ends, a tie, one outside
    expected = _overlay_one_marker_at_a_time(t, curves, labels, events)

    def no_insert(*args, **kwargs):
        raise AssertionError("np.insert: a copy of every array per marker")

    monkeypatch.setattr(np, "insert", no_insert)
    got = with_overlay(t, curves, labels, Overlay([], [], None, [], events=events), False)
    assert len(got) == len(expected) and len(got[0]) == 400 + 3 * 303
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
