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
* :class:`SuperTwisting` — Levant's super-twisting algorithm (STA) on the SMC surface s = ė + λe:
  a_cmd = q̈_d − λė + v, v = −α·sig(s)^½ + z, ż = −β·sign(s) (:func:`sta_accel`). The only law
  with a state of its own, the integrator z per joint (rad/s²), which the kernels carry beside
  (q, q̇) (``stateful``). Its σ is s.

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
    # a law with an integrator state (the STA): ``code`` also reads ``Z_{j}`` = z and sets ``g_{j}`` = ż
    stateful: bool = False


GAIN_ARRAYS = ("b", "c", "k1", "k2", "lam", "kp", "kd", "sta_alpha", "sta_beta")  # LawParameters' per-joint tuples


@dataclass(frozen=True)
class LawParameters:
    """A law as numbers, for the compiled kernel (closed_loop.cpp's ``Law``, the same formulas as the
    ``*_accel`` functions below): ``kind`` ``tsm`` (12-13), ``tsm_switching`` (10-11), ``smc``,
    ``ctc`` or ``sta`` (whose ``rho`` is the ½ of sig(s)^½); ``eps`` > 0 for the regularised powers
    of :func:`soft_sig` (0: exact); per-joint gains as tuples (zeros where a law has no such gain)."""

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
    sta_alpha: tuple[float, ...] = ()
    sta_beta: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in GAIN_ARRAYS:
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
    stateful: bool  # the law has an integrator state z per joint (the STA), see :class:`SuperTwisting`

    def law(self, q: Vec, v: Vec, qd: Vec, vd: Vec, ad: Vec, z: Vec | None = None) -> tuple[list[float], list[float]]:
        """(a_cmd in rad/s², σ) per joint for state (q, q̇), reference (q_d, q̇_d, q̈_d) and, for a
        stateful law, its integrator z (None: 0; the stateless laws ignore it)."""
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


STA_POWER = 0.5  # the ½ of the super-twisting term sig(s)^½


def sta_sufficient(alpha: float, beta: float, lipschitz: float) -> bool:
    """Levant's (1998) sufficient condition for the super-twisting law to bring s and ṡ to 0 in
    finite time against a disturbance d of ṡ with |ḋ| ≤ L = ``lipschitz`` (rad/s³): β > L and
    α² ≥ 4L·(β + L)/(β − L) (α in rad^½/s^(3/2), β in rad/s³; see :class:`SuperTwisting`)."""
    return beta > lipschitz and alpha * alpha >= 4.0 * lipschitz * (beta + lipschitz) / (beta - lipschitz)


def sta_accel(e, ed, add, z, lam, alpha, beta, sig=sig, w=sign):
    """Super-twisting on s = ė + λe: a = q̈d − λė − α·sig(s)^½ + z, ż = −β·w(s), w = sign (or a
    regularised sign). Returns (a, s, ż): a in rad/s², s in rad/s, ż in rad/s³."""
    s = ed + lam * e
    return add - lam * ed - alpha * sig(s, STA_POWER) + z, s, -beta * w(s)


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

    stateful = False

    def law(self, q, v, qd, vd, ad, z=None):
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

    stateful = False

    def law(self, q, v, qd, vd, ad, z=None):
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

    stateful = False

    def law(self, q, v, qd, vd, ad, z=None):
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

    stateful = False

    def law(self, q, v, qd, vd, ad, z=None):
        return _per_joint(ctc_accel, q, v, qd, vd, ad, self.kp, self.kd)

    def inline(self) -> Inline:
        return _calls(ctc_accel, self.kp, self.kd)

    def parameters(self) -> LawParameters:
        return LawParameters("ctc", len(self.kp), kp=self.kp, kd=self.kd)


class SuperTwisting:
    """Levant's super-twisting algorithm (STA) on the linear surface s = ė + λe, per joint:

        a_cmd = q̈_d − λė + v,   v = −α·sig(s)^½ + z,   ż = −β·sign(s)

    so that τ = M̂(q̈_d − λė + v) + Ĉq̇ + Ĝ. With the plant unlike the model (and noise), ë = a_cmd −
    q̈_d + d and, since ṡ = ë + λė, the surface obeys the perturbed STA

        ṡ = −α·sig(s)^½ + z + d(t),   ż = −β·sign(s).

    **Gains and units**: λ (``lam``, 1/s) the slope of the surface, on which e decays as e^(−λt);
    α (``sta_alpha``, rad^½/s^(3/2)) the proportional (continuous) term's gain; β (``sta_beta``,
    rad/s³) the integrator's gain: z (rad/s²) integrates −β·sign(s) and so builds up the torque
    that cancels the disturbance (the control v is continuous, its derivative switches).

    **A sufficient condition** for s = ṡ = 0 in finite time (Levant 1998, "Robust exact
    differentiation via sliding mode technique", Automatica 34(3): the convergence condition of
    his differentiator, whose error obeys this same system): with ξ = z + d, ṡ = −α·sig(s)^½ + ξ and
    ξ̇ = −β·sign(s) + ḋ, so if the disturbance is Lipschitz, |ḋ| ≤ L (rad/s³),

        β > L   and   α² ≥ 4L·(β + L)/(β − L)

    bring (s, ṡ) to (0, 0) in finite time, and then d is cancelled exactly (z = −d)
    (:func:`sta_sufficient`). The condition is sufficient, not necessary, and conservative: the
    choice Levant uses in practice, α = 1.5·√L, β = 1.1·L, does not meet it (the scenario's
    defaults α = 15, β = 110 are that choice for L = 100 rad/s³; they meet the condition for
    L ≤ 31 rad/s³). It is finite time *of s*: on s = 0 the error slides as ė = −λe,
    exponentially — unlike the TSM, whose surface makes e itself reach 0 in finite time.

    ``power`` is the sig(x)^p of the law (exact; :func:`soft_sig` in the accurate integrator, which
    then regularises the sign of ż as the discontinuous TSM's: power(s, 0)).
    """

    stateful = True

    def __init__(self, lam: Vec, alpha: Vec, beta: Vec, power: Callable[[float, float], float] = sig):
        self.lam, self.alpha, self.beta = tuple(lam), tuple(alpha), tuple(beta)
        self.power = power
        self.w = switch("sign", 1.0, power)

    def law_z(self, q: Vec, v: Vec, qd: Vec, vd: Vec, ad: Vec, z: Vec) -> tuple[list[float], list[float], list[float]]:
        """([a_cmd], [s], [ż]) per joint for the state (q, q̇), the reference and the integrator z."""
        acc, sigma, rate = [], [], []
        for qi, vi, qdi, vdi, adi, zi, lam, alpha, beta in zip(q, v, qd, vd, ad, z, self.lam, self.alpha, self.beta):
            a, s, g = sta_accel(qi - qdi, vi - vdi, adi, zi, lam, alpha, beta, self.power, self.w)
            acc.append(a)
            sigma.append(s)
            rate.append(g)
        return acc, sigma, rate

    def law(self, q, v, qd, vd, ad, z=None):
        return self.law_z(q, v, qd, vd, ad, [0.0] * len(self.lam) if z is None else z)[:2]

    def inline(self) -> Inline:
        n = len(self.lam)
        return Inline("a_{j}, s_{j}, g_{j} = accel(e_{j}, d_{j}, A_{j}, Z_{j}, *G_{j})\n",
                      {"G": list(zip(self.lam, self.alpha, self.beta, (self.power,) * n, (self.w,) * n))}, {"accel": sta_accel},
                      stateful=True)

    def parameters(self) -> LawParameters | None:
        eps = power_eps(self.power)
        return None if eps is None else LawParameters("sta", len(self.lam), "sign", rho=STA_POWER, eps=eps, lam=self.lam,
                                                      sta_alpha=self.alpha, sta_beta=self.beta)


CONTROLLERS: dict[str, str] = {
    "tsm": "continuous TSM (eq. 12-13)",
    "tsm_discontinuous": "discontinuous TSM (eq. 10-11)",
    "smc": "conventional SMC (linear surface)",
    "ctc": "computed torque PD",
    "sta": "super-twisting (STA, s = ė + λe)",
}
STATEFUL = ("sta",)  # the CONTROLLERS whose law has an integrator state of its own (``stateful``)
