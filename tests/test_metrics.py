"""Metric definitions: the dwell rule, diverged runs, the batch accumulator, the effort measures
that see the transient, effort matching."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import opening_scenario, paper_scenario, simulate
from app.core.model.dynamics import Limits
from app.core.sim.batch import simulate_batch
from app.core.sim.metrics import METRIC_KEYS, Accumulator, dwell, joint_metrics, settle_time, transient_start
from app.core.sim.setup import prepare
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
    ff = prepare(sc).feedforward()
    ref = joint_metrics(res.t, res.e, res.sigma, res.tau_cmd, sc.band, res.v, limits, feedforward=ff)
    acc = Accumulator(1, sc.dof, sc.dt, sc.band, limits, ff)
    alive = np.ones(1, dtype=bool)
    for k in range(len(res.t)):
        acc.add(k, res.e[k][None], res.sigma[k][None], res.tau_cmd[k][None], res.v[k][None], alive)
    for a, b in zip(acc.metrics(0), ref):
        assert set(a) == set(b)
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
    assert max(m["at_limit"] for m in ref) > 0
    assert all(m["rms_feedback"] > 0 and m["t_transient"] > 0 for m in ref)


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
    with pytest.raises(ValueError, match="effort: must be one of peak, peak_all, rms, rms_all"):
        effort(simulate(a).metrics, a.duration, "max")


def test_equal_effort_is_matched_on_the_continuous_time_torque():
    """The clean PUMA with the printed β: RK4's RMS torque is 12.85 N·m where the continuous-time
    solution's is 8.28 (an integrator artefact near σ = 0); B was scaled to the artefact. Now the
    target is A's continuous-time effort and B's continuous-time effort reaches it, checked by an
    independent accurate solve of the B that was returned."""
    from app.core import simulate_accurate
    from app.core.studies.compare import matched

    a = dataclasses.replace(paper_scenario("puma560"), uncertainty=0.0, noise_power=0.0)
    rk4 = effort(simulate(a).metrics, a.duration, "rms_all")
    true = effort(simulate_accurate(a).metrics, a.duration, "rms_all")
    assert rk4 > 1.3 * true  # the artefact the old match used
    b = same_conditions(dataclasses.replace(a, controller="smc"), a)
    m = matched(b, a, "rms_all")
    assert m.measure == "continuous-time" and m.target == pytest.approx(true, rel=1e-9) and m.met
    assert effort(simulate_accurate(m.scenario).metrics, a.duration, "rms_all") == pytest.approx(true, rel=0.02)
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


# ---- effort that sees the transient (issue 32) ------------------------------------------------
# The opening 2-link case starts at rest 0.2 rad off its reference: the first sample's torque is a
# step set by e(0) and the gains. Measured here (RK4 and the continuous-time solution agree to
# 0.1 %): joint 1 -70.65 N·m at t = 0, the braking bump of the motion 62.4 N·m at 0.263 s; joint 2
# 66.86 at t = 0, 63.0 at 0.243 s. An independent re-solve (issue 32) gave 62.4 / 63.0 as the
# peaks after 0.05 s.
OPENING_STEP = (70.65, 66.86)  # N·m, |τ(0)| per joint
OPENING_TRANSIENT = (62.4, 63.0)  # N·m, the peak after the step


def test_the_transient_peak_is_not_the_step_at_t_0():
    from app.core import opening_scenario, simulate_accurate

    sc = opening_scenario("planar_rr")
    for res in (simulate(sc), simulate_accurate(sc)):
        start, t_start = transient_start(res.t, res.e)
        # the cut: where ‖e‖ has fallen by 10 % (by hand, on the record: between two samples)
        norm = np.linalg.norm(res.e, axis=1)
        first = np.flatnonzero(norm <= 0.9 * norm[0])[0]
        assert start == first and res.t[first - 1] < t_start <= res.t[first] and 0.0 < t_start < 0.1
        assert np.interp(t_start, res.t, norm) == pytest.approx(0.9 * norm[0], rel=1e-12)
        for j, m in enumerate(res.metrics):
            assert m["max_tau"] == pytest.approx(OPENING_STEP[j], abs=0.01) and m["t_max_tau"] == 0.0
            assert m["max_tau"] == pytest.approx(abs(res.tau_cmd[0, j]))
            assert m["peak_transient"] == pytest.approx(OPENING_TRANSIENT[j], abs=0.1)
            assert m["peak_transient"] < 0.95 * m["max_tau"]  # it differs from |τ(0)|
            # the re-solve's rule (after 0.05 s) finds the same peak; the time marks where it is
            assert m["peak_transient"] == pytest.approx(np.max(np.abs(res.tau_cmd[res.t >= 0.05, j])), rel=1e-12)
            k = int(round(m["t_peak_transient"] / sc.dt))
            assert abs(res.tau_cmd[k, j]) == m["peak_transient"] and 0.2 < m["t_peak_transient"] < 0.3
        assert effort(res.metrics, sc.duration, "peak") < 0.95 * effort(res.metrics, sc.duration, "peak_all")


def test_matching_on_the_transient_peak_reaches_its_target_in_continuous_time():
    """B (a conventional SMC) scaled to A's transient peak: A's and B's measured on the
    continuous-time solution, B's checked by an accurate solve of the B returned."""
    from app.core import matched, opening_scenario, simulate_accurate

    a = opening_scenario("planar_rr")
    b = same_conditions(dataclasses.replace(a, controller="smc"), a)
    m = matched(b, a, "peak")
    target = max(x["peak_transient"] for x in simulate_accurate(a).metrics)
    assert m.measure == "continuous-time" and m.target == pytest.approx(target, rel=1e-12) and m.met
    check = simulate_accurate(m.scenario).metrics
    assert max(x["peak_transient"] for x in check) == pytest.approx(target, rel=0.02)
    assert "equal transient peak |τ|" in m.line() and "not matched" not in m.line()
    # its step at t = 0 is another matter: the SMC's saturated reaching term starts far higher
    assert max(x["max_tau"] for x in check) > 1.5 * target


def test_the_feedback_part_is_zero_on_the_reference_and_the_rms_of_tau_is_mostly_gravity():
    """Started on its reference (q0 = q_d(0), q̇0 = q̇_d(0)) with the exact model and no noise, a law
    commands τ_ff(q_d) = M̂q̈_d + Ĉq̇_d + Ĝ: the feedback part is 0 while the RMS of τ is that of
    the nominal inverse dynamics along q_d (7.46 N·m on the PUMA over 10 s, gravity alone 6.99).
    Computed torque: its law is Lipschitz, so e stays at 0 (the TSM's sig(·)^ρ is not: from the
    round-off of e = 0 it drifts to 3·10⁻⁸ rad, and its feedback RMS is 0.03–0.09 N·m: its loop is
    not Lipschitz at 0, so e = 0 is not its only solution)."""
    base = paper_scenario("puma560")
    arm = prepare(base).arm
    qd, vd, _ = arm.reference(np.array([0.0]))
    sc = dataclasses.replace(base, controller="ctc", plant="nominal", uncertainty=0.0, noise_power=0.0,
                             q0=tuple(qd[0]), v0=tuple(vd[0]), duration=2.0)
    res = simulate(sc)
    ff = prepare(sc).feedforward()
    # τ_ff by hand: RNEA of the nominal model at every reference sample
    t = res.t[::100]
    q, v, acc = arm.reference(t)
    by_hand = np.array([arm.nominal.inverse_dynamics(*row) for row in zip(q, v, acc)])
    assert np.max(np.abs(ff[::100] - by_hand)) < 1e-9
    assert np.max(np.abs(res.tau_cmd - ff)) < 1e-6
    assert all(m["rms_feedback"] < 1e-6 for m in res.metrics)
    assert transient_start(res.t, res.e) == (0, 0.0)  # no initial error: no step to cut
    rms = effort(res.metrics, sc.duration, "rms_all")
    assert rms == pytest.approx(math.sqrt(np.sum(np.trapezoid(ff ** 2, res.t, axis=0)) / sc.duration), rel=1e-9)
    assert effort(res.metrics, sc.duration, "rms") < 1e-6 * rms


def test_the_matcher_takes_the_rising_branch_when_effort_is_not_monotone_in_the_gains():
    """Computed torque on the clean PUMA (printed β): its feedback RMS falls, then rises, as its
    gains grow (c = 0.03, 0.1, 0.3, 1: 3.32, 1.89, 1.53, 5.34 N·m, fixed step, measured), so A's
    target is crossed twice; the match lies where more gain is more effort. A target below B's
    least effort is said, with B's range."""
    from app.core.studies.compare import scaled, search_factor

    a = dataclasses.replace(paper_scenario("puma560"), uncertainty=0.0, noise_power=0.0, duration=10.0)
    b = same_conditions(dataclasses.replace(a, controller="ctc"), a)
    values = [effort(simulate(scaled(b, c)).metrics, a.duration, "rms") for c in (0.03, 0.1, 0.3, 1.0)]
    assert values[0] > values[1] > values[2] < values[3]
    target = 2.0  # N·m: crossed between 0.03 and 0.1 (falling) and between 0.3 and 1 (rising)
    c, reached, why = search_factor(b, target, "rms")
    assert why == "" and reached == pytest.approx(target, rel=0.02) and 0.3 < c < 1.0
    assert effort(simulate(scaled(b, 1.1 * c)).metrics, a.duration, "rms") > reached
    c, reached, why = search_factor(b, 0.5, "rms")
    assert "no gains reach it" in why and "is below that" in why


def test_the_accuracy_check_compares_the_tables_metrics_unless_asked_for_the_effort_ones():
    """agreement's default keys are the table's (METRIC_KEYS): the effort measures are compared
    when asked for, the peaks' times like settling times (within two steps)."""
    from app.core import EFFORT_KEYS, METRIC_KEYS, TIME_KEYS, agreement

    fixed = [dict.fromkeys(METRIC_KEYS + EFFORT_KEYS + TIME_KEYS, 1.0)]
    accurate = [dict(fixed[0], peak_transient=1.05, t_peak_transient=1.0015)]
    assert set(agreement(fixed, accurate, 1e-3)[0]) == set(METRIC_KEYS)
    flags = agreement(fixed, accurate, 1e-3, keys=METRIC_KEYS + EFFORT_KEYS + TIME_KEYS)[0]
    assert not flags["peak_transient"] and flags["t_peak_transient"] and flags["rms_feedback"]


@pytest.mark.parametrize("robot, changes", [("panda", {"k2": 2000.0}), ("planar_rr", {}), ("planar_rr", {"k2": 2.0})])
def test_bounds_never_exceed_the_finished_runs_metrics_at_any_chunk_boundary(robot, changes):
    """What a stop rule reads: at every chunk boundary, each bound (from the records so far, fed a
    chunk at a time) is ≤ the finished run's metric; at the end they are the metrics. Saturating
    (the share at the limit), settling and never settling (k2 = 2: t_e ∞) runs."""
    from app.core.sim.simulate import CHUNK

    sc = dataclasses.replace((paper_scenario if robot == "panda" else opening_scenario)(robot), duration=1.5, **changes)
    res = simulate(sc)
    limits = Limits((87.0,) * 4 + (12.0,) * 3, (2.175,) * 4 + (2.61,) * 3) if robot == "panda" else None
    final = joint_metrics(res.t, res.e, res.sigma, res.tau_cmd, sc.band, res.v, limits)
    acc = Accumulator(1, sc.dof, sc.dt, sc.band, limits)
    seen = []
    for k in range(0, len(res.t), CHUNK):
        rows = slice(k, min(k + CHUNK, len(res.t)))
        acc.add_block(k, *(x[rows][:, None, :] for x in (res.e, res.sigma, res.tau_cmd, res.v)))
        bounds = acc.bounds(0, len(res.t))
        for b, f in zip(bounds, final):
            assert set(b) == set(f)
            for key in b:
                assert b[key] <= f[key] * (1 + 1e-12) + 1e-15, (k, key, b[key], f[key])
        seen.append(bounds)
    for b, f in zip(seen[-1], final):  # all the samples: the bounds are the metrics (those the records feed:
        for key in METRIC_KEYS:         # the effort measures' bounds from records are 0, which holds)
            assert b[key] == pytest.approx(f[key], rel=1e-9, abs=1e-12), key
    iae = [sum(m["iae"] for m in b) for b in seen]
    assert iae == sorted(iae) and iae[0] < iae[-1]
    if robot == "panda":
        assert max(m["at_limit"] for m in final) > 0 and seen[0][0]["at_limit"] > 0  # the limit shows at once
    if changes.get("k2") == 2.0:
        assert max(m["t_e"] for m in final) == math.inf
        assert any(m["t_e"] == math.inf for m in seen[-2])  # known before the end: too late to dwell
    else:
        assert max(m["t_e"] for m in final) < 1.0
