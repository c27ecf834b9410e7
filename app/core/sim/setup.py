"""What one run is made of, resolved once from its scenario: :func:`prepare` gives the
:class:`Setup` that the fixed-step simulator, the batch engine, the accurate integrator and live
mode carry down (the arm and its models, the plant with the scenario's uncertainty, the
actuators, the controller, the noise sequences).

This is the one place where a run turns its robot's name into models (:func:`~app.core.model.dynamics.load_arm`);
the modules below it are handed what they need.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.laws import ComputedTorquePD, ContinuousTSM, Controller, ConventionalSMC, DiscontinuousTSM, SuperTwisting, sig
from ..model.actuators import Actuation
from ..model.dynamics import Arm, ArmDynamics, Limits, load_arm
from ..model.noise import band_limited_noise, measurement_noise
from ..model.trajectory import ExpTrajectory
from ..scenario.definition import Scenario


def make_controller(sc: Scenario, power: Callable[[float, float], float] = sig) -> Controller:
    """The controller object of ``sc.controller`` with the scenario's gains; ``power`` is the
    sig(x)^p of the TSM, switching and super-twisting laws (exact; regularised in
    :mod:`app.core.sim.accurate`)."""
    if sc.controller == "tsm":
        return ContinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.rho, power)  # type: ignore[arg-type]
    if sc.controller == "tsm_discontinuous":
        return DiscontinuousTSM(sc.b, sc.gamma, sc.k1, sc.k2, sc.switching, sc.boundary, power)  # type: ignore[arg-type]
    if sc.controller == "smc":
        return ConventionalSMC(sc.lam, sc.k1, sc.k2, sc.switching, sc.boundary, power)  # type: ignore[arg-type]
    if sc.controller == "sta":
        return SuperTwisting(sc.lam, sc.sta_alpha, sc.sta_beta, power)  # type: ignore[arg-type]
    return ComputedTorquePD(sc.kp, sc.kd)  # type: ignore[arg-type]


_FEEDFORWARD: dict[tuple[str, float, int], np.ndarray] = {}  # (robot, dt, samples) -> τ_ff rows (Setup.feedforward)


@dataclass
class Setup:
    """Everything a run of ``scenario`` is made of, built once by :func:`prepare`."""

    scenario: Scenario
    arm: Arm  # spec, nominal model (the controller's), limits, reference
    plant: ArmDynamics  # the true arm the run integrates (eq. 17/19/payload scaled by u)
    controller: Controller
    noise: np.ndarray  # (samples, dof), the torque noise held over [k·Ts, (k+1)·Ts)
    actuation: Actuation
    measurement: np.ndarray | None  # (controller samples, dof) of q noise, sampled mode with measurement
    filter_gains: tuple[float, float]  # (α, (1 − α)/T_s) of the filtered velocity

    @property
    def nominal(self) -> ArmDynamics:
        return self.arm.nominal

    @property
    def reference(self) -> ExpTrajectory:
        return self.arm.reference

    def feedforward(self, count: int | None = None) -> np.ndarray:
        """τ_ff(t_k) on the run's grid t_k = k·dt, k < ``count`` (default: the whole run, steps + 1),
        N·m (:meth:`~app.core.model.dynamics.Arm.feedforward`): the same for every run of the robot
        at that step, so kept (read-only) for the next."""
        steps = self.steps + 1
        key = (self.arm.spec.name, float(self.scenario.dt), steps)
        rows = _FEEDFORWARD.get(key)
        if rows is None:
            rows = self.arm.feedforward(np.arange(steps) * self.scenario.dt)
            rows.flags.writeable = False
            while len(_FEEDFORWARD) >= 8:
                _FEEDFORWARD.pop(next(iter(_FEEDFORWARD)), None)
            _FEEDFORWARD[key] = rows
        return rows if count is None else rows[:count]

    @property
    def limits(self) -> Limits:
        return self.arm.limits

    @property
    def steps(self) -> int:
        return int(round(self.scenario.duration / self.scenario.dt))

    @property
    def measured(self) -> str:
        """"" (the controller sees the true state), "exact" (noisy q, true q̇) or "filtered"."""
        return "" if self.measurement is None else self.scenario.velocity


def prepare(sc: Scenario, power: Callable[[float, float], float] = sig, arm: Arm | None = None) -> Setup:
    """The models, reference, controller, noise sequences and actuators of one run of ``sc``;
    ``arm`` (that of ``sc.robot``, owned by the caller's thread) saves loading it again."""
    arm = load_arm(sc.robot) if arm is None else arm
    if arm.spec.name != sc.robot:
        raise ValueError(f"arm: the scenario runs {sc.robot}, the arm given is {arm.spec.name}")
    plant = arm.plant(sc.uncertainty, sc.uncertainty_mix) if sc.plant == "true" else ArmDynamics(arm.nominal.model.copy())
    n = sc.dof
    measurement, gains = None, (0.0, 0.0)
    if sc.control != "continuous" and (sc.q_noise > 0.0 or sc.velocity == "filtered"):
        samples = int(round(sc.duration * float(sc.control))) + 2
        measurement = measurement_noise(sc.q_noise, samples, n, sc.seed)
        period = 1.0 / float(sc.control)
        alpha = math.exp(-2.0 * math.pi * sc.velocity_cutoff * period)
        gains = (alpha, (1.0 - alpha) / period)
    return Setup(
        scenario=sc,
        arm=arm,
        plant=plant,
        controller=make_controller(sc, power),
        noise=band_limited_noise(sc.noise_power, sc.noise_sample_time, sc.duration, n, sc.seed),
        actuation=arm.actuation(bool(sc.saturate), sc.friction),
        measurement=measurement,
        filter_gains=gains,
    )
