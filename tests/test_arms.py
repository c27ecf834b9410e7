"""The example-robot-data arms: load with locked grippers, a payload plant, and presets that track."""
import numpy as np
import pinocchio as pin
import pytest

from app.core import load_arm, paper_scenario, robot_spec, simulate

ARMS = ("ur5", "panda", "z1", "xarm7", "so100")
DOF = {"ur5": 6, "panda": 7, "z1": 6, "xarm7": 7, "so100": 5}


@pytest.mark.parametrize("robot", ARMS)
def test_loads_from_example_robot_data_with_grippers_locked(robot):
    arm = load_arm(robot)
    spec = arm.spec
    assert arm.dof == DOF[robot] == len(spec.joints) and spec.mesh_root is not None
    assert "example-robot-data" in str(spec.urdf) and spec.urdf.exists()
    names = [arm.nominal.model.names[i] for i in range(1, arm.nominal.model.njoints)]
    assert names == list(spec.joints) and not set(spec.locked_joints) & set(names)
    assert spec.paper_table is None and paper_scenario(robot).surface == "inverse"


@pytest.mark.parametrize("robot", ARMS)
def test_payload_plant_equals_scaled_model_plus_point_mass(robot):
    """M_plant(q) = (1 + 0.1u)·M(q) + m·Jᵀ J, with J the translational Jacobian of the payload point."""
    arm = load_arm(robot)
    unc = arm.spec.uncertainty
    u = 1.5
    plant = arm.plant(uncertainty=u)
    model = arm.nominal.model
    data = model.createData()
    fid = model.getFrameId(unc["link"], pin.FrameType.BODY)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = pin.randomConfiguration(model)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        expected = (1 + unc["scale"] * u) * arm.nominal.mass_matrix(q) + u * unc["mass"] * J.T @ J
        np.testing.assert_allclose(plant.mass_matrix(q), expected, atol=1e-9)
        v = rng.normal(size=arm.dof)
        assert np.all(np.isfinite(plant.forward_dynamics(q, v, np.zeros(arm.dof))))


@pytest.mark.parametrize("robot", ARMS)
def test_default_gains_track_with_the_payload(robot):
    res = simulate(paper_scenario(robot))
    assert res.status == "ok"
    for j, m in enumerate(res.metrics):
        assert m["t_e"] < 1.0, (robot, j, m)


def test_reference_follows_the_paper_profile_around_home():
    """q_d = home + Δ(f(t) − 1) with f = 1 − (4/3)e^(−t) + (1/3)e^(−4t): q_d(∞) = home, q̇_d(0) = 0."""
    from app.core import ExpTrajectory

    for robot in ARMS:
        spec = robot_spec(robot)
        qd, vd, _ = ExpTrajectory.from_spec(spec)(np.array([0.0, 60.0]))
        np.testing.assert_allclose(qd[1], spec.home, atol=1e-12)
        np.testing.assert_allclose(vd[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(qd[0] - spec.q0), 0.1, atol=1e-6)
