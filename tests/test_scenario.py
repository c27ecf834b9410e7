"""Scenario presets and every ValueError path, each naming its field and range."""
import dataclasses
from fractions import Fraction

import pytest

from app.core import Scenario, paper_scenario


def test_paper_presets_are_the_papers_numbers():
    sc = paper_scenario("planar_rr")  # §4.1.1
    assert sc.beta == (15.0, 15.0) and sc.k1 == sc.k2 == (5.0, 5.0)
    assert sc.gamma == float(Fraction(11, 9)) and sc.rho == 0.4
    assert (sc.uncertainty, sc.noise_power, sc.noise_sample_time, sc.duration) == (1.0, (0.1, 0.1), 0.1, 10.0)
    assert sc.controller == "tsm" and sc.surface == "printed" and sc.control == "continuous"
    assert sc.q0 == (0.4, 1.8) and sc.v0 == (0.0, 0.0)
    pu = paper_scenario("puma560")  # §4.2.1
    assert pu.beta == (21.0, 9.0, 20.0) and pu.k1 == pu.k2 == (10.0, 20.0, 10.0)
    assert pu.q0 == (0.4, 1.8, 1.8)


def test_replace_revalidates_and_broadcasts_scalars():
    sc = dataclasses.replace(paper_scenario("puma560"), beta=3, k1=[1, 2, 3])
    assert sc.beta == (3.0, 3.0, 3.0) and sc.k1 == (1.0, 2.0, 3.0)
    assert sc.b == (3.0,) * 3
    assert dataclasses.replace(sc, surface="inverse").b == (1 / 3,) * 3


def test_round_trip_through_dict():
    sc = dataclasses.replace(paper_scenario("puma560"), control=200.0, seed=7)
    assert Scenario.from_dict(sc.to_dict()) == sc


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(gamma=1.0), r"gamma: must be in the open interval \(1, 2\)"),
        (dict(gamma=2.0), r"gamma: must be in the open interval \(1, 2\)"),
        (dict(rho=0.0), r"rho: must be in the open interval \(0, 1\)"),
        (dict(rho=1.0), r"rho: must be in the open interval \(0, 1\)"),
        (dict(rho="x"), r"rho: must be a number"),
        (dict(beta=0.0), r"beta\[0\]: must be > 0"),
        (dict(k1=[5, -1]), r"k1\[1\]: must be >= 0"),
        (dict(k2=-1), r"k2\[0\]: must be >= 0"),
        (dict(kd=0), r"kd\[0\]: must be > 0"),
        (dict(lam=-2), r"lam\[0\]: must be >= 0"),
        (dict(beta=[1, 2, 3]), r"beta: must have 2 entries \(one per joint\), got 3"),
        (dict(q0=[0.1]), r"q0: must have 2 entries"),
        (dict(k1=float("nan")), r"k1\[0\]: must be a finite number"),
        (dict(robot="kuka"), r"robot: unknown robot 'kuka'; choose one of planar_rr, puma560, ur5, panda, z1, xarm7, so100"),
        (dict(controller="pid"), r"controller: must be one of tsm, tsm_discontinuous, smc, ctc"),
        (dict(surface="x"), r"surface: must be one of printed, inverse"),
        (dict(switching="x"), r"switching: must be one of sat, sign"),
        (dict(plant="x"), r"plant: must be one of true, nominal"),
        (dict(uncertainty=-1), r"uncertainty: must be >= 0"),
        (dict(noise_power=-0.1), r"noise_power\[0\]: must be >= 0"),
        (dict(noise_sample_time=0), r"noise_sample_time: must be > 0"),
        (dict(boundary=0), r"boundary: must be > 0"),
        (dict(seed=-1), r"seed: must be an integer in \[0, 2\*\*63\)"),
        (dict(seed=1.5), r"seed: must be an integer in \[0, 2\*\*63\)"),
        (dict(seed=2**64), r"seed: must be an integer in \[0, 2\*\*63\)"),
        (dict(noise_sample_time=1e-7), r"noise_sample_time: must be a whole multiple of dt = 0.001 s"),
        (dict(noise_sample_time=0.0015), r"noise_sample_time: must be a whole multiple of dt"),
        (dict(duration=600.0, dt=1e-4), r"duration: duration/dt × joints = .* exceeds the budget of 1e\+06"),
        (dict(friction=True), r"friction: planar_rr has no friction model \(robots with one: puma560\)"),
        (dict(saturate="yes"), r"saturate: must be true or false"),
        (dict(q_noise=0.001), r"q_noise: measurement noise and a filtered velocity need a sampled controller"),
        (dict(velocity="filtered"), r"velocity: measurement noise and a filtered velocity need a sampled controller"),
        (dict(velocity="guess"), r"velocity: must be one of exact, filtered"),
        (dict(control=200.0, velocity_cutoff=0), r"velocity_cutoff: must be > 0"),
        (dict(duration=0), r"duration: must be > 0"),
        (dict(duration=1e4), r"duration: must be in \(0, 600\] s"),
        (dict(dt=0), r"dt: must be > 0"),
        (dict(dt=20.0), r"dt: must be in \(0, duration\]"),
        (dict(dt=1e-9), r"duration: duration/dt × joints = 10/1e-09 × 2 = 2e\+10 joint-steps exceeds the budget"),
        (dict(control=3000.0), r"control: a sample rate must be 1/\(m·dt\)"),
        (dict(control=300.0), r"control: a sample rate must be 1/\(m·dt\)"),
        (dict(control="fast"), r"control: must be 'continuous' or a sample rate in Hz"),
        (dict(band=0), r"band: must be > 0"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(paper_scenario("planar_rr"), **change)


def test_work_budget_names_the_longest_run_allowed():
    """10 s at dt = 1 ms fits every robot; the budget is joint-steps, so the 7-joint Panda gets
    a shorter maximum than the 2-link arm at the same dt."""
    from app.core.scenario.definition import MAX_WORK

    assert dataclasses.replace(paper_scenario("panda"), duration=20.0).duration == 20.0
    with pytest.raises(ValueError, match=r"at most 142.857 s"):
        dataclasses.replace(paper_scenario("panda"), duration=200.0)
    assert 600.0 / 1e-3 * 2 > MAX_WORK  # the 2-link arm's longest run at 1 ms is below the 600 s cap too


def test_the_discontinuous_tsm_is_eq_10_11_by_default():
    """Picking the discontinuous TSM gives sign switching and k1 = 0 (eq. 10: σ̇ = −k·sign σ);
    the boundary layer is an option; back to the continuous TSM restores k1 > 0 (eq. 12)."""
    from app.core.scenario.cases import controller_label, switch_controller

    paper = paper_scenario("planar_rr")
    d = switch_controller(paper, "tsm_discontinuous")
    assert d.switching == "sign" and d.k1 == (0.0, 0.0) and d.k2 == paper.k2
    assert controller_label(d) == "discontinuous TSM (eq. 10-11)"
    layer = dataclasses.replace(d, switching="sat")
    assert controller_label(layer).startswith("TSM with boundary layer sat(σ/Δ), Δ = 0.05")
    assert "k1σ" in controller_label(dataclasses.replace(d, k1=1.0))
    back = switch_controller(d, "tsm")
    assert back.k1 == paper.k1 and controller_label(back) == "continuous TSM (eq. 12-13)"
    assert Scenario(controller="tsm_discontinuous").switching == "sign"
    assert Scenario(controller="smc").switching == "sat"


def test_noise_power_follows_the_robot_preset():
    """The paper's P = 0.1 suits its own arms; the other arms' presets scale it to their torques."""
    from app.core.scenario.cases import noise_level, with_noise_level

    assert paper_scenario("planar_rr").noise_power == (0.1, 0.1)
    assert Scenario(robot="so100").noise_power == paper_scenario("so100").noise_power
    assert 0.0 < min(paper_scenario("so100").noise_power) <= max(paper_scenario("so100").noise_power) < 1e-6  # its servos: N·cm
    ur5 = paper_scenario("ur5")
    assert noise_level(ur5) == 1.0 and noise_level(with_noise_level(ur5, 2.5)) == pytest.approx(2.5)
    assert with_noise_level(ur5, 0.0).noise_power == (0.0,) * 6


def test_unknown_field_in_dict():
    with pytest.raises(ValueError, match="betta: not a scenario field"):
        Scenario.from_dict({"betta": 1})


def test_unknown_robot_preset():
    with pytest.raises(ValueError, match="robot: unknown robot"):
        paper_scenario("kuka")


def test_uncertainty_mix_is_validated():
    sc = dataclasses.replace(paper_scenario("puma560"), uncertainty_mix=[1, 0, 0.5])
    assert sc.uncertainty_mix == (1.0, 0.0, 0.5)
    with pytest.raises(ValueError, match=r"uncertainty_mix: every entry must be in \[0, 1\]"):
        dataclasses.replace(sc, uncertainty_mix=[1, 2, 0])
    with pytest.raises(ValueError, match=r"uncertainty_mix: must have 3 entries"):
        dataclasses.replace(sc, uncertainty_mix=[1, 1])
