"""Metric definitions: the dwell rule, diverged runs, the batch accumulator, effort matching."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import paper_scenario, simulate
from app.core.model.dynamics import Limits
from app.core.sim.batch import simulate_batch
from app.core.sim.metrics import Accumulator, dwell, joint_metrics, settle_time
from app.core.studies.compare import better, effort, match_effort, same_conditions


def test_a_signal_that_only_touches_the_band_at_the_end_never_settled():
    t = np.arange(1001) * 0.01  # 10 s
    x = np.where(t < 9.99, 1.0, 0.0)  # in the band for the last sample only
    assert settle_time(t, x, 0.01) == math.inf
    x = np.where(t < 9.4, 1.0, 0.0)  # 0.6 s inside: more than the 0.5 s dwell
    assert settle_time(t, x, 0.01) == pytest.approx(9.4)
    assert dwell(10.0) == 0.5 and dwell(2.0) == pytest.approx(0.2)


def test_the_issue_case_k1_k2_100_at_20_hz_reports_never():
    """k1 = k2 = 100 sampled at 20 Hz (inverse β): |e| wanders and enters the band only in the
    last samples; without the dwell that read t_e = 9.991 s."""
    sc = dataclasses.replace(paper_scenario("planar_rr"), k1=100.0, k2=100.0, control=20.0, surface="inverse")
    res = simulate(sc)
    assert settle_time(res.t, res.e[:, 0], sc.band, min_dwell=0.0) == pytest.approx(9.991)
    assert res.metrics[0]["t_e"] == math.inf
    fine = simulate(dataclasses.replace(sc, control=50.0))  # at 50 Hz it settles early and stays
    assert fine.metrics[0]["t_e"] < 0.5


def test_a_diverged_run_never_settled_and_is_never_the_better():
    sc = dataclasses.replace(paper_scenario("planar_rr"), controller="ctc", kp=1e6, kd=1e3, duration=5.0, dt=1e-2)
    res = simulate(sc)
    assert res.status == "diverged" and res.diverged_at == res.t_end < 5.0
    assert all(m["t_e"] == math.inf and m["t_sigma"] == math.inf for m in res.metrics)
    assert better(0.5, 10.0, a_ok=False) == "B" and better(10.0, 0.5, b_ok=False) == "A"
    assert better(0.5, 0.4, a_ok=False, b_ok=False) == ""


def test_accumulated_metrics_equal_those_of_the_recorded_run():
    """The batch engine's step-by-step metrics (no time series kept) equal joint_metrics on the
    records of the same run: every key, the dwell rule and the limits included."""
    sc = dataclasses.replace(paper_scenario("panda"), duration=1.0, k2=2000.0)  # saturates
    res = simulate(sc)
    limits = Limits((87.0,) * 4 + (12.0,) * 3, (2.175,) * 4 + (2.61,) * 3)
    ref = joint_metrics(res.t, res.e, res.sigma, res.tau_cmd, sc.band, res.v, limits)
    acc = Accumulator(1, sc.dof, sc.dt, sc.band, limits)
    alive = np.ones(1, dtype=bool)
    for k in range(len(res.t)):
        acc.add(k, res.e[k][None], res.sigma[k][None], res.tau_cmd[k][None], res.v[k][None], alive)
    for a, b in zip(acc.metrics(0), ref):
        assert set(a) == set(b)
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
    assert max(m["at_limit"] for m in ref) > 0


def test_batch_with_actuators_equals_single_runs():
    """Saturation (Panda) and the PUMA's friction in the batch engine, against simulate()."""
    for sc in (dataclasses.replace(paper_scenario("panda"), duration=0.5, k2=2000.0),
               dataclasses.replace(paper_scenario("puma560"), duration=1.0, friction=True, surface="inverse")):
        batch = simulate_batch([sc])
        single = simulate(sc)
        for mb, ms in zip(batch.metrics[0], single.metrics):
            assert mb["iae"] == pytest.approx(ms["iae"], rel=1e-6)
            assert mb["max_tau"] == pytest.approx(ms["max_tau"], rel=1e-6)
            assert mb["at_limit"] == pytest.approx(ms["at_limit"], abs=2e-3)


def test_match_effort_scales_b_to_the_torque_of_a():
    a = dataclasses.replace(paper_scenario("planar_rr"), surface="inverse", beta=15.0, k1=10.0, k2=50.0, duration=3.0,
                            noise_power=0.0)
    target = effort(simulate(a).metrics, a.duration, "peak")
    b = same_conditions(dataclasses.replace(a, controller="ctc", kp=100.0, kd=20.0), a)
    matched, reached = match_effort(b, target, "peak")
    assert reached == pytest.approx(target, rel=0.02)
    assert effort(simulate(matched).metrics, a.duration, "peak") == pytest.approx(reached, rel=1e-6)
    c = matched.kd[0] / b.kd[0]
    assert matched.kp[0] == pytest.approx(b.kp[0] * c * c)  # same damping ratio
    with pytest.raises(ValueError, match="effort: must be one of peak, rms"):
        effort(simulate(a).metrics, a.duration, "max")


def test_equal_effort_is_matched_on_the_continuous_time_torque():
    """The clean PUMA with the printed β: RK4's RMS torque is 12.85 N·m where the continuous-time
    solution's is 8.28 (an integrator artefact near σ = 0); B was scaled to the artefact. Now the
    target is A's continuous-time effort and B's continuous-time effort reaches it, checked by an
    independent accurate solve of the B that was returned."""
    from app.core import simulate_accurate
    from app.core.studies.compare import matched

    a = dataclasses.replace(paper_scenario("puma560"), uncertainty=0.0, noise_power=0.0)
    rk4 = effort(simulate(a).metrics, a.duration, "rms")
    true = effort(simulate_accurate(a).metrics, a.duration, "rms")
    assert rk4 > 1.3 * true  # the artefact the old match used
    b = same_conditions(dataclasses.replace(a, controller="smc"), a)
    m = matched(b, a, "rms")
    assert m.measure == "continuous-time" and m.target == pytest.approx(true, rel=1e-9) and m.met
    assert effort(simulate_accurate(m.scenario).metrics, a.duration, "rms") == pytest.approx(true, rel=0.02)
    assert "A 8.28" in m.line() and "not matched" not in m.line()


def test_a_missed_effort_match_is_said():
    """Computed torque with kp = kd = 1e-6 only feeds forward: scaling its gains cannot change its
    effort, so A's cannot be reached; the match says so instead of passing off the closest."""
    from app.core.studies.compare import matched

    a = dataclasses.replace(paper_scenario("planar_rr"), surface="inverse", duration=2.0, noise_power=0.0)
    b = same_conditions(dataclasses.replace(a, controller="ctc", kp=1e-6, kd=1e-6), a)
    m = matched(b, a, "peak")
    assert not m.met and "not matched" in m.line() and abs(m.reached - m.target) > 0.02 * m.target


def test_a_nan_sample_is_outside_the_band():
    """A record whose last samples are NaN (a diverged run) has not settled: NaN > band is False,
    so the old test counted NaN as inside."""
    t = np.linspace(0.0, 2.0, 201)
    x = np.where(t < 1.0, 1.0, 0.0)
    assert settle_time(t, x, 0.01) == pytest.approx(1.0)
    x[-20:] = np.nan
    assert math.isinf(settle_time(t, x, 0.01))
