"""A run's record: :class:`Result` (arrays on the grid t_k = k·dt, status, metrics) and how one is
built from the recorded rows (:func:`build_result`) or from streamed ones (:func:`result_from`);
:class:`Snapshot`, a running run's partial result, whole or its newest rows; :func:`thin` for
plots of long records.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np

from ..model.dynamics import Limits
from ..model.trajectory import ExpTrajectory
from ..scenario.definition import Scenario
from .metrics import joint_metrics

FIELDS = ("q", "v", "sigma", "tau", "w")  # what a run records per step (tau = τ_cmd after saturation)


@lru_cache(maxsize=64)
def thin(k: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` samples out of ``k``, evenly spread, first and last
    included (what a plot draws of a long record). Read-only and kept per (k, max_points): a live
    plot asks for the same ones ten times a second."""
    out = np.arange(k) if k <= max_points else np.unique(np.linspace(0, k - 1, max_points).astype(int))
    out.flags.writeable = False
    return out


@dataclass
class Result:
    """Recorded run, sampled at every integrator step t_k = k·dt (arrays are (K, dof)).

    ``tau_cmd`` is the actuators' torque (the controller's, clipped at the effort limits when
    the scenario saturates), ``tau`` the applied one (τ_cmd + noise).
    ``status``: ``ok``, ``diverged``, ``cancelled``, ``error`` or ``running`` (a partial
    snapshot). ``metrics`` holds one dict per joint (see :mod:`app.core.sim.metrics`); ``method``
    says which integrator made the run (``rk4`` or ``accurate``); ``theory`` holds the
    predictions of :func:`app.core.studies.theory.predict` when someone asked for them.
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    e: np.ndarray
    ed: np.ndarray
    sigma: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    status: str = "ok"
    message: str = ""
    elapsed: float = 0.0  # wall-clock seconds
    metrics: list[dict] = field(default_factory=list)
    theory: list[dict] | None = None
    method: str = "rk4"
    reference: ExpTrajectory | None = None  # q_d(t) of the run (None: recorded rows, e.g. a live window)
    kernel: str = ""  # the fixed-step kernel that made it: "compiled" or "python" ("" for the accurate integrator)

    @property
    def t_end(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def diverged_at(self) -> float | None:
        """The time at which a diverged run stopped (None if it did not diverge)."""
        return self.t_end if self.status == "diverged" else None


STREAMED = ("q", "v", "sigma", "tau_cmd", "tau")  # the arrays a partial result is made of


def result_from(sc: Scenario, reference: ExpTrajectory, arrays: dict[str, np.ndarray], status: str, message: str = "",
                elapsed: float = 0.0, method: str = "rk4", kernel: str = "") -> Result:
    """A :class:`Result` (no metrics) from its :data:`STREAMED` arrays on the grid t_k = k·dt; the
    reference rows and the errors are computed here from the run's ``reference``."""
    q = arrays["q"]
    t = np.arange(len(q)) * sc.dt
    qd, vd, _ = reference(t)
    return Result(sc, t, q, arrays["v"], qd, vd, q - qd, arrays["v"] - vd, arrays["sigma"], arrays["tau_cmd"],
                  arrays["tau"], status, message, elapsed, method=method, reference=reference, kernel=kernel)


def streamed_rows(arrays: dict[str, np.ndarray], start: int) -> dict[str, np.ndarray]:
    """The :data:`STREAMED` rows ``start`` … of recorded ``arrays`` (:data:`FIELDS`), copied: what
    :func:`build_result` makes of them, at a cost of the rows asked for."""
    tau_cmd = np.array(arrays["tau"][start:])
    return {"q": np.array(arrays["q"][start:]), "v": np.array(arrays["v"][start:]), "sigma": np.array(arrays["sigma"][start:]),
            "tau_cmd": tau_cmd, "tau": tau_cmd + arrays["w"][start:]}


class Snapshot:
    """The partial result of a running run, built when asked: whole (call it: a :class:`Result`,
    O(run so far)) or only its rows since a given one (:meth:`rows`, what a stream sends:
    O(new rows)). ``records()`` gives views of the recorded :data:`FIELDS`, ``elapsed()`` the
    wall-clock seconds so far."""

    def __init__(self, sc: Scenario, reference: ExpTrajectory, records: Callable[[], dict[str, np.ndarray]],
                 elapsed: Callable[[], float], kernel: str = ""):
        self.scenario, self.reference, self.kernel = sc, reference, kernel
        self._records, self._elapsed = records, elapsed

    @property
    def elapsed(self) -> float:
        return self._elapsed()

    def __call__(self) -> Result:
        return build_result(self.scenario, self.reference, self._records(), "running", "", self._elapsed(), False,
                            kernel=self.kernel)

    def rows(self, start: int) -> dict[str, np.ndarray]:
        """The :data:`STREAMED` rows ``start`` … recorded so far (copies)."""
        return streamed_rows(self._records(), start)


def build_result(sc: Scenario, reference: ExpTrajectory, arrays: dict[str, np.ndarray], status: str, message: str,
                 elapsed: float, final: bool, limits: Limits | None = None, method: str = "rk4", kernel: str = "",
                 feedforward: np.ndarray | None = None) -> Result:
    """A :class:`Result` from the recorded ``arrays`` (:data:`FIELDS`, on the grid t_k = k·dt);
    with ``final``, its metrics too (``feedforward``: the rows τ_ff(t_k) of the effort metrics;
    the predictions of :mod:`app.core.studies.theory` are separate)."""
    tau_cmd = arrays["tau"]
    res = result_from(sc, reference, {"q": arrays["q"], "v": arrays["v"], "sigma": arrays["sigma"], "tau_cmd": tau_cmd,
                                      "tau": tau_cmd + arrays["w"]}, status, message, elapsed, method, kernel)
    if final and len(res.t) > 0:
        res.metrics = joint_metrics(res.t, res.e, res.sigma, tau_cmd, sc.band, res.v, limits, status, feedforward)
    return res
