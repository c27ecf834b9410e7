"""Arm dynamics from Pinocchio against independent oracles."""
import json
import pathlib

import numpy as np
import pytest

from app.core import load_arm

DATA = pathlib.Path(__file__).parent / "data"
G = 9.81


def planar_closed_form(q, v, m1, m2, l1=1.0, l2=0.85, J=(5.0, 5.0), dI=0.0):
    """Paper Appendix A (eqs. 20-21), with the corrected second row of C(q,q̇)q̇
    (m2·l1·l2·sin q2·q̇1², docs/paper-notes.md print error 2) and a load inertia dI about link 2's CoM."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    a11 = (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2 + J[0] + dI
    a12 = m2 * l2**2 + m2 * l1 * l2 * c2 + dI
    a22 = m2 * l2**2 + J[1] + dI
    M = np.array([[a11, a12], [a12, a22]])
    h = m2 * l1 * l2 * s2
    Cv = np.array([-h * v[1] ** 2 - 2 * h * v[0] * v[1], h * v[0] ** 2])
    Gv = np.array(
        [(m1 + m2) * l1 * G * np.cos(q[0]) + m2 * l2 * G * np.cos(q[0] + q[1]), m2 * l2 * G * np.cos(q[0] + q[1])]
    )
    return M, Cv, Gv


def random_states(n, count, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)) for _ in range(count)]


def test_planar_nominal_equals_closed_form():
    arm = load_arm("planar_rr")
    for q, v in random_states(2, 25, 1):
        M, Cv, Gv = planar_closed_form(q, v, m1=0.4, m2=1.2)
        np.testing.assert_allclose(arm.nominal.mass_matrix(q), M, atol=1e-10)
        np.testing.assert_allclose(arm.nominal.coriolis(q, v) @ v, Cv, atol=1e-10)
        np.testing.assert_allclose(arm.nominal.gravity(q), Gv, atol=1e-10)


@pytest.mark.parametrize("u", [0.0, 1.0, 1.7])
def test_planar_plant_equals_closed_form_with_state_dependent_load(u):
    """Eq. (17) at its bounds scaled by u: m2 + u·0.5·max(0, sin q2), l2 + u·0.25, ΔI2 = u·0.5."""
    arm = load_arm("planar_rr")
    plant = arm.plant(uncertainty=u)
    for q, v in random_states(2, 25, 2):
        m2 = 1.5 + u * 0.5 * max(0.0, np.sin(q[1]))
        M, Cv, Gv = planar_closed_form(q, v, m1=0.5, m2=m2, l2=0.85 + 0.25 * u, dI=0.5 * u)
        np.testing.assert_allclose(plant.mass_matrix(q), M, atol=1e-10)
        np.testing.assert_allclose(plant.coriolis(q, v) @ v, Cv, atol=1e-10)
        np.testing.assert_allclose(plant.gravity(q), Gv, atol=1e-10)
        acc = np.linalg.solve(M, np.ones(2) - Cv - Gv)
        np.testing.assert_allclose(plant.forward_dynamics(q, v, np.ones(2)), acc, atol=1e-10)


def test_the_batch_masses_of_eq17_equal_the_hooks():
    """The batch engine sets eq. (17)'s mass run by run from VaryingMass.masses (vectorised); the
    single-run path calls the hook. Both give 1.5 + u·0.5·max(0, sin q2) kg (the closed form)."""
    plant = load_arm("planar_rr").plant(uncertainty=1.3)
    load = plant.state_hook
    Q = np.random.default_rng(5).uniform(-np.pi, np.pi, (200, 2))
    masses = load.masses(Q)
    for q, m in zip(Q, masses):
        load(q)
        assert load.inertia.mass == pytest.approx(m, rel=1e-15)
        assert m == pytest.approx(1.5 + 1.3 * 0.5 * max(0.0, np.sin(q[1])), rel=1e-14)
    assert (masses == 1.5).any() and (masses > 1.5).any()  # both sides of the max


def test_planar_printed_coriolis_row_is_wrong():
    """The paper's printed second row (q̇2²) differs from the physics Pinocchio computes."""
    arm = load_arm("planar_rr")
    q, v = np.array([0.3, 1.0]), np.array([1.0, 0.0])
    printed_row2 = 1.2 * 1.0 * 0.85 * np.sin(q[1]) * v[1] ** 2
    assert abs((arm.nominal.coriolis(q, v) @ v)[1] - printed_row2) > 0.5


def test_puma_matches_corke_robotics_toolbox():
    ref = json.loads((DATA / "puma560_rtb_reference.json").read_text())
    assert "roboticstoolbox" in ref["source"]
    arm = load_arm("puma560")
    for case in ref["cases"]:
        q, qd, qdd = (np.array(case[k]) for k in ("q", "qd", "qdd"))
        np.testing.assert_allclose(arm.nominal.mass_matrix(q), case["M"], atol=1e-8)
        np.testing.assert_allclose(arm.nominal.coriolis(q, qd), case["C"], atol=1e-8)
        np.testing.assert_allclose(arm.nominal.gravity(q), case["G"], atol=1e-8)
        np.testing.assert_allclose(arm.nominal.inverse_dynamics(q, qd, qdd), case["tau"], atol=1e-8)


def test_puma_plant_adds_eq19_to_the_diagonal():
    arm = load_arm("puma560")
    for q, _ in random_states(3, 5, 3):
        diff = arm.plant(uncertainty=2.0).mass_matrix(q) - arm.nominal.mass_matrix(q)
        np.testing.assert_allclose(diff, np.diag([3.0, 6.0, 1.0]), atol=1e-12)


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
def test_mdot_minus_2c_is_skew(robot):
    arm = load_arm(robot)
    n = arm.dof
    for q, v in random_states(n, 5, 4):
        eps = 1e-6
        Mdot = (arm.nominal.mass_matrix(q + eps * v) - arm.nominal.mass_matrix(q - eps * v)) / (2 * eps)
        S = Mdot - 2 * arm.nominal.coriolis(q, v)
        np.testing.assert_allclose(S, -S.T, atol=1e-6)


def test_unknown_robot_and_bad_uncertainty():
    with pytest.raises(ValueError, match="robot: unknown robot 'kuka'.*planar_rr"):
        load_arm("kuka")
    with pytest.raises(ValueError, match="uncertainty: must be a finite number >= 0"):
        load_arm("planar_rr").plant(uncertainty=-0.1)


def test_uncertainty_mix_selects_which_bounds_are_hit():
    """Eq. (17) with only Δl2 at its bound (mix = (0, 1, 0)): the mass stays 1.5 kg, no ΔI2."""
    arm = load_arm("planar_rr")
    plant = arm.plant(uncertainty=1.0, mix=(0.0, 1.0, 0.0))
    for q, v in random_states(2, 5, 9):
        M, Cv, Gv = planar_closed_form(q, v, m1=0.5, m2=1.5, l2=0.85 + 0.25)
        np.testing.assert_allclose(plant.mass_matrix(q), M, atol=1e-10)
        np.testing.assert_allclose(plant.gravity(q), Gv, atol=1e-10)
    with pytest.raises(ValueError, match=r"uncertainty_mix: must have 3 entries \(Δm2, Δl2, ΔI2\)"):
        arm.plant(1.0, mix=(1.0, 1.0))
