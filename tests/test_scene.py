"""The 3D scene: one URDF parse per robot shared by every scene, posed safely from many threads,
each pose as yourdfpy's forward kinematics would give it, and only what moved visibly sent."""
import sys
import threading
import warnings

import numpy as np
import pytest
import viser

import viser.transforms as tf
from viser.extras import ViserUrdf

from app.core import ROBOT_NAMES, load_arm
from app.core.model.robots import robot_spec
from app.ui.views.scene import POSE_STEP, ArmScene, shared_urdf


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
    from app.ui.views.scene import GHOST_MIN_ERROR, ArmScene
    from app.ui.server.app import App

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


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_a_pose_is_yourdfpys_forward_kinematics(servers, robot):
    """The scene poses its joint frames itself (issue 37: no shared configuration, no lock); each
    frame ends where ViserUrdf.update_cfg (yourdfpy's forward kinematics) puts it, at a
    configuration that turns every joint, on the arm and on the smaller ghost, after another pose."""
    scene = ArmScene(servers[0])
    scene.load(robot)
    q = np.random.default_rng(3).uniform(-1.0, 1.0, load_arm(robot).dof)
    scene.pose(-q, -0.5 * q)  # the first pose sets every frame, the next only what the joints move
    scene.pose(q, 0.5 * q)
    for mine, cfg, scale in ((scene._arm, q, 1.0), (scene._ghost, 0.5 * q, scene._ghost._scale)):
        with scene._urdf_lock:
            ref = ViserUrdf(servers[1], scene._urdf, root_node_name="/reference", scale=scale)
            ref.update_cfg(scene._display(cfg))
        assert len(mine._joint_frames) == len(ref._joint_frames)
        for a, b in zip(mine._joint_frames, ref._joint_frames):
            np.testing.assert_allclose(a.position, b.position, atol=1e-12)
            np.testing.assert_allclose(tf.SO3(a.wxyz).as_matrix(), tf.SO3(b.wxyz).as_matrix(), atol=1e-12)
        with warnings.catch_warnings():  # ViserUrdf.remove() removes nested nodes twice
            warnings.simplefilter("ignore", UserWarning)
            ref.remove()
    scene.clear()


def test_a_pose_that_moves_no_joint_visibly_is_not_sent(servers):
    scene = ArmScene(servers[0])
    scene.load("planar_rr")
    q = np.array(robot_spec("planar_rr").q0)
    sent = scene.sent
    scene.pose(q + 0.9 * POSE_STEP, q)
    assert scene.sent == sent
    scene.pose(q + 1.1 * POSE_STEP, q)
    assert scene.sent == sent + 1  # the arm; its ghost stayed
    scene.clear()
