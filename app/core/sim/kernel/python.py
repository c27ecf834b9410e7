"""The Python kernel: RK4 steps of the closed loop as generated code, for the arm's dof and controller.

The fallback where the compiled kernel is not built, and the oracle it is tested against;
:class:`PythonLoop` gives it the kernel contract of :mod:`app.core.sim.kernel`.

One step from (q, q̇) at t_k = k·dt is the classical RK4 on the plant's forward dynamics
(eq. 7 with the true parameters),

    q̈ = ABA_plant(q, q̇, τ + w),   τ = RNEA_nominal(q, q̇, a_cmd)   (the form of eqs. 11/13),

with a_cmd from the controller (:mod:`app.core.control.laws`) and w the torque noise held over the
step. ``continuous`` control evaluates the controller in all four stages (references at t_k,
t_k + dt/2, t_k + dt/2, t_k + dt); ``sampled`` control evaluates σ at t_k on every step but τ
only every ``hold`` steps, and holds it (zero-order hold) through the stages.

Why generated code: on a 2-3 joint arm, Pinocchio's RNEA/ABA cost ≈ 1 µs each, while CPython
3.11 spends ≈ 0.4 µs to create a list comprehension and ≈ 0.15 µs per function call. The loop
is therefore written out per joint, with scalar Python floats, as text (``_source``) compiled
once per (dof, controller law, mode, hook) and cached. The controller supplies its law as
per-joint statements (:class:`~app.core.control.laws.Inline`); the arithmetic is the same, in
the same order, as a plain loop over the joints would do.

Between the controller and the plant sit the actuators of :mod:`app.core.model.actuators` (optional
saturation of τ_cmd, then τ_net = τ_act + w − friction(q̇) at each stage's velocity). In
sampled mode the controller may also see *measured* joint angles (q + measurement noise, one row
of ``mrows`` per sample) and a *filtered* velocity estimate v̂_k = α·v̂_{k−1} + (1 − α)(z_k −
z_{k−1})/T_s of the measured angles z (α = exp(−2π·f_c·T_s)); its state (z_{k−1}, v̂_{k−1}) is
carried between calls in ``est``. The recorded σ is always that of the true state.

Records are appended to the caller's lists, one tuple per step: q, q̇, σ, τ_cmd (stage 1, or
the held τ; after saturation) and the noise row w.

A stateful law (:attr:`Inline.stateful`, the super-twisting algorithm) reads its integrator
``Z_{j}`` and sets its rate ``g_{j}`` = ż: in continuous control z rides along the RK4 stages
(z, z + h/2·g1, z + h/2·g2, z + h·g3, then z + h/6·(g1 + 2g2 + 2g3 + g4)); in sampled control it
is updated at each sample, z ← z + T_s·g, T_s = hold·h, after the sample's torque (see
:mod:`app.core.sim.kernel`).
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from ...control.laws import Inline
from ...model.actuators import Actuation

# names the generated code owns; an Inline's shared constants must not use them, nor its per-joint
# constants (bound as name_{j}) the per-joint prefixes
_BOUND = ("rnea", "aba", "nm", "nd", "pm", "pd", "qa", "va", "aa", "ta", "hook", "h", "h2", "h6", "tanh", "al", "bl")  # set by make_loop
_RESERVED = set(_BOUND) | {"consts", "run", "make", "k0", "steps", "x", "ref", "mid", "noise", "spn", "hold", "tau", "Q", "V", "S", "T", "W",
             "est", "mrows", "qd", "vd", "ad", "qm", "vm", "am", "i", "w", "fs", "zs", "hs"}
_PREFIXES = {"x", "y", "t", "w", "r", "e", "d", "A", "a", "s", "p", "u", "pp", "uu", "ppp", "uuu",
             "acc1", "acc2", "acc3", "acc4", "Pq", "Pv", "Pa", "Mq", "Mv", "Ma", "Nq", "Nv", "Na",
             "lim", "fb", "fp", "fn", "fv", "mz", "zq", "zp", "vh", "z", "Z", "g", "g1", "g2", "g3", "g4", "z2", "z3", "z4"}


def _tup(prefix: str, n: int) -> str:
    """'p_0, p_1, ' — a tuple display / unpacking target (valid for n = 1)."""
    return "".join(f"{prefix}_{j}, " for j in range(n))


def _law(code: str, n: int, indent: str) -> list[str]:
    return [indent + line for j in range(n) for line in code.format(j=j).splitlines()]


def _per(code: str, n: int, indent: str, **names: str) -> list[str]:
    """Per-joint statements ``code`` (with ``{j}`` and other ``names``) for every joint."""
    return [indent + line for j in range(n) for line in code.format(j=j, **names).splitlines()]


def _stage(code: str, n: int, pos: str, vel: str, ref: str, out: str, hooked: bool, indent: str, law: bool,
           sat: str, net: str, zin: str = "", gout: str = "") -> list[str]:
    """One RK4 stage at (pos, vel): out = ABA(pos, vel, τ_net). With ``law`` (continuous mode) τ =
    RNEA(a_cmd) of the controller at that stage, reference ``ref``, then ``sat`` and ``net`` (the
    actuators); else ``ta`` holds the held τ_net, recomputed here only if it depends on the
    velocity (friction). A stateful law reads its integrator at ``zin`` and leaves its rate in ``gout``."""
    if law:
        lines = [f"{indent}e_{j} = {pos}_{j} - {ref}q_{j}; d_{j} = {vel}_{j} - {ref}v_{j}; A_{j} = {ref}a_{j}" for j in range(n)]
        if zin:
            lines += [f"{indent}Z_{j} = {zin}_{j}" for j in range(n)]
        lines += _law(code, n, indent)
        if gout:
            lines += [f"{indent}{gout}_{j} = g_{j}" for j in range(n)]
        lines += [f"{indent}qa[{j}] = {pos}_{j}; va[{j}] = {vel}_{j}; aa[{j}] = a_{j}" for j in range(n)]
        lines.append(f"{indent}{_tup('t', n)}= rnea(nm, nd, qa, va, aa).tolist()")
        lines += _per(sat + net, n, indent, vel=vel)
    else:
        lines = [f"{indent}qa[{j}] = {pos}_{j}; va[{j}] = {vel}_{j}" for j in range(n)]
        if "{vel}" in net:
            lines += _per(net, n, indent, vel=vel)
    if hooked:
        lines.append(f"{indent}hook(({_tup(pos, n)}))")
    lines.append(f"{indent}{_tup(out, n)}= aba(pm, pd, qa, va, ta).tolist()")
    return lines


NET = "ta[{j}] = t_{j} + w_{j}\n"  # τ_net without friction (see app.core.model.actuators)


def _source(code: str, shared: tuple[str, ...], joint: tuple[str, ...], n: int, sampled: bool, hooked: bool,
            sat: str = "", net: str = NET, measured: str = "", stateful: bool = False) -> str:
    """Text of ``make(consts) -> run``: ``run(k0, steps, x, ref, mid, noise, spn, hold, tau, Q, V, S, T, W, est,
    mrows, zs)`` advances ``steps`` RK4 steps from step index k0 and returns (x, tau, zs), x = (q…, q̇…) in
    rad and rad/s, tau the last τ_cmd (N·m), zs a ``stateful`` law's integrator (see the module docstring). ``ref``/``mid`` hold (q_d, q̇_d, q̈_d) rows at t_k (k0 …
    k0 + steps) and t_k + dt/2; ``noise[int(k / spn)]`` is the noise row of step k; ``law``
    statements ``code`` use the constants ``shared`` and ``joint``_{j}; the plant ``hook`` runs
    before each ABA; ``sat``/``net`` are the actuator statements (:meth:`Actuation.inline`).
    ``measured`` ("", "exact" or "filtered", sampled mode only): the controller sees q + a row of
    ``mrows`` per sample and the true or the filtered velocity; ``est`` = [z…, v̂…] is the
    estimator's state, updated in place."""
    consts = set(shared) | {f"{name}_{j}" for name in joint for j in range(n)}
    names = sorted(consts | set(_BOUND) | _actuator_names(sat + net, n))
    L = ["def make(consts):"]
    L += [f"    {name} = consts[{name!r}]" for name in names]
    L.append("    def run(k0, steps, x, ref, mid, noise, spn, hold, tau, Q, V, S, T, W, est, mrows, zs):")
    I = " " * 8
    L.append(f"{I}{_tup('x', n)}{_tup('y', n)}= x")
    if stateful:
        L.append(f"{I}{_tup('z', n)}= zs")
        L.append(f"{I}hs = hold * h")  # the sample period T_s of sampled control
    if sampled:
        L.append(f"{I}{_tup('t', n)}= tau")
    if measured:
        L.append(f"{I}{_tup('zp', n)}{_tup('vh', n)}= est")
    L.append(f"{I}qd, vd, ad = ref")
    L.append(f"{I}qm, vm, am = mid")
    L.append(f"{I}for i in range(steps):")
    I = " " * 12
    L.append(f"{I}w = noise[int((k0 + i) / spn + 1e-9)]")  # app.core.model.noise.step_sample, inline
    L.append(f"{I}{_tup('w', n)}= w")
    L.append(f"{I}{_tup('Pq', n)}= qd[i]; {_tup('Pv', n)}= vd[i]; {_tup('Pa', n)}= ad[i]")  # at t_k
    L.append(f"{I}Q.append(({_tup('x', n)})); V.append(({_tup('y', n)})); W.append(w)")
    zin = lambda name: name if stateful and not sampled else ""  # noqa: E731 (continuous: z in the stages)
    stage = lambda pos, vel, ref, out, z="": _stage(code, n, pos, vel, ref, out, hooked, I, not sampled, sat, net,  # noqa: E731
                                                    zin(z), zin(z) and "g" + out[-1])
    zupdate = [f"z_{j} = z_{j} + hs * g_{j}" for j in range(n)] if stateful else []  # sampled: at the sample
    zcur = [f"Z_{j} = z_{j}" for j in range(n)] if stateful else []
    if sampled and measured:  # the controller's τ from measured q and the exact or filtered q̇
        L.append(f"{I}if (k0 + i) % hold == 0:")
        J = I + "    "
        L.append(f"{J}{_tup('mz', n)}= mrows[(k0 + i) // hold]")
        L += [f"{J}zq_{j} = x_{j} + mz_{j}" for j in range(n)]
        if measured == "filtered":
            L += [f"{J}vh_{j} = al * vh_{j} + bl * (zq_{j} - zp_{j}); zp_{j} = zq_{j}" for j in range(n)]
        else:
            L += [f"{J}vh_{j} = y_{j}" for j in range(n)]
        L += [f"{J}e_{j} = zq_{j} - Pq_{j}; d_{j} = vh_{j} - Pv_{j}; A_{j} = Pa_{j}" for j in range(n)]
        L += [J + line for line in zcur]
        L += _law(code, n, J)
        L += [f"{J}qa[{j}] = zq_{j}; va[{j}] = vh_{j}; aa[{j}] = a_{j}" for j in range(n)]
        L.append(f"{J}{_tup('t', n)}= rnea(nm, nd, qa, va, aa).tolist()")
        L += _per(sat, n, J)
        L += [J + line for line in zupdate]
        L += [f"{I}e_{j} = x_{j} - Pq_{j}; d_{j} = y_{j} - Pv_{j}; A_{j} = Pa_{j}" for j in range(n)]
        L += [I + line for line in zcur]
        L += _law(code, n, I)  # the true σ, for the record
        L.append(f"{I}S.append(({_tup('s', n)})); T.append(({_tup('t', n)}))")
        if "{vel}" not in net:  # else each stage sets τ_net at its own velocity
            L += _per(net, n, I)
    elif sampled:  # σ at t_k on every step; τ only every ``hold`` steps, then held
        L += [f"{I}e_{j} = x_{j} - Pq_{j}; d_{j} = y_{j} - Pv_{j}; A_{j} = Pa_{j}" for j in range(n)]
        L += [I + line for line in zcur]
        L += _law(code, n, I)
        L.append(f"{I}if (k0 + i) % hold == 0:")
        L += [f"{I}    qa[{j}] = x_{j}; va[{j}] = y_{j}; aa[{j}] = a_{j}" for j in range(n)]
        L.append(f"{I}    {_tup('t', n)}= rnea(nm, nd, qa, va, aa).tolist()")
        L += _per(sat, n, I + "    ")
        L += [I + "    " + line for line in zupdate]
        L.append(f"{I}S.append(({_tup('s', n)})); T.append(({_tup('t', n)}))")
        if "{vel}" not in net:  # else each stage sets τ_net at its own velocity
            L += _per(net, n, I)
    rk_z = stateful and not sampled  # z rides along the stages
    L += stage("x", "y", "P", "acc1", "z")
    if not sampled:
        L.append(f"{I}S.append(({_tup('s', n)})); T.append(({_tup('t', n)}))")
        L.append(f"{I}{_tup('Mq', n)}= qm[i]; {_tup('Mv', n)}= vm[i]; {_tup('Ma', n)}= am[i]")  # at t_k + h/2
    L += [f"{I}p_{j} = x_{j} + h2 * y_{j}; u_{j} = y_{j} + h2 * acc1_{j}" for j in range(n)]
    if rk_z:
        L += [f"{I}z2_{j} = z_{j} + h2 * g1_{j}" for j in range(n)]
    L += stage("p", "u", "M", "acc2", "z2")
    L += [f"{I}pp_{j} = x_{j} + h2 * u_{j}; uu_{j} = y_{j} + h2 * acc2_{j}" for j in range(n)]
    if rk_z:
        L += [f"{I}z3_{j} = z_{j} + h2 * g2_{j}" for j in range(n)]
    L += stage("pp", "uu", "M", "acc3", "z3")
    if not sampled:
        L.append(f"{I}{_tup('Nq', n)}= qd[i + 1]; {_tup('Nv', n)}= vd[i + 1]; {_tup('Na', n)}= ad[i + 1]")  # t_k + h
    L += [f"{I}ppp_{j} = x_{j} + h * uu_{j}; uuu_{j} = y_{j} + h * acc3_{j}" for j in range(n)]
    if rk_z:
        L += [f"{I}z4_{j} = z_{j} + h * g3_{j}" for j in range(n)]
    L += stage("ppp", "uuu", "N", "acc4", "z4")
    L += [f"{I}x_{j} = x_{j} + h6 * (y_{j} + 2.0 * u_{j} + 2.0 * uu_{j} + uuu_{j})" for j in range(n)]
    L += [f"{I}y_{j} = y_{j} + h6 * (acc1_{j} + 2.0 * acc2_{j} + 2.0 * acc3_{j} + acc4_{j})" for j in range(n)]
    if rk_z:
        L += [f"{I}z_{j} = z_{j} + h6 * (g1_{j} + 2.0 * g2_{j} + 2.0 * g3_{j} + g4_{j})" for j in range(n)]
    I = " " * 8
    if measured:
        L.append(f"{I}est[:] = ({_tup('zp', n)}{_tup('vh', n)})")
    L.append(f"{I}return ({_tup('x', n)}{_tup('y', n)}), ({_tup('t', n)}), ({_tup('z', n) if stateful else ''})")
    L.append("    return run")
    return "\n".join(L) + "\n"


def _actuator_names(code: str, n: int) -> set[str]:
    """The constants the actuator statements use (per joint ``lim``, ``fb``, ``fp``, ``fn`` and ``fs``)."""
    names = {f"{p}_{j}" for p in ("lim", "fb", "fp", "fn") if f"{p}_{{j}}" in code for j in range(n)}
    return names | ({"fs"} if "fs" in code else set())


@lru_cache(maxsize=64)
def _compiled(code: str, shared: tuple[str, ...], joint: tuple[str, ...], n: int, sampled: bool, hooked: bool,
              sat: str, net: str, measured: str, stateful: bool = False) -> Callable:
    """``make`` of :func:`_source`, compiled once per law text, constant names, dof, mode and extras."""
    scope: dict[str, Any] = {}
    source = _source(code, shared, joint, n, sampled, hooked, sat, net, measured, stateful)
    exec(compile(source, f"<tsmc-lab kernel dof={n} {'sampled' if sampled else 'continuous'}>", "exec"), scope)
    return scope["make"]


def _check(law: Inline) -> None:
    clash = (set(law.shared) & _RESERVED) | (set(law.joint) & _PREFIXES)
    if clash:
        raise ValueError(f"law constants use names the kernel owns: {sorted(clash)}")


def make_loop(law: Inline, n: int, sampled: bool, nominal: Any, plant: Any, h: float, actuation: Actuation | None = None,
              measured: str = "", filter_gains: tuple[float, float] = (0.0, 0.0)) -> Callable:
    """The compiled loop ``run`` of one run: ``law`` with its constants, the ``nominal`` and
    ``plant`` models (:class:`~app.core.model.dynamics.ArmDynamics`; the plant's ``state_hook`` is
    called before each ABA), the step ``h`` (s), the ``actuation`` (saturation, friction) and, in
    sampled mode, what the controller measures (``measured``, see :func:`_source`) with the
    velocity filter's (α, (1 − α)/T_s) = ``filter_gains``, bound in."""
    _check(law)
    if measured and not sampled:
        raise ValueError("measured: only a sampled controller measures")
    sat, net, act_consts = (actuation or Actuation()).inline()
    hook = plant.state_hook
    make = _compiled(law.code, tuple(sorted(law.shared)), tuple(sorted(law.joint)), n, sampled, hook is not None,
                     sat, net, measured, law.stateful)
    consts: dict[str, Any] = dict(law.shared)
    for name, values in law.joint.items():
        consts.update({f"{name}_{j}": values[j] for j in range(n)})
    consts.update(act_consts)
    consts.update(
        rnea=pin.rnea, aba=pin.aba, nm=nominal.model, nd=nominal.data, pm=plant.model, pd=plant.data,
        qa=np.zeros(n), va=np.zeros(n), aa=np.zeros(n), ta=np.zeros(n), hook=hook, h=h, h2=0.5 * h, h6=h / 6.0,
        tanh=math.tanh, al=filter_gains[0], bl=filter_gains[1],
    )
    return make(consts)


class PythonLoop:
    """The kernel contract (:class:`app.core.sim.kernel.Loop`) on the generated loop of :func:`make_loop`:
    the arrays of a chunk become Python floats and lists here (the noise and measurement rows once
    per array), the generated code appends one tuple per step, and the rows go into the records."""

    kernel = "python"

    def __init__(self, controller: Any, n: int, sampled: bool, nominal: Any, plant: Any, h: float,
                 actuation: Actuation | None = None, measured: str = "", filter_gains: tuple[float, float] = (0.0, 0.0)):
        self._run = make_loop(controller.inline(), n, sampled, nominal, plant, h, actuation, measured, filter_gains)
        self._lists: dict[str, tuple[Any, list | None]] = {"noise": (None, None), "mrows": (None, None)}

    def _rows(self, name: str, array: np.ndarray | None) -> list | None:
        """``array`` as a list of rows, converted once per array object."""
        source, rows = self._lists[name]
        if array is not source:
            rows = None if array is None else array.tolist()
            self._lists[name] = (array, rows)
        return rows

    def run(self, k0: int, steps: int, state: Any, ref: np.ndarray, mid: np.ndarray, noise: np.ndarray, spn: float,
            hold: int, mrows: np.ndarray | None, out: Any) -> None:
        """See :meth:`app.core.sim.kernel.Loop.run`."""
        rows: dict[str, list] = {name: [] for name in out.data}
        est = state.est.tolist()
        try:
            x, tau, z = self._run(k0, steps, tuple(state.x.tolist()), tuple(r.tolist() for r in ref),
                                  tuple(r.tolist() for r in mid), self._rows("noise", noise), spn, hold, tuple(state.tau.tolist()),
                                  rows["q"], rows["v"], rows["sigma"], rows["tau"], rows["w"], est, self._rows("mrows", mrows),
                                  tuple(state.z.tolist()))
        finally:  # the rows of whole steps, also when the arithmetic raised in the middle of one
            done = min(len(r) for r in rows.values())
            if done:
                for name, r in rows.items():
                    out.data[name][out.count:out.count + done] = r[:done]
                out.count += done
        state.x[:], state.tau[:], state.est[:] = x, tau, est
        if z:
            state.z[:] = z
