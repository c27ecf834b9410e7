"""Live mode's core (app.core.sim.live, app.core.model.kinematics): the same numbers as a batch run, changes at the
next step, kicks and drags as torques, a target reached through IK and the prefilter."""
import dataclasses

import numpy as np
import pytest

from app.core import load_arm, simulate
from app.core.model.kinematics import TOLERANCE, ToolKinematics
from app.core.model.noise import band_limited_noise
from app.core.scenario.cases import opening_scenario, paper_scenario
from app.core.scenario.definition import Scenario
from app.core.sim.live import DRAG_HOLD, LiveRun, Pacer, Prefilter
from app.core.sim.setup import make_controller, prepare

SCENARIOS = {
    "planar opening": opening_scenario("planar_rr"),
    "puma paper": paper_scenario("puma560"),
    "super-twisting": dataclasses.replace(opening_scenario("planar_rr"), controller="sta"),  # its z carried in the State
    "super-twisting 200 Hz": dataclasses.replace(opening_scenario("planar_rr"), controller="sta", control=200.0),
    "sampled, measured, filtered": dataclasses.replace(opening_scenario("planar_rr"), control=200.0, q_noise=1e-3,
                                                      velocity="filtered"),
    "friction, limits, Ts = 5 ms": dataclasses.replace(paper_scenario("puma560"), friction=True, saturate=True,
                                                       noise_sample_time=0.005),
}


def run_live(sc: Scenario, steps: int, seed: int = 0, window: float = 5.0) -> LiveRun:
    """A live run advanced ``steps`` steps in chunks of random sizes (as a real-time loop would)."""
    live = LiveRun(sc, window=window)
    rng = np.random.default_rng(seed)
    while live.k < steps:
        live.advance(min(int(rng.integers(1, 80)), steps - live.k))
    return live


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_live_run_without_disturbance_is_the_batch_run_step_for_step(name):
    sc = dataclasses.replace(SCENARIOS[name], duration=2.0)
    res = simulate(sc)
    steps = len(res.t) - 1  # the batch run also records the final sample at t = T
    live = run_live(sc, steps)
    w = live.window()
    assert len(w.t) == steps
    for field in ("t", "q", "v", "q_ref", "v_ref", "e", "sigma", "tau_cmd", "tau"):
        assert np.array_equal(getattr(w, field), getattr(res, field)[:steps]), field  # the same numbers
    assert np.array_equal(live.q, res.q[steps])


def test_the_endless_noise_stream_is_the_band_limited_noise():
    sc = dataclasses.replace(paper_scenario("puma560"), noise_sample_time=0.02, seed=7)
    live = LiveRun(sc)
    rows = live.noise.rows(0, 3000)
    table = band_limited_noise(sc.noise_power, sc.noise_sample_time, 3.0, 3, 7)
    assert np.array_equal(rows, table[np.arange(3000) // 20])
    assert np.abs(rows).max() > 0.5  # the noise is on


def test_the_window_keeps_the_last_seconds_only():
    live = run_live(dataclasses.replace(opening_scenario("planar_rr"), duration=1.0), 1500, window=1.0)
    w = live.window()
    assert len(w.t) == 1000 and w.t[0] == pytest.approx(0.5) and w.t[-1] == pytest.approx(1.499)
    assert len(live.window(points=100).t) == 100


def test_a_gain_change_takes_effect_at_the_next_step():
    sc = dataclasses.replace(opening_scenario("planar_rr"), uncertainty=0.5)
    new = dataclasses.replace(sc, k1=(40.0, 40.0), k2=(80.0, 80.0))
    a, b = LiveRun(sc), LiveRun(sc)
    a.advance(700)
    b.advance(700)
    assert b.change(new) == ["k1", "k2"]
    a.advance(300)
    b.advance(300)
    wa, wb = a.window(), b.window()
    assert np.array_equal(wa.tau_cmd[:700], wb.tau_cmd[:700])  # the same run up to the change
    assert not np.allclose(wa.tau_cmd[700], wb.tau_cmd[700])  # and a different torque at its step
    assert np.array_equal(wa.q[700], wb.q[700])  # from the same state
    assert b.scenario_at(699).k1 == (5.0, 5.0) and b.scenario_at(700).k1 == (40.0, 40.0)  # the recorded gains switch there
    assert [(e.t, e.kind) for e in b.recent_events()] == [(pytest.approx(0.7), "change")]
    setup = prepare(new)  # the torque at the change's step is the new law's (eq. 13 through RNEA)
    qd, vd, ad = setup.reference.at(0.7)
    a_cmd, _ = make_controller(new).law(wb.q[700].tolist(), wb.v[700].tolist(), qd, vd, ad)
    tau = setup.nominal.inverse_dynamics(wb.q[700], wb.v[700], np.array(a_cmd))
    assert np.allclose(wb.tau_cmd[700], tau, rtol=1e-12, atol=1e-12)


def test_controller_convention_and_uncertainty_change_without_a_restart():
    sc = opening_scenario("planar_rr")
    live = LiveRun(sc)
    live.advance(500)
    state = live.x
    live.change(dataclasses.replace(sc, controller="smc", surface="printed", uncertainty=2.0, noise_power=(0.5, 0.5)))
    assert live.x == state and live.k == 500  # the state is kept
    assert live.setup.controller.__class__.__name__ == "ConventionalSMC"
    live.advance(500)
    assert live.running and live.k == 1000
    with pytest.raises(ValueError, match="robot"):
        live.change(opening_scenario("puma560"))


def test_a_kick_on_joint_1_leaves_the_band_and_the_tsm_preset_returns():
    sc = opening_scenario("planar_rr")  # TSM, u = 1, the preset's noise
    live = LiveRun(sc)
    live.advance(3000)
    assert np.abs(live.window().e[-500:]).max() < sc.band  # settled
    live.kick(0, 200.0, 0.05)
    live.advance(4000)
    w = live.window()
    after = w.t >= 3.0
    e1 = np.abs(w.e[after, 0])
    assert e1.max() > sc.band  # pushed out of the band
    assert np.all(live.external()[after][:50, 0] == 200.0) and np.all(live.external()[after][50:, 0] == 0.0)
    r = live.recovery
    assert r is not None and r.left_band and r.recovered is not None
    back = 3.0 + r.recovered
    assert np.all(np.abs(w.e[w.t >= back]) <= sc.band)  # and back within it, for good
    assert np.abs(w.e[(w.t > 3.0) & (w.t < back), 0]).max() > sc.band
    print(f"\nkick 200 N·m × 50 ms on joint 1: max |e1| = {e1.max():.4f} rad, back within ±{sc.band} after {r.recovered:.3f} s")
    assert "back within ±band" in r.text(live.t)


def test_the_drag_torque_is_the_jacobian_transpose_of_the_force():
    arm = load_arm("puma560")
    kin = ToolKinematics(arm)
    q = np.array([0.3, -0.7, 1.1])
    force = np.array([12.0, -5.0, 30.0])
    eps = 1e-6
    fd = np.array([(kin.position(q + eps * np.eye(3)[j]) - kin.position(q - eps * np.eye(3)[j])) / (2 * eps) for j in range(3)]).T
    assert np.allclose(kin.jacobian(q), fd, atol=1e-8)  # Pinocchio's Jacobian = finite differences of the kinematics
    assert np.allclose(kin.external_torque(q, force), fd.T @ force, atol=1e-7)


@pytest.mark.parametrize("robot", ["planar_rr", "puma560", "panda"])
def test_a_joints_axis_and_origin_move_the_tool_as_its_jacobian_column_says(robot):
    """Where a kick's mark goes (app.ui.live.mode): joint j turns the tool about its axis through its
    origin, so ∂p/∂q_j = axis × (p − origin), the Jacobian column (itself checked by finite
    differences above); a unit axis, and a joint that is not the arm's refused."""
    kin = ToolKinematics(load_arm(robot))
    q = np.random.default_rng(1).uniform(np.maximum(kin.lower, -np.pi), np.minimum(kin.upper, np.pi))
    tool, jacobian = kin.position(q), kin.jacobian(q)
    for j in range(len(q)):
        origin, axis = kin.joint_axis(q, j)
        assert np.linalg.norm(axis) == pytest.approx(1.0)
        assert np.allclose(np.cross(axis, tool - origin), jacobian[:, j], atol=1e-9)
    with pytest.raises(ValueError, match="joint: must be 1 to"):
        kin.joint_axis(q, len(q))


def test_dragging_applies_k_times_the_stretch_through_the_jacobian_and_release_stops_it():
    sc = dataclasses.replace(opening_scenario("puma560"), noise_power=0.0)
    live = LiveRun(sc)
    live.advance(1000)
    q = live.q
    handle = live.kinematics.position(q) + np.array([0.1, 0.0, 0.05])
    live.drag(handle, 200.0)
    expected = live.kinematics.jacobian(q).T @ (200.0 * (handle - live.kinematics.position(q)))
    live.advance(DRAG_HOLD)
    ext = live.external()
    assert np.allclose(ext[-DRAG_HOLD:], expected, rtol=1e-12)  # held over DRAG_HOLD steps
    live.advance(490)
    moved = np.linalg.norm(live.kinematics.position(live.q) - live.kinematics.position(q))
    assert moved > 1e-3  # the arm gives way to the spring
    live.drag(None)
    live.advance(100)
    assert np.all(live.external()[-100:] == 0.0)
    assert [e.text for e in live.recent_events()] == ["drag, K = 200 N/m", "drag released"]


@pytest.mark.parametrize("robot", ["planar_rr", "puma560", "panda"])
def test_ik_reaches_reachable_targets_and_says_so_for_the_others(robot):
    arm = load_arm(robot)
    kin = ToolKinematics(arm)
    rng = np.random.default_rng(3)
    for _ in range(15):
        q_true = rng.uniform(np.maximum(kin.lower, -np.pi), np.minimum(kin.upper, np.pi))
        target = kin.position(q_true)
        res = kin.solve(target, np.array(arm.spec.q0))
        assert res.reached and np.linalg.norm(kin.position(res.q) - target) <= TOLERANCE
        assert np.all(res.q >= kin.lower) and np.all(res.q <= kin.upper)
    far = kin.solve(np.array([4.0, 0.0, 1.0]), np.array(arm.spec.q0))
    assert not far.reached and far.status.startswith("target out of reach") and far.error > 1.0


def test_the_arm_follows_a_moved_target_with_a_smooth_reference():
    sc = dataclasses.replace(opening_scenario("planar_rr"), noise_power=0.0)
    live = LiveRun(sc)
    live.advance(2000)
    target = live.kinematics.position(live.q) + np.array([0.2, 0.0, -0.3])
    assert live.set_target(target).reached
    live.advance(5000)
    assert np.linalg.norm(live.kinematics.position(live.q) - target) < 2e-3
    w = live.window()
    qd, vd, _ = live.setup.reference.at(2.0)  # the prefilter starts on the paper's reference (16): no jump
    assert np.allclose(w.q_ref[2000], qd, atol=1e-12) and np.allclose(w.v_ref[2000], vd, atol=1e-12)
    for x, bound in ((w.q_ref, 1e-5), (w.v_ref, 1e-3)):  # second differences ≈ h²·(q̈_d, q_d''') through the switch
        assert np.abs(np.diff(x[1990:2010], n=2, axis=0)).max() < bound
    assert live.recent_events()[-1].kind == "target"


def test_the_prefilter_solves_its_ode():
    """q_d''' = ω³(q* − q_d) − 3ω²q̇_d − 3ωq̈_d, integrated exactly: central differences of the rows
    agree with the derivatives they carry."""
    f = Prefilter(np.array([[0.0, 1.0], [0.5, 0.0], [0.0, -2.0]]), np.array([1.0, -1.0]), rate=6.0)
    h = 1e-4
    rows = f.rows(0, 20000, h)[0::2]  # (q_d, q̇_d, q̈_d) at t_k
    w = 6.0
    jerk = w ** 3 * (np.array([1.0, -1.0]) - rows[:, 0]) - 3 * w * w * rows[:, 1] - 3 * w * rows[:, 2]
    for i in range(2):
        assert np.allclose((rows[2:, i] - rows[:-2, i]) / (2 * h), rows[1:-1, i + 1], atol=1e-5)
    assert np.allclose((rows[2:, 2] - rows[:-2, 2]) / (2 * h), jerk[1:-1], atol=1e-3)
    assert np.allclose(rows[-1, 0], [1.0, -1.0], atol=2e-3) and np.allclose(f.z, rows[-1])


def test_a_diverging_live_run_stops_with_its_status():
    sc = opening_scenario("planar_rr")
    live = LiveRun(sc)
    live.advance(500)
    live.change(dataclasses.replace(sc, controller="ctc", kp=1e6, kd=5e3))  # |λ|·dt = 5 > 2.8: RK4 is unstable
    live.advance(5000)
    assert live.status == "diverged" and live.message.startswith("diverged at t = ")
    stopped = live.k
    live.advance(100)
    assert live.k == stopped  # a stopped run does not go on
    w = live.window()
    assert w.status == "diverged" and all(np.all(np.isfinite(x)) for x in (w.q, w.v, w.sigma, w.tau_cmd))


def test_the_pacer_follows_the_clock_and_slows_down_when_behind():
    p = Pacer(dt=1e-3)
    assert p.due(100.0, 0.0) == 0
    assert p.due(100.033, 0.0) == 33
    p.set_speed(0.25, 100.033, 0.033)
    assert p.due(100.073, 0.033) == 10  # a quarter of the 40 ms
    assert not p.behind
    assert p.due(101.073, 0.043) == 25  # 1 s late: only max_lag × speed = 25 ms, and it says so
    assert p.behind
    assert p.due(101.113, 0.068) == 10 and not p.behind  # the backlog was dropped, not piled up
    with pytest.raises(ValueError, match="speed"):
        p.set_speed(2.0, 0.0, 0.0)


def test_switching_to_or_from_the_super_twisting_law_empties_its_integrator():
    sc = dataclasses.replace(opening_scenario("planar_rr"), controller="sta")
    live = run_live(sc, 300)
    assert np.all(live.state.z != 0.0)  # z has built up (the load, the noise)
    live.change(dataclasses.replace(sc, sta_beta=200.0))  # a gain: the integrator is kept
    assert np.all(live.state.z != 0.0)
    live.change(dataclasses.replace(sc, controller="tsm"))
    assert np.all(live.state.z == 0.0)
    live.advance(50)
    assert np.all(live.state.z == 0.0) and live.running  # a stateless law leaves it alone
