"""The batch engine equals the single-run simulator; gain maps are built from it."""
import dataclasses
import math

import numpy as np
import pytest

from app.core import paper_scenario, simulate
from app.core.sim.batch import check_batch, simulate_batch
from app.core.studies.sweep import axis, gain_map


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
@pytest.mark.parametrize("controller", ["tsm", "tsm_discontinuous", "smc", "ctc"])
def test_batch_runs_equal_single_runs(robot, controller):
    base = dataclasses.replace(paper_scenario(robot), duration=1.0, controller=controller)
    scs = [dataclasses.replace(base, beta=b, k1=k, lam=b, kp=10 * k) for b, k in ((5.0, 2.0), (15.0, 10.0), (0.5, 30.0))]
    batch = simulate_batch(scs)
    for sc, metrics, status in zip(scs, batch.metrics, batch.status):
        single = simulate(sc)
        assert status == single.status == "ok"
        for mb, ms in zip(metrics, single.metrics):
            assert mb["iae"] == pytest.approx(ms["iae"], rel=1e-6)
            assert mb["l2"] == pytest.approx(ms["l2"], rel=1e-4)
            # TV is the metric that is not dt-converged either: rounding differences of the
            # batched Pinocchio calls grow in its fast torque oscillation (tests/test_simulate.py)
            assert mb["tv"] == pytest.approx(ms["tv"], rel=1e-2)
            assert mb["max_tau"] == pytest.approx(ms["max_tau"], rel=1e-6)


def test_batch_marks_diverged_runs_and_keeps_the_others():
    base = dataclasses.replace(paper_scenario("planar_rr"), controller="ctc", duration=2.0, dt=1e-2)
    batch = simulate_batch([dataclasses.replace(base, kd=1e3, kp=1e6), dataclasses.replace(base, kd=20.0, kp=100.0)])
    assert batch.status == ["diverged", "ok"] and batch.t_end[0] < 2.0
    assert all(math.isfinite(m["iae"]) for m in batch.metrics[0])


def test_batch_refuses_mixed_situations():
    a = paper_scenario("planar_rr")
    with pytest.raises(ValueError, match="uncertainty: every scenario of a batch must share it"):
        check_batch([a, dataclasses.replace(a, uncertainty=0.5)])
    with pytest.raises(ValueError, match="q_noise: the batch engine does not model measurement noise"):
        check_batch([dataclasses.replace(a, control=200.0, q_noise=1e-3)])


@pytest.mark.parametrize("robot", ["planar_rr", "puma560"])
def test_batch_sampled_runs_equal_single_runs(robot):
    """Sampled control (200 Hz, torque held through the stages): the batch engine's metrics equal
    simulate()'s, TV included (sampled TV is a physical, dt-converged quantity)."""
    base = dataclasses.replace(paper_scenario(robot), duration=1.0, control=200.0, surface="inverse")
    scs = [dataclasses.replace(base, k2=k) for k in (5.0, 30.0)]
    batch = simulate_batch(scs)
    for sc, metrics in zip(scs, batch.metrics):
        single = simulate(sc)
        for mb, ms in zip(metrics, single.metrics):
            for key in ("iae", "tv", "l2", "max_tau"):
                assert mb[key] == pytest.approx(ms[key], rel=1e-6), key


def test_gain_map_grid_and_best_cell():
    base = dataclasses.replace(paper_scenario("planar_rr"), duration=1.0, surface="inverse", noise_power=0.0)
    x, y = axis("k2", 1.0, 50.0, 3), axis("beta", 2.0, 30.0, 2)
    gm = gain_map(base, "k2", x, "beta", y)
    assert gm.maps["iae"].shape == (2, 3) and np.all(gm.status == "ok")
    i, j = gm.best("iae")
    best = gm.scenario(i, j)
    assert best.k2 == (x[j],) * 2 and best.beta == (y[i],) * 2
    single = simulate(best)
    assert gm.maps["iae"][i, j] == pytest.approx(sum(m["iae"] for m in single.metrics), rel=1e-6)
    assert gm.maps["iae"][i, j] == np.min(gm.maps["iae"])


@pytest.mark.parametrize(
    "args, message",
    [(("k9", 1, 2, 3), "gain: must be one of"), (("k1", 2, 1, 3), "0 < low < high"), (("rho", 0.5, 0.5, 3), "low < high"), (("k1", 1, 2, 1), "2 to 16"),
     (("k2", 1.0, math.inf, 3), r"^k2 to: must be a finite number, got inf"),  # issue 25: inf was a map of NaN gains
     (("rho", -math.inf, 0.5, 3), r"^rho from: must be a finite number, got -inf"), (("kp", 1.0, 10**400, 3), "kp to: must be a finite")],
)
def test_bad_axes(args, message):
    with pytest.raises(ValueError, match=message):
        axis(*args)


@pytest.mark.parametrize("engine, threads", [("compiled", 1), ("compiled", 2), ("numpy", 1)])
def test_a_stop_rule_stops_its_runs_at_chunk_boundaries_and_leaves_the_others_bit_for_bit(engine, threads, monkeypatch):
    """The racing hook (simulate_batch(..., stop=rule)) in both engines: the rule is asked per run
    at every chunk boundary with bounds that only grow; the runs it stops end there ("stopped",
    their metrics the bounds: ≤ the finished run's), every other run's metrics are those of the
    batch without a rule, to the bit."""
    from app.core import opening_scenario
    from app.core.sim.simulate import CHUNK

    monkeypatch.setenv("TSMC_LAB_KERNEL", "compiled" if engine == "compiled" else "python")
    base = dataclasses.replace(opening_scenario("planar_rr"), duration=1.0)
    scs = [dataclasses.replace(base, k2=(k, k)) for k in (5.0, 30.0, 120.0, 60.0)]
    whole = simulate_batch(scs, threads=threads)
    asked: dict[int, list[float]] = {}

    def rule(run, bounds):
        asked.setdefault(run, []).append(sum(m["iae"] for m in bounds))
        return run in (0, 3) and len(asked[run]) == (1 if run == 0 else 2)  # run 0 at the first boundary, run 3 at the second

    raced = simulate_batch(scs, threads=threads, stop=rule)
    assert raced.status == ["stopped", "ok", "ok", "stopped"] and whole.status == ["ok"] * 4
    assert list(raced.steps) == [CHUNK, 1000, 1000, 2 * CHUNK] and list(whole.steps) == [1000] * 4
    assert raced.metrics[1] == whole.metrics[1] and raced.metrics[2] == whole.metrics[2]
    for r in (0, 3):
        for b, f in zip(raced.metrics[r], whole.metrics[r]):
            assert b["iae"] < f["iae"] and b["max_tau"] <= f["max_tau"] and b["tv"] <= f["tv"]
    assert len(asked[1]) == len(asked[2]) == 1000 // CHUNK - 1  # every boundary before the end
    assert all(v == sorted(v) for v in asked.values())
