"""The generated hot loop (app.core.sim.kernel.python) against a plain, slow RK4 written here from the docs."""
import dataclasses

import numpy as np
import pytest

from app.core import load_arm, paper_scenario, simulate
from app.core.control.laws import Inline
from app.core.model.noise import band_limited_noise
from app.core.model.trajectory import ExpTrajectory
from app.core.sim.kernel.python import _source, make_loop
from app.core.sim.setup import make_controller


def reference_run(sc, steps):
    """RK4 on x = (q, q̇) with NumPy arrays and the controller's ``law`` (no generated code):
    continuous = the law in every stage; sampled = τ computed every ``hold_steps`` and held.
    Actuators written out here from the docs of app.core.model.actuators: τ clipped at the URDF effort
    limits (``saturate``), Corke's friction B·G²·q̇ + |G|·Tc±·tanh(q̇/v_s) subtracted (``friction``);
    a sampled controller sees q + measurement noise and, with ``velocity = "filtered"``, the
    low-passed difference of the measured angles."""
    arm = load_arm(sc.robot)
    plant = arm.plant(sc.uncertainty, sc.uncertainty_mix)
    law = make_controller(sc).law
    traj = ExpTrajectory.from_spec(arm.spec)
    noise = band_limited_noise(sc.noise_power, sc.noise_sample_time, sc.duration, sc.dof, sc.seed)
    h, hold = sc.dt, sc.hold_steps
    limit = arm.nominal.model.effortLimit if sc.saturate else np.full(sc.dof, np.inf)
    if sc.friction:
        model, gears = arm.spec.friction, np.array(arm.spec.raw["motor"]["G"])
        B, vs = np.array(model["B"]) * gears**2, model["smooth_velocity"]
        tc = np.abs(np.array(model["Tc"])) * np.abs(gears)[:, None]
        friction = lambda v: B * v + np.tanh(v / vs) * np.where(v >= 0, tc[:, 0], tc[:, 1])  # noqa: E731
    else:
        friction = lambda v: 0.0 * v  # noqa: E731
    measured = sc.control != "continuous" and (sc.q_noise > 0 or sc.velocity == "filtered")
    if measured:
        m_rows = np.random.default_rng([sc.seed, 1]).normal(0.0, sc.q_noise, size=(int(round(sc.duration * sc.control)) + 2, sc.dof)) \
            if sc.q_noise > 0 else np.zeros((int(round(sc.duration * sc.control)) + 2, sc.dof))
        period = 1.0 / sc.control
        alpha = np.exp(-2 * np.pi * sc.velocity_cutoff * period)
        z_prev, v_hat = np.array(sc.q0, float), np.array(sc.v0, float)
    q, v = np.array(sc.q0, float), np.array(sc.v0, float)
    tau_held = None
    taus, qs = [], []

    def tau_at(q, v, t):
        qd, vd, ad = (r.tolist() for r in traj(t))
        a_cmd, _ = law(q.tolist(), v.tolist(), qd, vd, ad)
        return np.clip(arm.nominal.inverse_dynamics(q, v, np.array(a_cmd)), -limit, limit)

    for k in range(steps):
        t, w = k * h, noise[int(k * h / sc.noise_sample_time + 1e-9)]
        if sc.control == "continuous":
            f = lambda q, v, t: plant.forward_dynamics(q, v, tau_at(q, v, t) + w - friction(v))  # noqa: E731
            taus.append(tau_at(q, v, t))
        else:
            if k % hold == 0:
                if measured:
                    z = q + m_rows[k // hold]
                    if sc.velocity == "filtered":
                        v_hat = alpha * v_hat + (1 - alpha) * (z - z_prev) / period
                        z_prev = z
                    tau_held = tau_at(z, v_hat if sc.velocity == "filtered" else v, t)
                else:
                    tau_held = tau_at(q, v, t)
            f = lambda q, v, t: plant.forward_dynamics(q, v, tau_held + w - friction(v))  # noqa: E731
            taus.append(tau_held)
        qs.append(q)
        a1 = f(q, v, t)
        a2 = f(q + h / 2 * v, v + h / 2 * a1, t + h / 2)
        v2 = v + h / 2 * a1
        v3 = v + h / 2 * a2
        a3 = f(q + h / 2 * v2, v3, t + h / 2)
        v4 = v + h * a3
        a4 = f(q + h * v3, v4, (k + 1) * h)
        q, v = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4), v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return np.array(qs), np.array(taus)


@pytest.mark.parametrize("robot", ["planar_rr", "panda"])
@pytest.mark.parametrize("controller", ["tsm", "tsm_discontinuous", "smc", "ctc"])
@pytest.mark.parametrize("control", ["continuous", 1000.0, 200.0])
def test_generated_loop_equals_a_plain_rk4(robot, controller, control):
    sc = dataclasses.replace(paper_scenario(robot), controller=controller, control=control, duration=0.3)
    steps = 300
    q_ref, tau_ref = reference_run(sc, steps)
    res = simulate(sc)
    assert res.status == "ok" and len(res.t) == steps + 1
    np.testing.assert_allclose(res.q[:steps], q_ref, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(res.tau_cmd[:steps], tau_ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "change",
    [
        dict(robot="puma560", friction=True),
        dict(robot="puma560", friction=True, control=200.0),
        dict(robot="panda", k2=3000.0),  # saturates
        dict(robot="planar_rr", control=200.0, q_noise=1e-3),
        dict(robot="puma560", control=500.0, q_noise=5e-4, velocity="filtered", velocity_cutoff=30.0, friction=True),
        dict(robot="planar_rr", control=1000.0, velocity="filtered"),
    ],
)
def test_generated_loop_with_actuators_and_measurement_equals_a_plain_rk4(change):
    robot = change.pop("robot")
    sc = dataclasses.replace(paper_scenario(robot), duration=0.3, **change)
    steps = 300
    q_ref, tau_ref = reference_run(sc, steps)
    res = simulate(sc)
    assert res.status == "ok"
    np.testing.assert_allclose(res.q[:steps], q_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(res.tau_cmd[:steps], tau_ref, rtol=1e-9, atol=1e-9)
    if sc.saturate and robot == "panda":
        limit = load_arm(robot).nominal.model.effortLimit
        assert np.all(np.abs(res.tau_cmd) <= limit + 1e-12)
        assert max(m["at_limit"] for m in res.metrics) > 0.0


def test_sampling_at_the_step_rate_is_not_continuous_control():
    """At 1/dt the torque is held through the four RK4 stages; continuous mode recomputes it."""
    sc = dataclasses.replace(paper_scenario("planar_rr"), duration=1.0)
    assert 1.0 / (1000.0 * sc.dt) == 1.0
    held, cont = simulate(dataclasses.replace(sc, control=1000.0)), simulate(sc)
    assert np.max(np.abs(held.q - cont.q)) > 1e-8


def test_the_inlined_tsm_statements_equal_tsm_accel_bit_for_bit():
    """The continuous TSM's Inline spells out tsm_accel; a plain joint loop must give the same floats."""
    rng = np.random.default_rng(3)
    sc = dataclasses.replace(paper_scenario("puma560"), gamma=1.3, rho=0.45, k1=(5.0, 7.0, 2.0), k2=(4.0, 9.0, 1.0))
    ctrl = make_controller(sc)
    inline = ctrl.inline()
    consts = dict(inline.shared)
    for name, values in inline.joint.items():
        consts.update({f"{name}_{j}": values[j] for j in range(3)})
    for _ in range(50):
        e, d, A = (rng.normal(size=3) * rng.choice([1e-6, 1.0, 1e3]) for _ in range(3))
        scope = dict(consts, **{f"{n}_{j}": float(x[j]) for n, x in (("e", e), ("d", d), ("A", A)) for j in range(3)})
        exec("\n".join(inline.code.format(j=j) for j in range(3)), scope)
        acc, sigma = ctrl.law((e).tolist(), (d).tolist(), [0.0] * 3, [0.0] * 3, A.tolist())
        assert [scope[f"a_{j}"] for j in range(3)] == acc
        assert [scope[f"s_{j}"] for j in range(3)] == sigma


def test_a_law_may_not_shadow_the_kernel_names():
    arm = load_arm("planar_rr")
    with pytest.raises(ValueError, match=r"names the kernel owns: \['h'\]"):
        make_loop(Inline("a_{j} = s_{j} = h\n", shared={"h": 1.0}), 2, False, arm.nominal, arm.plant(), 1e-3)
    with pytest.raises(ValueError, match=r"\['x'\]"):
        make_loop(Inline("a_{j} = s_{j} = x_{j}\n", joint={"x": [1.0, 2.0]}), 2, False, arm.nominal, arm.plant(), 1e-3)


@pytest.mark.parametrize("n", [1, 2, 7])
@pytest.mark.parametrize("sampled", [False, True])
def test_source_compiles_for_every_dof(n, sampled):
    inline = make_controller(paper_scenario("planar_rr")).inline()
    text = _source(inline.code, tuple(inline.shared), tuple(inline.joint), n, sampled, True)
    compile(text, "<test>", "exec")
    assert text.count("aba(") == 4 and text.count("rnea(") == (1 if sampled else 4)


def test_the_noise_sample_of_a_step_is_the_same_scalar_vector_and_inline():
    """Ts/dt = 50 (paper: 50 ms over 1 ms) and a ratio with round-off (0.3 / 0.1 = 2.9999…):
    step k holds sample floor(k·dt/Ts). The kernel's generated loop writes the same expression."""
    from app.core.model.noise import step_sample

    for per in (50.0, 0.3 / 0.1, 1.0):
        ks = np.arange(0, 400)
        vector = step_sample(ks, per)
        assert [step_sample(int(k), per) for k in ks] == vector.tolist()
        assert vector.tolist() == [int(k // round(per)) for k in ks]  # the exact integer ratio
    inline = make_controller(paper_scenario("planar_rr")).inline()
    assert "noise[int((k0 + i) / spn + 1e-9)]" in _source(inline.code, tuple(inline.shared), tuple(inline.joint), 2, False, True)
