"""The super-twisting algorithm (STA): Levant's law on s = ė + λe (app.core.control.laws.SuperTwisting).

1. A scalar double integrator ẍ = u + d(t) with a Lipschitz disturbance, solved independently
   here (scipy between the switchings of sign(s), each switching found by an event): s and ṡ reach
   0 in finite time (the switchings accumulate), x then decays as e^(−λt); our law function in an
   RK4 loop with z in its stages (the kernels' scheme) follows the same trajectory.
2. The 2-link planar arm: s settles before e (finite time of s, exponential e), the compiled
   kernel equals the Python one bit for bit, the accurate integrator agrees with the fixed step
   where the fixed step is not an artefact, and the STA's predictions hold.
3. The equal-effort comparison with the STA as B.
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from app.core import matched, opening_scenario, predict, simulate, simulate_accurate
from app.core.control.laws import SuperTwisting, sta_accel, sta_sufficient
from app.core.scenario.definition import STA_ALPHA, STA_BETA
from app.core.sim.kernel import compiled_available, loop_for
from app.core.sim.setup import prepare
from app.core.sim.simulate import run_setup
from app.core.studies.compare import same_conditions, scaled

# ---- 1. the scalar double integrator ------------------------------------------------------------
# d(t) = D0 + D1·sin(W·t): |ḋ| ≤ L = D1·W. Gains from the sufficient condition of Levant (1998),
# "Robust exact differentiation via sliding mode technique" (Automatica 34(3)): β > L and
# α² ≥ 4L(β + L)/(β − L); here L = 6, β = 12 > 6, α² = 81 ≥ 4·6·18/6 = 72.
D0, D1, W = 1.0, 2.0, 3.0
L = D1 * W
LAM, ALPHA, BETA = 2.0, 9.0, 12.0
X0, V0 = 1.0, 0.0
T_END = 4.0


def disturbance(t):
    return D0 + D1 * math.sin(W * t)


def test_the_gains_meet_levants_sufficient_condition():
    assert BETA > L and ALPHA ** 2 >= 4 * L * (BETA + L) / (BETA - L)
    assert sta_sufficient(ALPHA, BETA, L) and not sta_sufficient(8.0, BETA, L) and not sta_sufficient(100.0, L, L)
    # the scenario's defaults (α = 15, β = 110, Levant's 1.5√L, 1.1L for L = 100) meet it up to L = 31 only
    assert sta_sufficient(STA_ALPHA, STA_BETA, 31.0) and not sta_sufficient(STA_ALPHA, STA_BETA, 32.0)
    assert not sta_sufficient(1.5 * math.sqrt(100.0), 1.1 * 100.0, 100.0)


def independent_solve(tol=1e-4):
    """ẍ = −λẋ − α·sig(s)^½ + z + d, ż = −β·sign(s), s = ẋ + λx, integrated piece by piece with the
    sign fixed between the zeros of s (DOP853, each zero an event). At a zero ṡ = z + d (the
    root term is 0): s crosses with that sign. Once |ṡ| at a zero is below ``tol`` the STA is at
    its origin: the excursion left lasts ≈ 2|ṡ|/β < 2·10⁻⁵ s and reaches |s| ≈ ṡ²/(2β) < 10⁻⁹
    (below that the event's own tolerance decides), so from there s ≡ 0, z = −d and x =
    x*·e^(−λ(t − T*)). Returns (T*, the |ṡ| at each zero, the dense pieces)."""
    t, y, side = 0.0, np.array([X0, V0, 0.0]), np.sign(V0 + LAM * X0)
    speeds, pieces = [], []
    while t < T_END:
        def rhs(tt, yy, side=side):
            s = yy[1] + LAM * yy[0]
            root = math.copysign(math.sqrt(abs(s)), s)
            return [yy[1], -LAM * yy[1] - ALPHA * root + yy[2] + disturbance(tt), -BETA * side]

        zero = lambda tt, yy: yy[1] + LAM * yy[0]  # noqa: E731
        zero.terminal, zero.direction = True, -side
        sol = solve_ivp(rhs, (t, T_END), y, method="DOP853", rtol=1e-12, atol=1e-13, events=zero, dense_output=True)
        pieces.append((t, sol.t[-1], sol.sol))
        if sol.status != 1:  # no zero before the end
            return math.inf, speeds, pieces
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        ds = y[2] + disturbance(t)
        speeds.append(abs(ds))
        if abs(ds) < tol:
            return t, speeds, pieces
        side = np.sign(ds)
        y[1] = -LAM * y[0]  # on s = 0 (the event's root, to round-off)
    return math.inf, speeds, pieces


def law_rk4(h):
    """Our law function (laws.sta_accel) on the double integrator, RK4 with z in the stages as the
    kernels do (app/core/sim/kernel/python.py): (t, x, ẋ, z) on the grid."""
    steps = int(round(T_END / h))
    x, v, z = X0, V0, 0.0
    out = np.empty((steps + 1, 4))
    out[0] = 0.0, x, v, z

    def f(t, x, v, z):
        a, _s, g = sta_accel(x, v, 0.0, z, LAM, ALPHA, BETA)
        return v, a + disturbance(t), g

    for k in range(steps):
        t = k * h
        k1 = f(t, x, v, z)
        k2 = f(t + h / 2, x + h / 2 * k1[0], v + h / 2 * k1[1], z + h / 2 * k1[2])
        k3 = f(t + h / 2, x + h / 2 * k2[0], v + h / 2 * k2[1], z + h / 2 * k2[2])
        k4 = f(t + h, x + h * k3[0], v + h * k3[1], z + h * k3[2])
        x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        z += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        out[k + 1] = (k + 1) * h, x, v, z
    return out


def independent_x(t, t_star, pieces):
    """x(t) of :func:`independent_solve`."""
    if t >= t_star:
        x_star = next(sol(t_star)[0] for a, b, sol in pieces if a <= t_star <= b)
        return x_star * math.exp(-LAM * (t - t_star))
    return next(sol(t)[0] for a, b, sol in pieces if a <= t <= b)


def test_super_twisting_brings_s_and_its_rate_to_zero_in_finite_time():
    t_star, speeds, pieces = independent_solve()
    # finite time: the zeros of s accumulate at T* < T_END, |ṡ| at them shrinking geometrically
    assert 0.2 < t_star < 2.5 and len(speeds) >= 3
    ratios = np.array(speeds[1:]) / np.array(speeds[:-1])
    assert np.all(ratios < 0.1)
    # ... while x itself only decays exponentially afterwards: not 0 at the end
    assert abs(independent_x(T_END, t_star, pieces)) > 1e-4

    h = 1e-4
    run = law_rk4(h)
    t, x, v, z = run.T
    s = v + LAM * x
    ds = -ALPHA * np.sign(s) * np.sqrt(np.abs(s)) + z + np.array([disturbance(tt) for tt in t])
    after = t >= t_star + 0.05
    # the fixed step reaches the STA's accuracy of a sampled second-order sliding mode: s = O(h²), ṡ = O(h)
    assert np.max(np.abs(s[after])) < 20 * BETA * h * h and np.max(np.abs(ds[after])) < 20 * BETA * h
    assert np.max(np.abs(s[t <= 0.5 * t_star])) > 0.1  # ... and was far from it before
    assert np.max(np.abs(z[after] + np.array([disturbance(tt) for tt in t[after]]))) < 20 * BETA * h  # z = −d
    # the same trajectory as the independent solve
    grid = np.linspace(0.0, T_END, 81)
    ours = np.interp(grid, t, x)
    theirs = np.array([independent_x(tt, t_star, pieces) for tt in grid])
    assert np.max(np.abs(ours - theirs)) < 1e-5
    assert np.all(np.abs(np.log(np.abs(ours[grid > t_star + 0.1]) / np.abs(theirs[grid > t_star + 0.1]))) < 1e-3)


def test_the_controller_object_evaluates_the_law_function_joint_by_joint():
    ctrl = SuperTwisting([2.0, 3.0], [9.0, 4.0], [12.0, 7.0])
    a, s, g = ctrl.law_z([0.3, -0.2], [0.1, 0.5], [0.0, 0.1], [0.05, 0.0], [1.0, -1.0], [0.7, -0.4])
    e, ed = (0.3 - 0.0, -0.2 - 0.1), (0.1 - 0.05, 0.5 - 0.0)
    assert s == [ed[0] + 2.0 * e[0], ed[1] + 3.0 * e[1]]
    assert a[0] == 1.0 - 2.0 * ed[0] - 9.0 * math.sqrt(s[0]) + 0.7
    assert g == [-12.0, 7.0]  # −β·sign(s): s = (0.65, −0.4)
    assert ctrl.law([0.3, -0.2], [0.1, 0.5], [0.0, 0.1], [0.05, 0.0], [1.0, -1.0], [0.7, -0.4]) == (a, s)


def test_equal_effort_scaling_is_a_time_scaling_of_the_surface():
    """compare.scaled's (α, β) → (cα, c²β): s_c(t) = s(c·t) from the same s(0), z(0) = 0 (the STA's
    homogeneity), so the transient runs c times faster."""
    def s_path(alpha, beta, times):
        rhs = lambda t, y: [-alpha * math.copysign(math.sqrt(abs(y[0])), y[0]) + y[1], -beta * np.tanh(y[0] / 1e-9)]  # noqa: E731
        return solve_ivp(rhs, (0.0, times[-1]), [1.0, 0.0], method="LSODA", rtol=1e-10, atol=1e-12, t_eval=times).y[0]

    c = 2.0
    times = np.linspace(0.0, 0.6, 31)
    fast = s_path(c * ALPHA, c * c * BETA, times)
    slow = s_path(ALPHA, BETA, c * times)
    assert np.max(np.abs(fast - slow)) < 1e-6 and np.max(np.abs(slow)) > 0.5
    sc = dataclasses.replace(opening_scenario("planar_rr"), controller="sta")
    assert scaled(sc, c).sta_alpha == tuple(c * x for x in sc.sta_alpha)
    assert scaled(sc, c).sta_beta == tuple(c * c * x for x in sc.sta_beta)
    assert scaled(sc, c).lam == sc.lam


# ---- 2. the 2-link arm ----------------------------------------------------------------------------
def arm_case(**kw):
    return dataclasses.replace(opening_scenario("planar_rr"), controller="sta", **kw)


def test_on_the_arm_s_settles_in_finite_time_and_e_then_decays_exponentially():
    sc = arm_case(plant="nominal", noise_power=0.0, duration=2.0)
    res = simulate(sc)
    assert res.status == "ok"
    lam = sc.lam[0]
    for j, m in enumerate(res.metrics):
        assert m["t_sigma"] < m["t_e"] < 2.0
        t, e, s = res.t, res.e[:, j], res.sigma[:, j]
        # s at the fixed step's floor (O(β·dt²) = 1e-4 rad/s) from 0.25 s on, e still outside the band
        late = t > 0.25
        assert np.max(np.abs(s[late])) < 5e-3 * sc.band and np.max(np.abs(s[t < 0.05])) > 10 * sc.band
        assert np.min(np.abs(e[(t > 0.25) & (t < 0.5)])) > sc.band
        # on s = 0, e = e(t1)·exp(−λ(t − t1)): the slope of log|e| is −λ
        window = (t > 0.4) & (t < 1.5)
        slope = np.polyfit(t[window], np.log(np.abs(e[window])), 1)[0]
        assert slope == pytest.approx(-lam, rel=0.01)
    # the predictions (nominal error dynamics, app.core.studies.theory) say the same
    for row, m in zip(predict(sc), res.metrics):
        assert row["t_sigma"] == pytest.approx(m["t_sigma"], abs=2 * sc.dt)
        assert row["t_e"] == pytest.approx(m["t_e"], abs=2 * sc.dt)
        assert row["t_slide"] == math.inf and row["offset"] == 0.0


def test_the_integrator_holds_the_load_that_leaves_the_tsm_an_offset():
    """Joint 2 of the 2-link arm at u = 1 without noise: the paper's k2 = 5 leaves the TSM a steady
    offset of 0.0345 rad (docs/science.md, "Why they differ": predicted 0.0345, 0.0345 in a 30 s run; at 4 s
    it is still creeping up to it, 0.029); the STA's z supplies the gravity mismatch: e → 0."""
    sc = arm_case(noise_power=0.0, duration=4.0)
    res = simulate(sc)
    assert res.status == "ok" and abs(res.e[-1, 1]) < 1e-3 * sc.band
    tsm = simulate(dataclasses.replace(sc, controller="tsm", k2=(30.0, 5.0)))
    assert abs(tsm.e[-1, 1]) > 0.025


@pytest.mark.skipif(not compiled_available(), reason="the compiled kernel is not built")
@pytest.mark.parametrize("kw", [dict(), dict(control=200.0), dict(control=500.0, q_noise=1e-4, velocity="filtered"),
                                dict(control=1000.0, saturate=True)])
def test_compiled_and_python_kernels_agree_bit_for_bit(kw):
    sc = arm_case(duration=1.0, **kw)
    runs = []
    for kernel in ("python", "compiled"):
        setup = prepare(sc)
        runs.append(run_setup(setup, loop=loop_for(setup, kernel=kernel)))
    a, b = runs
    assert (a.kernel, b.kernel) == ("python", "compiled") and a.status == b.status == "ok"
    for name in ("q", "v", "sigma", "tau_cmd"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_sampled_control_integrates_z_at_the_sample_rate():
    """At 100 Hz (10 steps of 1 ms per sample) the torque is held between samples, and z moves by
    T_s·ż at each: the second sample's torque is the law's at z = 0 + T_s·(−β·sign(s_0))."""
    import pinocchio as pin

    sc = arm_case(control=100.0, duration=0.5, noise_power=0.0)
    res = simulate(sc)
    tau = res.tau_cmd
    changes = np.flatnonzero(np.any(np.diff(tau[:-1], axis=0) != 0.0, axis=1)) + 1
    assert len(changes) > 10 and np.all(changes % 10 == 0)
    setup = prepare(sc)
    ref = lambda k: [r[0].tolist() for r in setup.reference(np.array([k * sc.dt]))]  # noqa: E731
    _, s0 = setup.controller.law(list(sc.q0), list(sc.v0), *ref(0))
    z1 = [0.0 + (10 * sc.dt) * (-b * np.sign(s)) for b, s in zip(sc.sta_beta, s0)]
    a, _ = setup.controller.law(res.q[10].tolist(), res.v[10].tolist(), *ref(10), z1)
    expected = pin.rnea(setup.nominal.model, setup.nominal.data, res.q[10], res.v[10], np.array(a))
    assert np.array_equal(tau[10], expected)
    a0, _ = setup.controller.law(res.q[10].tolist(), res.v[10].tolist(), *ref(10))  # z = 0: not what ran
    assert not np.allclose(tau[10], pin.rnea(setup.nominal.model, setup.nominal.data, res.q[10], res.v[10], np.array(a0)))


def test_the_accurate_integrator_agrees_with_the_fixed_step_where_it_is_not_an_artefact():
    """Continuous control, 0.8 s (s settles at 0.17 s, e at 0.63 s): IAE, peak |τ| and 2-norm within
    0.5 %, t_σ and t_e within 2 dt; the fixed step's TV is an artefact of the root and the sign near
    s = 0 (RK4's torque jumps from step to step there, more the longer s sits at 0): ≥ 1.5× the
    continuous-time one (measured on joint 1: 375 against 198 N·m over 0.8 s, 815 against 222 over 2 s)."""
    sc = arm_case(duration=0.8)
    fixed, acc = simulate(sc), simulate_accurate(sc)
    assert acc.status == "ok" and acc.method == "accurate"
    for mf, ma in zip(fixed.metrics, acc.metrics):
        for key in ("iae", "max_tau", "l2"):
            assert mf[key] == pytest.approx(ma[key], rel=5e-3), key
        for key in ("t_sigma", "t_e"):
            assert mf[key] == pytest.approx(ma[key], abs=2 * sc.dt), key
        assert mf["tv"] > 1.5 * ma["tv"]


@pytest.mark.slow
def test_the_continuous_time_solution_is_converged_in_the_signs_regularisation():
    """ε/10 (the sign of ż and the root regularised at 1e-7 instead of 1e-6) moves the TV by < 1 %
    (measured: 214.61 / 167.33 against 214.41 / 167.04 N·m, RODAS4, 1.5 s)."""
    sc = arm_case(duration=1.5)
    acc, finer = simulate_accurate(sc), simulate_accurate(sc, eps=1e-7)
    for ma, mb in zip(acc.metrics, finer.metrics):
        assert mb["tv"] == pytest.approx(ma["tv"], rel=0.01)
        assert mb["iae"] == pytest.approx(ma["iae"], rel=1e-4)


def test_the_accurate_integrator_of_sampled_control_updates_z_as_the_kernels():
    sc = arm_case(control=200.0, duration=1.0)
    fixed, acc = simulate(sc), simulate_accurate(sc)
    assert acc.status == "ok"
    for mf, ma in zip(fixed.metrics, acc.metrics):
        for key in ("iae", "tv", "max_tau", "l2"):
            assert mf[key] == pytest.approx(ma[key], rel=1e-3), key
    assert np.max(np.abs(fixed.q - acc.q)) < 1e-6


@pytest.mark.skipif(not compiled_available(), reason="the compiled kernel is not built")
@pytest.mark.parametrize("kw", [dict(duration=0.8), dict(duration=0.8, control=200.0, q_noise=1e-4, velocity="filtered")])
def test_the_compiled_rodas4_and_scipy_agree_on_the_sta(kw):
    """RODAS4 with z in its state and exact Jacobian (closed_loop.cpp) against scipy's Radau /
    DOP853 on the Python right-hand side, both at rtol 1e-8: states to 1e-6 rad, metrics to 0.5 %."""
    sc = arm_case(**kw)
    compiled, scipy = simulate_accurate(sc, rtol=1e-8, method="compiled"), simulate_accurate(sc, rtol=1e-8, method="scipy")
    assert compiled.status == scipy.status == "ok"
    assert np.max(np.abs(compiled.q - scipy.q)) < 1e-6
    for mc, ms in zip(compiled.metrics, scipy.metrics):
        for key in ("iae", "tv", "l2", "max_tau"):
            assert mc[key] == pytest.approx(ms[key], rel=5e-3), key
        for key in ("t_sigma", "t_e"):
            assert mc[key] == pytest.approx(ms[key], abs=2 * sc.dt), key


# ---- 3. equal effort ------------------------------------------------------------------------------
def test_equal_effort_comparison_with_the_sta_as_b_sampled():
    """Sampled at 200 Hz the fixed step's held torque is exact: the match is measured there."""
    a = dataclasses.replace(opening_scenario("planar_rr"), duration=1.0, control=200.0)
    b = same_conditions(arm_case(control=200.0), a)
    match = matched(b, a, "rms")
    assert match.met and match.measure == "fixed step" and match.c != 1.0
    assert match.scenario.sta_beta[0] == pytest.approx(b.sta_beta[0] * match.c ** 2)
    from app.core.studies.compare import effort
    assert effort(simulate(match.scenario).metrics, 1.0, "rms") == pytest.approx(match.target, rel=0.02)


def test_equal_effort_comparison_with_the_sta_as_b():
    a = dataclasses.replace(opening_scenario("planar_rr"), duration=1.0)
    b = same_conditions(arm_case(), a)
    match = matched(b, a, "peak")
    assert match.met and match.measure == "continuous-time" and match.c != 1.0
    assert match.scenario.controller == "sta"
    reached = max(m["max_tau"] for m in simulate_accurate(match.scenario).metrics)
    assert reached == pytest.approx(match.target, rel=0.02)


def test_a_batch_of_sta_runs_without_the_compiled_kernel_goes_run_by_run_on_the_python_kernel(monkeypatch):
    """The NumPy engine has no form of the integrator z: the batch is simulate()'s runs exactly."""
    from app.core import simulate_batch

    monkeypatch.setenv("TSMC_LAB_KERNEL", "python")
    scs = [arm_case(duration=0.5, sta_alpha=a) for a in (10.0, 20.0)]
    batch = simulate_batch(scs)
    for sc, metrics, status in zip(scs, batch.metrics, batch.status):
        res = simulate(sc)
        assert res.kernel == "python" and status == res.status == "ok"
        assert metrics == res.metrics
