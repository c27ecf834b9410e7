"""The 3D scene: one URDF parse per robot shared by every scene, posed safely from many threads."""
import sys
import threading

import numpy as np
import pytest
import viser

from app.core import load_arm
from app.core.model.robots import robot_spec
from app.ui.scene import ArmScene, shared_urdf


@pytest.fixture(scope="module")
def servers():
    """Three servers: each scene gets its own, as each tab has its own scene in the app."""
    out = [viser.ViserServer(port=0, verbose=False) for _ in range(3)]
    yield out
    for s in out:
        s.stop()


def frames(scene):
    return np.array([np.concatenate([f.wxyz, f.position]) for f in scene._arm._joint_frames])


def test_scenes_share_one_parse_per_robot(servers):
    a, b = ArmScene(servers[0]), ArmScene(servers[1])
    a.load("so100")
    b.load("so100")
    assert shared_urdf(robot_spec("so100"))[0] is a._arm._urdf is b._arm._urdf is b._ghost._urdf
    a.clear(), b.clear()


def test_concurrent_poses_of_a_shared_urdf_do_not_mix(servers):
    """Two scenes of one robot posed from two threads (as two tabs' animation threads do): each
    ends showing its own configuration, equal to a scene posed alone."""
    dof = load_arm("so100").dof
    qs = {0: np.full(dof, 0.4), 1: np.full(dof, -0.7)}
    scenes = [ArmScene(s) for s in servers]
    for s in scenes:
        s.load("so100")

    def hammer(i):
        for k in range(300):
            scenes[i].pose(qs[i] * (k % 2), qs[i])
        scenes[i].pose(qs[i], qs[i])

    threads = [threading.Thread(target=hammer, args=(i,)) for i in (0, 1)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often, so that an unguarded update_cfg would mix
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    for i in (0, 1):
        scenes[2].pose(qs[i], qs[i])
        np.testing.assert_allclose(frames(scenes[i]), frames(scenes[2]), atol=1e-12)
    assert not np.allclose(frames(scenes[0]), frames(scenes[1]))
    for s in scenes:
        s.clear()


def test_the_ghost_shows_only_while_the_arm_is_off_its_reference():
    """No ghost inside an arm that tracks (it would flicker where their surfaces meet)."""
    from app.ui.scene import GHOST_MIN_ERROR, ArmScene
    from app.ui.server import App

    app = App(port=0)
    try:
        scene = ArmScene(app.server)
        scene.load("panda")
        q = np.array(robot_spec("panda").q0)
        scene.pose(q, q + 0.5 * GHOST_MIN_ERROR)
        assert not scene._ghost.show_visual
        scene.pose(q, q + 2 * GHOST_MIN_ERROR)
        assert scene._ghost.show_visual
        scene.clear()
    finally:
        app.stop()
