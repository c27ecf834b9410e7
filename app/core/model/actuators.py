"""What stands between the controller's torque and the arm: actuator limits, noise, friction.

Per joint j, with τ_cmd the controller's torque (eq. 11/13) and w the band-limited noise:

    τ_act = clip(τ_cmd, −L, L)        torque saturation at the URDF effort limit L (optional)
    τ_net = τ_act + w − f(q̇)         what the plant's forward dynamics receive (eq. 7)
    f(q̇)  = B·q̇ + tanh(q̇/v_s)·(Tc⁺ if q̇ ≥ 0 else |Tc⁻|)  joint friction (optional, PUMA 560)

The friction is Corke's PUMA 560 model (viscous B and direction-dependent Coulomb Tc, given on
the motor side and reflected through the gear ratio G: B·G², |G|·Tc), with the Coulomb step
smoothed over v_s (``smooth_velocity`` in ``robot.json``, 0.01 rad/s): a stiction model is out of
scope, and the smoothing keeps the fixed-step RK4 stable at dt = 1 ms (slope |G|·Tc/v_s / M_jj ≈
900 1/s at most, below RK4's limit 2.8/dt). The controller knows neither saturation nor friction.

The recorded ``tau_cmd`` of a run is τ_act (what the actuators deliver); ``tau`` is τ_act + w.
:class:`Actuation` holds the per-joint constants; its :meth:`applied` is the formula above on
floats, and :meth:`inline` the same formula as statements for the generated loop of
:mod:`app.core.sim.kernel.python` (a test checks that both give the same numbers).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .robots import RobotSpec


@dataclass(frozen=True)
class Actuation:
    """Saturation limits (N·m, or None) and friction constants (joint side, or None) of an arm."""

    limit: tuple[float, ...] | None = None
    viscous: tuple[float, ...] | None = None  # B·G², N·m·s/rad
    coulomb_pos: tuple[float, ...] | None = None  # |G|·Tc⁺, N·m (q̇ ≥ 0)
    coulomb_neg: tuple[float, ...] | None = None  # |G|·|Tc⁻|, N·m (q̇ < 0)
    smooth_velocity: float = 0.01  # v_s, rad/s

    @property
    def saturates(self) -> bool:
        return self.limit is not None

    @property
    def has_friction(self) -> bool:
        return self.viscous is not None

    def saturated(self, tau: float, j: int) -> float:
        """clip(τ, −L_j, L_j) (τ itself without limits)."""
        if self.limit is None:
            return tau
        lim = self.limit[j]
        return min(max(tau, -lim), lim)

    def friction(self, v: float, j: int) -> float:
        """f(q̇) of joint j, N·m (0 without friction)."""
        if self.viscous is None:
            return 0.0
        tc = self.coulomb_pos[j] if v >= 0.0 else self.coulomb_neg[j]  # type: ignore[index]
        return self.viscous[j] * v + math.tanh(v * (1.0 / self.smooth_velocity)) * tc

    def applied(self, tau: list[float], w: list[float], v: list[float]) -> tuple[list[float], list[float]]:
        """(τ_act, τ_net) per joint for commanded ``tau``, noise ``w`` and joint velocities ``v``."""
        act = [self.saturated(t, j) for j, t in enumerate(tau)]
        return act, [a + wj - self.friction(vj, j) for j, (a, wj, vj) in enumerate(zip(act, w, v))]

    def applied_arrays(self, tau: np.ndarray, w: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`applied` on arrays (runs, dof) (the batch engine)."""
        act = tau if self.limit is None else np.clip(tau, -np.array(self.limit), np.array(self.limit))
        net = act + w
        if self.viscous is not None:
            tc = np.where(v >= 0.0, np.array(self.coulomb_pos), np.array(self.coulomb_neg))
            net = net - (np.array(self.viscous) * v + np.tanh(v * (1.0 / self.smooth_velocity)) * tc)
        return act, net

    def inline(self) -> tuple[str, str, dict[str, float]]:
        """(saturation, net) statements with ``{j}`` for the kernel, and their constants: the first
        turns ``t_{j}`` (τ_cmd) into τ_act in place, the second sets ``ta[{j}]`` = τ_net from
        ``t_{j}``, ``w_{j}`` and the stage velocity ``{vel}_{j}``. Same arithmetic as :meth:`applied`."""
        consts: dict[str, float] = {}
        sat = ""
        if self.limit is not None:
            sat = "t_{j} = min(max(t_{j}, -lim_{j}), lim_{j})\n"
            consts.update({f"lim_{j}": x for j, x in enumerate(self.limit)})
        net = "ta[{j}] = t_{j} + w_{j}\n"
        if self.viscous is not None:
            net = (
                "fv_{j} = {vel}_{j}\n"
                "ta[{j}] = t_{j} + w_{j} - (fb_{j} * fv_{j} + tanh(fv_{j} * fs) * (fp_{j} if fv_{j} >= 0.0 else fn_{j}))\n"
            )
            consts.update({f"fb_{j}": x for j, x in enumerate(self.viscous)})
            consts.update({f"fp_{j}": x for j, x in enumerate(self.coulomb_pos)})  # type: ignore[arg-type]
            consts.update({f"fn_{j}": x for j, x in enumerate(self.coulomb_neg)})  # type: ignore[arg-type]
            consts["fs"] = 1.0 / self.smooth_velocity
        return sat, net, consts


def actuation(spec: RobotSpec, model_effort: tuple[float, ...], saturate: bool, friction: bool) -> Actuation:
    """The :class:`Actuation` of robot ``spec`` (``model_effort``: the URDF effort limits, N·m)."""
    limit = tuple(float(x) for x in model_effort) if saturate else None
    if not friction:
        return Actuation(limit=limit)
    f = spec.friction
    if f is None:
        raise ValueError(f"friction: {spec.name} has no friction model")
    gears = [float(g) for g in spec.raw["motor"]["G"]]
    return Actuation(
        limit=limit,
        viscous=tuple(float(b) * g * g for b, g in zip(f["B"], gears)),
        coulomb_pos=tuple(abs(g) * float(tc[0]) for tc, g in zip(f["Tc"], gears)),
        coulomb_neg=tuple(abs(g) * abs(float(tc[1])) for tc, g in zip(f["Tc"], gears)),
        smooth_velocity=float(f["smooth_velocity"]),
    )
