"""Tool kinematics of an arm: the tool's position, its Jacobian, forces on it, inverse kinematics.

With p(q) the world position (m) of the robot's end-effector frame (``robot.json``'s
``end_effector``) and J(q) = ∂p/∂q (m/rad, 3 × dof) the translational rows of Pinocchio's frame
Jacobian in ``LOCAL_WORLD_ALIGNED`` (world axes at the frame's origin):

* a force F (N, world axes) on the tool acts on the joints as τ_ext = J(q)ᵀ·F (N·m, virtual
  work: F·δp = F·J δq = τ_extᵀ δq) — :meth:`ToolKinematics.external_torque`;
* inverse kinematics of a target p* by damped least squares (Levenberg–Marquardt; Wampler 1986,
  Buss 2004 eq. 11), joint limits by clipping each iterate (:meth:`ToolKinematics.solve`):

      Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ (p* − p(q)),   q ← clip(q + Δq, q_min, q_max)

  λ = min(λ₀, |p* − p(q)|) (m) keeps the step bounded near singularities and for targets out of
  reach, where the iteration settles on the closest pose it can find (a least-squares point), and
  fades near the target (Gauss–Newton's fast finish). A target counts
  as reached when |p* − p(q)| ≤ :data:`TOLERANCE`; otherwise the result says how far it stayed.

Only positions: the tool's orientation is free (the 2-link arm has no other choice).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import Arm

TOLERANCE = 1e-4  # m: a target is reached within this distance
DAMPING = 1e-2  # λ₀ of the damped least squares, m
MAX_STEP = 0.5  # rad: the largest joint change of one iteration (the first steps far from p*)
ITERATIONS = 200  # per start
RESTARTS = 6  # further starts (the home pose, then random poses within the limits) if the first fails


@dataclass(frozen=True)
class IKResult:
    """A solution of :meth:`ToolKinematics.solve`: the joint angles (rad), the distance (m) left
    between the tool and the target, whether that is within :data:`TOLERANCE`, and a status."""

    q: np.ndarray
    error: float
    reached: bool
    status: str


class ToolKinematics:
    """p(q), J(q), τ_ext = JᵀF and inverse kinematics for one arm (its own Pinocchio ``Data``:
    one object per thread)."""

    def __init__(self, arm: Arm):
        self.model = arm.nominal.model  # the kinematics are the same in the nominal model and the plant
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(arm.spec.end_effector, pin.FrameType.BODY)
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.home = np.clip(np.array(arm.spec.home, dtype=float), self.lower, self.upper)

    def position(self, q: np.ndarray) -> np.ndarray:
        """p(q): the tool's world position, m."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.frame].translation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = ∂p/∂q, 3 × dof (m/rad): the translational rows of the frame Jacobian, LOCAL_WORLD_ALIGNED."""
        q = np.asarray(q, dtype=float)
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL_WORLD_ALIGNED)[:3].copy()

    def joint_axis(self, q: np.ndarray, joint: int) -> tuple[np.ndarray, np.ndarray]:
        """(origin, axis) of joint ``joint`` (0-based, in q's order) at q: the world position of
        its origin (m) and its unit rotation axis (world axes; a positive torque turns the arm
        beyond it about this axis, right-handed). ``ValueError`` for a joint that does not rotate."""
        q = np.asarray(q, dtype=float)
        ids = [i for i in range(1, self.model.njoints) if self.model.joints[i].idx_v == joint]
        if not ids:
            raise ValueError(f"joint: must be 1 to {self.model.nv}, got {joint + 1}")
        pin.computeJointJacobians(self.model, self.data, q)  # also the joints' placements (oMi)
        axis = pin.getJointJacobian(self.model, self.data, ids[0], pin.WORLD)[3:, joint]  # ω per unit q̇_j
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise ValueError(f"joint {joint + 1}: does not rotate (no axis)")
        return self.data.oMi[ids[0]].translation.copy(), axis / norm

    def external_torque(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """τ_ext = J(q)ᵀ·F, N·m, of a force F (N, world axes) on the tool at configuration q."""
        return self.jacobian(q).T @ np.asarray(force, dtype=float)

    def solve(self, target: np.ndarray, start: np.ndarray, seed: int = 0) -> IKResult:
        """Joint angles that put the tool at ``target`` (m), within the joint limits, by damped
        least squares from ``start`` (the nearest solution, for continuity), then from the home
        pose and random poses if that start does not reach it; the best found is returned."""
        target = np.asarray(target, dtype=float)
        rng = np.random.default_rng(seed)
        starts = [np.clip(np.asarray(start, dtype=float), self.lower, self.upper), self.home]
        best: tuple[float, np.ndarray] | None = None
        for attempt in range(RESTARTS + 1):
            if attempt >= len(starts):
                starts.append(rng.uniform(np.maximum(self.lower, -np.pi), np.minimum(self.upper, np.pi)))
            q, error = self._iterate(target, starts[attempt])
            if best is None or error < best[0]:
                best = (error, q)
            if error <= TOLERANCE:
                break
        error, q = best  # type: ignore[misc]
        if error <= TOLERANCE:
            return IKResult(q, error, True, f"target reached ({error * 1e3:.2g} mm)")
        return IKResult(q, error, False, f"target out of reach: the closest pose found leaves the tool {error:.3g} m from it")

    def _iterate(self, target: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Damped least-squares iterations from ``q``; (the last iterate, its distance to ``target``)."""
        error = np.inf
        for _ in range(ITERATIONS):
            residual = target - self.position(q)
            error = float(np.linalg.norm(residual))
            if error <= 0.01 * TOLERANCE:
                break
            J = self.jacobian(q)
            lam = min(DAMPING, error)  # less damping close to the target: Gauss–Newton's fast finish
            step = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(3), residual)
            biggest = float(np.max(np.abs(step)))
            if biggest > MAX_STEP:
                step *= MAX_STEP / biggest
            q_new = np.clip(q + step, self.lower, self.upper)
            if np.max(np.abs(q_new - q)) < 1e-12:  # stuck (at a limit or a least-squares point)
                break
            q = q_new
        return q, float(np.linalg.norm(target - self.position(q)))
