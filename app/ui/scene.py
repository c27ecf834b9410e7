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
import yourdfpy
from viser.extras import ViserUrdf

from ..core import Result, RobotSpec, load_arm, robot_spec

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
# rad: a pose that moves no joint by more than this (0.2 mm at 1 m) is not sent. A settled arm
# replays still frames for most of a run, and each sent pose costs the server ≈ 1 ms per arm
# (the URDF's forward kinematics and a message per link): 30 tabs × 30 frames/s were most of a
# classroom server's CPU (bench/bench_load.py)
POSE_STEP = 2e-4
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


class _Shared:
    """A robot's parsed URDF (set once, under ``parsing``) and the lock of its configuration."""

    def __init__(self) -> None:
        self.urdf: Any = None
        self.parsing = threading.Lock()
        self.posing = threading.Lock()


_SHARED: dict[str, _Shared] = {}
_SHARED_LOCK = threading.Lock()


def shared_urdf(spec: RobotSpec) -> tuple[Any, threading.Lock]:
    """One parsed URDF per robot for every scene of the process (parsing the meshed arms takes
    0.3-0.8 s; the arm, its ghost and compare mode's B of every tab reuse it), with the lock that
    must be held around ``ViserUrdf.update_cfg``: yourdfpy keeps the configuration in the object.
    Robots parse independently (one robot's parse does not wait for another's)."""
    with _SHARED_LOCK:
        entry = _SHARED.setdefault(spec.name, _Shared())
    with entry.parsing:
        if entry.urdf is None:
            entry.urdf = _parse(spec)
    return entry.urdf, entry.posing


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
        self._urdf: Any = None  # the robot's shared URDF and its lock, set by load()
        self._urdf_lock: Any = None
        self._b_frame: Any = None
        self._b_label: Any = None
        self._ghost_on = True
        self._sent: dict[str, np.ndarray] = {}  # the configuration last sent, per arm ("arm", "ghost", "b")

    def load(self, robot: str) -> None:
        if robot == self.robot:
            return
        self.clear()
        arm = load_arm(robot)
        spec = arm.spec
        self._kin = arm
        self._urdf, self._urdf_lock = shared_urdf(spec)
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
        with self._urdf_lock:  # the URDF object is shared (see shared_urdf)
            self._send("arm", self._arm, q)
            self._send("ghost", self._ghost, q_ref)
            if self._b is not None and q_b is not None:
                self._send("b", self._b, q_b)
        off = bool(np.max(np.abs(np.asarray(q, dtype=float) - np.asarray(q_ref, dtype=float))) > GHOST_MIN_ERROR)
        if off != self._ghost_on:  # the ghost shows only while the arm is visibly off its reference
            self._ghost_on = off
            self._ghost.show_visual = off

    def _send(self, name: str, urdf: Any, q: np.ndarray) -> None:
        """Pose one arm at q, unless no joint moved by more than :data:`POSE_STEP` since the last pose sent."""
        q = np.asarray(q, dtype=float)
        last = self._sent.get(name)
        if last is not None and last.shape == q.shape and np.max(np.abs(q - last)) <= POSE_STEP:
            return
        urdf.update_cfg(self._display(q))
        self._sent[name] = q.copy()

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
