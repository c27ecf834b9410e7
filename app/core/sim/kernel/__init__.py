"""The closed loop's hot loop: two kernels, one contract.

A :class:`Loop` advances one run's state by ``steps`` classical RK4 steps of dt on the plant's
forward dynamics (eq. 7 with the true parameters)::

    q̈ = ABA_plant(q, q̇, τ_net),   τ_net = τ_act + w − f(q̇),   τ_act = clip(RNEA_nominal(q, q̇, a_cmd))

with a_cmd from the control law (eqs. 11/13 and the textbook laws of :mod:`app.core.control.laws`),
w the torque noise held over the step and the actuators of :mod:`app.core.model.actuators`.
``continuous`` control evaluates the law in all four stages (references at t_k, t_k + dt/2,
t_k + dt/2, t_k + dt); ``sampled`` control evaluates σ at t_k on every step and τ every ``hold``
steps, held (zero-order hold) through the stages, from the true state or from measured angles
and an exact or filtered velocity. Each step records q, q̇, σ, τ_act and w (:class:`Records`).

A stateful law (the super-twisting algorithm, :class:`~app.core.control.laws.SuperTwisting`) has
an integrator z per joint, ż = g(s) (= −β·sign(s)), carried in :class:`State`: in continuous
control z is part of the RK4 state (each stage's law reads its stage's z, and z advances with
the stage rates like q and q̇); in sampled control z is what a digital controller keeps, updated
at each sample by forward Euler over the sample period, z ← z + T_s·g(s_m) (after the sample's
torque), and held in between.

The two kernels:

* **compiled** (:mod:`~app.core.sim.kernel.compiled`, ``closed_loop.cpp``): the whole loop in
  C++ on Pinocchio's own templates, ≈ 5× faster; built once per machine into a cache
  (:mod:`~app.core.sim.kernel.build`), which needs a C++ compiler;
* **python** (:mod:`~app.core.sim.kernel.python`): the same loop as generated Python, the
  fallback where nothing is built and the oracle the compiled kernel is tested against (they
  give the same floats: tests/test_compiled.py).

:func:`loop_for` picks one for a run: the compiled kernel when its library is built and it models
the run's arm and law, else the Python one. ``TSMC_LAB_KERNEL=python`` forces the fallback;
``TSMC_LAB_KERNEL=compiled`` makes a missing library an error instead.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from ...control.laws import Controller
from ..result import FIELDS
from ..setup import Setup

KERNELS = ("auto", "compiled", "python")
ENV = "TSMC_LAB_KERNEL"


@dataclass
class State:
    """What a loop carries from one call to the next (arrays, changed in place)."""

    x: np.ndarray  # (q, q̇): rad, rad/s (2·dof)
    tau: np.ndarray  # the held τ_act of sampled control, N·m (dof)
    est: np.ndarray  # the velocity filter's (z_prev, v̂): rad, rad/s (2·dof)
    z: np.ndarray  # a stateful law's integrator (the STA's z, rad/s²; 0 for the other laws) (dof)

    @classmethod
    def initial(cls, q0: Sequence[float], v0: Sequence[float]) -> "State":
        """At rest on (q0, v0), τ = 0, z = 0; the filter starts at the true state."""
        x = np.array(tuple(q0) + tuple(v0), dtype=float)
        return cls(x, np.zeros(len(q0)), x.copy(), np.zeros(len(q0)))


class Records:
    """The rows a loop writes, one per step: :data:`~app.core.sim.result.FIELDS` (q, q̇, σ, τ_act, w),
    in arrays allocated once for ``capacity`` steps (8 bytes per value; a snapshot costs nothing)."""

    def __init__(self, capacity: int, dof: int):
        self.capacity = capacity
        self.data = {name: np.empty((capacity, dof)) for name in FIELDS}
        self.count = 0

    def __len__(self) -> int:
        return self.count

    def arrays(self) -> dict[str, np.ndarray]:
        """Views of the rows written so far, (count, dof) each."""
        return {name: a[:self.count] for name, a in self.data.items()}

    def append(self, **row: Any) -> None:
        """One row written by the caller (a run's final sample)."""
        for name in FIELDS:
            self.data[name][self.count] = row[name]
        self.count += 1

    def truncate(self, k: int) -> None:
        self.count = min(self.count, k)


class Loop(Protocol):
    """One run's RK4 loop (see the module docstring)."""

    kernel: str  # "compiled" or "python"

    def run(self, k0: int, steps: int, state: State, ref: np.ndarray, mid: np.ndarray, noise: np.ndarray, spn: float,
            hold: int, mrows: np.ndarray | None, out: Records) -> None:
        """Advance ``steps`` steps from step index ``k0``: ``ref`` and ``mid`` are (3, steps + 1, dof)
        and (3, steps, dof) arrays of (q_d, q̇_d, q̈_d) at t_k and t_k + dt/2; step k holds the noise
        row ``noise[floor(k / spn + 1e-9)]`` and, when measuring, samples ``mrows[k // hold]``;
        ``state`` moves on and ``out`` gets one row per step. The arithmetic may raise (overflow,
        Pinocchio's errors): the rows before it are in ``out``."""
        ...


def choice() -> str:
    """``TSMC_LAB_KERNEL``: ``auto`` (the default), ``compiled`` or ``python``."""
    value = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if value not in KERNELS:
        raise ValueError(f"{ENV}: must be one of {', '.join(KERNELS)}, got {value!r}")
    return value


def loop_for(setup: Setup, controller: Controller | None = None, kernel: str | None = None, arms: Any = None) -> Loop:
    """The loop of ``setup``'s run (with ``controller`` instead of the setup's, for a batch):
    compiled if available and able (see the module docstring), else Python. ``arms``: C++ arm
    models to share between the compiled loops of one thread."""
    from .build import Unavailable

    kernel = kernel or choice()
    sc = setup.scenario
    controller = controller or setup.controller
    if kernel != "python":
        from . import compiled

        try:
            law = controller.parameters()
            if law is None:
                raise Unavailable(f"the compiled kernel has no form of {type(controller).__name__} with this power")
            return compiled.CompiledLoop(setup.nominal, setup.plant, law, setup.actuation, setup.reference, sc.dt,
                                         sc.control != "continuous", setup.measured, setup.filter_gains, arms)
        except Unavailable:
            if kernel == "compiled":
                raise
    from .python import PythonLoop

    return PythonLoop(controller, sc.dof, sc.control != "continuous", setup.nominal, setup.plant, sc.dt, setup.actuation,
                      setup.measured, setup.filter_gains)


def compiled_available() -> bool:
    """Whether the compiled kernel's library is built and loads (never builds it)."""
    from .build import Unavailable
    from .compiled import library

    try:
        library()
    except (Unavailable, OSError):
        return False
    return True


def kernel_info() -> str:
    """One line on the kernel runs use here, for the app's banner."""
    from .build import Unavailable, library_path

    if choice() == "python":
        return f"kernel: Python ({ENV}=python)"
    try:
        path = library_path()
    except Unavailable as exc:
        return f"kernel: Python — the compiled one cannot be built: {exc}"
    if compiled_available():
        return f"kernel: compiled C++ ({path})"
    return f"kernel: Python until the compiled one is built ({path}, about a minute)"


def build_kernel_in_background(done: Callable[[str], None] | None = None) -> threading.Thread | None:
    """Start building the compiled kernel in a daemon thread if it is wanted and missing (the
    Python kernel serves meanwhile; runs switch at their next start); ``done`` gets one line on
    the outcome of that build. None when there is nothing to build, also when it cannot be built
    (no compiler: :func:`kernel_info`, the banner's line, says so; issue 35: it was said twice)."""
    from .build import Unavailable, build, library_path

    if choice() == "python" or compiled_available():
        return None
    try:
        library_path()
    except Unavailable:
        return None

    def work() -> None:
        try:
            path = build()
            line = f"kernel: compiled C++ from now on ({path})"
        except Unavailable as exc:
            line = f"kernel: Python — building the compiled one failed: {str(exc).splitlines()[0]}"
        if done:
            done(line)

    thread = threading.Thread(target=work, name="kernel-build", daemon=True)
    thread.start()
    return thread
