"""The compiled kernel: the closed loop of ``closed_loop.cpp`` (C++ on Pinocchio's own templates),
called through ctypes.

What crosses the C interface is plain numbers: each arm model as arrays (:func:`export_model`:
joint kinds, placements, inertias, armature, gravity, and eq. (17)'s state-dependent load), each
law as its :class:`~app.core.control.laws.LawParameters`, the actuators and the reference as
:class:`Spec` (a ``ctypes.Structure`` laid out as the C++ ``tsmc_spec``), and the rows of a chunk
as C-contiguous float64 arrays. ctypes releases the GIL for the length of each call, so runs in
several threads (live arms, a batch's threads) use several cores.

:class:`CompiledLoop` honours the kernel contract of :mod:`app.core.sim.kernel` (the same rows
as :mod:`~app.core.sim.kernel.python`'s loop, float for float: tests/test_compiled.py);
:class:`CompiledRHS` gives the accurate integrator (:mod:`app.core.sim.accurate`) its
right-hand side, law and RODAS4 segments.
"""
from __future__ import annotations

import ctypes
import threading
from typing import Any

import numpy as np

from ...control.laws import GAIN_ARRAYS, LawParameters
from ...model.actuators import Actuation
from ...model.dynamics import ArmDynamics
from ...model.trajectory import ExpTrajectory
from .build import Unavailable, library_path

MAXJ = 16  # joints at most (closed_loop.cpp's MAXJ)
KINDS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelRevoluteUnaligned": 3}
LAWS = {"tsm": 0, "tsm_switching": 1, "smc": 2, "ctc": 3, "sta": 4}
MEASURED = {"": 0, "exact": 1, "filtered": 2}
ERRORS = {1: "a noise or measurement row is out of range", 2: "the step size collapsed below 1e-12 s",
          3: "the C++ code raised", 4: "the state left the limits"}

_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)
_L = ctypes.POINTER(ctypes.c_long)
_Row = ctypes.c_double * MAXJ


class _Law(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("switching", ctypes.c_int), ("gamma", ctypes.c_double), ("g2", ctypes.c_double),
                ("rho", ctypes.c_double), ("inv_boundary", ctypes.c_double), ("eps2", ctypes.c_double),
                *((name, _Row) for name in GAIN_ARRAYS)]


class _Actuators(ctypes.Structure):
    _fields_ = [("saturate", ctypes.c_int), ("friction", ctypes.c_int), ("limit", _Row), ("viscous", _Row),
                ("coulomb_pos", _Row), ("coulomb_neg", _Row), ("inv_smooth", ctypes.c_double)]


class _Reference(ctypes.Structure):
    _fields_ = [("c0", _Row), ("c1", _Row), ("c2", _Row), ("r1", ctypes.c_double), ("r2", ctypes.c_double)]


class Spec(ctypes.Structure):
    """One loop's settings, as closed_loop.cpp's ``tsmc_spec``."""

    _fields_ = [("n", ctypes.c_int), ("sampled", ctypes.c_int), ("measured", ctypes.c_int), ("h", ctypes.c_double),
                ("al", ctypes.c_double), ("bl", ctypes.c_double), ("law", _Law), ("act", _Actuators), ("ref", _Reference)]


_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "tsmc_error": (ctypes.c_char_p, []),
    "tsmc_max_joints": (ctypes.c_int, []),
    "tsmc_arm_new": (ctypes.c_void_p, [ctypes.c_int, _I, _I, _D, _D, _D, _D, _D, ctypes.c_int, ctypes.c_double,
                                       ctypes.c_double, ctypes.c_int]),
    "tsmc_arm_free": (None, [ctypes.c_void_p]),
    "tsmc_arm_rnea": (None, [ctypes.c_void_p, _D, _D, _D, _D]),
    "tsmc_arm_aba": (None, [ctypes.c_void_p, _D, _D, _D, _D]),
    "tsmc_floor": (ctypes.c_double, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long, _D, _D]),
    "tsmc_loop_new": (ctypes.c_void_p, [ctypes.POINTER(Spec), ctypes.c_void_p, ctypes.c_void_p]),
    "tsmc_loop_free": (None, [ctypes.c_void_p]),
    "tsmc_loop_run": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, _D, _D, _D, _D, _D, _D, _D, _D, _D, _D,
                                     ctypes.c_long, ctypes.c_double, ctypes.c_long, _D, ctypes.c_long, _D, _D, _D, _D, _D, _D]),
    "tsmc_loop_law": (None, [ctypes.c_void_p, ctypes.c_double, _D, _D, _D, _D, _D, _D]),
    "tsmc_accurate_new": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                            ctypes.c_double, ctypes.c_double]),
    "tsmc_accurate_free": (None, [ctypes.c_void_p]),
    "tsmc_accurate_segment": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double, _D, _D, _D,
                                             ctypes.c_int, _D, _D, _D, _D, _L, _L]),
}

_lib: ctypes.CDLL | None = None
_load_lock = threading.Lock()


def library() -> ctypes.CDLL:
    """The built library, loaded once (``Unavailable`` if it is not built: :func:`app.core.sim.kernel.build.build`)."""
    global _lib
    if _lib is not None:
        return _lib
    with _load_lock:
        if _lib is None:
            path = library_path()
            if not path.exists():
                raise Unavailable(f"not built yet ({path})")
            try:
                lib = ctypes.CDLL(str(path))
            except OSError as exc:
                raise Unavailable(f"cannot load {path}: {exc}") from None
            for name, (restype, argtypes) in _SIGNATURES.items():
                fn = getattr(lib, name)
                fn.restype, fn.argtypes = restype, argtypes
            if lib.tsmc_max_joints() != MAXJ:
                raise Unavailable("the library was built from another closed_loop.cpp")
            _lib = lib
    return _lib


def _p(a: np.ndarray | None) -> Any:
    return None if a is None else a.ctypes.data_as(_D)


def _error(lib: ctypes.CDLL, what: str) -> RuntimeError:
    return RuntimeError(f"{what}: {lib.tsmc_error().decode(errors='replace')}")


def supported(dyn: ArmDynamics) -> str:
    """'' if the compiled kernel can hold this model, else why not (the Python kernel serves then)."""
    m = dyn.model
    if m.nv > MAXJ or m.nq != m.nv:
        return f"{m.nv} joints (at most {MAXJ} revolute joints)"
    kinds = {m.joints[i].shortname() for i in range(1, m.njoints)} - set(KINDS)
    if kinds:
        return f"joints of kind {', '.join(sorted(kinds))}"
    hook = dyn.state_hook
    if hook is not None and not hasattr(hook, "joint"):
        return f"a plant hook of type {type(hook).__name__}"
    return ""


def export_model(dyn: ArmDynamics) -> dict[str, Any]:
    """The arrays closed_loop.cpp's ``tsmc_arm_new`` rebuilds ``dyn``'s model from (see there)."""
    m = dyn.model
    nj = m.njoints
    out = {"nj": nj, "parents": np.array(list(m.parents), dtype=np.int32), "kinds": np.zeros(nj, dtype=np.int32),
           "axes": np.zeros((nj, 3)), "placements": np.zeros((nj, 12)), "inertias": np.zeros((nj, 13)),
           "armature": np.array(m.armature, dtype=float), "gravity": np.array(m.gravity.linear, dtype=float)}
    for i in range(1, nj):
        joint = m.joints[i]
        out["kinds"][i] = KINDS[joint.shortname()]
        if out["kinds"][i] == KINDS["JointModelRevoluteUnaligned"]:
            out["axes"][i] = joint.extract().axis
        placement = m.jointPlacements[i]
        out["placements"][i, :9] = placement.rotation.reshape(-1)
        out["placements"][i, 9:] = placement.translation
        body = m.inertias[i]
        out["inertias"][i, 0] = body.mass
        out["inertias"][i, 1:4] = body.lever
        out["inertias"][i, 4:] = body.inertia.reshape(-1)
    hook = dyn.state_hook  # eq. (17): VaryingMass
    out["load"] = (-1, 0.0, 0.0, 0) if hook is None else (hook.joint, hook.mass, hook.amplitude, hook.index)
    return out


class CArm:
    """One arm model on the C++ side (freed with this object)."""

    def __init__(self, dyn: ArmDynamics):
        why = supported(dyn)
        if why:
            raise Unavailable(f"the compiled kernel does not model {why}")
        self.lib = library()
        self.dof = dyn.dof
        a = export_model(dyn)
        handle = self.lib.tsmc_arm_new(a["nj"], a["parents"].ctypes.data_as(_I), a["kinds"].ctypes.data_as(_I),
                                       _p(a["axes"]), _p(a["placements"]), _p(a["inertias"]), _p(a["armature"]),
                                       _p(a["gravity"]), *a["load"])
        if not handle:
            raise _error(self.lib, "tsmc_arm_new")
        self._arm = _ArmHandle(self.lib, handle)

    @property
    def handle(self) -> int:
        return self._arm.handle

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        out = np.empty(self.dof)
        self.lib.tsmc_arm_rnea(self.handle, *(_p(np.ascontiguousarray(x, dtype=float)) for x in (q, v, a)), _p(out))
        return out

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        out = np.empty(self.dof)
        self.lib.tsmc_arm_aba(self.handle, *(_p(np.ascontiguousarray(x, dtype=float)) for x in (q, v, tau)), _p(out))
        return out


def make_spec(n: int, h: float, sampled: bool, measured: str, filter_gains: tuple[float, float], law: LawParameters,
              actuation: Actuation, reference: ExpTrajectory) -> Spec:
    """The C++ settings of one loop."""
    spec = Spec(n=n, sampled=int(sampled), measured=MEASURED[measured], h=h, al=filter_gains[0], bl=filter_gains[1])
    L = spec.law
    L.kind, L.switching = LAWS[law.kind], 0 if law.switching == "sign" else 1
    L.gamma, L.g2, L.rho = law.gamma, 2.0 - law.gamma, law.rho
    L.inv_boundary, L.eps2 = 1.0 / law.boundary, law.eps * law.eps
    for name in GAIN_ARRAYS:
        getattr(L, name)[:n] = getattr(law, name)
    A = spec.act
    A.saturate, A.friction = int(actuation.limit is not None), int(actuation.viscous is not None)
    if actuation.limit is not None:
        A.limit[:n] = actuation.limit
    if actuation.viscous is not None:
        A.viscous[:n], A.coulomb_pos[:n], A.coulomb_neg[:n] = actuation.viscous, actuation.coulomb_pos, actuation.coulomb_neg
    A.inv_smooth = 1.0 / actuation.smooth_velocity
    R = spec.ref
    R.c0[:n], R.c1[:n], R.c2[:n] = reference.c0, reference.c1, reference.c2
    R.r1, R.r2 = reference.rates
    return spec


def floor(nominal: ArmDynamics, plant: ArmDynamics, rnea_calls: int, aba_calls: int, q: np.ndarray, v: np.ndarray) -> float:
    """Seconds for ``rnea_calls`` RNEA (nominal) and ``aba_calls`` ABA (plant) called from C++ (the
    compiled floor of bench/bench_sim.py)."""
    a, b = CArm(nominal), CArm(plant)
    return a.lib.tsmc_floor(a.handle, b.handle, rnea_calls, aba_calls, _p(np.ascontiguousarray(q, dtype=float)),
                            _p(np.ascontiguousarray(v, dtype=float)))


class _Handle:
    """A C++ object freed with this Python object (its ``keep`` objects outlive it)."""

    free = ""

    def __init__(self, lib: ctypes.CDLL, handle: int, *keep: Any):
        self.lib, self.handle, self.keep = lib, handle, keep

    def __del__(self) -> None:
        if getattr(self, "handle", None):
            getattr(self.lib, self.free)(self.handle)
            self.handle = None


class _ArmHandle(_Handle):
    free = "tsmc_arm_free"


class _LoopHandle(_Handle):
    free = "tsmc_loop_free"


class _AccurateHandle(_Handle):
    free = "tsmc_accurate_free"


class CompiledLoop:
    """The kernel contract (:class:`app.core.sim.kernel.Loop`) on the C++ loop: RK4 steps of one
    run's closed loop. ``arms`` (nominal, plant) may be given to share their C++ models between the
    loops of one thread (a batch); a loop and its arms are used by one thread at a time."""

    kernel = "compiled"

    def __init__(self, nominal: ArmDynamics, plant: ArmDynamics, law: LawParameters, actuation: Actuation,
                 reference: ExpTrajectory, h: float, sampled: bool, measured: str = "",
                 filter_gains: tuple[float, float] = (0.0, 0.0), arms: tuple[CArm, CArm] | None = None):
        self.lib = library()
        self.n = nominal.dof
        self.arms = arms if arms is not None else (CArm(nominal), CArm(plant))
        self.spec = make_spec(self.n, h, sampled, measured, filter_gains, law, actuation, reference)
        handle = self.lib.tsmc_loop_new(ctypes.byref(self.spec), self.arms[0].handle, self.arms[1].handle)
        if not handle:
            raise _error(self.lib, "tsmc_loop_new")
        self._loop = _LoopHandle(self.lib, handle, *self.arms)

    def run(self, k0: int, steps: int, state: Any, ref: np.ndarray, mid: np.ndarray, noise: np.ndarray, spn: float,
            hold: int, mrows: np.ndarray | None, out: Any) -> None:
        """See :meth:`app.core.sim.kernel.Loop.run`."""
        c = out.count
        if c + steps > out.capacity:
            raise ValueError(f"records: room for {out.capacity - c} rows, {steps} asked")
        rows = [out.data[name][c:] for name in out.data]
        m = 0 if mrows is None else len(mrows)
        code = self.lib.tsmc_loop_run(self._loop.handle, k0, steps, _p(state.x), _p(state.tau), _p(state.est),
                                      _p(ref[0]), _p(ref[1]), _p(ref[2]), _p(mid[0]), _p(mid[1]), _p(mid[2]), _p(noise),
                                      len(noise), spn, hold, _p(mrows), m, *(_p(r) for r in rows), _p(state.z))
        if code == 1:
            raise IndexError(ERRORS[1])
        if code:
            raise _error(self.lib, ERRORS.get(code, f"tsmc_loop_run returned {code}"))
        out.count = c + steps

    def law(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ_act, σ) of the law at time t for the controller's view (q, q̇), the reference at t
        evaluated in C++ (the accurate integrator's records and sampled controller)."""
        return self.law_z(t, q, v)[:2]

    def law_z(self, t: float, q: np.ndarray, v: np.ndarray, z: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(τ_act, σ, ż) of :meth:`law` with a stateful law's integrator z (None: 0; ż: its rate,
        zeros for the stateless laws)."""
        tau, sigma, rate = np.empty(self.n), np.empty(self.n), np.empty(self.n)
        zz = None if z is None else np.ascontiguousarray(z, dtype=float)
        self.lib.tsmc_loop_law(self._loop.handle, t, _p(np.ascontiguousarray(q, dtype=float)),
                               _p(np.ascontiguousarray(v, dtype=float)), _p(zz), _p(tau), _p(sigma), _p(rate))
        return tau, sigma, rate


class StepFailed(FloatingPointError):
    """The accurate integrator stopped inside a segment: ``rows`` were recorded, ``why`` says why
    (the state left the limits, or the step size collapsed)."""

    def __init__(self, rows: int, code: int, t: float):
        super().__init__(f"{ERRORS[code]} at t = {t:.4f} s")
        self.rows, self.code = rows, code


class Rodas4:
    """The accurate integrator's C++ half: RODAS4 with error control on one loop's continuous-time
    closed loop (see closed_loop.cpp). :meth:`segment` integrates over grid points with the noise
    row and the held torque (or the law) fixed, recording the state, σ and τ at each. The state is
    (q, q̇), or (q, q̇, z) for a stateful law (the STA) in continuous control (:attr:`size`)."""

    def __init__(self, loop: CompiledLoop, rtol: float, atol: float, h0: float, q_limit: float, v_limit: float):
        self.loop, self.lib, self.n = loop, loop.lib, loop.n
        handle = self.lib.tsmc_accurate_new(loop._loop.handle, rtol, atol, h0, q_limit, v_limit)
        self._acc = _AccurateHandle(self.lib, handle, loop)
        self.counts = np.zeros(3, dtype=np.int64)  # accepted steps, rejected steps, right-hand sides
        self.size = (3 if loop.spec.law.kind == LAWS["sta"] and not loop.spec.sampled else 2) * self.n  # closed_loop.cpp's m

    def segment(self, k: int, stop: int, dt: float, x: np.ndarray, w: np.ndarray, held: np.ndarray | None, last: bool,
                rows: dict[str, np.ndarray]) -> int:
        """Grid points k … stop − 1 (and stop if ``last``) into ``rows`` (arrays from row 0); x in/out.
        Returns the rows written; :class:`StepFailed` when the state leaves the limits or the step
        size collapses."""
        done = ctypes.c_long(0)
        code = self.lib.tsmc_accurate_segment(self._acc.handle, k, stop, dt, _p(x), _p(np.ascontiguousarray(w, dtype=float)),
                                              _p(held), int(last), _p(rows["q"]), _p(rows["v"]), _p(rows["sigma"]),
                                              _p(rows["tau"]), ctypes.byref(done), self.counts.ctypes.data_as(_L))
        if code in (2, 4):
            raise StepFailed(done.value, code, (k + done.value) * dt)
        if code:
            raise _error(self.lib, ERRORS.get(code, f"tsmc_accurate_segment returned {code}"))
        return done.value
