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
