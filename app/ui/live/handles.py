"""Live mode's handles in the 3D view: the drag handle on the tool with its force arrow, a kick's
mark (an arc arrow about the kicked joint's axis) and the target handle.

GUI callbacks (the handles' ``async`` callbacks, in order on the event loop) only record the
newest position; the live loop (:mod:`app.ui.live.mode`) takes it at its next frame.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser.transforms as tf

from ...core import ToolKinematics
from ..views.scene import POSE_STEP, _segments
from ..views.callbacks import on

GRIP = 0.6  # the target handle's grip from the target, × the arm's reach: clear of the drag handle's gizmo (0.25 × reach)
PUSH_RGB = (198, 40, 40)  # the same red in the 3D view: the force arrow, a kick's mark
KICK_SHOWN = 0.6  # s (wall clock): a kick's mark stays at least this long, however short the kick (50 ms: 1½ frames)
KICK_ARC = 0.35  # × the arm's reach: the length of a kick's mark (at most a quarter circle)


@dataclass(frozen=True)
class KickMark:
    """A kick to mark in the 3D view: on ``joint`` (0-based), the sign of its torque, shown until
    the run's time ``end`` (s, when the kick stops acting) and at least until ``until``
    (``time.monotonic()``, :data:`KICK_SHOWN` after the click)."""

    joint: int
    sign: float
    end: float
    until: float


@dataclass(frozen=True)
class _KickNodes:
    sign: float
    radius: float  # m: the arc's, the tool's distance from the joint's axis when the mark appeared
    frame: Any  # on the joint's axis, its z along it, its x towards the tool: the others are its children
    arc: Any
    head: Any


class LiveScene:
    """The drag handle on the tool, the force arrow, the kicks' marks and the target handle (3D
    nodes of one tab)."""

    def __init__(self, target: Any, kinematics: ToolKinematics, q: np.ndarray):
        scene = target.scene
        tool = kinematics.position(q)
        reach = max(float(np.linalg.norm(tool)), 0.3)
        axes = _moving_axes(kinematics)
        common = dict(scale=0.25 * reach, disable_rotations=True, active_axes=axes, depth_test=False)
        # the target's grip sits beside the target (the dot), off the drag handle on the tool: on it,
        # the drag handle took every grab (issue 24) and the target could not be moved
        self.grip = _grip_offset(axes, GRIP * reach)
        self.drag = scene.add_transform_controls("/live/drag", position=tool, **common)
        self.target = scene.add_transform_controls("/live/target", position=tool + self.grip, visible=False, **common)
        self.dot = scene.add_icosphere("/live/target/dot", radius=0.02 * reach, color=(119, 104, 174), position=-self.grip)
        self.stem = scene.add_line_segments("/live/target/stem", np.array([[np.zeros(3), -self.grip]]), (119, 104, 174),
                                            thickness=2.0, thickness_units="screen")
        self.arrow = scene.add_arrows("/live/force", np.zeros((1, 2, 3)), colors=PUSH_RGB, shaft_radius=0.008 * reach,
                                      head_radius=0.02 * reach, head_length=0.05 * reach, visible=False)
        self.scene, self.reach = scene, reach
        self.kicks: dict[int, KickMark] = {}  # the kicks to mark, per joint (a new kick replaces its joint's): the tab's lock
        self.kick_nodes: dict[int, _KickNodes] = {}  # their nodes: the loop's thread only
        self.dragging = False
        self._held_at: np.ndarray | None = None  # where the drag handle was last sent while it follows the tool
        self.handle: np.ndarray | None = None  # where the drag handle is while dragged
        self.goal: np.ndarray | None = None  # a new target position, not yet taken
        self.goal_started = False  # the goal starts a target drag (marked on the plots)
        on(self.drag, self._dragged)
        on(self.target, self._targeted)

    async def _dragged(self, event: Any) -> None:  # on the event loop, in order: record only
        self.dragging = event.phase != "end"
        self.handle = np.array(event.target.position, dtype=float) if self.dragging else None

    async def _targeted(self, event: Any) -> None:
        self.goal = np.array(event.target.position, dtype=float) - self.grip  # the dot, not the grip
        self.goal_started = self.goal_started or event.phase == "start"

    def follow(self, tool: np.ndarray, force: np.ndarray, stiffness: float) -> None:
        """Keep the drag handle on the tool (unless dragged), sent only when the tool moved by a
        visible amount (:data:`~app.ui.views.scene.POSE_STEP` × the reach); the arrow shows F/K
        from the tool."""
        if not self.dragging:
            if self._held_at is None or np.max(np.abs(tool - self._held_at)) > POSE_STEP * self.reach:
                self.drag.position = tool
                self._held_at = np.array(tool, dtype=float)
            if self.arrow.visible:
                self.arrow.visible = False
            return
        self._held_at = None  # let go, it goes back to the tool at once
        if stiffness > 0:
            self.arrow.points = np.array([[tool, tool + force / stiffness]])
            self.arrow.visible = True

    def mark_kick(self, mark: KickMark) -> None:
        """Mark ``mark``'s kick (under the tab's lock), in place of an earlier one on its joint."""
        self.kicks[mark.joint] = mark

    def kicks_due(self, t: float, now: float) -> list[KickMark]:
        """The marks to show at the run's time ``t`` and the wall time ``now`` (under the tab's
        lock): a kick's mark stays while the kick acts and until its ``until``; the others go."""
        self.kicks = {j: m for j, m in self.kicks.items() if t < m.end or now < m.until}
        return list(self.kicks.values())

    def show_kicks(self, marks: list[tuple[KickMark, np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Draw each (mark, joint origin, joint axis, tool position): an arc arrow from the tool
        along its circle about the joint's axis, the way the torque turns the arm (on the
        outside of the arm, where a mark at the joint would hide in its links); a tool on the
        axis gets a small circle about the joint. Remove the marks no longer due."""
        due = {mark.joint for mark, *_ in marks}
        for joint in [j for j in self.kick_nodes if j not in due]:
            self._remove_kick(joint)
        for mark, origin, axis, tool in marks:
            center = origin + axis * float(axis @ (tool - origin))  # the point of the axis nearest the tool
            radius = float(np.linalg.norm(tool - center))
            if radius < 0.05 * self.reach:
                center, radius = origin, 0.15 * self.reach
            nodes = self.kick_nodes.get(mark.joint)
            fresh = nodes is None or nodes.sign != mark.sign
            if fresh:
                self._remove_kick(mark.joint)
                nodes = self._kick_nodes(mark.joint, mark.sign, radius)
            nodes.frame.position, nodes.frame.wxyz = center, _joint_frame(axis, tool - center)
            if fresh:  # listed once placed (a reader of the list never sees a mark at the origin)
                self.kick_nodes[mark.joint] = nodes

    def _kick_nodes(self, joint: int, sign: float, r: float) -> _KickNodes:
        """A kick's mark of radius ``r`` in its frame (z: the joint's axis, x: towards the tool)."""
        name = f"/live/kick/{joint}"
        angle = sign * np.linspace(0.0, min(0.5 * np.pi, KICK_ARC * self.reach / r), 17)
        arc = r * np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
        tangent = sign * np.array([-np.sin(angle[-1]), np.cos(angle[-1]), 0.0])
        h = 0.08 * self.reach  # the head's length
        frame = self.scene.add_frame(name, show_axes=False)
        return _KickNodes(
            sign, r, frame,
            self.scene.add_line_segments(f"{name}/arc", _segments(arc), PUSH_RGB, thickness=4.0, thickness_units="screen"),
            self.scene.add_arrows(f"{name}/head", np.array([[arc[-1], arc[-1] + h * tangent]]), colors=PUSH_RGB,
                                  shaft_radius=0.1 * h, head_radius=0.4 * h, head_length=0.8 * h))

    def _remove_kick(self, joint: int) -> None:
        nodes = self.kick_nodes.pop(joint, None)
        if nodes is not None and not nodes.frame._impl.removed:
            with contextlib.suppress(Exception):
                nodes.frame.remove()  # and its children

    def remove(self) -> None:
        for joint in list(self.kick_nodes):
            self._remove_kick(joint)
        for node in (self.dot, self.stem, self.target, self.drag, self.arrow):
            if not node._impl.removed:  # (scenes sharing one scene API replace each other's nodes)
                with contextlib.suppress(Exception):
                    node.remove()


def _joint_frame(axis: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """The wxyz of a frame whose z is ``axis`` (unit) and whose x points along ``towards``
    (projected off the axis; any perpendicular if it lies on the axis)."""
    x = towards - axis * float(axis @ towards)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(axis, np.eye(3)[int(np.argmin(np.abs(axis)))])
    x /= np.linalg.norm(x)
    return tf.SO3.from_matrix(np.stack([x, np.cross(axis, x), axis], axis=1)).wxyz


def _grip_offset(axes: tuple[bool, bool, bool], length: float) -> np.ndarray:
    """From the target to its grip: ``length`` along the highest world axis the tool moves along
    (up, for an arm that moves in z), so the grip stays in the plane of a planar arm."""
    offset = np.zeros(3)
    offset[max(i for i, moving in enumerate(axes) if moving)] = length
    return offset


def _moving_axes(kin: ToolKinematics) -> tuple[bool, bool, bool]:
    """The world axes the tool can move along (the 2-link arm: its plane), from J at a few poses."""
    rng = np.random.default_rng(0)
    reach = np.zeros(3)
    for _ in range(4):
        q = rng.uniform(np.maximum(kin.lower, -np.pi), np.minimum(kin.upper, np.pi))
        reach += np.abs(kin.jacobian(q)).sum(axis=1)
    return tuple(bool(r > 1e-9) for r in reach)  # type: ignore[return-value]
