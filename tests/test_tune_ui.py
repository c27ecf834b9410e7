"""The Tune tab without a browser: a Session on the server's own GUI runs a small tuning through
its scheduler (each generation a call of a worker's child process), shows it, loads its gains and
compares them with what was there."""
import math

import numpy as np
import pytest
from deadlines import DEADLINE, wait

from app.core import Constraints, Objective, robust_cases, tune
from app.ui.jobs.tuning import bounds_around, parse_u


def test_a_tuning_from_the_tab_runs_shows_its_checks_and_loads_and_compares(session):
    view = session.longjobs.tuner
    session.controls.duration.value = 1.5
    assert session.wait_idle(DEADLINE)
    base = session.runs.wanted
    view.budget.value = 30
    view.peak.value = "a value (N·m)"
    view.peak_value.value = 150.0
    seen = []
    real = view.progressed
    view.progressed = lambda f, snap=None: (seen.append(f), real(f, snap))
    view.run.value = True  # a click
    assert wait(lambda: view.result is not None)
    r = view.result
    # the same tuning in this process: the tab ran the core's function with the tab's settings
    here = tune(base, Objective("iae"), Constraints(peak=150.0), robust_cases(base, (0.0, 1.0), 2), ("beta", "k1", "k2"),
                budget=30, seed=0)
    assert r.chosen.gains == here.chosen.gains and np.array_equal(r.history["fitness"], here.history["fitness"])
    assert r.feasible and r.evaluations == 30 and len(r.cases) == 4
    assert seen and seen == sorted(seen)
    assert "Tuned" in view.summary.content and "beats the panel's" in view.summary.content
    table = view.checks.content
    assert table.count("<tr") == 1 + 4 and table.count('class="bad"') == 1  # a row per case, the worst in red
    assert view.box.visible  # the two plots, built once and fed (issue 31: rebuilt at every redraw, they never drew)
    conv, cloud = view.convergence.data, view.cloud.data
    best = conv[1][np.isfinite(conv[1])]
    assert np.all(np.diff(best) <= 0) and best[-1] == pytest.approx(r.chosen.objective)
    exact = ~r.history["bound"] & ~r.history["screen"]  # racing's lower bounds and one-case screens are not drawn
    assert len(cloud[0]) == (np.isfinite(r.history["iae"]) & exact).sum() and r.history["bound"].any()
    view.load_best.value = True  # "Load the tuned gains"
    assert session.wait_idle(DEADLINE) and session.result.scenario == r.best
    view.compare_best.value = True  # A tuned, B what was there
    assert wait(lambda: session.runs.b_side is not None and session.runs.result_b is not None
                and session.runs.result_b.scenario.k1 == base.k1)
    assert session.result.scenario == r.best and session.controls.effort.value == "as set"


def test_a_tuning_whose_process_dies_runs_that_generation_again_and_ends_as_without(session, monkeypatch):
    """A child killed mid-generation lost the whole tuning (the gain map's call ran once more, the
    tuning's generations did not). Now that generation runs again on a fresh child, the tab says
    so and the tuning ends with the numbers of the same tuning run in this process."""
    import os
    import signal

    from app.core.run.isolated import IsolatedSimulator
    from app.core.studies.tune import run_generation

    killed = []
    call = IsolatedSimulator.call

    def dying(self, fn, *args, progress=None, **kw):
        if fn is run_generation and not killed and progress is not None:
            def first(f, snap=None, me=self):  # the child is mid-generation: it told its progress
                if not killed:
                    killed.append(me.pid)
                    os.kill(me.pid, signal.SIGKILL)
                return progress(f, snap)
            return call(self, fn, *args, progress=first, **kw)
        return call(self, fn, *args, progress=progress, **kw)

    monkeypatch.setattr(IsolatedSimulator, "call", dying)
    view = session.longjobs.tuner
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    base = session.runs.wanted
    view.budget.value = 20
    view.run.value = True
    assert wait(lambda: view.result is not None or not view.cancel.visible)
    assert killed and view.result is not None, view.status.content
    assert "a generation ran again: the simulation process ended mid-run (exit code -9)" in view.status.content
    here = tune(base, **view.settings(base))  # the tab's tuning, in this process, no death
    assert view.result.chosen.gains == here.chosen.gains
    assert np.array_equal(view.result.history["fitness"], here.history["fitness"])


def test_the_tab_refuses_bad_settings_before_anything_is_queued(session):
    view = session.longjobs.tuner
    for field in view.free.values():
        field.value = False
    view.run.value = True
    assert "not run: free: choose at least one gain" in view.status.content and view.run.visible
    view.free["k1"].value = True
    view.u.value = "0, one"
    view.run.value = True
    assert "not run: cases u" in view.status.content
    assert not session.scheduler.busy(session, "sweep")


def test_the_free_gains_follow_the_controller(session):
    view = session.longjobs.tuner
    assert view.free["gamma"].visible and not view.free["kp"].visible
    session.controls.controller.value = "computed torque PD"
    assert wait(lambda: view.free["kp"].visible and not view.free["beta"].visible and not view.free["beta"].value)


def test_a_tuning_can_be_cancelled(session):
    view = session.longjobs.tuner
    view.budget.value = 2000
    view.run.value = True
    assert wait(lambda: session.scheduler.busy(session, "sweep") and view.partial is not None)
    view.cancel.value = True
    assert "cancelled" in view.status.content and view.run.visible
    assert wait(lambda: not session.scheduler.busy(session, "sweep"))


def test_parse_u_and_bounds_around_the_panel():
    assert parse_u("0, 1; 2") == (0.0, 1.0, 2.0)
    for bad in ("", "a", "-1", "0,1,2,3,4,5,6", "inf"):
        with pytest.raises(ValueError, match="cases u"):
            parse_u(bad)
    from app.core import opening_scenario

    sc = opening_scenario("planar_rr")
    b = bounds_around(sc, ["k1", "beta[1]", "gamma"], 10.0)
    assert b["k1"] == (0.5, 50.0) and b["beta[1]"] == (1.5, 150.0)
    assert 1.05 <= b["gamma"][0] < sc.gamma < b["gamma"][1] <= 1.95 and not math.isnan(b["gamma"][0])
    assert bounds_around(sc, ["k1"], None) is None


def test_a_tuning_that_finds_nothing_better_says_so_without_load_or_compare(session):
    """Issue 33: a small budget returned the panel's own gains under "Tuned: …" with Load and
    Compare buttons. The tab says outright that nothing better was found, and offers neither."""
    import dataclasses

    base = dataclasses.replace(session.runs.wanted, duration=1.0)
    r = tune(base, Objective("iae"), Constraints(peak=None), robust_cases(base, (1.0,), 1), ("k2",), {"k2": (1.0, 30.0)},
             budget=10, seed=0)  # k2 = 30 at the top of its range: nothing in range beats it
    view = session.longjobs.tuner
    view.started()
    view.show(r)
    assert not r.improved
    assert view.summary.content.startswith("**no better gains than the panel's found in 10 evaluations")
    assert "raise the budget" in view.summary.content and "Tuned" not in view.summary.content
    assert not view.load_best.visible and not view.compare_best.visible


def test_six_tabs_tuning_and_a_seventh_tabs_gain_map_take_turns():
    """Issue 35's acceptance, through the tabs: six people each start a tuning; the sixth is told
    where it stands; the tunings take turns (all six run before any ends); a seventh person's gain
    map is done while they all still run (one long job at a time, each to its end, made it wait for
    all six); a tuning that paused between turns ends with the numbers of the same tuning run alone
    in this process, bit for bit."""
    from app.ui.server.app import App
    from app.ui.tab.session import Session

    app = App(port=0)
    app.scheduler.slice = 0.5  # s (3 s in the app): short turns keep the test short
    tabs = []
    try:
        tabs = [Session(app.server, scheduler=app.scheduler, owner=f"10.0.0.{i}") for i in range(7)]
        for s in tabs:
            s.controls.duration.value = 1.0
            assert s.wait_idle(DEADLINE)
        tuners = [s.longjobs.tuner for s in tabs[:6]]
        tuners[0].budget.value = 40  # the first one ends while the others run (it pauses between its turns)
        for view in tuners[1:]:
            view.budget.value = 2000
        for view in tuners:
            view.run.value = True
        assert tuners[5].status.content.startswith("queued: 5 long jobs ahead")  # the sixth is told where it stands
        assert wait(lambda: all(v.partial is not None for v in tuners[1:])), [v.status.content for v in tuners]
        assert all(v.result is None for v in tuners[1:])  # all six have run, none of the long ones has ended
        assert wait(lambda: any("paused at" in v.status.content for v in tuners[1:]))  # and a paused one says so
        gm = tabs[6].longjobs.gainmap
        gm.size.value = 4
        gm.run.value = True  # the seventh person's gain map
        assert wait(lambda: gm.map is not None), gm.status.content
        assert all(v.result is None and v.partial is not None for v in tuners[1:])  # it did not wait for them
        assert wait(lambda: tuners[0].result is not None)
        first = tuners[0]
        here = tune(tabs[0].runs.wanted, **first.settings(tabs[0].runs.wanted))  # the same tuning, alone, here
        assert first.result.chosen.gains == here.chosen.gains
        assert np.array_equal(first.result.history["fitness"], here.history["fitness"])
        assert app.scheduler.by_kind["sweep", "failed"] == 0
    finally:
        for s in tabs:
            s.close()
        app.stop()
