"""The 3D view of one session: the arm, a translucent ghost on q_d(t), end-effector trails."""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from viser.extras import ViserUrdf

from ..core import Result, load_arm

GHOST_COLOR = (0.30, 0.62, 1.0, 0.35)
TRAIL_ACTUAL = (230, 90, 30)
TRAIL_REF = (60, 140, 255)
TRAIL_POINTS = 400
# A camera that frames each arm: (position, look_at), metres
CAMERAS = {
    "planar_rr": ((0.6, -3.6, 1.0), (0.6, 0.0, 0.3)),
    "puma560": ((1.5, -1.6, 1.25), (0.15, 0.0, 0.75)),
}


GRID_AT = {"planar_rr": (0.0, 0.0, -1.2), "puma560": (0.0, 0.0, 0.0)}


def _segments(points: np.ndarray) -> np.ndarray:
    """Polyline (K, 3) as line segments (K-1, 2, 3)."""
    return np.stack([points[:-1], points[1:]], axis=1)


class ArmScene:
    """Scene nodes for one robot; ``target`` is a viser ClientHandle (or the server)."""

    def __init__(self, target: Any):
        self.target = target
        self.robot: str | None = None
        self._arm = self._ghost = None
        self._trails: list[Any] = []
        self._grid: Any = None

    def load(self, robot: str) -> None:
        if robot == self.robot:
            return
        self.clear()
        arm = load_arm(robot)
        self._kin = arm
        self._arm = ViserUrdf(self.target, arm.spec.urdf, root_node_name="/arm")
        self._ghost = ViserUrdf(self.target, arm.spec.urdf, root_node_name="/ghost", mesh_color_override=GHOST_COLOR)
        self.robot = robot
        self._grid = self.target.scene.add_grid("/grid", width=4.0, height=4.0, cell_size=0.25, position=GRID_AT[robot])
        q0 = np.array(arm.spec.q0)
        self.pose(q0, q0)
        camera = getattr(self.target, "camera", None)
        if camera is not None:
            position, look_at = CAMERAS[robot]
            camera.position, camera.look_at = position, look_at
            camera.up_direction = (0.0, 0.0, 1.0)

    def clear(self) -> None:
        with warnings.catch_warnings():  # ViserUrdf.remove() warns about its nested nodes
            warnings.simplefilter("ignore", UserWarning)
            for node in (self._arm, self._ghost):
                if node is not None:
                    node.remove()
            for trail in self._trails:
                trail.remove()
            if self._grid is not None:
                self._grid.remove()
                self._grid = None
        self._arm = self._ghost = None
        self._trails = []
        self.robot = None

    def pose(self, q: np.ndarray, q_ref: np.ndarray) -> None:
        """Show the arm at q and the ghost at q_ref (rad)."""
        if self._arm is not None:
            self._arm.update_cfg(np.asarray(q, dtype=float))
            self._ghost.update_cfg(np.asarray(q_ref, dtype=float))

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
