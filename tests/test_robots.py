"""The robot files in robots/ are what robots/make_urdf.py writes, and load as documented."""
import importlib.util

from app.core import ROBOT_NAMES, robot_spec
from app.core.model.robots import ROBOTS_DIR


def test_committed_urdfs_equal_the_generator_output():
    spec = importlib.util.spec_from_file_location("make_urdf", ROBOTS_DIR / "make_urdf.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for name, build in gen.BUILDERS.items():
        assert (ROBOTS_DIR / name / f"{name}.urdf").read_text() == build(), name


def test_specs_are_complete_and_consistent():
    for name in ROBOT_NAMES:
        s = robot_spec(name)
        n = s.dof
        assert len(s.armature) == len(s.q0) == len(s.v0) == len(s.home) == n
        for key in ("beta", "k1", "k2"):
            assert len(s.paper[key]) == n
        assert abs(s.paper["gamma"] - 11 / 9) < 1e-15 and abs(s.paper["rho"] - 0.4) < 1e-15
        assert set(s.camera) == {"position", "look_at"}
        assert s.from_paper == (name in ("planar_rr", "puma560"))
        if s.from_paper:
            for key in ("iae", "tv", "l2", "t_sigma", "t_e"):
                assert len(s.paper_table[key]) == n


def test_puma_armature_is_jm_times_g_squared():
    s = robot_spec("puma560")
    assert abs(s.armature[0] - 0.0002 * 62.6111**2) < 1e-12


# ---- joint limits and their sources (issue 32) ----------------------------------------------
# tests/data/arm_limits.json: each arm's limits as its source gives them (written by
# tests/data/make_arm_limits.py from Corke's Robotics Toolbox for Python 1.5.0 and from the
# example-robot-data 6.0.0 URDFs; each entry names its source).
def _limit_data():
    import json
    import pathlib

    return json.loads((pathlib.Path(__file__).with_name("data") / "arm_limits.json").read_text())


def test_every_arm_names_where_its_limits_come_from():
    data = _limit_data()
    for name in ROBOT_NAMES:
        s = robot_spec(name)
        assert "source" in s.limits, name
        if s.limits["source"] is None:  # no source exists: robot.json says why
            assert name == "planar_rr" and "No source" in s.limits["note"] and data[name]["source"] is None
        else:
            assert data[name]["source"], name


def test_the_pumas_effort_limits_are_corkes_not_placeholders():
    """Joints 1-3: 56, 97, 52 N·m (Corke 1996, Table 2.17, the motor fuse limits, as the toolbox
    uses them), where the URDF said 1000 on every joint; the velocity limit has no source and
    robot.json says so."""
    from app.core import joint_limits

    data = _limit_data()["puma560"]
    assert "Table 2.17" in data["source"] and "roboticstoolbox-python 1.5.0" in data["source"]
    lim = joint_limits("puma560")
    assert lim.effort == tuple(data["effort"]) == (56.0, 97.0, 52.0)
    spec = robot_spec("puma560")
    assert tuple(spec.limits["effort"]) == lim.effort and "Table 2.17" in spec.limits["source"]
    assert data["velocity"] is None and spec.limits["velocity_source"] is None and "No source" in spec.limits["velocity_note"]


def test_the_other_arms_limits_equal_their_source():
    from app.core import joint_limits

    data = _limit_data()
    for name in ROBOT_NAMES:
        entry = data[name]
        if entry["effort"] is None or name == "puma560":
            continue
        lim = joint_limits(name)
        assert lim.effort == tuple(entry["effort"]) and lim.velocity == tuple(entry["velocity"]), name
        assert "example-robot-data 6.0.0" in entry["source"] and "example-robot-data 6.0.0" in robot_spec(name).limits["source"]
    assert "Not checked" in robot_spec("so100").limits["note"]  # 35 N·m / 1 rad/s: the vendor URDF's, unverified
