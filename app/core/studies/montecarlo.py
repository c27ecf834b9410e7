"""Robustness studies: Monte Carlo over the uncertainty and the noise, per controller.

Each case draws, from one seeded generator: the uncertainty factor u ~ U(0, u_max), which bounds
are hit (each uncertain parameter of :func:`app.core.model.dynamics.uncertain_parameters` at 0 or at its
bound, with probability ½ each: the vertices of the box of eq. 17 / 19), and the noise seed.
Every controller is run on *the same* cases, so their distributions compare like with like.

Runs go through ``dask.distributed``: a ``LocalCluster`` by default, or the scheduler whose
address the user gives (``python -m app --scheduler tcp://host:8786``, or
:func:`connect`), so a lab can use its own cluster; its workers need tsmc-lab installed.
Without a client (``client=None``) the cases run in this process, for small studies and tests.
With a client they are handed over in waves of :data:`WAVE` runs.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from ..scenario.definition import Scenario
from ..sim.metrics import over_joints
from ..sim.simulate import simulate
from .compare import same_conditions

STUDY_SUMMARY = ("iae", "t_e")
MAX_CASES = 5_000
MAX_STUDY_WORK = 200_000_000  # cases × controllers × joint-steps of one study (≈ 15 min on 2 cores for the 2-link arm)
# runs handed to dask at once: the next wave goes once this one is in, so a study whose long job
# pauses between turns (app.ui.jobs.turns) stops computing within a wave (the results are the
# same: every case runs on its own); 40 keeps a cluster of a few dozen workers busy
WAVE = 40


def draw_cases(base: Scenario, count: int, seed: int = 0, u_max: float = 2.0) -> list[Scenario]:
    """``count`` situations around ``base``: u, which bounds are hit, noise seed."""
    if not 1 <= count <= MAX_CASES:
        raise ValueError(f"count: must be 1 to {MAX_CASES}, got {count}")
    if not 0.0 <= u_max <= 10.0:
        raise ValueError(f"u_max: must be in [0, 10], got {u_max}")
    rng = np.random.default_rng(seed)
    n_par = len(base.uncertain_parameters)
    out = []
    for _ in range(count):
        mix = tuple(float(x) for x in rng.integers(0, 2, n_par))
        out.append(dataclasses.replace(base, uncertainty=float(rng.uniform(0.0, u_max)), uncertainty_mix=mix,
                                       seed=int(rng.integers(0, 2**31 - 1))))
    return out


def with_controller(case: Scenario, controller: Scenario) -> Scenario:
    """``controller``'s controller side in ``case``'s situation."""
    return same_conditions(controller, case)


def run_case(sc: Scenario) -> dict[str, Any]:
    """One run, summarised (picklable; what a dask worker returns): IAE summed over the joints,
    t_e of the slowest joint (∞ if one never settles or the run diverged)."""
    res = simulate(sc)
    summary = over_joints(res.metrics, res.status)
    return {
        "status": res.status,
        "iae": summary["iae"],
        "t_e": summary["t_e"],
        "uncertainty": sc.uncertainty,
        "mix": sc.uncertainty_mix,
        "seed": sc.seed,
    }


@dataclass
class Study:
    labels: list[str]  # one per controller
    cases: list[Scenario]  # the situations (controller side of the first controller)
    rows: dict[str, list[dict[str, Any]]]  # label -> one summary per case, in case order

    def values(self, label: str, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.rows[label]], dtype=float)

    def stats(self, label: str, key: str) -> dict[str, float]:
        """Median, quartiles, 95th percentile, max and the share of finite values."""
        x = self.values(label, key)
        fin = x[np.isfinite(x)]
        if fin.size == 0:
            return {"median": math.inf, "q1": math.inf, "q3": math.inf, "p95": math.inf, "max": math.inf, "finite": 0.0}
        xs = np.where(np.isfinite(x), x, np.inf)
        def q(p: float) -> float:  # between two ∞ values NumPy interpolates to NaN: that is ∞ too
            v = float(np.quantile(xs, p))
            return v if math.isfinite(v) else math.inf

        return {"median": q(0.5), "q1": q(0.25), "q3": q(0.75), "p95": q(0.95), "max": float(np.max(xs)),
                "finite": float(fin.size / x.size)}


def check_study(base: Scenario, controllers: dict[str, Scenario], count: int) -> None:
    """``ValueError`` unless the study fits its budget (cases × controllers × joint-steps)."""
    if not controllers:
        raise ValueError("controllers: at least one is needed")
    if not 1 <= count <= MAX_CASES:
        raise ValueError(f"count: must be 1 to {MAX_CASES}, got {count}")
    work = count * len(controllers) * base.duration / base.dt * base.dof
    if work > MAX_STUDY_WORK:
        raise ValueError(f"count: cases × controllers × duration/dt × joints = {work:.3g} exceeds the study budget of "
                         f"{MAX_STUDY_WORK:.0e}; use fewer cases or a shorter run")


def equal_effort(controllers: dict[str, Scenario], kind: str) -> dict[str, Scenario]:
    """The controllers with their gains scaled (:func:`app.core.studies.compare.matched`, each
    effort measured where it is true) so that each uses the first one's ``kind`` effort ("peak"
    or "rms") on the first one's case."""
    from .compare import matched

    labels = list(controllers)
    first = controllers[labels[0]]
    out = {labels[0]: first}
    for label in labels[1:]:
        out[label] = matched(same_conditions(controllers[label], first), first, kind).scenario
    return out


def study(
    base: Scenario,
    controllers: dict[str, Scenario],
    count: int,
    seed: int = 0,
    u_max: float = 2.0,
    client: Any = None,
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Study:
    """Run every controller on the same ``count`` cases (through ``client`` if given)."""
    check_study(base, controllers, count)
    cases = draw_cases(base, count, seed, u_max)
    jobs = [(label, i, with_controller(case, ctrl)) for label, ctrl in controllers.items() for i, case in enumerate(cases)]
    rows: dict[str, list] = {label: [None] * count for label in controllers}
    for done, (label, i, row) in enumerate(_run(jobs, client, cancel), start=1):
        rows[label][i] = row
        if progress is not None and (done % 10 == 0 or done == len(jobs)):
            progress(done / len(jobs))
    if any(r is None for rs in rows.values() for r in rs):
        raise RuntimeError("study: cancelled")
    return Study(list(controllers), cases, rows)


def _run(jobs: list[tuple[str, int, Scenario]], client: Any, cancel) -> Iterable[tuple[str, int, dict]]:
    if client is None:
        for label, i, sc in jobs:
            if cancel is not None and cancel():
                return
            yield label, i, run_case(sc)
        return
    from distributed import as_completed

    for start in range(0, len(jobs), WAVE):  # in waves: a study whose consumer pauses stops computing
        wave = jobs[start:start + WAVE]
        futures = client.map(run_case, [sc for _, _, sc in wave], pure=False)
        where = {f.key: (label, i) for f, (label, i, _) in zip(futures, wave)}
        try:
            for future in as_completed(futures):
                if cancel is not None and cancel():
                    return
                label, i = where[future.key]
                yield label, i, future.result()
        finally:
            client.cancel([f for f in futures if not f.done()])
