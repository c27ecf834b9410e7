"""The compiled kernel (app/core/sim/kernel/closed_loop.cpp) against its oracles.

* Its arm models against Pinocchio's Python bindings (RNEA, ABA, on every robot, nominal and
  plant with eq. 17's load): bit for bit, since both are the same templates.
* Its RK4 loop against the Python kernel on every robot, controller and mode (continuous,
  sampled, saturation, friction, measurement noise, filtered velocity, payload, divergence):
  **bit for bit**. The stated tolerance is 0: both kernels do the same operations in the same
  order, with the same libm and no fused multiply-add (build.py's -ffp-contract=off), and the
  Pinocchio algorithms are the same code; any difference is a bug, not round-off.
* Its accurate integrator (RODAS4) against scipy's Radau and DOP853 at tight tolerances.
* The fallback: with TSMC_LAB_KERNEL=python (what a machine without a compiler runs) the
  results are the compiled ones; with no compiler the Python kernel serves.
"""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from deadlines import DEADLINE

from app.core import ROBOT_NAMES, load_arm, opening_scenario, paper_scenario, simulate, simulate_accurate, simulate_batch
from app.core.sim.kernel import ENV, kernel_info, loop_for
from app.core.sim.kernel.build import library_path
from app.core.sim.kernel.compiled import CArm
from app.core.sim.setup import prepare

FIELDS = ("q", "v", "sigma", "tau_cmd", "tau")


def run_with(kernel, sc, monkeypatch):
    monkeypatch.setenv(ENV, kernel)
    res = simulate(sc)
    assert res.kernel == kernel
    return res


def assert_identical(a, b):
    assert a.status == b.status and len(a.t) == len(b.t), (a.status, b.status, len(a.t), len(b.t))
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.metrics == b.metrics


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_the_cpp_arm_models_are_pinocchios(robot):
    arm = load_arm(robot)
    rng = np.random.default_rng(3)
    for dyn in (arm.nominal, arm.plant(1.0)):
        c = CArm(dyn)
        data = dyn.model.createData()
        for _ in range(20):
            q, v, a = rng.normal(size=(3, arm.dof))
            if dyn.state_hook is not None:
                dyn.state_hook(q)  # eq. (17): the load's mass at this q, as the C++ arm sets it itself
            assert np.array_equal(c.rnea(q, v, a), pin.rnea(dyn.model, data, q, v, a))
            assert np.array_equal(c.aba(q, v, a), pin.aba(dyn.model, data, q, v, a))


def cases():
    planar, puma = opening_scenario("planar_rr"), paper_scenario("puma560")
    short = dict(duration=1.5)
    yield "planar continuous TSM, u = 1 and noise", dataclasses.replace(planar, **short)
    yield "planar printed β 10 s", paper_scenario("planar_rr")
    yield "puma paper case", dataclasses.replace(puma, **short)
    yield "puma friction", dataclasses.replace(puma, friction=True, **short)
    yield "puma saturated", dataclasses.replace(puma, saturate=True, k2=(400.0, 800.0, 400.0), **short)
    yield "planar sampled 200 Hz", dataclasses.replace(planar, control=200.0, **short)
    yield "planar sampled, q noise, filtered q̇", dataclasses.replace(planar, control=500.0, q_noise=2e-4, velocity="filtered", **short)
    yield "puma sampled, q noise, exact q̇, friction", dataclasses.replace(puma, control=250.0, q_noise=1e-4, friction=True, **short)
    yield "planar discontinuous sign", dataclasses.replace(planar, controller="tsm_discontinuous", switching="sign", k1=0.0, **short)
    yield "planar discontinuous sat + k1", dataclasses.replace(planar, controller="tsm_discontinuous", switching="sat", **short)
    yield "planar SMC", dataclasses.replace(planar, controller="smc", **short)
    yield "planar SMC sign sampled", dataclasses.replace(planar, controller="smc", switching="sign", control=100.0, **short)
    yield "planar computed torque", dataclasses.replace(planar, controller="ctc", **short)
    yield "planar super-twisting", dataclasses.replace(planar, controller="sta", **short)
    yield "puma super-twisting sampled, q noise, friction", dataclasses.replace(puma, controller="sta", control=250.0, q_noise=1e-4,
                                                                                  friction=True, lam=10.0, **short)
    yield "planar nominal plant", dataclasses.replace(planar, plant="nominal", noise_power=0.0, **short)
    yield "planar noise every step", dataclasses.replace(planar, noise_sample_time=1e-3, **short)
    for robot in ROBOT_NAMES[2:]:  # the example-robot-data arms: payload, saturation at the URDF limits
        yield f"{robot} preset", dataclasses.replace(paper_scenario(robot), duration=0.6)


@pytest.mark.parametrize("name,sc", list(cases()), ids=[name for name, _ in cases()])
def test_compiled_equals_the_python_kernel_bit_for_bit(name, sc, monkeypatch):
    assert_identical(run_with("compiled", sc, monkeypatch), run_with("python", sc, monkeypatch))


def test_a_diverging_run_stops_at_the_same_step_in_both_kernels(monkeypatch):
    # explicit RK4 is unstable for |λ|·dt > 2.8: kd = 1e3 1/s with dt = 10 ms blows up (as in test_simulate)
    sc = dataclasses.replace(paper_scenario("planar_rr"), controller="ctc", kp=1e6, kd=1e3, duration=5.0, dt=1e-2)
    a, b = run_with("compiled", sc, monkeypatch), run_with("python", sc, monkeypatch)
    assert a.status == b.status == "diverged", a.message
    assert_identical(a, b)
    assert a.message.split(":")[0] == b.message.split(":")[0]  # "diverged at t = …"


def test_the_batch_through_the_compiled_kernel_is_simulate_run_by_run(monkeypatch):
    base = dataclasses.replace(opening_scenario("planar_rr"), duration=1.0)
    scs = [dataclasses.replace(base, k2=k2, beta=b) for k2 in (5.0, 30.0, 120.0) for b in (5.0, 12.0)]
    monkeypatch.setenv(ENV, "compiled")
    batch = simulate_batch(scs)
    threaded = simulate_batch(scs, threads=2)
    for sc, status, metrics, m2 in zip(scs, batch.status, batch.metrics, threaded.metrics):
        res = simulate(sc)
        assert status == res.status and metrics == res.metrics == m2
    monkeypatch.setenv(ENV, "python")  # the NumPy engine agrees to round-off, amplified where the loop chatters
    numpy_batch = simulate_batch(scs)
    for sc, m_c, m_p in zip(scs, batch.metrics, numpy_batch.metrics):
        for row_c, row_p in zip(m_c, m_p):
            for key, rel in CHATTER_TOLERANCE.items() if sc.k2[0] >= 120 else dict.fromkeys(CHATTER_TOLERANCE, 1e-10).items():
                assert row_c[key] == pytest.approx(row_p[key], rel=rel), (sc.k2, sc.beta, key)


# k2 = 120 with β = 12 at 1 kHz: the sampled loop chatters (k2·Ts·|σ|^(ρ−1) is not small near σ = 0),
# and the NumPy batch, which orders its sums otherwise than the compiled loop, sees its round-off
# grown step by step: measured (2-link, 1 s) IAE 6e-11, ‖τ‖₂ 1.2e-7, TV 1.2e-4 relative (TV adds
# |Δτ| of every step, the chatter's included); the five other cases agree to 1.1e-13 in every metric.
CHATTER_TOLERANCE = {"iae": 1e-9, "tv": 1e-3, "l2": 1e-6, "max_tau": 1e-12}


def test_live_mode_steps_the_compiled_loop(monkeypatch):
    from app.core import LiveRun

    sc = opening_scenario("planar_rr")
    monkeypatch.setenv(ENV, "compiled")
    live = LiveRun(sc)
    assert live.kernel == "compiled"
    live.advance(1234)
    monkeypatch.setenv(ENV, "python")
    res = simulate(dataclasses.replace(sc, duration=1.5))
    w = live.window()
    assert np.array_equal(w.q, res.q[:1234]) and np.array_equal(w.tau_cmd, res.tau_cmd[:1234])


ACCURATE = [
    ("planar opening", opening_scenario("planar_rr")),
    ("planar printed, clean", dataclasses.replace(paper_scenario("planar_rr"), uncertainty=0.0, noise_power=0.0, duration=4.0)),
    ("puma inverse, noise", dataclasses.replace(paper_scenario("puma560"), surface="inverse", duration=4.0)),
    ("planar discontinuous sign", dataclasses.replace(opening_scenario("planar_rr"), controller="tsm_discontinuous",
                                                        switching="sign", k1=0.0, duration=3.0)),
    ("planar sampled, filtered", dataclasses.replace(opening_scenario("planar_rr"), control=200.0, q_noise=1e-4,
                                                       velocity="filtered", duration=3.0)),
    ("puma friction", dataclasses.replace(paper_scenario("puma560"), friction=True, surface="inverse", duration=3.0)),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,sc", ACCURATE, ids=[n for n, _ in ACCURATE])
def test_compiled_rodas4_is_scipys_solution(name, sc):
    """RODAS4 at rtol 1e-7 (what the app runs) against scipy at rtol 1e-9 (Radau for continuous
    control, DOP853 between samples): the states to 1e-5 rad, every metric to 0.5 % (TV and the
    2-norm are the most sensitive; the app flags differences above 2 %)."""
    fast = simulate_accurate(sc, method="compiled")
    ref = simulate_accurate(sc, rtol=1e-9, method="scipy")
    assert fast.status == ref.status == "ok"
    assert np.max(np.abs(fast.q - ref.q)) < 1e-5
    for row_f, row_r in zip(fast.metrics, ref.metrics):
        for key in ("iae", "tv", "l2", "max_tau"):
            assert row_f[key] == pytest.approx(row_r[key], rel=5e-3, abs=1e-9), (key, row_f[key], row_r[key])
        for key in ("t_sigma", "t_e"):
            assert row_f[key] == pytest.approx(row_r[key], abs=2 * sc.dt) or row_f[key] == row_r[key], key


def test_rodas4_error_follows_its_tolerance():
    """On a coarse grid (dt = 20 ms, so the steps are the error control's, not the grid's), the
    error against a far tighter solve shrinks with rtol: 1000× tighter, ≥ 100× smaller (measured
    1.2e-6 → 4.5e-10 for the TSM), and it is below the tolerance asked for."""
    for controller in ("ctc", "tsm"):
        sc = dataclasses.replace(opening_scenario("planar_rr"), plant="nominal", noise_power=0.0, controller=controller,
                                 duration=2.0, dt=0.02)
        ref = simulate_accurate(sc, rtol=1e-11, method="compiled")
        errors = [np.max(np.abs(simulate_accurate(sc, rtol=r, method="compiled").q - ref.q)) for r in (1e-4, 1e-7)]
        assert errors[1] < errors[0] / 100 and errors[1] < 1e-7 * 10, (controller, errors)


def test_rodas4_default_tolerance_gives_the_converged_torque_variation():
    """The PUMA's clean printed-β paper case, where at rtol 1e-7 joint 1's TV came out 2.7 % high
    (38.17 against 37.15: the states right to 2e-9 rad, the torque evaluated on them spiking where
    σ ≈ 0 and the regularised power's slope is ~1e7): at the compiled default (RTOL_COMPILED) every
    joint's TV is within 0.1 % of a 100× tighter solve."""
    sc = dataclasses.replace(paper_scenario("puma560"), surface="printed", uncertainty=0.0, noise_power=0.0)
    default = simulate_accurate(sc, method="compiled")
    tight = simulate_accurate(sc, rtol=1e-10, method="compiled")
    for a, b in zip(default.metrics, tight.metrics):
        assert a["tv"] == pytest.approx(b["tv"], rel=1e-3)


@pytest.mark.parametrize("cxx, why", [("/nonexistent/c++", "CXX='/nonexistent/c++' is not a C++ compiler this machine has"),
                                       (None, "no C++ compiler (g++, c++ or clang++) on the PATH")])
def test_without_a_compiler_the_python_kernel_serves(tmp_path, cxx, why):
    """A machine with no C++ compiler and an empty cache: the run is made, by the Python kernel,
    and the app's banner line says so, once (a fresh process: nothing loaded before). Issue 35:
    the start printed the line twice (the background build said it again), and a ``CXX`` that
    names no compiler was told "no C++ compiler on the PATH"."""
    code = ("import dataclasses; from app.core import build_kernel_in_background, opening_scenario, simulate, kernel_info; "
            "r = simulate(dataclasses.replace(opening_scenario('planar_rr'), duration=0.3)); "
            "said = []; print(r.status, r.kernel); print(kernel_info()); print(build_kernel_in_background(said.append), said)")
    env = {**os.environ, "PATH": str(tmp_path), "TSMC_LAB_KERNEL_CACHE": str(tmp_path / "cache")}
    env.pop(ENV, None)
    env.pop("CXX", None)
    if cxx is not None:
        env["CXX"] = cxx
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=DEADLINE)
    assert out.returncode == 0, out.stderr
    status, info, background = out.stdout.splitlines()
    assert status == "ok python"
    assert info.startswith("kernel: Python — the compiled one cannot be built: " + why), info
    assert background == "None []"  # nothing more is said: the banner's line is the one


def test_the_compiled_kernel_is_what_the_library_path_names(monkeypatch):
    monkeypatch.setenv(ENV, "auto")
    setup = prepare(dataclasses.replace(opening_scenario("planar_rr"), duration=0.2))
    assert loop_for(setup).kernel == "compiled" and library_path().exists()
    assert kernel_info().startswith("kernel: compiled C++") and str(library_path()) in kernel_info()
    monkeypatch.setenv(ENV, "nonsense")
    with pytest.raises(ValueError, match="TSMC_LAB_KERNEL: must be one of auto, compiled, python"):
        loop_for(setup)
