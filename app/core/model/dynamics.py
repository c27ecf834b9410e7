"""Arm dynamics M(q)q̈ + C(q,q̇)q̇ + G(q) = τ (paper eq. 7) evaluated by Pinocchio.

:func:`load_arm` builds, from a robot's URDF and its ``robot.json``:

* ``arm.nominal``: the model the controller believes (nominal masses, paper Table III);
* ``arm.plant(uncertainty=u)``: the "true" arm the simulation integrates, with the paper's
  bounded uncertainty scaled by ``u >= 0`` (``u = 1`` is the paper, ``u = 0`` the true
  parameters without the load):

  - ``planar_load`` (eq. 17): link 2 carries a load, its mass becomes
    m2 + Δm2(q) with Δm2 = u·0.5·max(0, sin q2) kg, its centre of mass moves out by
    Δl2 = u·0.25 m and it gains ΔI2 = u·0.5 kg·m² about its centre of mass (isotropic; only
    the component about the joint axis acts in the plane). Δm2 depends on q2, so the plant
    re-reads its parameters at every state it is evaluated at ("parameters frozen at the
    current state"; the ∂m/∂q terms of a true variable-mass system are not modelled).
    sin q2 < 0 would make the load negative; it is clamped at 0 so that (17)'s 0 ≤ Δm2 holds.
  - ``diagonal_inertia`` (eq. 19): M(q) + u·diag(add), i.e. extra armature.
  - ``payload`` (the example-robot-data arms): a payload of u·m kg at the tool and every
    link's mass and inertia ×(1 + 0.1·u).

Units: rad, rad/s, rad/s², N·m, kg·m². Each :class:`ArmDynamics` owns its Pinocchio ``Data``:
one per thread; :func:`load_arm` returns fresh objects on every call.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .actuators import Actuation, actuation
from .robots import RobotSpec, robot_spec
from .trajectory import ExpTrajectory


@lru_cache(maxsize=None)
def _urdf_model(name: str) -> pin.Model:
    spec = robot_spec(name)
    text = spec.urdf.read_text()
    for joint in spec.locked_joints:  # grippers are locked at 0: a fixed joint, merged into the parent
        text, count = re.subn(rf'(<joint\s+name="{re.escape(joint)}"\s+type=")\w+(")', r"\1fixed\2", text)
        if count != 1:
            raise RuntimeError(f"{spec.urdf}: cannot lock joint {joint!r}")
    model = pin.buildModelFromXML(text)
    names = tuple(model.names[i] for i in range(1, model.njoints))
    if names != spec.joints:
        raise RuntimeError(f"{spec.urdf}: joints {names} differ from robot.json {spec.joints}")
    return model


def _joint_of_link(model: pin.Model, link: str) -> int:
    return model.frames[model.getFrameId(link, pin.FrameType.BODY)].parentJoint


class ArmDynamics:
    """Rigid-body terms of one arm model (Pinocchio ``Model`` + its own ``Data``).

    ``state_hook(q)``, if given, updates state-dependent parameters before each evaluation
    (the plant of eq. 17: a :class:`VaryingMass`); it accepts an array or a list of floats. All methods take and return NumPy arrays of length ``dof``.
    """

    def __init__(self, model: pin.Model, state_hook: VaryingMass | None = None):
        self.model = model
        self.data = model.createData()
        self.state_hook = state_hook

    @property
    def dof(self) -> int:
        return self.model.nv

    def _at(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if self.state_hook is not None:
            self.state_hook(q)
        return q

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), kg·m², including the armature (rotor inertia) on the diagonal (CRBA)."""
        q = self._at(q)
        M = pin.crba(self.model, self.data, q).copy()
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇), the Christoffel-symbol Coriolis/centrifugal matrix (Ṁ − 2C is skew)."""
        q = self._at(q)
        return pin.computeCoriolisMatrix(self.model, self.data, q, np.asarray(v, float)).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), N·m (gravity 9.81 m/s² along −z)."""
        q = self._at(q)
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇)q̇ + G(q), N·m."""
        q = self._at(q)
        return pin.nonLinearEffects(self.model, self.data, q, np.asarray(v, float)).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M(q)a + C(q, q̇)q̇ + G(q) (RNEA), N·m."""
        q = self._at(q)
        return pin.rnea(self.model, self.data, q, np.asarray(v, float), np.asarray(a, float))

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M(q)⁻¹(τ − C(q, q̇)q̇ − G(q)) (ABA), rad/s²."""
        q = self._at(q)
        return pin.aba(self.model, self.data, q, np.asarray(v, float), np.asarray(tau, float))


UNCERTAIN = {  # the parameters each uncertainty kind scales (uncertainty_mix has one entry each)
    "planar_load": ("Δm2", "Δl2", "ΔI2"),
    "diagonal_inertia": ("Δa11", "Δa22", "Δa33"),
    "payload": ("payload", "scaling"),
}


def uncertain_parameters(spec: RobotSpec) -> tuple[str, ...]:
    return UNCERTAIN[spec.uncertainty["kind"]]


def _planar_load(model: pin.Model, spec: RobotSpec, u: tuple[float, float, float]) -> "VaryingMass":
    """Apply eq. (17), each bound scaled by its entry of ``u``; return the hook that sets Δm2(q)."""
    unc = spec.uncertainty
    u_m, u_l, u_i = u
    jid = _joint_of_link(model, unc["link"])
    base = model.inertias[jid]
    lever = np.array(base.lever)
    length = float(np.linalg.norm(lever))
    m_true = float(base.mass)
    new_lever = lever * (length + u_l * float(unc["dl"])) / length
    model.inertias[jid] = pin.Inertia(m_true, new_lever, np.array(base.inertia) + u_i * float(unc["dI"]) * np.eye(3))
    return VaryingMass(model.inertias[jid], jid, m_true, u_m * float(unc["dm_amplitude"]), int(unc["sin_joint"]))


class VaryingMass:
    """Eq. (17)'s state-dependent load: body mass m(q) = m + a·max(0, sin q[i]) (kg), with the
    body's centre of mass and rotational inertia fixed.

    Called with ``q`` (rad), it sets m(q) in place on ``inertia`` (a reference into the plant's
    model: that of joint ``joint``) before an evaluation. :meth:`masses` gives m(q) for many states at once, for batch
    code (:mod:`app.core.sim.batch`) that sets the mass run by run itself."""

    __slots__ = ("inertia", "joint", "mass", "amplitude", "index")

    def __init__(self, inertia: pin.Inertia, joint: int, mass: float, amplitude: float, index: int):
        self.inertia, self.joint, self.mass, self.amplitude, self.index = inertia, joint, mass, amplitude, index
        self(np.zeros(index + 1))

    def __call__(self, q: np.ndarray) -> None:
        self.inertia.mass = self.mass + self.amplitude * max(0.0, math.sin(q[self.index]))

    def masses(self, Q: np.ndarray) -> np.ndarray:
        """m(q) of each row of ``Q`` (runs, nq), kg."""
        return self.mass + self.amplitude * np.maximum(0.0, np.sin(Q[:, self.index]))


def _payload(model: pin.Model, spec: RobotSpec, u: tuple[float, float]) -> None:
    """Plant of the example-robot-data arms: a point payload of u0·mass kg at ``link`` (offset in
    its frame, m) and every body's mass and rotational inertia scaled by (1 + scale·u1)."""
    unc = spec.uncertainty
    u_load, u_scale = u
    grow = 1.0 + u_scale * float(unc["scale"])
    for i in range(1, model.njoints):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(body.mass * grow, np.array(body.lever), np.array(body.inertia) * grow)
    frame = model.frames[model.getFrameId(unc["link"], pin.FrameType.BODY)]
    lever = frame.placement.act(np.array(unc["offset"], dtype=float))
    load = pin.Inertia(u_load * float(unc["mass"]), lever, np.zeros((3, 3)))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + load


@dataclass(frozen=True)
class Limits:
    """Per-joint effort (N·m) and velocity (rad/s) limits of the arm's URDF."""

    effort: tuple[float, ...]
    velocity: tuple[float, ...]


@dataclass
class Arm:
    """A robot resolved from its name once (:func:`load_arm`): its spec, the controller's nominal
    model, the URDF's limits, the reference (eq. 16/18 or the arm's) and factories for the plant
    and the actuators. A run carries it (:func:`app.core.sim.setup.prepare`)."""

    spec: RobotSpec
    nominal: ArmDynamics
    limits: Limits
    reference: ExpTrajectory

    @property
    def dof(self) -> int:
        return self.spec.dof

    def actuation(self, saturate: bool, friction: bool) -> Actuation:
        """The actuators between controller and plant: saturation at the effort limits, friction."""
        return actuation(self.spec, self.limits.effort, saturate, friction)

    def end_effector_positions(self, qs: np.ndarray) -> np.ndarray:
        """World position (m) of the robot's end-effector frame for each row of ``qs`` (K, dof)."""
        model = self.nominal.model
        data = model.createData()
        fid = model.getFrameId(self.spec.end_effector, pin.FrameType.BODY)
        out = np.empty((len(qs), 3))
        for k, q in enumerate(np.asarray(qs, dtype=float)):
            pin.framesForwardKinematics(model, data, q)
            out[k] = data.oMf[fid].translation
        return out

    def feedforward(self, t: np.ndarray) -> np.ndarray:
        """τ_ff(t) = M̂(q_d)q̈_d + Ĉ(q_d, q̇_d)q̇_d + Ĝ(q_d), N·m, rows (len(t), dof): the nominal
        inverse dynamics (RNEA on the controller's model, armature included) along the reference
        eq. (16)/(18), what a law commands at e = ė = 0 (the effort metrics' feed-forward,
        :mod:`app.core.sim.metrics`)."""
        qd, vd, ad = self.reference(np.asarray(t, dtype=float))
        model = self.nominal.model
        pool = pin.ModelPool(model, 1)  # one call for every sample (C++), not one per sample
        return pin.rneaInParallel(1, pool, qd.T.copy(), vd.T.copy(), ad.T.copy()).T.copy()

    def plant(self, uncertainty: float = 1.0, mix: tuple[float, ...] | None = None) -> ArmDynamics:
        """The true arm with the paper's uncertainty scaled by ``uncertainty`` (≥ 0); ``mix``
        (one factor in [0, 1] per :func:`uncertain_parameters`, default all 1) says how far
        towards its bound each uncertain parameter goes (Monte Carlo: which bounds are hit)."""
        u = float(uncertainty)
        if not (u >= 0.0 and math.isfinite(u)):
            raise ValueError(f"uncertainty: must be a finite number >= 0, got {uncertainty!r}")
        names = uncertain_parameters(self.spec)
        mix = (1.0,) * len(names) if mix is None else tuple(float(x) for x in mix)
        if len(mix) != len(names):
            raise ValueError(f"uncertainty_mix: must have {len(names)} entries ({', '.join(names)}), got {len(mix)}")
        us = tuple(u * x for x in mix)
        model = _urdf_model(self.spec.name).copy()
        model.armature = np.array(self.spec.armature)
        kind = self.spec.uncertainty["kind"]
        if kind == "planar_load":
            return ArmDynamics(model, _planar_load(model, self.spec, us))
        if kind == "payload":
            _payload(model, self.spec, us)
            return ArmDynamics(model)
        if kind == "diagonal_inertia":
            model.armature = model.armature + np.array(us) * np.array(self.spec.uncertainty["add"], dtype=float)
            return ArmDynamics(model)
        raise RuntimeError(f"{self.spec.name}: unknown uncertainty kind {kind!r}")


def nominal_model(spec: RobotSpec) -> pin.Model:
    """The URDF model with the nominal masses of ``robot.json`` and the armature."""
    model = _urdf_model(spec.name).copy()
    model.armature = np.array(spec.armature)
    for link, mass in spec.nominal_mass.items():
        model.inertias[_joint_of_link(model, link)].mass = mass
    return model


@lru_cache(maxsize=None)
def joint_limits(name: str) -> Limits:
    """The effort (N·m) and velocity (rad/s) limits of robot ``name``'s joints (its URDF)."""
    model = _urdf_model(robot_spec(name).name)
    return Limits(tuple(float(x) for x in model.effortLimit), tuple(float(x) for x in model.velocityLimit))


def load_arm(name: str) -> Arm:
    """Fresh :class:`Arm` for one of the known robots (``ValueError`` for an unknown name): the one
    place where a robot's name becomes its models."""
    spec = robot_spec(name)
    return Arm(spec=spec, nominal=ArmDynamics(nominal_model(spec)), limits=joint_limits(name),
               reference=ExpTrajectory.from_spec(spec))
