"""Predictions of app.core.studies.theory against runs (each formula against the phase it describes)."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import Scenario, paper_scenario, simulate
from app.core.scenario.cases import opening_scenario, switch_controller
from app.core.sim.metrics import sliding_time
from app.core.studies.theory import predict, steady_offset


def nominal(robot="planar_rr", **kw):
    """The nominal plant without noise: the error dynamics the predictions are exact for."""
    base = dict(plant="nominal", noise_power=0.0, duration=10.0)
    base.update(kw)
    return dataclasses.replace(paper_scenario(robot), **base)


CASES = [
    ("planar_rr", dict(surface="printed")),
    ("planar_rr", dict(surface="inverse")),
    ("puma560", dict(surface="printed")),
    ("puma560", dict(surface="inverse")),
    ("planar_rr", dict(surface="inverse", beta=15.0, k1=10.0, k2=50.0)),
    ("planar_rr", dict(surface="inverse", controller="smc", lam=3.0)),
]


@pytest.mark.parametrize("robot, change", CASES)
def test_predicted_reaching_time_equals_the_runs(robot, change):
    """Reaching phase: the predicted t_σ (from the per-joint error dynamics ë = v(e, ė), no arm
    model) equals the measured one on the nominal plant to within two steps, for both β readings
    (printed ~5 ms, inverse ~1-2 s: the factor bγ|ė|^(γ−1) that eq. (12) alone ignores)."""
    sc = nominal(robot, **change)
    res = simulate(sc)
    for pred, m in zip(predict(sc), res.metrics):
        assert pred["t_sigma"] == pytest.approx(m["t_sigma"], abs=2 * sc.dt + 0.002 * m["t_sigma"])


@pytest.mark.parametrize("robot, change", CASES)
def test_predicted_settling_time_equals_the_runs(robot, change):
    """Reaching + sliding: the predicted t_e equals the measured one where the run settles, and
    lies beyond the run (t_e = ∞ within it) where it does not (printed β: the slow sliding)."""
    sc = nominal(robot, **change)
    res = simulate(sc)
    for pred, m in zip(predict(sc), res.metrics):
        if math.isfinite(m["t_e"]):
            assert pred["t_e"] == pytest.approx(m["t_e"], abs=2 * sc.dt + 0.005 * m["t_e"])
        else:
            assert pred["t_e"] > sc.duration - 0.5


def test_sliding_phase_alone_takes_the_closed_form_time():
    """Printed β: reaching takes ~12 ms, then e slides for tens of seconds; the closed form
    T_slide(e_h) = γ/(γ−1)·b^(1/γ)·|e_h|^((γ−1)/γ) times a 60 s run's arrival in the band
    (to 0.5 %: the hand-off from reaching to sliding is at |σ| = 10⁻⁴·band, not 0)."""
    sc = nominal(duration=60.0, dt=2e-3)
    res = simulate(sc)
    for j, pred in enumerate(predict(sc)):
        assert 30.0 < pred["t_slide"] < 45.0
        assert pred["t_e"] == pytest.approx(res.metrics[j]["t_e"], rel=0.005)
        k = int(round(pred["t_sigma"] / sc.dt))
        expected = res.t[k] + sliding_time(res.e[k, j], sc.b[j], sc.gamma) - sliding_time(sc.band, sc.b[j], sc.gamma)
        assert res.metrics[j]["t_e"] == pytest.approx(expected, rel=0.01)


def test_ultimate_bound_equals_the_steady_offset_of_the_uncertain_arm():
    """Under eq. (17) at u = 1 and no noise, joint 2 of the 2-link arm does not converge to 0 but
    to the offset where k1·e + k2·sig(e)^ρ balances the gravity mismatch: 0.0345 rad predicted,
    the same in a 30 s run (to 0.5 %); with noise its |e| stays within the predicted bound."""
    sc = dataclasses.replace(paper_scenario("planar_rr"), surface="inverse", noise_power=0.0, duration=30.0)
    pred = predict(sc)
    res = simulate(sc)
    assert pred[1]["offset"] == pytest.approx(0.0345, abs=5e-4)
    for j in range(2):
        assert res.e[-1, j] == pytest.approx(pred[j]["offset"], rel=5e-3)
    noisy = dataclasses.replace(sc, noise_power=0.1)
    res, pred = simulate(noisy), predict(noisy)
    tail = res.t > 20.0
    for j in range(2):
        assert np.max(np.abs(res.e[tail, j])) <= pred[j]["bound"]
        assert pred[j]["bound"] > abs(pred[j]["offset"])


def test_a_mismatch_free_plant_has_no_offset_and_sign_switching_rejects_a_small_one():
    """The PUMA's eq. (19) only adds inertia: at rest no mismatch, offset 0. Sign switching with
    k2 above the disturbance holds e* = 0 exactly; the boundary layer with k1 = 0 holds an offset;
    a disturbance beyond k2 cannot be held at all (∞)."""
    assert all(abs(p["offset"]) < 1e-9 for p in predict(paper_scenario("puma560")))
    sign = switch_controller(paper_scenario("planar_rr"), "tsm_discontinuous")
    assert np.all(np.abs(steady_offset(sign, np.array([0.5, -0.5]))) < 1e-12)
    layer = dataclasses.replace(sign, switching="sat")
    assert np.all(np.abs(steady_offset(layer, np.array([0.5, -0.5]))) > 0.0)
    assert np.all(np.isinf(steady_offset(sign, np.array([50.0, -50.0]))))
    smc = Scenario(controller="ctc", kp=100.0)
    np.testing.assert_allclose(steady_offset(smc, np.array([1.0, -2.0])), [-0.01, 0.02], rtol=1e-9)


def test_the_sliding_phase_lasts_even_when_e_settles_while_reaching():
    """β = 15 read as 1/15 with k1 = k2 = 5: |e| is already inside the band when σ reaches 0, but
    the manifold phase still lasts until e = 0 (it was reported as t_slide = 0). Measured on the
    nominal plant at dt = 0.1 ms: from |σ1| ≤ 1e-6 (the prediction's handoff) to |e1| ≤ 1e-7,
    plus the closed-form rest from 1e-7 to 0."""
    sc = dataclasses.replace(opening_scenario("planar_rr"), uncertainty=0.0, noise_power=0.0, plant="nominal",
                             beta=(15.0, 15.0), k1=(5.0, 5.0), k2=(5.0, 5.0), dt=1e-4, duration=4.0)
    pred = predict(sc)[0]
    assert pred["t_e"] < pred["t_sigma"] + 0.1  # e settles as σ arrives: the case the old code got wrong
    res = simulate(sc)
    handoff = np.flatnonzero(np.abs(res.sigma[:, 0]) <= 1e-6)[0]
    zero = np.flatnonzero(np.abs(res.e[:, 0]) <= 1e-7)[0]
    measured = res.t[zero] - res.t[handoff] + sliding_time(1e-7, 1.0 / 15.0, sc.gamma)
    assert pred["t_slide"] == pytest.approx(measured, rel=0.05)


def test_no_bound_is_predicted_for_sampled_control():
    """The hold adds an error the continuous-time bound does not cover (the discontinuous TSM at
    200 Hz: 1e-23 predicted, |e| ~ 1e-3 measured): NaN, and the table says why."""
    from app.ui.views.table import full_table

    sc = switch_controller(dataclasses.replace(opening_scenario("planar_rr"), control=200.0), "tsm_discontinuous")
    pred = predict(sc)
    assert all(math.isnan(p["bound"]) and math.isfinite(p["offset"]) for p in pred)
    res = simulate(dataclasses.replace(sc, duration=1.0))
    assert "no bound for sampled control" in full_table(res, predictions=pred)
    assert all(math.isfinite(p["bound"]) for p in predict(opening_scenario("planar_rr")))
