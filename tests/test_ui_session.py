"""App logic without a browser: a Session built on the server's own GUI and scene."""
import json
import threading
import time

import numpy as np
import pytest

from app.core import paper_scenario
from app.ui.plots import thin
from app.ui.server import App
from app.ui.session import Session


@pytest.fixture()
def session():
    app = App(port=0)
    s = Session(app.server)
    assert s.wait_idle(30)
    yield s
    s.close()
    app.stop()


def test_first_run_is_the_paper_preset(session):
    assert session.result.scenario == paper_scenario("planar_rr")
    assert "Table I" in session.panel.table.content
    assert session.panel.status.content.startswith("**Status:** ok")


def test_changing_beta_runs_a_new_simulation_and_updates_the_table(session):
    before = session.panel.table.content
    session.panel.beta[0].value = 3.0
    assert session.wait_idle(30)
    assert session.result.scenario.beta == (3.0, 15.0)
    assert session.panel.table.content != before
    assert "Table I" not in session.panel.table.content


def test_rapid_changes_cancel_stale_runs_and_the_last_one_wins(session):
    names = lambda: [t for t in threading.enumerate() if t.name.startswith("sim-")]  # noqa: E731
    threads_before = len(names())
    for i in range(40):
        session.panel.k1[0].value = 1.0 + 0.25 * i
    assert session.wait_idle(60)
    assert session.result.scenario.k1[0] == 1.0 + 0.25 * 39
    w = session.scheduler
    assert w.started < 2 * 41  # changes that arrive while a run is going are coalesced
    assert w.cancelled >= 1 and w.failed == 0
    assert len(names()) == threads_before  # still the same worker pool


def test_robot_switch_loads_the_puma_preset(session):
    session.panel.robot.value = "PUMA 560 joints 1–3 (paper §4.2)"
    assert session.wait_idle(30)
    assert session.result.scenario == paper_scenario("puma560")
    assert session.panel.beta[2].visible and session.panel.beta[2].value == 20.0
    assert session.scene.robot == "puma560" and session.plots.dof == 3
    session.panel.k1[0].value = 33.0
    assert session.wait_idle(30)
    session.panel.reset.value = True  # a click
    assert session.wait_idle(30)
    assert session.result.scenario == paper_scenario("puma560") and session.panel.k1[0].value == 10.0
    session.panel.robot.value = "2-link planar (paper §4.1)"
    assert session.wait_idle(30)
    assert not session.panel.beta[2].visible


def test_invalid_value_is_reported_not_run(session):
    started = session.scheduler.started
    session.panel.k1[1].value = -1.0
    time.sleep(0.2)
    assert "not run: k1[1]: must be >= 0" in session.panel.status.content
    assert session.scheduler.started == started


def test_partial_results_stream_and_animation_runs(session):
    session.panel.duration.value = 20.0
    assert session.wait_idle(60)
    assert session.streamed >= 1
    frames = session.frames_sent
    time.sleep(0.5)
    assert session.frames_sent > frames  # the animation loop poses the arm


def test_downloads(session):
    sent = {}

    class Client:
        def send_file_download(self, name, content):
            sent[name] = content

    class Event:
        client = Client()

    session._download(Event(), "csv")
    session._download(Event(), "json")
    csv = sent["tsmc_planar_rr_tsm.csv"].decode().splitlines()
    assert csv[0].startswith("t,q1,q2,v1,v2") and len(csv) == 10002
    doc = json.loads(sent["tsmc_planar_rr_tsm.json"])
    assert doc["scenario"]["beta"] == [15.0, 15.0] and len(doc["metrics"]) == 2


def test_busy_port_fails_loudly():
    app = App(port=0)
    try:
        with pytest.raises(OSError, match="already in use"):
            App(port=app.port)
    finally:
        app.stop()


def test_dt_check_marks_unconverged_metrics(session):
    """The paper preset's TV is not dt-converged in continuous mode (tests/test_simulate.py)."""
    assert session.wait_checked(60)
    conv = session.convergence
    assert all(row["iae"] for row in conv)
    table = session.panel.table.content
    assert ("not dt-converged" in table) == any(not ok for row in conv for ok in row.values())
    session.panel.control.value = "200 Hz"
    assert session.wait_checked(60)
    assert "dt check" in session.panel.table.content


def test_only_the_gains_a_controller_uses_are_shown(session):
    p = session.panel
    assert p.beta[0].visible and p.rho.visible and not p.kp.visible and not p.beta[2].visible
    p.controller.value = "computed torque PD"
    assert session.wait_idle(30) and session.result.scenario.controller == "ctc"
    assert p.kp.visible and p.kd.visible and not p.beta[0].visible and not p.k1[0].visible
    p.controller.value = "conventional SMC (linear surface)"
    assert session.wait_idle(30)
    assert p.lam.visible and p.boundary.visible and p.k1[1].visible and not p.gamma.visible


def test_compare_mode_runs_b_in_a_situation_and_marks_the_better(session):
    p = session.panel
    p.b_controller.value = "computed torque PD"
    deadline = time.monotonic() + 60
    while session.result_b is None and time.monotonic() < deadline:
        time.sleep(0.05)
    b = session.result_b
    assert b is not None and b.scenario.controller == "ctc"
    assert b.scenario.uncertainty == session.result.scenario.uncertainty and b.scenario.seed == session.result.scenario.seed
    table = p.table.content
    assert "**Compare**" in table and "**B**: ctc" in table and "Better values: A" in table
    assert session.plots.compare and len(session.plots.handles["e"].data) == 1 + 2 * 2
    # phase portrait: A and B on one x array, each NaN where the other is, y range set by hand
    a, ph = session.result, session.plots.handles["phase0"]
    x, ed_a, ed_b, surf_a, surf_b = ph.data
    na = len(thin(len(a.t)))
    assert np.array_equal(ed_a[:na], a.ed[thin(len(a.t)), 0]) and np.all(np.isnan(ed_a[na:]))
    assert np.array_equal(ed_b[na:], b.ed[thin(len(b.t)), 0]) and np.all(np.isnan(ed_b[:na]))
    assert np.isnan(surf_a[na]) and np.isnan(surf_b[na])  # no chord between the two halves
    lo, hi = ph.scales["y"]["range"]
    assert lo < min(np.nanmin(ed_a), np.nanmin(ed_b)) and hi > max(np.nanmax(ed_a), np.nanmax(ed_b))
    # a change of A's situation re-runs B in it
    p.uncertainty.value = 0.5
    assert session.wait_idle(30)
    deadline = time.monotonic() + 60
    while (session.result_b is None or session.result_b.scenario.uncertainty != 0.5) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert session.result_b.scenario.uncertainty == 0.5 and session.result_b.scenario.controller == "ctc"
    p.compare_off.value = True
    assert session.compare_b is None and not session.plots.compare and "**Compare**" not in p.table.content


def test_gain_map_runs_in_the_background_and_a_cell_loads_its_gains(session):
    gm_view = session.gainmap
    gm_view.size.value = 3
    session.panel.duration.value = 1.0
    assert session.wait_idle(30)
    gm_view.run.value = True  # a click
    deadline = time.monotonic() + 120
    while gm_view.map is None and time.monotonic() < deadline:
        time.sleep(0.05)
    gm = gm_view.map
    assert gm is not None and gm.maps["iae"].shape == (3, 3)
    assert "Best Σ IAE" in gm_view.status.content and gm_view.images["iae"].visible
    iae = gm.maps["iae"]
    assert f"{np.min(iae):.3g} (left of the scale) … {np.max(iae):.3g} (right)" in gm_view.legends["iae"].content
    assert gm_view.ramp.visible and abs(gm_view.images["iae"].image.shape[1] - 240) <= 3  # a readable size
    assert len([t for t in gm_view._tiles]) == 9 + 3  # tiles and three labels
    gm_view.best.value = True  # load the best cell
    assert session.wait_idle(30)
    i, j = gm.best("iae")
    assert session.result.scenario == gm.scenario(i, j)
    assert session.panel.k2[0].value == pytest.approx(gm.x[j])


def test_gain_map_can_be_cancelled(session):
    gm_view = session.gainmap
    gm_view.size.value = 16
    gm_view.run.value = True
    time.sleep(0.5)
    gm_view.cancel.value = True
    assert "cancelled" in gm_view.status.content and gm_view.run.visible
    assert not session.scheduler.busy(session, "sweep")


def test_robustness_study_shows_distributions_per_controller(session):
    view = session.robust
    view.count.value = 10
    session.panel.duration.value = 1.0
    assert session.wait_idle(30)
    view.run.value = True  # a click; this session runs the study in-process (no dask client)
    deadline = time.monotonic() + 120
    while view.study is None and time.monotonic() < deadline:
        time.sleep(0.05)
    st = view.study
    assert st is not None and st.labels == ["continuous TSM (eq. 12-13)", "conventional SMC (linear surface)"]
    assert "settled" in view.table.content and len(view.plots) == 2
    assert "10 cases × 2 controllers done" in view.status.content
    x, *outlines = view.plots[0].data  # Σ IAE histograms: stepped outlines that count every case
    assert np.all(np.diff(x) >= 0) and len(outlines) == 2
    for y in outlines:
        assert y[0] == y[-1] == 0.0 and y[1::2].sum() == 10  # each bin's count once per step
