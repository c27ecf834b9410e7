"""Closed-loop behaviour of the simulator and controllers."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import ExpTrajectory, Scenario, load_arm, paper_scenario, simulate
from app.core.sim.metrics import sliding_time


def exact(robot="planar_rr", **kw):
    """Plant = nominal model, no noise, continuous control: the ideal case of eq. (14)."""
    base = dict(robot=robot, plant="nominal", noise_power=0.0, surface="inverse", duration=2.0, dt=2e-4)
    base.update(kw)
    return Scenario(**base)


def reaching_rhs(res, j, law):
    sc = res.scenario
    b, g = sc.b[j], sc.gamma
    s, ed = res.sigma[:, j], res.ed[:, j]
    if law == "tsm":
        w = sc.k1[j] * s + sc.k2[j] * np.sign(s) * np.abs(s) ** sc.rho
    elif sc.switching == "sat":  # discontinuous TSM with the boundary layer sat(σ/Δ)
        w = sc.k1[j] * s + sc.k2[j] * np.clip(s / sc.boundary, -1, 1)
    else:  # eq. (10): sign
        w = sc.k1[j] * s + sc.k2[j] * np.sign(s)
    return -b * g * np.abs(ed) ** (g - 1) * w


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
@pytest.mark.parametrize("controller, switching", [("tsm", None), ("tsm_discontinuous", "sat"), ("tsm_discontinuous", "sign")])
@pytest.mark.parametrize("surface", ["printed", "inverse"])
def test_sigma_follows_the_reaching_law(robot, controller, switching, surface):
    """Along the run, σ̇ = ė + bγ|ė|^(γ−1)·ë (eq. 6, ë from the plant's forward dynamics under the
    recorded torque) equals −bγ|ė|^(γ−1)(k1σ + k2·sig(σ)^ρ) (eq. 14; sign(σ) for eq. 10, or its
    boundary layer sat(σ/Δ))."""
    res = simulate(exact(robot, controller=controller, switching=switching, surface=surface, duration=1.0))
    assert res.status == "ok"
    sc, arm = res.scenario, load_arm(robot)
    _, _, add = ExpTrajectory.from_spec(arm.spec)(res.t)
    for k in range(0, len(res.t), 25):
        qdd = arm.nominal.forward_dynamics(res.q[k], res.v[k], res.tau[k])
        for j in range(sc.dof):
            b, g, ed = sc.b[j], sc.gamma, res.ed[k, j]
            sigma_dot = ed + b * g * abs(ed) ** (g - 1) * (qdd[j] - add[k, j])
            rhs = reaching_rhs(res, j, controller)[k]
            assert sigma_dot == pytest.approx(rhs, rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
def test_recorded_sigma_derivative_follows_the_reaching_law(robot):
    """σ̇ of the record itself (central differences), inverse convention, where |σ| > 0.01:
    closer to σ = 0 the fixed-step loop is stiff and sits near σ ≈ 0 (docs/paper-notes.md, Numerics)."""
    res = simulate(exact(robot, duration=1.0))
    ds = np.gradient(res.sigma, res.scenario.dt, axis=0)
    rhs = np.stack([reaching_rhs(res, j, "tsm") for j in range(res.scenario.dof)], axis=1)
    far = np.abs(res.sigma) > 0.01
    far[:50] = far[-5:] = False  # ė = 0 at t = 0 is a kink of |ė|^(γ−1)
    assert far.sum() >= 1000
    np.testing.assert_allclose(ds[far], rhs[far], rtol=1e-3, atol=1e-4)


def test_sliding_phase_reaches_zero_in_the_predicted_finite_time():
    """On σ = 0, e obeys ė = −sig(e/b)^(1/γ) and hits 0 at t1 + γ/(γ−1)·b^(1/γ)|e(t1)|^((γ−1)/γ)."""
    # printed convention with β = 1: reaching takes ~0.05 s, sliding ~4 s, so the phases separate
    res = simulate(exact(duration=6.0, surface="printed", beta=1.0, k1=20.0, k2=20.0, dt=5e-4))
    sc = res.scenario
    for j in range(2):
        on = np.flatnonzero(np.abs(res.sigma[:, j]) < 1e-4)
        k1 = on[0]
        e1 = res.e[k1, j]
        assert abs(e1) > 1e-2, "the test needs a real sliding phase"
        below = np.flatnonzero(np.abs(res.e[:, j]) < 1e-3)
        t_meas = res.t[below[below > k1][0]] - res.t[k1]
        b, g = sc.b[j], sc.gamma
        t_pred = sliding_time(e1, b, g) - sliding_time(1e-3, b, g)
        assert t_meas == pytest.approx(t_pred, rel=0.03), (j, t_meas, t_pred)
        # finite time, not exponential: e is ~0 shortly after the predicted instant
        t_zero = res.t[k1] + sliding_time(e1, b, g)
        after = res.t > t_zero + 0.05
        assert np.max(np.abs(res.e[after, j])) < 1e-5


def test_noise_variance_and_seed():
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=10.0, noise_power=0.2, noise_sample_time=0.01)
    a, b = simulate(sc), simulate(sc)
    w = a.tau - a.tau_cmd
    assert np.var(w) == pytest.approx(0.2 / 0.01, rel=0.1)
    # held for Ts = 0.01 s = 10 steps: constant inside a hold interval
    np.testing.assert_allclose(w[1:10], np.repeat(w[:1], 9, axis=0), atol=1e-12)
    assert np.all(np.abs(w[10] - w[0]) > 1e-9)
    np.testing.assert_array_equal(a.q, b.q)
    c = simulate(dataclasses.replace(sc, seed=1))
    assert not np.array_equal(a.q, c.q)
    quiet = simulate(dataclasses.replace(sc, noise_power=0.0))
    np.testing.assert_array_equal(quiet.tau, quiet.tau_cmd)


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
def test_dt_convergence_of_paper_presets(robot):
    """Halving dt changes IAE by < 0.5 %; so also t_sigma, t_e (to one step) and, for the
    2-link arm, the torque 2-norm. NOT dt-converged in continuous mode: TV (and for the PUMA
    the 2-norm) — the loop is stiff near σ = 0 (docs/paper-notes.md, Numerics) and the integrator's
    spurious fast oscillation of τ changes with dt."""
    sc = paper_scenario(robot)
    coarse, fine = simulate(sc), simulate(dataclasses.replace(sc, dt=sc.dt / 2))
    for mc, mf in zip(coarse.metrics, fine.metrics):
        assert abs(mc["iae"] - mf["iae"]) < 0.005 * mf["iae"]
        for key in ("t_sigma", "t_e"):
            if math.isfinite(mf[key]):
                assert abs(mc[key] - mf[key]) <= 2 * sc.dt
            else:
                assert not math.isfinite(mc[key]) or mc[key] > 9.0
    if robot == "planar_rr":
        for mc, mf in zip(coarse.metrics, fine.metrics):
            assert abs(mc["l2"] - mf["l2"]) < 0.005 * mf["l2"]
    else:  # documented non-convergence: this must keep failing to converge, or the doc is stale
        assert max(abs(mc["tv"] - mf["tv"]) / mf["tv"] for mc, mf in zip(coarse.metrics, fine.metrics)) > 0.02


def test_sampled_control_holds_the_torque():
    sc = dataclasses.replace(paper_scenario("planar_rr"), control=100.0, noise_power=0.0, duration=1.0)
    res = simulate(sc)
    assert res.status == "ok" and sc.hold_steps == 10
    tau = res.tau_cmd[:-1]
    assert np.all(tau[1:10] == tau[0]) and np.any(tau[10] != tau[0])
    cont = simulate(dataclasses.replace(sc, control="continuous"))
    assert abs(res.metrics[0]["iae"] - cont.metrics[0]["iae"]) < 0.2 * cont.metrics[0]["iae"]


@pytest.mark.parametrize("controller", ["smc", "ctc", "tsm_discontinuous"])
def test_other_controllers_track(controller):
    res = simulate(exact(controller=controller, duration=4.0, dt=1e-3))
    assert res.status == "ok"
    assert np.max(np.abs(res.e[-100:])) < 2e-2


def test_divergence_stops_cleanly_with_finite_records():
    # explicit RK4 is unstable for |λ|·dt > 2.8: kd = 1e3 1/s with dt = 10 ms blows up
    sc = Scenario(robot="planar_rr", controller="ctc", kp=1e6, kd=1e3, duration=5.0, dt=1e-2)
    res = simulate(sc)
    assert res.status == "diverged" and res.message.startswith("diverged at t = ")
    assert res.t_end < 5.0
    for x in (res.q, res.v, res.sigma, res.tau, res.tau_cmd):
        assert np.all(np.isfinite(x))
    assert all(math.isfinite(m["iae"]) for m in res.metrics)


def test_cancel_and_progress():
    seen = []

    def progress(fraction, snapshot):
        part = snapshot()
        seen.append((fraction, part.status, len(part.t)))

    res = simulate(paper_scenario("planar_rr"), progress=progress, cancel=lambda: len(seen) >= 3)
    assert res.status == "cancelled" and "cancelled at t =" in res.message
    assert [s[1] for s in seen] == ["running"] * 3
    assert seen[0][2] < seen[1][2] < seen[2][2] and 0 < seen[0][0] < seen[2][0] < 1
    assert len(res.t) < 10001
