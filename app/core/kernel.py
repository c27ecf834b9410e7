"""The single-run hot loop: RK4 steps of the closed loop, generated for the arm's dof and controller.

One step from (q, q̇) at t_k = k·dt is the classical RK4 on the plant's forward dynamics
(eq. 7 with the true parameters),

    q̈ = ABA_plant(q, q̇, τ + w),   τ = RNEA_nominal(q, q̇, a_cmd)   (the form of eqs. 11/13),

with a_cmd from the controller (:mod:`app.core.controllers`) and w the torque noise held over the
step. ``continuous`` control evaluates the controller in all four stages (references at t_k,
t_k + dt/2, t_k + dt/2, t_k + dt); ``sampled`` control evaluates σ at t_k on every step but τ
only every ``hold`` steps, and holds it (zero-order hold) through the stages.

Why generated code: on a 2-3 joint arm, Pinocchio's RNEA/ABA cost ≈ 1 µs each, while CPython
3.11 spends ≈ 0.4 µs to create a list comprehension and ≈ 0.15 µs per function call. The loop
is therefore written out per joint, with scalar Python floats, as text (``_source``) compiled
once per (dof, controller law, mode, hook) and cached. The controller supplies its law as
per-joint statements (:class:`~app.core.controllers.Inline`); the arithmetic is the same, in
the same order, as a plain loop over the joints would do.

Records are appended to the caller's lists, one tuple per step: q, q̇, σ, τ_cmd (stage 1, or
the held τ) and the noise row w.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from .controllers import Inline

# names the generated code owns; an Inline's shared constants must not use them, nor its per-joint
# constants (bound as name_{j}) the per-joint prefixes
_BOUND = ("rnea", "aba", "nm", "nd", "pm", "pd", "qa", "va", "aa", "ta", "hook", "h", "h2", "h6")  # set by make_loop
_RESERVED = set(_BOUND) | {"consts", "run", "make", "k0", "steps", "x", "ref", "mid", "noise", "spn", "hold", "tau", "Q", "V", "S", "T", "W",
             "qd", "vd", "ad", "qm", "vm", "am", "i", "w"}
_PREFIXES = {"x", "y", "t", "w", "r", "e", "d", "A", "a", "s", "p", "u", "pp", "uu", "ppp", "uuu",
             "acc1", "acc2", "acc3", "acc4", "Pq", "Pv", "Pa", "Mq", "Mv", "Ma", "Nq", "Nv", "Na"}


def _tup(prefix: str, n: int) -> str:
    """'p_0, p_1, ' — a tuple display / unpacking target (valid for n = 1)."""
    return "".join(f"{prefix}_{j}, " for j in range(n))


def _law(code: str, n: int, indent: str) -> list[str]:
    return [indent + line for j in range(n) for line in code.format(j=j).splitlines()]


def _stage(code: str, n: int, pos: str, vel: str, ref: str, out: str, hooked: bool, indent: str, law: bool) -> list[str]:
    """One RK4 stage at (pos, vel): out = ABA(pos, vel, τ + w). With ``law`` (continuous mode) τ =
    RNEA(a_cmd) of the controller at that stage, reference ``ref``; else ``ta`` holds the held τ + w."""
    if law:
        lines = [f"{indent}e_{j} = {pos}_{j} - {ref}q_{j}; d_{j} = {vel}_{j} - {ref}v_{j}; A_{j} = {ref}a_{j}" for j in range(n)]
        lines += _law(code, n, indent)
        lines += [f"{indent}qa[{j}] = {pos}_{j}; va[{j}] = {vel}_{j}; aa[{j}] = a_{j}" for j in range(n)]
        lines.append(f"{indent}{_tup('t', n)}= rnea(nm, nd, qa, va, aa).tolist()")
        lines += [f"{indent}ta[{j}] = t_{j} + w_{j}" for j in range(n)]
    else:
        lines = [f"{indent}qa[{j}] = {pos}_{j}; va[{j}] = {vel}_{j}" for j in range(n)]
    if hooked:
        lines.append(f"{indent}hook(({_tup(pos, n)}))")
    lines.append(f"{indent}{_tup(out, n)}= aba(pm, pd, qa, va, ta).tolist()")
    return lines


def _source(code: str, shared: tuple[str, ...], joint: tuple[str, ...], n: int, sampled: bool, hooked: bool) -> str:
    """Text of ``make(consts) -> run``: ``run(k0, steps, x, ref, mid, noise, spn, hold, tau, Q, V, S, T, W)``
    advances ``steps`` RK4 steps from step index k0 and returns (x, tau), x = (q…, q̇…) in rad and
    rad/s, tau the last τ_cmd (N·m). ``ref``/``mid`` hold (q_d, q̇_d, q̈_d) rows at t_k (k0 … k0 +
    steps) and t_k + dt/2; ``noise[int(k / spn)]`` is the noise row of step k; ``law`` statements
    ``code`` use the constants ``shared`` and ``joint``_{j}; the plant ``hook`` runs before each ABA."""
    consts = set(shared) | {f"{name}_{j}" for name in joint for j in range(n)}
    names = sorted(consts | set(_BOUND))
    L = ["def make(consts):"]
    L += [f"    {name} = consts[{name!r}]" for name in names]
    L.append("    def run(k0, steps, x, ref, mid, noise, spn, hold, tau, Q, V, S, T, W):")
    I = " " * 8
    L.append(f"{I}{_tup('x', n)}{_tup('y', n)}= x")
    if sampled:
        L.append(f"{I}{_tup('t', n)}= tau")
    L.append(f"{I}qd, vd, ad = ref")
    L.append(f"{I}qm, vm, am = mid")
    L.append(f"{I}for i in range(steps):")
    I = " " * 12
    L.append(f"{I}w = noise[int((k0 + i) / spn + 1e-9)]")
    L.append(f"{I}{_tup('w', n)}= w")
    L.append(f"{I}{_tup('Pq', n)}= qd[i]; {_tup('Pv', n)}= vd[i]; {_tup('Pa', n)}= ad[i]")  # at t_k
    L.append(f"{I}Q.append(({_tup('x', n)})); V.append(({_tup('y', n)})); W.append(w)")
    stage = lambda pos, vel, ref, out: _stage(code, n, pos, vel, ref, out, hooked, I, not sampled)  # noqa: E731
    if sampled:  # σ at t_k on every step; τ only every ``hold`` steps, then held
        L += [f"{I}e_{j} = x_{j} - Pq_{j}; d_{j} = y_{j} - Pv_{j}; A_{j} = Pa_{j}" for j in range(n)]
        L += _law(code, n, I)
        L.append(f"{I}if (k0 + i) % hold == 0:")
        L += [f"{I}    qa[{j}] = x_{j}; va[{j}] = y_{j}; aa[{j}] = a_{j}" for j in range(n)]
        L.append(f"{I}    {_tup('t', n)}= rnea(nm, nd, qa, va, aa).tolist()")
        L.append(f"{I}S.append(({_tup('s', n)})); T.append(({_tup('t', n)}))")
        L += [f"{I}ta[{j}] = t_{j} + w_{j}" for j in range(n)]
    L += stage("x", "y", "P", "acc1")
    if not sampled:
        L.append(f"{I}S.append(({_tup('s', n)})); T.append(({_tup('t', n)}))")
        L.append(f"{I}{_tup('Mq', n)}= qm[i]; {_tup('Mv', n)}= vm[i]; {_tup('Ma', n)}= am[i]")  # at t_k + h/2
    L += [f"{I}p_{j} = x_{j} + h2 * y_{j}; u_{j} = y_{j} + h2 * acc1_{j}" for j in range(n)]
    L += stage("p", "u", "M", "acc2")
    L += [f"{I}pp_{j} = x_{j} + h2 * u_{j}; uu_{j} = y_{j} + h2 * acc2_{j}" for j in range(n)]
    L += stage("pp", "uu", "M", "acc3")
    if not sampled:
        L.append(f"{I}{_tup('Nq', n)}= qd[i + 1]; {_tup('Nv', n)}= vd[i + 1]; {_tup('Na', n)}= ad[i + 1]")  # t_k + h
    L += [f"{I}ppp_{j} = x_{j} + h * uu_{j}; uuu_{j} = y_{j} + h * acc3_{j}" for j in range(n)]
    L += stage("ppp", "uuu", "N", "acc4")
    L += [f"{I}x_{j} = x_{j} + h6 * (y_{j} + 2.0 * u_{j} + 2.0 * uu_{j} + uuu_{j})" for j in range(n)]
    L += [f"{I}y_{j} = y_{j} + h6 * (acc1_{j} + 2.0 * acc2_{j} + 2.0 * acc3_{j} + acc4_{j})" for j in range(n)]
    I = " " * 8
    L.append(f"{I}return ({_tup('x', n)}{_tup('y', n)}), ({_tup('t', n)})")
    L.append("    return run")
    return "\n".join(L) + "\n"


@lru_cache(maxsize=64)
def _compiled(code: str, shared: tuple[str, ...], joint: tuple[str, ...], n: int, sampled: bool, hooked: bool) -> Callable:
    """``make`` of :func:`_source`, compiled once per law text, constant names, dof and mode."""
    scope: dict[str, Any] = {}
    source = _source(code, shared, joint, n, sampled, hooked)
    exec(compile(source, f"<tsmc-lab kernel dof={n} {'sampled' if sampled else 'continuous'}>", "exec"), scope)
    return scope["make"]


def _check(law: Inline) -> None:
    clash = (set(law.shared) & _RESERVED) | (set(law.joint) & _PREFIXES)
    if clash:
        raise ValueError(f"law constants use names the kernel owns: {sorted(clash)}")


def make_loop(law: Inline, n: int, sampled: bool, nominal: Any, plant: Any, h: float) -> Callable:
    """The compiled loop ``run`` of one run: ``law`` with its constants, the ``nominal`` and
    ``plant`` models (:class:`~app.core.dynamics.ArmDynamics`; the plant's ``state_hook`` is
    called before each ABA) and the step ``h`` (s) bound in."""
    _check(law)
    hook = plant.state_hook
    make = _compiled(law.code, tuple(sorted(law.shared)), tuple(sorted(law.joint)), n, sampled, hook is not None)
    consts: dict[str, Any] = dict(law.shared)
    for name, values in law.joint.items():
        consts.update({f"{name}_{j}": values[j] for j in range(n)})
    consts.update(
        rnea=pin.rnea, aba=pin.aba, nm=nominal.model, nd=nominal.data, pm=plant.model, pd=plant.data,
        qa=np.zeros(n), va=np.zeros(n), aa=np.zeros(n), ta=np.zeros(n), hook=hook, h=h, h2=0.5 * h, h6=h / 6.0,
    )
    return make(consts)
