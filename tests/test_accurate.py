"""The accurate integrator (app.core.sim.accurate) against independent solutions, and the accuracy check."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import paper_scenario, simulate
from app.core.scenario.cases import switch_controller
from app.core.sim.accuracy import agreement, agrees
from app.core.sim.accurate import resolved, simulate_accurate


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
def test_smooth_problem_agrees_with_fixed_step_rk4(robot):
    """Computed torque is smooth: RK4 at dt = 1 ms (global error ~1e-10 here) and the accurate
    integrator (Radau, rtol 1e-10) are independent methods and must agree to 1e-8."""
    sc = dataclasses.replace(paper_scenario(robot), controller="ctc", duration=2.0)
    fixed, acc = simulate(sc), simulate_accurate(sc, rtol=1e-10)
    assert acc.status == "ok" and acc.method == "accurate" and len(acc.t) == len(fixed.t)
    np.testing.assert_allclose(acc.q, fixed.q, atol=1e-8)
    np.testing.assert_allclose(acc.tau_cmd, fixed.tau_cmd, atol=1e-6)
    assert all(agreement(fixed.metrics, acc.metrics, sc.dt)[j][k] for j in range(sc.dof) for k in ("iae", "tv", "l2"))


def test_sampled_control_agrees_with_fixed_step_rk4():
    """With a zero-order-hold controller the plant's ODE is smooth between samples: DOP853 from
    sample to sample and RK4 agree to round-off, whatever the law (here the TSM, 200 Hz)."""
    sc = dataclasses.replace(paper_scenario("puma560"), control=200.0, duration=2.0)
    fixed, acc = simulate(sc), simulate_accurate(sc, rtol=1e-10)
    np.testing.assert_allclose(acc.q, fixed.q, atol=1e-9)
    np.testing.assert_allclose(acc.tau_cmd, fixed.tau_cmd, atol=1e-6)


def test_sign_switching_tv_converges_like_the_regularisation():
    """The discontinuous TSM (sign, regularised at ε): ε/10 lowers its TV by about 0.5 % (what the
    module docstring says; the audit measured +2 % where it claimed < 0.5 %), the tolerance /10 by
    < 0.05 %."""
    sc = switch_controller(dataclasses.replace(paper_scenario("planar_rr"), surface="inverse"), "tsm_discontinuous")
    base, finer = simulate_accurate(sc), simulate_accurate(sc, eps=1e-7)
    tight = simulate_accurate(sc, rtol=resolved()[1] / 10)
    for b, f, t in zip(base.metrics, finer.metrics, tight.metrics):
        assert 0.002 < (b["tv"] - f["tv"]) / f["tv"] < 0.007
        assert abs(t["tv"] - b["tv"]) < 5e-4 * t["tv"]


@pytest.mark.slow
def test_puma_printed_paper_case_tv_is_converged_in_tolerance_and_regularisation():
    """The paper's PUMA case (printed β, u = 1, P = 0.1): TV from the accurate integrator moves
    by < 1 % when its tolerance is tightened 10×, and by < 1 % when ε is divided by 10; the
    fixed-step RK4's TV is several times larger (its torque oscillates from step to step)."""
    sc = paper_scenario("puma560")
    base = simulate_accurate(sc)
    tight = simulate_accurate(sc, rtol=resolved()[1] / 10)
    finer = simulate_accurate(sc, eps=1e-7)
    rk4 = simulate(sc)
    for b, t, f, r in zip(base.metrics, tight.metrics, finer.metrics, rk4.metrics):
        assert abs(t["tv"] - b["tv"]) < 0.01 * t["tv"]
        assert abs(f["tv"] - b["tv"]) < 0.01 * f["tv"]
        assert abs(t["l2"] - b["l2"]) < 0.01 * t["l2"]
    assert rk4.metrics[0]["tv"] > 5 * base.metrics[0]["tv"]


def test_the_check_flags_exactly_the_metrics_that_differ_by_more_than_2_percent():
    keys = ("iae", "tv", "l2", "t_sigma", "t_e", "max_tau", "at_limit", "v_ratio")
    acc = [{"iae": 1.0, "tv": 100.0, "l2": 10.0, "t_sigma": 0.5, "t_e": math.inf, "max_tau": 50.0, "at_limit": 0.10, "v_ratio": 0.5}]
    fixed = [{"iae": 1.019, "tv": 102.1, "l2": 9.79, "t_sigma": 0.5019, "t_e": 9.9, "max_tau": 50.0, "at_limit": 0.125, "v_ratio": 0.5}]
    flags = agreement(fixed, acc, dt=1e-3)[0]
    assert set(flags) == set(keys)
    assert [k for k in keys if not flags[k]] == ["tv", "l2", "t_e", "at_limit"]
    assert agrees("t_e", 1.0, 1.002, 1e-3)  # two steps
    assert not agrees("t_e", 1.0, 1.1, 1e-3)
    assert agrees("t_e", math.inf, math.inf, 1e-3)


def test_on_the_paper_case_the_check_flags_the_torque_metrics_not_the_errors():
    sc = dataclasses.replace(paper_scenario("puma560"), duration=3.0)
    flags = agreement(simulate(sc).metrics, simulate_accurate(sc).metrics, sc.dt)
    assert not flags[0]["tv"] and not flags[1]["tv"]
    assert all(row["iae"] and row["max_tau"] for row in flags)


def test_sign_switching_chatter_in_continuous_mode_is_a_step_size_artefact():
    """Discontinuous TSM (eq. 10-11, sign, k1 = 0), continuous control: RK4's TV is huge and
    grows as dt shrinks, while the continuous-time solution (a sliding mode) has a TV of the
    order of the continuous TSM's. A sampled (ZOH) controller really chatters: its TV is
    converged in dt and set by the sample rate."""
    sc = dataclasses.replace(switch_controller(dataclasses.replace(paper_scenario("planar_rr"), surface="inverse"),
                                               "tsm_discontinuous"), duration=3.0)
    coarse, fine = simulate(sc), simulate(dataclasses.replace(sc, dt=sc.dt / 2))
    acc = simulate_accurate(sc)
    tsm = simulate_accurate(dataclasses.replace(sc, controller="tsm", k1=5.0))
    assert fine.metrics[0]["tv"] > 1.5 * coarse.metrics[0]["tv"] > 100 * acc.metrics[0]["tv"]
    assert acc.metrics[0]["tv"] < 3 * tsm.metrics[0]["tv"]
    held = dataclasses.replace(sc, control=200.0)
    a, b = simulate(held), simulate(dataclasses.replace(held, dt=held.dt / 2))
    assert abs(a.metrics[0]["tv"] - b.metrics[0]["tv"]) < 0.01 * b.metrics[0]["tv"]
    assert a.metrics[0]["tv"] > 100 * acc.metrics[0]["tv"]


def test_bad_tolerances_are_refused():
    with pytest.raises(ValueError, match=r"rtol, eps: must be in \(0, 0.01\)"):
        simulate_accurate(paper_scenario("planar_rr"), rtol=0.5)


def test_cancel_and_progress():
    seen = []
    res = simulate_accurate(paper_scenario("planar_rr"), progress=lambda f, _s: seen.append(f), cancel=lambda: len(seen) >= 2)
    assert res.status == "cancelled" and len(res.t) < 10001 and seen[0] < seen[1] < 1
