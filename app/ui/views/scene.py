"""The 3D view of one session: the arm, a translucent ghost on q_d(t), end-effector trails, and
in compare mode arm B beside A (offset by the robot's ``compare_offset``, so it never hides A).

The ghost is drawn 1.5 % smaller than the arm (``GHOST_SCALE``) and only while some joint is more
than ``GHOST_MIN_ERROR`` off its reference: at the same pose their surfaces would coincide and
flicker (z-fighting), and a ghost that only pokes out of an arm on its reference tells nothing.
"""
from __future__ import annotations

import threading
import warnings
from functools import partial
from typing import Any

import numpy as np
import viser.transforms as tf
import yourdfpy
from viser.extras import ViserUrdf

from ...core import Result, RobotSpec, load_arm, robot_spec

# ViserUrdf.remove() removes a robot's nodes, then each nested one again: viser warns about the
# second removal (it has no effect). Only that message, from viser, is silenced.
warnings.filterwarnings("ignore", message="Attempted to remove already removed node", category=UserWarning, module="viser")

GHOST_COLOR = (0.30, 0.62, 1.0, 0.35)
COMPARE_COLOR = (0.20, 0.80, 0.35, 0.55)  # case B of compare mode
TRAIL_ACTUAL = (230, 90, 30)
TRAIL_REF = (60, 140, 255)
TRAIL_POINTS = 400
GHOST_SCALE = 0.985
GHOST_MIN_ERROR = 0.02  # rad: below this on every joint the ghost is hidden (it would sit inside the arm)
# rad: a pose that moves no joint by more than this is not sent: 1 mm at 1 m from the joint, under
# a pixel at every robot's default camera (viser's 75° view, 720 px high: 1.4 mm per pixel for the
# SO-100's camera, 7.8 mm for the 2-link arm's). Each sent pose costs the
# server ≈ 1 ms per arm (the URDF's forward kinematics and a message per link); a settled arm, a
# replay's still end and a live arm at rest send nothing (issue 37: it was 2·10⁻⁴ rad, 0.2 mm)
POSE_STEP = 1e-3
PACKAGE = "package://example-robot-data/robots/"


def _parse(spec: RobotSpec) -> Any:
    """The URDF to display, as a yourdfpy.URDF with its visual meshes. Ours (primitives) resolve
    paths beside the file; the example-robot-data arms' ``package://`` paths point into the package."""
    if spec.mesh_root is None:
        return yourdfpy.URDF.load(str(spec.urdf), filename_handler=partial(yourdfpy.filename_handler_magic, dir=spec.urdf.parent),
                                  load_collision_meshes=False)
    root = spec.mesh_root

    def resolve(fname: str) -> str:
        return str(root / fname[len(PACKAGE):]) if fname.startswith(PACKAGE) else fname

    return yourdfpy.URDF.load(str(spec.urdf), filename_handler=resolve, load_collision_meshes=False)


class Joints:
    """The display URDF's joints, to pose a :class:`ViserUrdf`'s joint frames from a configuration
    without yourdfpy's ``update_cfg``: that keeps the configuration in the URDF object, shared by
    every scene of the process, so every tab's every pose took one lock (16 live arms queued on it)
    and ran yourdfpy's scene-graph update. Here each joint frame's pose is its origin times its
    joint's motion (a rotation about the axis, a shift along it; a mimic joint follows its joint
    × multiplier + offset; fixed joints stay), the edge ``update_cfg`` would give the frame
    (``tests/test_scene.py`` checks that both agree on every robot). Read-only once built."""

    def __init__(self, urdf: Any):
        names = list(urdf.actuated_joint_names)
        self.rows: list[tuple[str, int, float, float, np.ndarray, np.ndarray, np.ndarray]] = []
        for joint in urdf.joint_map.values():  # ViserUrdf's joint frames are in this order
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            kind = joint.type if joint.type in ("revolute", "continuous", "prismatic") else "fixed"
            source, scale, offset = (names.index(joint.name) if joint.name in names else -1), 1.0, 0.0
            if joint.mimic is not None:
                source = names.index(joint.mimic.joint) if joint.mimic.joint in names else -1
                scale = 1.0 if joint.mimic.multiplier is None else float(joint.mimic.multiplier)
                offset = 0.0 if joint.mimic.offset is None else float(joint.mimic.offset)
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            self.rows.append((kind, source, scale, offset, axis / np.linalg.norm(axis), origin[:3, 3].copy(),
                              tf.SO3.from_matrix(origin[:3, :3]).wxyz))

    def pose(self, frames: list[Any], cfg: np.ndarray, scale: float = 1.0, full: bool = True) -> None:
        """Pose ``frames`` (a ViserUrdf's joint frames) at ``cfg`` (its actuated joints' values).
        ``full=False`` sets only what a joint moves (a revolute joint's rotation, a prismatic
        joint's shift): a fixed joint's frame, a revolute joint's position and a prismatic
        joint's rotation do not depend on the configuration and stay as the first, full pose set
        them (ViserUrdf builds its frames at the identity). Each property set costs viser a
        comparison with the last value (≈ 20 µs): half of a live arm's drawing was on frames
        that never move."""
        for frame, (kind, source, mult, offset, axis, position, wxyz) in zip(frames, self.rows):
            if kind == "fixed" and not full:
                continue
            q = (cfg[source] if source >= 0 else 0.0) * mult + offset
            if kind == "prismatic":
                frame.position = (position + tf.SO3(wxyz).apply(q * axis)) * scale
            elif full:
                frame.position = position * scale
            if kind in ("revolute", "continuous"):
                half = 0.5 * q
                frame.wxyz = _quat_mul(wxyz, np.array([np.cos(half), *(np.sin(half) * axis)]))
            elif full:
                frame.wxyz = wxyz


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product a·b of two wxyz quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


class _Shared:
    """A robot's parsed URDF and its :class:`Joints` (set once, under ``parsing``), and the lock
    held while a ViserUrdf is built from it."""

    def __init__(self) -> None:
        self.urdf: Any = None
        self.joints: Joints | None = None
        self.parsing = threading.Lock()
        self.posing = threading.Lock()


_SHARED: dict[str, _Shared] = {}
_SHARED_LOCK = threading.Lock()


def shared_urdf(spec: RobotSpec) -> tuple[Any, threading.Lock, Joints]:
    """One parsed URDF per robot for every scene of the process (parsing the meshed arms takes
    0.3-0.8 s; the arm, its ghost and compare mode's B of every tab reuse it), the lock to hold
    while building a ViserUrdf from it (yourdfpy keeps a configuration in the object: it is never
    changed after the parse, the scenes pose their frames with :class:`Joints`) and its joints.
    Robots parse independently (one robot's parse does not wait for another's)."""
    with _SHARED_LOCK:
        entry = _SHARED.setdefault(spec.name, _Shared())
    with entry.parsing:
        if entry.urdf is None:
            entry.urdf = _parse(spec)
            entry.joints = Joints(entry.urdf)
    return entry.urdf, entry.posing, entry.joints  # type: ignore[return-value]


def _segments(points: np.ndarray) -> np.ndarray:
    """Polyline (K, 3) as line segments (K-1, 2, 3)."""
    return np.stack([points[:-1], points[1:]], axis=1)


class ArmScene:
    """Scene nodes for one robot; ``target`` is a viser ClientHandle (or the server)."""

    def __init__(self, target: Any):
        self.target = target
        self.robot: str | None = None
        self._arm = self._ghost = self._b = None
        self._index: list[int] = []
        self._trails: list[Any] = []
        self._grid: Any = None
        self._urdf: Any = None  # the robot's shared URDF, its lock and its joints, set by load()
        self._urdf_lock: Any = None
        self._joints: Joints | None = None
        self._b_frame: Any = None
        self._b_label: Any = None
        self._ghost_on = True
        self._sent: dict[str, np.ndarray] = {}  # the configuration last sent, per arm ("arm", "ghost", "b")
        self.sent = 0  # poses sent (of any arm): what the page was told to draw

    def load(self, robot: str) -> None:
        if robot == self.robot:
            return
        self.clear()
        arm = load_arm(robot)
        spec = arm.spec
        self._kin = arm
        self._urdf, self._urdf_lock, self._joints = shared_urdf(spec)
        with self._urdf_lock:
            self._arm = ViserUrdf(self.target, self._urdf, root_node_name="/arm")
            self._ghost = ViserUrdf(self.target, self._urdf, root_node_name="/ghost", mesh_color_override=GHOST_COLOR,
                                    scale=GHOST_SCALE)
        # display configuration = the model's joints plus the locked ones (at 0)
        shown = self._arm.get_actuated_joint_names()
        self._index = [spec.joints.index(j) if j in spec.joints else -1 for j in shown]
        self.robot = robot
        self._ghost_on = True
        self._grid = self.target.scene.add_grid(
            "/grid", width=4.0, height=4.0, cell_size=0.25, position=(0.0, 0.0, spec.floor_z)
        )
        q0 = np.array(arm.spec.q0)
        self.pose(q0, q0)
        camera = getattr(self.target, "camera", None)
        if camera is not None:
            camera.position, camera.look_at = spec.camera["position"], spec.camera["look_at"]
            camera.up_direction = (0.0, 0.0, 1.0)

    def clear(self) -> None:
        with warnings.catch_warnings():  # ViserUrdf.remove() warns about its nested nodes
            warnings.simplefilter("ignore", UserWarning)
            for node in (self._arm, self._ghost, self._b, self._b_frame, self._b_label):
                if node is not None:
                    node.remove()
            for trail in self._trails:
                trail.remove()
            if self._grid is not None:
                self._grid.remove()
                self._grid = None
        self._arm = self._ghost = self._b = self._b_frame = self._b_label = None
        self._trails = []
        self._sent = {}
        self.robot = None

    def show_b(self, on: bool) -> None:
        """Add (or remove) the green arm of compare mode's case B."""
        if on and self._b is None and self.robot is not None:
            offset = tuple(robot_spec(self.robot).raw.get("compare_offset", (0.0, 0.8, 0.0)))
            self._b_frame = self.target.scene.add_frame("/compare_b", position=offset, show_axes=False)
            with self._urdf_lock:
                self._b = ViserUrdf(self.target, self._urdf, root_node_name="/compare_b", mesh_color_override=COMPARE_COLOR)
            self._sent.pop("b", None)
            self._b_label = self.target.scene.add_label("/compare_b_label", "B", position=tuple(
                o + d for o, d in zip(offset, (0.0, 0.0, robot_spec(self.robot).floor_z + 0.15))))
        elif not on and self._b is not None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self._b.remove()
                for node in (self._b_frame, self._b_label):
                    if node is not None:
                        node.remove()
            self._b = self._b_frame = self._b_label = None

    def pose(self, q: np.ndarray, q_ref: np.ndarray, q_b: np.ndarray | None = None) -> None:
        """Show the arm at q, the ghost at q_ref and, in compare mode, arm B at q_b (rad)."""
        if self._arm is None:
            return
        self._send("arm", self._arm, q)
        self._send("ghost", self._ghost, q_ref)
        if self._b is not None and q_b is not None:
            self._send("b", self._b, q_b)
        off = bool(np.max(np.abs(np.asarray(q, dtype=float) - np.asarray(q_ref, dtype=float))) > GHOST_MIN_ERROR)
        if off != self._ghost_on:  # the ghost shows only while the arm is visibly off its reference
            self._ghost_on = off
            self._ghost.show_visual = off

    def due(self, q: np.ndarray, q_ref: np.ndarray) -> bool:
        """Whether :meth:`pose` at (q, q_ref) would send anything (a joint of the arm or of its ghost
        moved visibly)."""
        return self._arm is not None and (self._moved("arm", q) or self._moved("ghost", q_ref))

    def _moved(self, name: str, q: np.ndarray) -> bool:
        q = np.asarray(q, dtype=float)
        last = self._sent.get(name)
        return last is None or last.shape != q.shape or bool(np.max(np.abs(q - last)) > POSE_STEP)

    def _send(self, name: str, urdf: Any, q: np.ndarray) -> None:
        """Pose one arm at q, unless no joint moved by more than :data:`POSE_STEP` since the last pose sent."""
        if not self._moved(name, q):
            return
        q = np.asarray(q, dtype=float)
        # (viser's frames of the URDF's joints; the first pose of an arm sets every frame)
        self._joints.pose(urdf._joint_frames, self._display(q), urdf._scale, full=name not in self._sent)
        self._sent[name] = q.copy()
        self.sent += 1

    def _display(self, q: np.ndarray) -> np.ndarray:
        """Model configuration → the display URDF's actuated joints (locked ones at 0)."""
        padded = np.append(np.asarray(q, dtype=float), 0.0)
        return padded[self._index]

    def show_trails(self, on: bool) -> None:
        """Show or hide the end-effector trails (live mode hides the finished run's)."""
        for trail in self._trails:
            if not trail._impl.removed:  # (scenes that share one scene API replace each other's trails)
                trail.visible = on

    def trails(self, res: Result) -> None:
        """End-effector paths of the run (actual, orange) and of the reference (blue)."""
        if self._arm is None or len(res.t) < 2:
            return
        idx = np.unique(np.linspace(0, len(res.t) - 1, TRAIL_POINTS).astype(int))
        scene = self.target.scene
        new = []
        for name, q, color in (("actual", res.q, TRAIL_ACTUAL), ("reference", res.q_ref, TRAIL_REF)):
            pts = self._kin.end_effector_positions(q[idx])
            new.append(scene.add_line_segments(f"/trail/{name}", _segments(pts), color, thickness=3.0, thickness_units="screen"))
        self._trails = new
