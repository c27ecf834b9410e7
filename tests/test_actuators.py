"""Actuators between controller and arm: saturation, Corke's PUMA friction, the kernel's inline form."""
import json
import math
import pathlib

import numpy as np
import pytest

from app.core import load_arm
from app.core.model.actuators import Actuation, actuation

DATA = json.loads((pathlib.Path(__file__).parent / "data" / "puma560_rtb_friction.json").read_text())


def test_puma_friction_equals_corkes_toolbox():
    """f(q̇) = B·G²·q̇ + |G|·Tc±·tanh(q̇/v_s) against roboticstoolbox-python's Puma560().friction(qd)
    (which returns −f); at |q̇| ≥ 0.05 rad/s, tanh(q̇/0.01) ≥ 0.99991, so the smoothing is < 1e-4."""
    arm = load_arm("puma560")
    act = actuation(arm.spec, arm.nominal.model.effortLimit, False, True)
    for case in DATA["cases"]:
        mine = [act.friction(v, j) for j, v in enumerate(case["qd"])]
        np.testing.assert_allclose(mine, -np.array(case["tau_friction"]), rtol=2e-4)
    assert [link["B"] for link in DATA["links"]] == arm.spec.friction["B"]


def test_the_inline_statements_equal_the_float_formula():
    act = Actuation(limit=(5.0, 2.0), viscous=(1.5, 0.3), coulomb_pos=(2.0, 0.5), coulomb_neg=(2.5, 0.7), smooth_velocity=0.01)
    sat, net, consts = act.inline()
    rng = np.random.default_rng(1)
    for _ in range(200):
        tau, w, v = rng.normal(scale=4, size=2), rng.normal(size=2), rng.normal(scale=0.02, size=2)
        scope = dict(consts, tanh=math.tanh, ta=[0.0, 0.0])
        for j in range(2):
            scope.update({f"t_{j}": float(tau[j]), f"w_{j}": float(w[j]), f"y_{j}": float(v[j])})
        exec("".join(sat.format(j=j) + net.format(j=j, vel="y") for j in range(2)), scope)
        a, n = act.applied(tau.tolist(), w.tolist(), v.tolist())
        assert [scope["t_0"], scope["t_1"]] == a and scope["ta"] == n
        aa, nn = act.applied_arrays(tau[None], w[None], v[None])
        np.testing.assert_allclose(aa[0], a, rtol=1e-15)
        np.testing.assert_allclose(nn[0], n, rtol=1e-13, atol=1e-15)


def test_saturation_clips_at_the_effort_limits_and_none_without():
    act = Actuation(limit=(5.0,))
    assert act.saturated(7.0, 0) == 5.0 and act.saturated(-9.0, 0) == -5.0 and act.saturated(1.0, 0) == 1.0
    assert Actuation().saturated(1e6, 0) == 1e6 and Actuation().friction(3.0, 0) == 0.0
    with pytest.raises(ValueError, match="friction: planar_rr has no friction model"):
        arm = load_arm("planar_rr")
        actuation(arm.spec, arm.nominal.model.effortLimit, False, True)
