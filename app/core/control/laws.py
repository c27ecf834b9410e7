"""Controllers: each maps the state and the reference to a commanded joint acceleration a_cmd.

All laws are inverse-dynamics laws on the *nominal* model: the simulator applies
τ = M̂(q)·a_cmd + Ĉ(q, q̇)q̇ + Ĝ(q) = RNEA_nominal(q, q̇, a_cmd), which is the form of the paper's
(11) and (13). With e = q − q_d, ė = q̇ − q̇_d (per joint, rad and rad/s):

* :class:`ContinuousTSM` — surface (8) σ = e + b·sig(ė)^γ, reaching law (12) σ̇ = −k1σ − k2·sig(σ)^ρ,
  torque (13) *as corrected* (docs/paper-notes.md, print error 1): the paper prints |ė|^(2−γ), but only the
  sign-preserving sig(ė)^(2−γ) makes σ̇ = −bγ|ė|^(γ−1)·(k1σ + k2·sig(σ)^ρ) (the form of eq. 14):
  a_cmd = q̈_d − k1σ − k2·sig(σ)^ρ − sig(ė)^(2−γ)/(bγ).
* :class:`DiscontinuousTSM` — same surface, reaching law (10) generalised to
  σ̇ = −k1σ − k2·sw(σ) with sw = sign (eq. 10 when k1 = 0) or the boundary layer sat(σ/Δ) of §4.1;
  torque (11) corrected the same way. It is the ρ → 0 limit of the continuous law.
* :class:`ConventionalSMC` — linear surface s = ė + λe, ṡ = −k1·s − k2·sat(s/Δ) (or sign):
  a_cmd = q̈_d − λė − k1·s − k2·sw(s). Its sliding phase is exponential (no finite time).
* :class:`ComputedTorquePD` — a_cmd = q̈_d − kd·ė − kp·e; its "σ" is recorded as ė + (kp/kd)·e.

``b`` is β for the ``printed`` convention σ = e + β·sig(ė)^γ and β⁻¹ for the ``inverse`` one,
σ = e + β⁻¹·sig(ė)^γ (Feng, Yu & Man 2002; docs/paper-notes.md, print error 3).

Each formula is written once as a ``*_accel`` function that works on Python floats (one joint;
:meth:`law` evaluates it joint by joint) and on NumPy arrays (the batch engine of
:mod:`app.core.sim.batch`). The kernels of :mod:`app.core.sim.kernel` take them in two forms: the compiled one
reads a law's :class:`LawParameters` (the same formulas, in C++), the Python one is generated code; each
controller hands it an :class:`Inline`: per-joint statements that call its ``*_accel``, except the
continuous TSM, whose statements spell out :func:`tsm_accel` (a function call per joint costs as
much as a Pinocchio call); a test checks that they give exactly the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import copysign
from typing import Any, Callable, Protocol, Sequence

import numpy as np

Vec = Sequence[float]


def sig(x: float, p: float) -> float:
    """sig(x)^p = |x|^p·sign(x), the sign-preserving power of the paper's notation."""
    return copysign(abs(x) ** p, x)


def sig_array(x, p):
    """:func:`sig` on NumPy arrays (the batch engine)."""
    return np.copysign(np.abs(x) ** p, x)


def soft_sig(eps: float) -> Callable[[float, float], float]:
    """The regularised power sig_ε(x)^p = x·(x² + ε²)^((p−1)/2), ε > 0 (units of x).

    It is smooth (Lipschitz with constant ~ε^(p−1) at 0) and tends to sig(x)^p as ε → 0 for every
    p ≥ 0; p = 0 gives a smooth sign, x/sqrt(x² + ε²). The accurate integrator
    (:mod:`app.core.sim.accurate`) evaluates the laws with it, because the exact powers with p < 1
    (sig(σ)^ρ, sig(ė)^(2−γ), sign) have an infinite slope at 0, where implicit solvers stall;
    its tests show the metrics converge as ε shrinks."""
    e2 = eps * eps

    def f(x: float, p: float) -> float:
        return x * (x * x + e2) ** ((p - 1.0) * 0.5)

    f.eps = eps  # type: ignore[attr-defined]  (the compiled kernel reads it: LawParameters.eps)
    return f


def sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def sat(x: float) -> float:
    """sat(x) = x for |x| ≤ 1, else sign(x)."""
    return x if -1.0 <= x <= 1.0 else sign(x)


@dataclass(frozen=True)
class Inline:
    """A control law as per-joint statements for the generated loop of :mod:`app.core.sim.kernel.python`.

    ``code`` is formatted with ``j`` = 0 … dof−1; it reads ``e_{j}`` = e, ``d_{j}`` = ė and ``A_{j}``
    = q̈_d and must set ``a_{j}`` (a_cmd, rad/s²) and ``s_{j}`` (σ). Its other names are the
    constants: ``joint`` maps a name to its per-joint values (bound as ``name_{j}``), ``shared``
    maps a name to one value for all joints.
    """

    code: str
    joint: dict[str, Sequence[Any]] = field(default_factory=dict)
    shared: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LawParameters:
    """A law as numbers, for the compiled kernel (closed_loop.cpp's ``Law``, the same formulas as the
    ``*_accel`` functions below): ``kind`` ``tsm`` (12-13), ``tsm_switching`` (10-11), ``smc`` or
    ``ctc``; ``eps`` > 0 for the regularised powers of :func:`soft_sig` (0: exact); per-joint
    gains as tuples (zeros where a law has no such gain)."""

    kind: str
    n: int
    switching: str = "sat"
    boundary: float = 1.0
    gamma: float = 1.5
    rho: float = 0.5
    eps: float = 0.0
    b: tuple[float, ...] = ()
    c: tuple[float, ...] = ()
    k1: tuple[float, ...] = ()
    k2: tuple[float, ...] = ()
    lam: tuple[float, ...] = ()
    kp: tuple[float, ...] = ()
    kd: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("b", "c", "k1", "k2", "lam", "kp", "kd"):
            if not getattr(self, name):
                object.__setattr__(self, name, (0.0,) * self.n)


def power_eps(power: Callable[[float, float], float]) -> float | None:
    """0 for the exact :func:`sig`, ε for a :func:`soft_sig`, None for any other power."""
    if power is sig:
        return 0.0
    return getattr(power, "eps", None)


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

    def parameters(self) -> LawParameters | None:
        """The same law as numbers for the compiled kernel (None: it cannot run this law)."""
        ...


# ---- the laws, written once -----------------------------------------------------------------
# Each ``*_accel`` works on Python floats (one joint, the single-run hot loop) and on NumPy arrays
# (many runs at once, app.core.sim.batch): pass sig / sign / sat or their NumPy versions, or the
# regularised soft_sig of the accurate integrator.


def tsm_accel(e, ed, add, b, c, k1, k2, gamma, rho, sig=sig):
    """Continuous TSM: σ = e + b·sig(ė)^γ (8); a = q̈d − k1σ − k2·sig(σ)^ρ − c·sig(ė)^(2−γ),
    c = 1/(bγ) ((12)-(13) corrected). Returns (a, σ)."""
    s = e + b * sig(ed, gamma)
    return add - k1 * s - k2 * sig(s, rho) - c * sig(ed, 2.0 - gamma), s


def tsm_switching_accel(e, ed, add, b, c, k1, k2, gamma, w, sig=sig):
    """Discontinuous TSM: same σ (8); a = q̈d − k1σ − k2·w(σ) − c·sig(ė)^(2−γ) ((10)-(11) corrected),
    w = sign or sat(σ/Δ) (a function of σ). Returns (a, σ)."""
    s = e + b * sig(ed, gamma)
    return add - k1 * s - k2 * w(s) - c * sig(ed, 2.0 - gamma), s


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


def switch(switching: str, boundary: float, power: Callable[[float, float], float] = sig) -> Callable[[float], float]:
    """The switching function w(σ) of eq. (10)/(11) and of SMC: ``sign`` (the exact sign, or
    power(σ, 0) of a regularised ``power``) or the boundary layer ``sat`` (sat(σ/Δ), Δ = ``boundary``)."""
    if switching == "sign":
        return sign if power is sig else (lambda s: power(s, 0.0))
    inv = 1.0 / boundary
    return lambda s: sat(s * inv)


class ContinuousTSM:
    """Continuous terminal sliding mode control, eqs. (8), (12), (13) (corrected).

    ``power`` is the sig(x)^p the law uses: exact by default, :func:`soft_sig` in the
    accurate integrator."""

    def __init__(self, b: Vec, gamma: float, k1: Vec, k2: Vec, rho: float, power: Callable[[float, float], float] = sig):
        self.b, self.gamma, self.k1, self.k2, self.rho = tuple(b), gamma, tuple(k1), tuple(k2), rho
        self.c = tuple(1.0 / (bi * gamma) for bi in b)  # β⁻¹γ⁻¹ of (13) for the printed convention
        self.power = power

    def law(self, q, v, qd, vd, ad):
        n = len(self.b)
        return _per_joint(tsm_accel, q, v, qd, vd, ad, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.rho,) * n,
                          (self.power,) * n)

    def inline(self) -> Inline:
        if self.power is not sig:
            return _calls(tsm_accel, self.b, self.c, self.k1, self.k2, (self.gamma,) * len(self.b), (self.rho,) * len(self.b),
                          (self.power,) * len(self.b))
        # tsm_accel spelled out (same expressions, same order: bit-identical results)
        code = (
            "m_{j} = abs(d_{j})\n"
            "s_{j} = e_{j} + b_{j} * copysign(m_{j} ** gamma, d_{j})\n"  # (8)
            "a_{j} = A_{j} - k1_{j} * s_{j} - k2_{j} * copysign(abs(s_{j}) ** rho, s_{j}) - c_{j} * copysign(m_{j} ** g2, d_{j})\n"  # (13)
        )
        joint = {"b": self.b, "c": self.c, "k1": self.k1, "k2": self.k2}
        return Inline(code, joint, {"gamma": self.gamma, "g2": 2.0 - self.gamma, "rho": self.rho, "copysign": copysign})

    def parameters(self) -> LawParameters | None:
        eps = power_eps(self.power)
        return None if eps is None else LawParameters("tsm", len(self.b), gamma=self.gamma, rho=self.rho, eps=eps, b=self.b,
                                                      c=self.c, k1=self.k1, k2=self.k2)


class DiscontinuousTSM:
    """Discontinuous TSM, eqs. (8), (10), (11) (corrected), switching by sign or sat(σ/Δ)."""

    def __init__(self, b: Vec, gamma: float, k1: Vec, k2: Vec, switching: str, boundary: float,
                 power: Callable[[float, float], float] = sig):
        self.b, self.gamma, self.k1, self.k2 = tuple(b), gamma, tuple(k1), tuple(k2)
        self.c = tuple(1.0 / (bi * gamma) for bi in b)
        self.switching, self.boundary = switching, boundary
        self.w = switch(switching, boundary, power)
        self.power = power

    def law(self, q, v, qd, vd, ad):
        n = len(self.b)
        return _per_joint(tsm_switching_accel, q, v, qd, vd, ad, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.w,) * n,
                          (self.power,) * n)

    def inline(self) -> Inline:
        n = len(self.b)
        return _calls(tsm_switching_accel, self.b, self.c, self.k1, self.k2, (self.gamma,) * n, (self.w,) * n, (self.power,) * n)

    def parameters(self) -> LawParameters | None:
        eps = power_eps(self.power)
        return None if eps is None else LawParameters("tsm_switching", len(self.b), self.switching, self.boundary, self.gamma,
                                                      eps=eps, b=self.b, c=self.c, k1=self.k1, k2=self.k2)


class ConventionalSMC:
    """Conventional SMC: s = ė + λe, ṡ = −k1·s − k2·sw(s) (sw = sat(s/Δ) or sign)."""

    def __init__(self, lam: Vec, k1: Vec, k2: Vec, switching: str, boundary: float,
                 power: Callable[[float, float], float] = sig):
        self.lam, self.k1, self.k2 = tuple(lam), tuple(k1), tuple(k2)
        self.switching, self.boundary, self.power = switching, boundary, power
        self.w = switch(switching, boundary, power)

    def law(self, q, v, qd, vd, ad):
        return _per_joint(smc_accel, q, v, qd, vd, ad, self.lam, self.k1, self.k2, (self.w,) * len(self.lam))

    def inline(self) -> Inline:
        return _calls(smc_accel, self.lam, self.k1, self.k2, (self.w,) * len(self.lam))

    def parameters(self) -> LawParameters | None:
        eps = power_eps(self.power)
        return None if eps is None else LawParameters("smc", len(self.lam), self.switching, self.boundary, eps=eps,
                                                      lam=self.lam, k1=self.k1, k2=self.k2)


class ComputedTorquePD:
    """Computed-torque PD: a_cmd = q̈_d − kd·ė − kp·e (linear, exponential error decay)."""

    def __init__(self, kp: Vec, kd: Vec):
        self.kp, self.kd = tuple(kp), tuple(kd)

    def law(self, q, v, qd, vd, ad):
        return _per_joint(ctc_accel, q, v, qd, vd, ad, self.kp, self.kd)

    def inline(self) -> Inline:
        return _calls(ctc_accel, self.kp, self.kd)

    def parameters(self) -> LawParameters:
        return LawParameters("ctc", len(self.kp), kp=self.kp, kd=self.kd)


CONTROLLERS: dict[str, str] = {
    "tsm": "continuous TSM (eq. 12-13)",
    "tsm_discontinuous": "discontinuous TSM (eq. 10-11)",
    "smc": "conventional SMC (linear surface)",
    "ctc": "computed torque PD",
}
