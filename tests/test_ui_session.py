"""App logic without a browser: a Session built on the server's own GUI and scene."""
import dataclasses
import json
import re
import math
import threading
import time

import numpy as np
import pytest
from deadlines import DEADLINE, wait

from app.core import from_preset_json, paper_scenario
from app.core.scenario.cases import opening_scenario
from app.ui.views.series import thin
from app.ui.server.app import App
from app.ui.tab.session import Session


def test_first_run_is_the_opening_case_with_a_line_on_why(session):
    assert session.result.scenario == opening_scenario("planar_rr")
    c = session.controls
    assert "Move a gain" in c.header.content and "Opening case" in c.case_line.content and "why?" in c.case_line.content
    assert "joint 1" in session.results.metrics.content and "0.316" in session.results.metrics.content
    assert session.results.status.content.startswith("**Status:** ok")
    c.paper_gains.value = True  # a click: the paper's own gains, and the sentence on why they do not converge
    assert session.wait_idle(DEADLINE) and session.result.scenario == paper_scenario("planar_rr")
    assert "do not converge within 10 s" in c.case_line.content


def test_changing_beta_runs_and_the_metric_row_follows_with_its_change(session):
    before = session.results.metrics.content
    session.controls.beta[0].value = 3.0
    assert session.wait_idle(DEADLINE)
    assert session.result.scenario.beta == (3.0, 15.0)
    row = session.results.metrics.content
    assert row != before and ("▲" in row or "▼" in row)  # the change since the previous run


def test_rapid_changes_cancel_stale_runs_and_the_last_one_wins(session):
    for i in range(40):
        session.controls.k1[0].value = 1.0 + 0.25 * i
    assert session.wait_idle(DEADLINE)
    assert session.result.scenario.k1[0] == 1.0 + 0.25 * 39
    w = session.scheduler
    assert w.started < 41 and w.failed == 0  # pending changes are replaced, not queued one by one


def test_back_to_the_opening_case_without_a_reload(session):
    """Issue 24: there was no way back to the opening case but a reload. The button undoes every
    change, a comparison and a lesson, on the robot on show."""
    c = session.controls
    c.beta[0].value, c.k2[1].value = 3.0, 50.0
    c.freeze_b.value = True  # a click: B is the changed case
    assert session.wait_idle(DEADLINE) and session.runs.b_side is not None
    c.opening.value = True
    assert session.wait_idle(DEADLINE) and session.result.scenario == opening_scenario("planar_rr")
    assert (c.beta[0].value, c.k2[1].value) == (15.0, 30.0) and session.runs.b_side is None
    assert "Opening case" in c.case_line.content
    session.lessons.go(1)  # lesson 1, then back
    assert session.wait_idle(DEADLINE) and session.lesson == 0
    c.opening.value = True
    assert session.wait_idle(DEADLINE) and session.result.scenario == opening_scenario("planar_rr")
    assert session.lesson is None and session.lessons.index is None and not session.results.lesson.visible
    c.robot.value = "PUMA 560 (§4.2)"
    assert session.wait_idle(DEADLINE)
    c.k1[2].value = 7.0
    assert session.wait_idle(DEADLINE) and session.result.scenario != opening_scenario("puma560")
    c.opening.value = True
    assert session.wait_idle(DEADLINE) and session.result.scenario == opening_scenario("puma560")


def test_robot_switch_opens_the_pumas_converging_case(session):
    c = session.controls
    c.robot.value = "PUMA 560 (§4.2)"
    assert session.wait_idle(DEADLINE)
    assert session.result.scenario == opening_scenario("puma560")
    assert c.beta[2].visible and c.beta[2].value == 20.0 and not c.linked.value
    assert session.scene.robot == "puma560" and session.results.plots.dof == 3
    assert all(m["t_e"] < 2.0 for m in session.result.metrics)
    c.robot.value = "Franka Panda"
    assert session.wait_idle(DEADLINE) and session.result.scenario.robot != "puma560"
    assert c.linked.value and c.beta_all.visible and not c.beta[0].visible  # > 3 joints: one set of gains


def test_same_gains_on_every_joint_drives_all_joints(session):
    c = session.controls
    c.linked.value = True
    assert c.k2_all.visible and not c.k2[0].visible
    c.k2_all.value = 42.0
    assert session.wait_idle(DEADLINE) and session.result.scenario.k2 == (42.0, 42.0)
    c.linked.value = False
    assert c.k2[1].visible


def test_an_invalid_value_is_refused_at_once_and_its_box_put_back(session):
    """Issue 31: a box sends its value when it is committed (the page keeps the keys), so a
    refused value is a finished one: it is said at once, nothing runs, and the box is put back to
    the value in force at once (issue 24 had to leave it to the typing hand until the user moved
    on, since the page sent every key)."""
    shown = session.result.scenario
    started = session.scheduler.by_kind[("main", "started")]
    c = session.controls
    c.k1[1].value = -1.0
    status = session.results.status.content
    assert f"not run: k1 joint 2 is at least 0 (got -1) — k1 joint 2 back to {shown.k1[1]:g}" in status
    assert c.k1[1].value == shown.k1[1] and session.runs.wanted == shown
    assert session.scheduler.by_kind[("main", "started")] == started  # (the accuracy check may start meanwhile)
    session.wait_checked(DEADLINE)  # a later background update does not hide the refusal
    assert "not run" in session.results.status.content
    c.k2[0].value = 25.0  # the user moves on: a valid change runs, with the box's value in force
    assert session.wait_idle(DEADLINE) and session.result.scenario.k2 == (25.0, shown.k2[1])
    assert session.result.scenario.k1 == shown.k1


def test_a_nan_seed_is_refused_with_a_message(session):
    session.controls.seed.value = float("nan")
    assert "not run: Noise seed: nan is not a number" in session.results.status.content
    session.controls.seed.value = 2.5  # within the coalescing period of the first: read when it is over
    assert wait(lambda: "not run: seed: must be a whole number, got 2.5" in session.results.status.content)


def test_a_refused_value_then_a_valid_one_runs_the_valid_one(session):
    """ρ = 0 is refused (said, the box put back), then ρ = 0.7 runs and the refusal is gone."""
    shown = session.result.scenario
    session.controls.rho.value = 0.0
    assert "not run: ρ" in session.results.status.content and session.controls.rho.value == shown.rho  # put back
    session.controls.rho.value = 0.7
    assert session.wait_idle(DEADLINE) and session.result.scenario.rho == 0.7
    assert "not run" not in session.results.status.content and session.controls.rho.value == 0.7


def test_a_nan_replay_time_leaves_the_replay_where_it_was(session):
    """Issue "hardening" 7: a NaN in the replay's time box must not make the replay time NaN."""
    pb = session.playback
    pb.time.value = 1.5
    time.sleep(0.2)
    pb.time.value = float("nan")
    time.sleep(0.3)
    assert math.isfinite(pb.t) and 0.0 <= pb.t <= session.runs.result.t_end


def test_a_value_beyond_a_sliders_end_is_refused_with_the_end(session):
    """The page no longer clamps a typed value to the slider's end (issue 31: "80" in β1 ran 50
    on leaving the box): the server refuses it, naming the end, and the box shows what ran."""
    c = session.controls
    shown = session.result.scenario
    c.beta[0].value = 999.0
    assert f"not run: β1 is at most 50 (got 999) — β1 back to {shown.beta[0]:g}" in session.results.status.content
    assert c.beta[0].value == shown.beta[0] and session.runs.wanted == shown
    c.beta[0].value = 50.0  # the end itself runs
    assert session.wait_idle(DEADLINE) and session.result.scenario.beta[0] == 50.0


def test_preset_fields_the_panel_does_not_show_survive_a_change(session):
    case = dataclasses.replace(opening_scenario("planar_rr"), dt=5e-4, band=0.02, q0=(0.3, 1.7), lam=(4.0, 6.0))
    session.apply(case)
    assert session.wait_idle(DEADLINE) and session.result.scenario == case
    session.controls.k2[0].value = 25.0
    assert session.wait_idle(DEADLINE)
    sc = session.result.scenario
    assert (sc.dt, sc.band, sc.q0, sc.lam, sc.k2) == (5e-4, 0.02, (0.3, 1.7), (4.0, 6.0), (25.0, 30.0))


def test_partial_results_stream_and_the_arm_is_replayed(session):
    session.controls.duration.value = 20.0
    assert session.wait_idle(DEADLINE)
    assert session.runs.streamed >= 1
    frames = session.playback.frames
    time.sleep(0.5)
    assert session.playback.frames > frames


def test_downloads_are_the_run_on_show(session):
    """Each file downloads at once (one click, issue 31) and is named after its case."""
    from app.ui.tab.files import case_name

    sent = {}

    class Client:
        def send_file_download(self, name, content, save_immediately=False):
            assert save_immediately  # no notification with a link to click
            sent[name] = content

    class Event:
        client = Client()

    session.wait_checked(DEADLINE)
    session.download(Event(), "csv")
    session.download(Event(), "json")
    name = case_name(session.result.scenario)
    assert re.fullmatch(r"tsmc_planar_rr_tsm_[0-9a-f]{6}", name)
    csv = sent[f"{name}.csv"].decode().splitlines()
    assert csv[0].startswith("t,q1,q2,v1,v2") and len(csv) == 10002
    doc = json.loads(sent[f"{name}.json"])
    assert doc["scenario"] == json.loads(json.dumps(session.result.scenario.to_dict()))
    assert doc["metrics"][0]["iae"] == pytest.approx(session.result.metrics[0]["iae"]) and len(doc["predictions"]) == 2
    session.download(Event(), "py")  # the case as code: its preset is the scenario on show
    script = sent[f"{name}.py"].decode()
    assert "continuous TSM" in script.splitlines()[0] and "from app.core import" in script
    preset = script.split('PRESET = r"""', 1)[1].split('"""', 1)[0]
    assert from_preset_json(preset) == session.result.scenario
    session.download(Event(), "ipynb")  # the case as a notebook: the same cells, the same preset
    notebook = json.loads(sent[f"{name}.ipynb"])
    assert "".join(notebook["cells"][0]["source"]).startswith("# tsmc-lab case: 2-link planar")
    code = ["".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code"]
    assert code[0] in script and from_preset_json(code[0].split('PRESET = r"""', 1)[1].split('"""', 1)[0]) == session.result.scenario
    kinds = []
    session.download = lambda _event, kind: kinds.append(kind)  # the buttons' wiring
    for label in session.controls.download_code.options:
        session.controls.download_code.value = label  # a click on that button
    assert kinds == ["py", "ipynb"]


def test_the_accuracy_check_replaces_integrator_artefacts_by_the_accurate_value(session):
    """The PUMA's printed paper case: continuous-mode TV is an artefact; the metric row shows the
    continuous-time value (≈), the table names the flagged metrics; predictions arrive too."""
    session.apply(paper_scenario("puma560"))
    assert session.wait_checked(DEADLINE)
    flags = session.runs.flags
    assert not flags[0]["tv"] and all(row["iae"] for row in flags)
    acc = session.runs.accurate.metrics[0]["tv"]
    assert f"≈{acc:.4g}" in session.results.metrics.content
    assert "≈: the continuous-time value" in session.results.metrics.content  # said, not only in a tooltip
    assert "Integrator artefacts" in session.results.table.content
    assert "Predicted" in session.results.table.content
    h = session.results.plots.handles["e"]
    labels = session.results.plots.extra["e"]
    marker = h.data[1 + 3 + labels.index("t_e predicted")]  # x, three joints, then the overlays
    assert np.isfinite(marker).sum() == 0  # predicted t_e lie beyond the 10 s run (printed β)
    band = h.data[1 + 3 + labels.index("band +")]
    assert np.all(band == 0.01)


def test_the_json_export_agrees_with_the_table(session):
    """Issue 24: the JSON held only the fixed-step metrics, so it could disagree with the table's ≈
    values. With the check in, it holds the accurate metrics, the flags, the artefacts and the
    values as shown (the PUMA's printed paper case: joint 1's TV is an artefact)."""
    from app.ui.views.table import shown

    sent = {}

    class Event:
        class client:
            @staticmethod
            def send_file_download(name, content, save_immediately=False):
                sent[name.rsplit("_", 1)[0]] = json.loads(content)  # (the case's hash after the last "_")

    session.apply(paper_scenario("puma560"))
    assert session.wait_checked(DEADLINE)
    session.download(Event(), "json")
    check = sent["tsmc_puma560_tsm"]["accuracy_check"]
    r = session.runs
    assert check["run"] and check["agrees"] == r.flags and "tv joint 1" in check["artefacts"]
    for j in range(3):
        for key, value in check["metrics_shown"][j].items():
            want = shown(r.result, j, key, r.accurate.metrics, r.flags)[0]
            assert value == (json.loads(json.dumps(want)) if math.isfinite(want) else "inf"), (j, key)
    assert check["metrics_shown"][0]["tv"] == r.accurate.metrics[0]["tv"] != r.result.metrics[0]["tv"]
    assert f"≈{check['metrics_shown'][0]['tv']:.4g}" in session.results.metrics.content  # what the row shows


def test_markers_at_the_measured_and_predicted_times(session):
    assert session.wait_checked(DEADLINE)
    plots = session.results.plots
    data, labels = plots.handles["e"].data, plots.extra["e"]
    x = data[0]
    for name, times in (("t_e measured", [m["t_e"] for m in session.result.metrics]),
                        ("t_e predicted", [p["t_e"] for p in session.runs.predicted])):
        series = data[1 + 2 + labels.index(name)]
        at = x[np.isfinite(series)]
        assert len(at) == 4 and all(np.any(np.isclose(at, t)) for t in times)  # two samples per joint's marker


def test_log_scale_shows_magnitudes(session):
    session.results.zoom.value = False  # the whole run, thinned
    session.results.log.value = True
    assert wait(lambda: session.results.plots.log)
    session.on_extra()
    data = session.results.plots.handles["e"].data
    e = session.result.e[thin(len(session.result.t)), 0]
    assert np.allclose(data[1][:10], np.log10(np.maximum(np.abs(e), 1e-10))[:10])  # before the first marker
    assert session.results.plots.handles["e"].axes[1]["label"] == "log₁₀|e|"  # short enough for the plot's height (issue 31: "log₁₀|e| (ra")


def test_only_the_gains_a_controller_uses_are_shown(session):
    c = session.controls
    assert c.beta[0].visible and c.rho.visible and not c.kp.visible and not c.beta[2].visible
    c.controller.value = "computed torque PD"
    assert session.wait_idle(DEADLINE) and session.result.scenario.controller == "ctc"
    assert c.kp.visible and c.kd.visible and not c.beta[0].visible and not c.k1[0].visible
    c.controller.value = "TSM, discontinuous"
    assert session.wait_idle(DEADLINE)
    sc = session.result.scenario
    assert (sc.switching, sc.k1) == ("sign", (0.0, 0.0)) and c.switching.visible and not c.boundary.visible
    c.switching.value = "boundary layer sat(σ/Δ)"
    assert session.wait_idle(DEADLINE) and session.result.scenario.switching == "sat" and c.boundary.visible


def test_super_twisting_for_a_shows_its_gains_and_runs_as_b(session):
    from app.ui.tab.controls import CONTROLLER_MENU

    c = session.controls
    c.duration.value = 2.0  # (its continuous-time check is scipy's: short runs keep the test fast)
    assert session.wait_idle(DEADLINE)
    c.controller.value = CONTROLLER_MENU["sta"]
    assert session.wait_idle(DEADLINE) and session.result.scenario.controller == "sta"
    assert c.lam.visible and c.sta_alpha.visible and c.sta_beta.visible
    assert not (c.beta[0].visible or c.k1[0].visible or c.k2[0].visible or c.rho.visible or c.switching.visible)
    c.sta_beta.value = 150.0
    assert session.wait_idle(DEADLINE) and session.result.scenario.sta_beta == (150.0, 150.0)
    assert session.result.status == "ok"
    c.controller.value = CONTROLLER_MENU["tsm"]
    assert session.wait_idle(DEADLINE) and not c.sta_alpha.visible
    c.b_controller.value = CONTROLLER_MENU["sta"]
    assert wait(lambda: session.result_b is not None and session.result_b.scenario.controller == "sta")
    assert session.result_b.scenario.sta_beta == (150.0, 150.0)  # B keeps the gains the panel had
    assert wait(lambda: "super-twisting (STA) on s = ė + λe" in session.controls.b_summary.content)


def test_compare_mode_runs_b_in_a_situation_and_marks_the_better(session):
    c = session.controls
    c.b_controller.value = "computed torque PD"
    assert wait(lambda: session.result_b is not None)
    b = session.result_b
    assert b.scenario.controller == "ctc" and b.scenario.uncertainty == session.result.scenario.uncertainty
    assert wait(lambda: "**Compare**" in session.results.table.content and "Better values: A" in session.results.table.content)
    assert '<span class="vs">' in session.results.metrics.content and "<b>" in session.results.metrics.content  # B under A
    plots = session.results.plots
    assert plots.compare and len(plots.handles["e"].data) == 1 + 2 * 2 + len(plots.extra["e"])
    a, ph = session.result, plots.handles["phase0"]
    x, ed_a, ed_b, surf_a, surf_b = ph.data
    na = len(thin(len(a.t)))
    assert np.array_equal(ed_a[:na], a.ed[thin(len(a.t)), 0]) and np.all(np.isnan(ed_a[na:]))
    c.uncertainty.value = 0.5  # a change of A's situation re-runs B in it
    assert wait(lambda: session.result_b is not None and session.result_b.scenario.uncertainty == 0.5)
    c.compare_off.value = True
    assert session.runs.b_side is None and not plots.compare


def test_the_metric_row_says_b_is_computing_until_it_arrives(session):
    """Compare mode (a lesson's A/B) before B's run is back: the row must not read as the answer."""
    from app.ui.views.table import metric_row_html

    assert "B: computing…" in metric_row_html(session.result, b_pending=True)
    assert "B: computing…" not in metric_row_html(session.result)
    session.controls.b_controller.value = "computed torque PD"
    assert wait(lambda: session.result_b is not None and '<span class="vs">' in session.results.metrics.content)
    assert "B: computing…" not in session.results.metrics.content


def test_compare_at_equal_peak_torque(session):
    c = session.controls
    c.effort.value = "equal transient peak"
    c.b_controller.value = "SMC, linear surface"
    assert wait(lambda: session.result_b is not None, 120)
    peak = lambda r: max(m["peak_transient"] for m in r.metrics)  # noqa: E731  (the transient peak: app.core.sim.metrics)
    assert peak(session.result_b) == pytest.approx(peak(session.result), rel=0.02)
    assert session.result_b.scenario.k2 != session.runs.wanted.k2  # B's gains were scaled
    match = session.runs.match_b  # the target and the effort reached, said in the compare table
    assert match is not None and match.met and match.measure == "continuous-time"
    assert wait(lambda: "**Effort**: equal transient peak |τ| (continuous-time)" in session.results.table.content)
    from app.ui.views.table import describe  # the panel's summary of B is what B ran (it said the gains as set)
    assert wait(lambda: session.controls.b_summary.content.startswith(f"**B**: {describe(session.result_b.scenario)} — its gains"))


def test_a_lesson_sets_up_its_case_its_b_and_its_highlight(session):
    session.lessons.go(1)  # lesson 1: finite time against exponential
    assert wait(lambda: session.result_b is not None, 120)
    assert session.lesson == 0 and session.results.plots.log
    assert "Lesson 1 of 6" in session.results.lesson.content and session.results.lesson.visible
    assert session.result.scenario.uncertainty == 0.0 and session.result_b.scenario.controller == "smc"
    assert 'class="hl"' in session.results.metrics.content  # t_e highlighted
    assert session.results.plots.order[0] == "e"
    session.lessons.go(1)  # lesson 2: chattering at 200 Hz, τ first
    assert wait(lambda: session.result_b is not None and session.result_b.scenario.control == 200.0, 120)
    assert session.results.plots.order[0] == "tau" and session.result_b.scenario.switching == "sign"
    session.lessons.pick.value = session.lessons.pick.options[0]  # back to free tuning
    assert not session.results.lesson.visible


def test_free_tuning_after_the_lessons_gives_back_what_the_tab_had_before_them(session):
    """A reviewer found "free tuning" kept the last lesson's setup (its B, the log scale, noise
    off, effort matching): the case, B, log scale, zoom and effort matching before come back."""
    session.controls.k1[0].value = 7.0
    assert session.wait_idle(DEADLINE)
    before, zoom, effort = session.runs.wanted, session.results.zoom.value, session.controls.effort.value
    assert session.runs.b_side is None and not session.results.log.value
    session.lessons.go(1)  # lesson 1: B = the SMC, log scale
    assert wait(lambda: session.result_b is not None, 120) and session.results.log.value
    session.lessons.go(1)  # lesson 2: B sampled at 200 Hz, effort matched
    assert wait(lambda: session.result_b is not None and session.result_b.scenario.control == 200.0, 120)
    session.lessons.pick.value = session.lessons.pick.options[0]  # back to free tuning
    assert wait(lambda: session.runs.b_side is None and session.result is not None and session.result.scenario == before, 120)
    assert session.wait_idle(DEADLINE) and session.result_b is None and session.lesson is None
    assert not session.results.log.value and session.results.zoom.value == zoom and session.controls.effort.value == effort
    assert session.controls.k1[0].value == 7.0 and "Back to free tuning" in session.controls.case_line.content
    assert not session.results.plots.compare and not session.results.lesson.visible


def test_a_diverged_run_shows_where_it_stopped_and_no_metrics(session):
    session.apply(dataclasses.replace(paper_scenario("planar_rr"), controller="ctc", kp=1e6, kd=1e3, duration=5.0, dt=1e-2))
    assert session.wait_idle(DEADLINE) and session.result.status == "diverged"
    row = session.results.metrics.content
    assert "diverged at t = " in row and "no metrics to compare" in row and "0." not in row.split("no metrics")[1][:5]


def test_gain_map_runs_in_the_background_and_reads_as_gains(session):
    gm_view = session.longjobs.gainmap
    gm_view.size.value = 3
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    gm_view.run.value = True  # a click
    assert wait(lambda: gm_view.map is not None, 120)
    gm = gm_view.map
    assert gm.maps["iae"].shape == (3, 3) and "Best Σ IAE" in gm_view.status.content
    heat = gm_view.heat["iae"].content
    for x in gm.x:  # both axes ticked in gain units, a value per cell on hover, the current gains outlined
        assert f"<th>{x:.3g}</th>" in heat
    assert heat.count("title=") == 9 and 'class="cur' in heat or 'class="cur best"' in heat
    assert ("extend the range" in heat) == gm.on_edge("iae")
    assert gm_view.front_box.visible and len(gm_view.front_pick.options) == 1 + len(gm.pareto())
    # the front plot (issue 24): on its log scales uPlot drew every NaN at the axis, so each point
    # had a line to it; no series that draws a line holds a NaN, and the legend has no "--"
    plot = gm_view.front_plot
    x, *ys = plot.data
    for series, y in zip(plot.series[1:], ys):
        assert series.get("width", 1) == 0 or np.isfinite(y).all(), series["label"]
    labels = [series["label"] for series in plot.series]
    line, marks = ys[labels.index("Pareto front") - 1], ys[labels.index("front cells") - 1]
    front = sorted((gm.maps["iae"][i, j], gm.maps["tv"][i, j]) for i, j in gm.pareto())
    assert np.allclose(sorted(zip(x[np.isfinite(marks)], marks[np.isfinite(marks)])), front)  # every front cell, no other
    assert np.allclose(line[np.isfinite(marks)], marks[np.isfinite(marks)]) and np.all(np.diff(line) <= 1e-9 * line[:-1])
    assert plot.legend["live"] is False
    assert len(gm_view._tiles) == 9 + 3  # clickable tiles and three labels
    words = [heat, gm_view.status.content, *gm_view.front_pick.options, *gm_view.x_field.options, gm_view._tiles[-2].text]
    assert "rows: β ↑" in heat and gm_view._tiles[-2].text == "β ↑"  # the gains as the panel names them
    assert not any("beta" in w for w in words)
    gm_view.best.value = True  # load the best cell
    assert session.wait_idle(DEADLINE)
    i, j = gm.best("iae")
    assert session.result.scenario == gm.scenario(i, j)
    gm_view.front_pick.value = gm_view.front_pick.options[1]  # a Pareto cell
    assert session.wait_idle(DEADLINE) and session.result.scenario == gm.scenario(*gm_view.front[0])


def test_a_gain_map_whose_process_dies_runs_once_more_and_says_so(session, monkeypatch):
    """Issue 25: a child killed mid-map lost the map in embedded mode (dask runs the part again).
    The slice of rows it ran runs once more on a fresh child and the tab says so; a second death
    in that slice is its error. (The map is one slice here, so that the kills land mid-slice.)"""
    import os
    import signal

    import app.ui.jobs.gainmap as gainmap_mod
    from app.core.run.isolated import IsolatedSimulator
    from app.core.studies.sweep import map_rows

    pids = []  # the child of each call of the map
    call = IsolatedSimulator.call

    def recorded(self, fn, *args, **kw):
        if fn is map_rows:
            self._ensure()
            pids.append(self.pid)
        return call(self, fn, *args, **kw)

    monkeypatch.setattr(IsolatedSimulator, "call", recorded)
    monkeypatch.setattr(gainmap_mod, "MAP_SLICES", 1)
    view = session.longjobs.gainmap
    view.size.value = 12
    assert session.wait_checked(DEADLINE)
    for deaths in (1, 2):
        pids.clear()
        view.run.value = True
        assert wait(lambda: len(pids) == 1 and view.progress.value > 0)  # mid-map
        os.kill(pids[0], signal.SIGKILL)
        assert wait(lambda: len(pids) == 2 and view.progress.value > 0 or not view.cancel.visible)
        assert "a slice of rows ran again: the simulation process ended mid-run (exit code -9)" in view.status.content
        if deaths == 1:
            assert wait(lambda: view.map is not None)
            assert view.map.maps["iae"].shape == (12, 12) and "Best Σ IAE" in view.status.content
            assert "a slice of rows ran again" in view.status.content
        else:
            os.kill(pids[1], signal.SIGKILL)
            assert wait(lambda: not view.cancel.visible)
            assert view.status.content.startswith("error: ") and "ended mid-run (exit code -9)" in view.status.content
            assert len(pids) == 2  # once more, not for ever


def test_gain_map_can_be_cancelled(session):
    gm_view = session.longjobs.gainmap
    gm_view.size.value = 16
    gm_view.run.value = True
    time.sleep(0.5)
    gm_view.cancel.value = True
    assert "cancelled" in gm_view.status.content and gm_view.run.visible
    assert not session.scheduler.busy(session, "sweep")


def test_robustness_study_shows_distributions_per_controller(session):
    view = session.longjobs.robust
    view.count.value = 10
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    view.run.value = True  # a click; this session runs the study in-process (no dask client)
    assert wait(lambda: view.study is not None, 120)
    st = view.study
    assert st.labels == ["continuous TSM (eq. 12-13)", "conventional SMC (linear surface)"]
    assert "settled" in view.table.content and len(view.plots) == 2 and view.box.visible
    x, *outlines = view.plots[0].data
    assert np.all(np.diff(x) >= 0) and len(outlines) == 2
    for y in outlines:
        assert y[0] == y[-1] == 0.0 and y[1::2].sum() == 10


def test_a_study_seed_with_a_fraction_is_refused(session):
    """Issue 24: the study's seed box was int-typed (viser cast 1.5 to 1 silently) and took no
    decimals in the page; it is refused as the noise seed is."""
    view = session.longjobs.robust
    view.seed.value = 1.5
    view.run.value = True
    assert view.status.content == "not run: study seed: must be a whole number, got 1.5" and view.study is None


def test_another_robot_clears_the_study_tab(session):
    """Issue 24: the Study tab kept the 2-link arm's study (table, histograms) after the robot
    was changed to the PUMA; the gain map tab was cleared, the study tab not."""
    view = session.longjobs.robust
    view.count.value = 10
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    view.run.value = True
    assert wait(lambda: view.study is not None)
    assert view.table.content and view.plots and view.box.visible
    session.controls.robot.value = "PUMA 560 (§4.2)"
    assert session.wait_idle(DEADLINE) and session.result.scenario.robot == "puma560"
    assert view.study is None and view.table.content == "" and view.plots == [] and not view.box.visible
    assert view.status.content == view.intro and view.run.visible


def test_the_projector_size_enlarges_text_and_lines(session):
    session.controls.text_size.value = "projector"
    session._projector("projector")
    assert "font-size: 22px" in session.controls.style.content
    axis = session.results.plots.handles["e"]._impl.props.axes if hasattr(session.results.plots.handles["e"], "_impl") else None
    assert session.results.plots.size == "projector"
    assert axis is None or "16px" in json.dumps(axis)


def test_parallel_callbacks_never_lose_a_tabs_last_change():
    """Issue "hardening" 1: viser runs callbacks on many threads at once. Eight tabs, each changed
    by four threads at once: every tab ends showing the result of its last change read, and its
    JSON download is that result. The old Session (newest job set, then submitted, in two
    steps) left tabs waiting forever for a job the scheduler had replaced."""
    app = App(port=0)
    sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(8)]
    try:
        for s in sessions:
            assert s.wait_idle(DEADLINE)
        for rep in range(3):
            def hammer(s, seed):
                rng = np.random.default_rng(seed)
                for _ in range(15):
                    s.controls.k2[0].value = float(rng.integers(1, 400))
            threads = [threading.Thread(target=hammer, args=(s, 100 * rep + 10 * i + k)) for i, s in enumerate(sessions) for k in range(4)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            for s in sessions:
                assert s.wait_idle(DEADLINE), "a tab never got the result of its last change"
                assert s.result.scenario == s.runs.wanted
                assert s.result.scenario.k2[0] == s.controls.k2[0].value  # the panel and the result agree
                sent = {}

                class Client:
                    def send_file_download(self, name, content, save_immediately=False):
                        sent["doc"] = json.loads(content)

                class Event:
                    client = Client()

                s.download(Event(), "json")
                assert sent["doc"]["scenario"]["k2"][0] == s.result.scenario.k2[0]
    finally:
        for s in sessions:
            s.close()
        app.stop()


def test_the_deltas_compare_with_the_run_on_show_before_a_burst_of_changes(session, monkeypatch):
    """Typing k2 = 120 key by key runs k2 = 1, 12, 120: the ▼▲ of 120 must be against the run on
    show before (the opening case), not against the 12 shown for a fraction of a second."""
    import app.ui.views.results as results

    base = session.result
    monkeypatch.setattr(results, "SETTLED", 60.0)  # every run of the burst is on show < 60 s
    time.sleep(0.05)
    for k2 in (1.0, 12.0, 120.0):
        session.controls.k2[0].value = k2
        assert session.wait_idle(DEADLINE) and session.result.scenario.k2[0] == k2
    assert session.results._previous is base
    monkeypatch.setattr(results, "SETTLED", 0.0)  # now every run counts as read
    shown = session.result
    session.controls.k2[0].value = 60.0
    assert session.wait_idle(DEADLINE) and session.result.scenario.k2[0] == 60.0
    assert session.results._previous is shown


def test_the_deltas_compare_like_with_like(monkeypatch):
    """Issue 24 (lesson 5 → 6): TV said "▼99%" against the previous run's fixed-step 43 522 while
    that run's cell showed ≈354. Once the run on show is checked, a ▼▲ compares with the previous
    run's value as it was on show; before its check, fixed step with fixed step."""
    import re

    import app.ui.views.results as results
    from app.core import simulate

    monkeypatch.setattr(results, "SETTLED", 0.0)
    before = simulate(dataclasses.replace(opening_scenario("planar_rr"), duration=1.0))
    now = simulate(dataclasses.replace(opening_scenario("planar_rr"), duration=1.0, k2=(40.0, 40.0)))
    tv_before, tv_now = before.metrics[0]["tv"], now.metrics[0]["tv"]
    accurate_before = [dict(m) for m in before.metrics]
    accurate_before[0]["tv"] = tv_now / 1.5  # the previous run's TV was an artefact: its ≈ was on show
    flags_before = [{k: not (j == 0 and k == "tv") for k in m} for j, m in enumerate(before.metrics)]
    agree = [{k: True for k in m} for m in now.metrics]

    def tv_cell(view):
        cell = re.findall(r"<tr><td>joint 1</td>(.*?)</tr>", view.metrics.content)[0]
        return re.findall(r"<td[^>]*>(.*?)</td>", cell)[2]  # IAE, t_e, TV

    app = App(port=0)
    try:
        view = results.Results(app.server.gui)
        view.build(2)
        view.show(before, checking=True)
        view.show(before, accurate=accurate_before, flags=flags_before)  # its check came: ≈ on show
        assert tv_cell(view).startswith("≈")
        view.show(now, checking=True)  # the next run, not checked yet: fixed step against fixed step
        change = (tv_now - tv_before) / tv_before
        assert f"{'▼' if change < 0 else '▲'}{abs(change) * 100:.0f}%" in tv_cell(view)
        view.show(now, accurate=now.metrics, flags=agree)  # checked: against the ≈ that was on show
        assert "▲50%" in tv_cell(view) and "values on show" in tv_cell(view)
    finally:
        app.stop()


def test_first_two_seconds_shows_the_transient_at_full_resolution(session):
    """The opening case settles in 0.31 s of a 10 s run: on the whole axis the transient has ~12
    of the 400 plotted samples. "first 2 s" plots [0, 2] s with every sample there (dt = 1 ms,
    thinned to ≤ 400); the phase portraits keep the whole run."""
    h, phase = session.results.plots.handles["e"], session.results.plots.handles["phase0"]
    whole = len(phase.data[0])
    assert session.results.zoom.value  # on when the page opens: the opening case's transient
    assert wait(lambda: h.data[0][-1] <= 2.0)
    t = h.data[0]
    assert t[-1] > 1.99 and 300 <= len(t) <= 420 and np.all(np.diff(t) <= 0.0065)  # 5 ms (whole run: 25 ms); ≤ 400 samples + the markers' points
    assert h.scales["x"]["range"] == (0.0, 2.0)
    assert len(session.results.plots.handles["phase0"].data[0]) == whole
    session.results.zoom.value = False
    assert wait(lambda: session.results.plots.handles["e"].data[0][-1] == session.result.t[-1])
    session.lessons.go(1)  # a lesson shows the whole run
    assert wait(lambda: session.result_b is not None) and not session.results.zoom.value


def test_the_plant_is_shown_and_can_be_the_controllers_own_model(session):
    """Lesson 1 runs on the exact model (plant = nominal); the panel says so, hides u (which the
    controller's own model does not have) and a user can pick either plant."""
    c = session.controls
    assert c.plant.value == "the true arm (+ u)" and c.uncertainty.visible
    session.lessons.go(1)  # lesson 1
    assert wait(lambda: session.result_b is not None)
    assert session.result.scenario.plant == "nominal"
    assert c.plant.value == "the nominal model" and not c.uncertainty.visible
    session.lessons.pick.value = session.lessons.pick.options[0]
    c.plant.value = "the true arm (+ u)"
    assert session.wait_idle(DEADLINE) and session.result.scenario.plant == "true" and c.uncertainty.visible


def test_a_burst_of_refused_values_costs_one_thread_and_the_last_is_refused(session):
    """Issue 25 item 6: each refused value started a Timer thread of its own (3000 refusals: 277
    threads at once); now a refusal is said at once, on no thread of its own, the newest last."""
    before = threading.active_count()
    for i in range(300):
        session.controls.k1[1].value = -1.0 - i
    assert threading.active_count() <= before + 1
    assert wait(lambda: "not run: k1 joint 2 is at least 0 (got -300)" in session.results.status.content)
    # the box is put back to the value in force; the run is the valid one
    assert session.controls.k1[1].value == 5.0 and session.result.scenario.k1[1] == 5.0


@pytest.mark.parametrize("kind, name, said", [("check", "simulate_accurate", "accuracy check failed"),
                                              ("predict", "predictions", "prediction failed")])
def test_a_failed_check_or_prediction_keeps_the_runs_status_and_says_what_failed(monkeypatch, kind, name, said):
    """Issue 25: a dead accuracy-check child said "error inside the simulation" of a fine run, and
    the tab said it was checking for good."""
    import app.ui.jobs.runs as runs_module
    from app.ui.jobs.scheduler import Scheduler

    def dies(*args, **kwargs):
        raise RuntimeError("the simulation's child process died")

    monkeypatch.setattr(runs_module, name, dies)
    app = App(port=0)
    sched = Scheduler(workers=2, isolate=False)  # in-thread, so that the patched function is the one run
    s = Session(app.server, scheduler=sched)
    try:
        assert s.wait_idle(DEADLINE) and s.result.status == "ok"
        assert wait(lambda: said in s.results.status.content), s.results.status.content
        status = s.results.status.content
        assert status.startswith("**Status:** ok:") and "child process died" in status, status
        assert "error inside the simulation" not in status
        assert wait(lambda: s.drawn >= s.runs.version)
        if kind == "check":
            assert not s.runs.checking()
            assert "Accuracy check failed: RuntimeError" in s.results.table.content
            assert "solving the continuous-time" not in s.results.table.content
    finally:
        s.close()
        sched.close()
        app.stop()


def test_a_burst_of_changes_from_one_tab_costs_a_bounded_number_of_reads_and_submits(session):
    """Issue 25 item 4: every change read the panel and submitted a run (≈ 8 ms of the web
    server's CPU each, no limit), so one client sending hundreds of changes a second slowed every
    tab. Now a tab's panel is read and submitted at most once per COALESCE s, the newest values,
    the last change always. The clock is the test's: frozen during the burst, so the 500 changes
    make one read and submit at once and one more when the period is over."""
    now = [0.0]
    if hasattr(session, "_changes"):  # the old code had none: each of its 500 callbacks read and submitted
        session._changes.clock = lambda: now[0]
    counts = {"read": 0, "submit": 0}

    def counted(name, inner):
        def call(*args, **kwargs):
            counts[name] += 1
            return inner(*args, **kwargs)
        return call

    session.controls.read = counted("read", session.controls.read)
    session.runs.submit = counted("submit", session.runs.submit)
    values = [round(5.0 + 0.001 * (i + 1), 6) for i in range(500)]
    for v in values:
        session.controls.k1[0].value = v
    assert counts == {"read": 1, "submit": 1}, counts
    now[0] += 1.0  # the period is over: the newest values go
    assert session.wait_idle(DEADLINE)
    assert counts == {"read": 2, "submit": 2}, counts
    assert session.result.scenario.k1[0] == values[-1] == session.runs.wanted.k1[0]


def test_alerts_do_not_pile_up_and_go_away(session, monkeypatch):
    """Nine errors in a row stacked nine notifications over the results (issue 24), and over the 3D
    view, cutting their text (issue 31): errors are said in the results column, the newest two,
    and each goes after its time."""
    from app.ui.tab import alerts

    monkeypatch.setattr(alerts, "ALERT_SECONDS", 0.5)
    for i in range(9):
        session.on_error(f"Error {i}", f"text {i}")
    content = session.results.alerts.content
    assert "Error 7" in content and "Error 8" in content and "Error 6" not in content and session.results.alerts.visible
    assert wait(lambda: not session.results.alerts.visible and session.results.alerts.content == "")


def test_a_lesson_says_what_its_win_cost_from_its_runs(session):
    """Issue 32: a lesson's win hid its cost (lesson 2's B: 5× the peak torque, 1330–1950× the TV).
    The callout says it, with the numbers of the runs on show and their accuracy checks."""
    import html as html_module

    from app.core import Runs as LessonRuns
    from app.core import lessons

    session.start_lesson(1)  # lesson 2: chattering
    assert wait(lambda: "What it cost" in session.results.lesson.content and "computing" not in session.results.lesson.content,
                DEADLINE)
    r = session.runs
    lesson = lessons()[1]
    true = lambda res, check: res.metrics if res.scenario.control != "continuous" else check.metrics  # noqa: E731
    expected = lesson.cost_line(LessonRuns(r.result, r.result_b, r.predicted or [], None,
                                           true(r.result, r.accurate), true(r.result_b, r.accurate_b)))
    assert expected and html_module.escape(expected) in session.results.lesson.content


def test_a_live_speed_out_of_range_never_reaches_the_pacer(session):
    """Issue 35: a refused speed stayed in the slider and Restart built the Pacer from it (50×
    real time, past the live budget; NaN killed the loop thread). The speed is checked where it
    is used: the slider goes back to 1×, and the tab says so."""
    live = session.live
    live.controls.switch.value = True
    assert wait(lambda: live.on and live.frames > 2)
    for bad in (50.0, float("nan")):
        live.controls.speed._impl.value = bad  # what the slider holds (no callback ran for it)
        live.controls.restart.value = True  # a click on Restart
        assert wait(lambda: live.pacer is not None and live.pacer.speed == 1.0 and live.frames > 2)
        assert live.controls.speed.value == 1.0 and live.on
    assert wait(lambda: "Speed (× real time): nan is not in [0.1, 1]" in session.results.alerts.content)
    live.controls.switch.value = False


def test_a_live_loop_that_raises_ends_live_mode_and_frees_its_budget(session, monkeypatch):
    """Issue 35: an exception in the live loop killed its thread silently, while the tab kept its
    share of the live budget (other tabs were told 'Live mode is busy') until it was closed."""
    from app.ui.live.budget import BUDGET

    live = session.live
    live.controls.switch.value = True
    assert wait(lambda: live.on and live.frames > 2) and BUDGET.held(live) > 0

    def broken(steps):
        raise ValueError("cannot convert float NaN to integer")

    monkeypatch.setattr(live.run, "advance", broken)
    assert wait(lambda: not live.on and BUDGET.held(live) == 0.0)
    assert not live.controls.switch.value
    assert wait(lambda: "Live mode stopped" in session.results.alerts.content)
    assert session.wait_idle(DEADLINE) and session.result.scenario == session.runs.wanted  # a batch run again


def test_a_refusal_stays_over_an_older_runs_result(session):
    """Issue 35: a valid change, then NaN 0.12 s later: 3 s later the status read "ok: …" (the
    older run's result overwrote the refusal). It stands until a newer valid value runs."""
    k1 = session.controls.k1[0]
    k1.value = 20.0
    time.sleep(0.12)
    k1.value = float("nan")
    assert session.wait_idle(DEADLINE) and session.result.scenario.k1[0] == 20.0
    time.sleep(0.5)
    assert "not run: " in session.results.status.content and "ok: " in session.results.status.content
    k1.value = 7.0  # a newer valid value ends it
    assert session.wait_idle(DEADLINE) and session.result.scenario.k1[0] == 7.0
    assert wait(lambda: "not run" not in session.results.status.content)


def test_six_runs_pinned_are_drawn_with_a_legend_and_survive_a_share_link(session):
    """Issue 34: a β sweep made by hand kept on the same axes, each pinned run in its own dash with
    a legend line saying what it changes of the first; unpin one, clear all; a share link keeps them."""
    from app.core import decode
    from app.ui.tab.pins import split_code

    c, pins = session.controls, session.pins
    betas = (15.0, 5.0, 8.0, 11.0, 20.0, 25.0)
    for b in betas:
        c.beta[0].value = b
        assert session.wait_idle(DEADLINE) and session.result.scenario.beta[0] == b
        session._pin()
    assert [p.scenario.beta[0] for p in pins.runs] == list(betas)
    c.beta[0].value = 30.0
    assert session.wait_idle(DEADLINE)
    session._pin()  # a seventh: refused, said
    assert len(pins.runs) == 6 and "unpin one first" in session.results.alerts.content
    labels = [s["label"] for s in session.results.plots.handles["e"].series]
    assert "pin 6 e₂" in labels or any(lab.startswith("pin 6") for lab in labels)
    assert sum(lab.startswith("pin ") for lab in labels) == 6 * 2  # six runs × two joints
    legend = session.results.legend.content
    assert "pin 1: the first pinned run: β 15" in legend and "pin 6:" in legend and "β" in legend and "25" in legend
    session._share()  # the link carries the case and its six pinned cases
    case, codes = split_code(c.code.value)
    assert decode(case).beta[0] == 30.0 and [decode(k).beta[0] for k in codes] == list(betas)
    other = Session(session.target, scheduler=session.scheduler, preset_code=c.code.value)
    try:
        deadline = time.monotonic() + DEADLINE
        while len(other.pins.runs) < 6 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sorted(p.scenario.beta[0] for p in other.pins.runs) == sorted(betas)
        assert other.result.scenario.beta[0] == 30.0
    finally:
        other.close()
    pins.pinned.value = pins.pinned.options[2]  # pin 2 (β 5) unpinned
    pins.drop(pins._index())
    assert [p.scenario.beta[0] for p in pins.runs] == [15.0, 8.0, 11.0, 20.0, 25.0]
    pins.drop(None)
    assert pins.runs == [] and not any(s["label"].startswith("pin ") for s in session.results.plots.handles["e"].series)
    assert "pin 1" not in session.results.legend.content


def test_presenter_mode_off_gives_back_the_text_size_it_found(session):
    """The reviewer's find: after 'Back to the lab bench' the projector text stayed on."""
    session.controls.text_size.value = "present"  # (a click)
    assert session.presenting and session.results.size == "projector"
    session.presenter(False)
    assert not session.presenting and session.results.size == "normal"
    session.controls.text_size.value = "projector"
    session.presenter(True)
    session.presenter(False)
    assert session.results.size == "projector"  # chosen before presenting: kept
