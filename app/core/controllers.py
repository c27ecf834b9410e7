"""Controllers: each maps the state and the reference to a commanded joint acceleration a_cmd.

All laws are inverse-dynamics laws on the *nominal* model: the simulator applies
τ = M̂(q)·a_cmd + Ĉ(q, q̇)q̇ + Ĝ(q) = RNEA_nominal(q, q̇, a_cmd), which is the form of the paper's
(11) and (13). With e = q − q_d, ė = q̇ − q̇_d (per joint, rad and rad/s):

* :class:`ContinuousTSM` — surface (8) σ = e + b·sig(ė)^γ, reaching law (12) σ̇ = −k1σ − k2·sig(σ)^ρ,
  torque (13) *as corrected* (NOTES.md, print error 1): the paper prints |ė|^(2−γ), but only the
  sign-preserving sig(ė)^(2−γ) makes σ̇ = −bγ|ė|^(γ−1)·(k1σ + k2·sig(σ)^ρ) (the form of eq. 14):
  a_cmd = q̈_d − k1σ − k2·sig(σ)^ρ − sig(ė)^(2−γ)/(bγ).
* :class:`DiscontinuousTSM` — same surface, reaching law (10) generalised to
  σ̇ = −k1σ − k2·sw(σ) with sw = sign (eq. 10 when k1 = 0) or the boundary layer sat(σ/Δ) of §4.1;
  torque (11) corrected the same way. It is the ρ → 0 limit of the continuous law.
* :class:`ConventionalSMC` — linear surface s = ė + λe, ṡ = −k1·s − k2·sat(s/Δ) (or sign):
  a_cmd = q̈_d − λė − k1·s − k2·sw(s). Its sliding phase is exponential (no finite time).
* :class:`ComputedTorquePD` — a_cmd = q̈_d − kd·ė − kp·e; its "σ" is recorded as ė + (kp/kd)·e.

``b`` is β for the ``printed`` convention σ = e + β·sig(ė)^γ and β⁻¹ for the ``inverse`` one,
σ = e + β⁻¹·sig(ė)^γ (Feng, Yu & Man 2002; NOTES.md, print error 3).

Each formula is written once as a ``*_accel`` function that works on Python floats (one joint;
:meth:`law` evaluates it joint by joint) and on NumPy arrays (the batch engine of
:mod:`app.core.batch`). The single-run hot loop (:mod:`app.core.kernel`) is generated code; each
controller hands it an :class:`Inline`: per-joint statements that call its ``*_accel``, except the
continuous TSM, whose statements spell out :func:`tsm_accel` (a function call per joint costs as
much as a Pinocchio call); a test checks that they give exactly the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import copysign
from typing import Any, Protocol, Sequence

Vec = Sequence[float]


def sig(x: float, p: float) -> float:
    """sig(x)^p = |x|^p·sign(x), the sign-preserving power of the paper's notation."""
    return copysign(abs(x) ** p, x)


def sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def sat(x: float) -> float:
    """sat(x) = x for |x| ≤ 1, else sign(x)."""
    return x if -1.0 <= x <= 1.0 else sign(x)


@dataclass(frozen=True)
class Inline:
    """A control law as per-joint statements for the generated loop of :mod:`app.core.kernel`.

    ``code`` is formatted with ``j`` = 0 … dof−1; it reads ``e_{j}`` = e, ``d_{j}`` = ė and ``A_{j}``
    = q̈_d and must set ``a_{j}`` (a_cmd, rad/s²) and ``s_{j}`` (σ). Its other names are the
    constants: ``joint`` maps a name to its per-joint values (bound as ``name_{j}``), ``shared``
    maps a name to one value for all joints.
    """

    code: str
    joint: dict[str, Sequence[Any]] = field(default_factory=dict)
    shared: dict[str, Any] = field(default_factory=dict)


def _calls(accel, *gains: Sequence[Any]) -> Inline:
    """The generic :class:`Inline`: ``a, s = accel(e, ė, q̈d, *gains of the joint)``."""
    return Inline("a_{j}, s_{j} = accel(e_{j}, d_{j}, A_{j}, *G_{j})\n", {"G": list(zip(*gains))}, {"accel": accel})


class Controller(Protocol):
    def law(self, q: Vec, v: Vec, qd: Vec, vd: Vec, ad: Vec) -> tuple[list[float], list[float]]:
        """(a_cmd in rad/s², σ) per joint for state (q, q̇) and reference (q_d, q̇_d, q̈_d)."""
        ...

    def inline(self) -> Inline:
        """The same law as statements for the generated hot loop."""
        ...


# ---- the laws, written once -----------------------------------------------------------------
# Each ``*_accel`` works on Python floats (one joint, the single-run hot loop) and on NumPy arrays
# (many runs at once, app.core.batch): pass math.copysign / sign / sat or their NumPy versions.


def tsm_accel(e, ed, add, b, c, k1, k2, gamma, rho, copysign=copysign):
    """Continuous TSM: σ = e + b·sig(ė)^γ (8); a = q̈d − k1σ − k2·sig(σ)^ρ − c·sig(ė)^(2−γ),
    c = 1/(bγ) ((12)-(13) corrected). Returns (a, σ)."""
    m = abs(ed)
    s = e + b * copysign(m**gamma, ed)
    return add - k1 * s - k2 * copysign(abs(s) ** rho, s) - c * copysign(m ** (2.0 - gamma), ed), s


def tsm_switching_accel(e, ed, add, b, c, k1, k2, gamma, w, copysign=copysign):
    """Discontinuous TSM: same σ (8); a = q̈d − k1σ − k2·w(σ) − c·sig(ė)^(2−γ) ((10)-(11) corrected),
    w = sign or sat(σ/Δ) (a function of σ). Returns (a, σ)."""
    m = abs(ed)
    s = e + b * copysign(m**gamma, ed)
    return add - k1 * s - k2 * w(s) - c * copysign(m ** (2.0 - gamma), ed), s


def smc_accel(e, ed, add, lam, k1, k2, w):
    """Conventional SMC: s = ė + λe; a = q̈d − λė − k1·s − k2·w(s). Returns (a, s)."""
    s = ed + lam * e
    return add - lam * ed - k1 * s - k2 * w(s), s


def ctc_accel(e, ed, add, kp, kd):
    """Computed torque PD: a = q̈d − kd·ė − kp·e; "σ" = ė + (kp/kd)·e. Returns (a, σ)."""
    return add - kd * ed - kp * e, ed + (kp / kd) * e


def _per_joint(accel, q, v, qd, vd, ad, *gains):
    """Evaluate ``accel`` joint by joint on floats: ([a_i], [σ_i])."""
    acc, sigma = [], []
    for qi, vi, qdi, vdi, adi, *g in zip(q, v, qd, vd, ad, *gains):
        a, s = accel(qi - qdi, vi - vdi, adi, *g)
        acc.append(a)
        sigma.append(s)
    return acc, sigma


class ContinuousTSM:
    """Continuous terminal sliding mode control, eqs. (8), (12), (13) (corrected)."""

    def __init__(self, b: Vec, gamma: float, k1: Vec, k2: Vec, rho: float):
        self.b, self.gamma, self.k1, self.k2, self.rho = tuple(b), gamma, tuple(k1), tuple(k2), rho
        self.c = tuple(1.0 / (bi * gamma) for bi in b)  # β⁻¹γ⁻¹ of (13) for the printed convention

    def law(self, q, v, qd, vd, ad):
        n = len(self.b)
        return _per_joint(tsm_accel, q, v, qd, vd, ad, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.rho,) * n)

    def inline(self) -> Inline:
        # tsm_accel spelled out (same expressions, same order: bit-identical results)
        code = (
            "m_{j} = abs(d_{j})\n"
            "s_{j} = e_{j} + b_{j} * copysign(m_{j} ** gamma, d_{j})\n"  # (8)
            "a_{j} = A_{j} - k1_{j} * s_{j} - k2_{j} * copysign(abs(s_{j}) ** rho, s_{j}) - c_{j} * copysign(m_{j} ** g2, d_{j})\n"  # (13)
        )
        joint = {"b": self.b, "c": self.c, "k1": self.k1, "k2": self.k2}
        return Inline(code, joint, {"gamma": self.gamma, "g2": 2.0 - self.gamma, "rho": self.rho, "copysign": copysign})


class DiscontinuousTSM:
    """Discontinuous TSM, eqs. (8), (10), (11) (corrected), switching by sign or sat(σ/Δ)."""

    def __init__(self, b: Vec, gamma: float, k1: Vec, k2: Vec, switching: str, boundary: float):
        self.b, self.gamma, self.k1, self.k2 = tuple(b), gamma, tuple(k1), tuple(k2)
        self.c = tuple(1.0 / (bi * gamma) for bi in b)
        inv = 1.0 / boundary
        self.w = sign if switching == "sign" else (lambda s: sat(s * inv))

    def law(self, q, v, qd, vd, ad):
        n = len(self.b)
        return _per_joint(tsm_switching_accel, q, v, qd, vd, ad, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.w,) * n)

    def inline(self) -> Inline:
        n = len(self.b)
        return _calls(tsm_switching_accel, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.w,) * n)


class ConventionalSMC:
    """Conventional SMC: s = ė + λe, ṡ = −k1·s − k2·sw(s) (sw = sat(s/Δ) or sign)."""

    def __init__(self, lam: Vec, k1: Vec, k2: Vec, switching: str, boundary: float):
        self.lam, self.k1, self.k2 = tuple(lam), tuple(k1), tuple(k2)
        inv = 1.0 / boundary
        self.w = sign if switching == "sign" else (lambda s: sat(s * inv))

    def law(self, q, v, qd, vd, ad):
        return _per_joint(smc_accel, q, v, qd, vd, ad, self.lam, self.k1, self.k2, (self.w,) * len(self.lam))

    def inline(self) -> Inline:
        return _calls(smc_accel, self.lam, self.k1, self.k2, (self.w,) * len(self.lam))


class ComputedTorquePD:
    """Computed-torque PD: a_cmd = q̈_d − kd·ė − kp·e (linear, exponential error decay)."""

    def __init__(self, kp: Vec, kd: Vec):
        self.kp, self.kd = tuple(kp), tuple(kd)

    def law(self, q, v, qd, vd, ad):
        return _per_joint(ctc_accel, q, v, qd, vd, ad, self.kp, self.kd)

    def inline(self) -> Inline:
        return _calls(ctc_accel, self.kp, self.kd)


CONTROLLERS: dict[str, str] = {
    "tsm": "continuous TSM (eq. 12-13)",
    "tsm_discontinuous": "discontinuous TSM (eq. 10-11)",
    "smc": "conventional SMC (linear surface)",
    "ctc": "computed torque PD",
}
