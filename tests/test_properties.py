"""Property-based: over the whole scenario space, a run finishes with finite metrics or stops
with a clear status; nothing raises; no NaN reaches the records, the plots or the table."""
import math
import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.core import CONTROLLERS, Scenario, simulate
from app.ui.views.series import thin
from app.ui.views.table import full_table, metric_row_html


def gains(lo, hi):
    return st.floats(lo, hi).map(lambda x: float(10**x))  # log-uniform


@st.composite
def scenarios(draw):
    robot = draw(st.sampled_from(["planar_rr", "puma560"]))
    n = 2 if robot == "planar_rr" else 3
    vec = lambda lo, hi: draw(st.lists(gains(lo, hi), min_size=n, max_size=n))  # noqa: E731
    dt = draw(st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 1e-2, 5e-2]))
    rates = [r for r in (1000.0, 200.0, 50.0, 10.0) if abs(1 / (r * dt) - round(1 / (r * dt))) < 1e-9 and 1 / (r * dt) >= 1]
    control = draw(st.sampled_from(["continuous", *rates]))
    sampled = control != "continuous"
    eps = 1e-6
    return Scenario(
        robot=robot,
        controller=draw(st.sampled_from(list(CONTROLLERS))),
        surface=draw(st.sampled_from(["printed", "inverse"])),
        switching=draw(st.sampled_from(["sat", "sign"])),
        beta=vec(-3, 3),
        k1=[0.0 if draw(st.booleans()) and i == 0 else g for i, g in enumerate(vec(-3, 4))],
        k2=vec(-3, 4),
        gamma=draw(st.floats(1 + eps, 2 - eps)),
        rho=draw(st.floats(eps, 1 - eps)),
        boundary=draw(gains(-4, 0)),
        lam=vec(-2, 3),
        sta_alpha=vec(-2, 3),
        sta_beta=vec(-2, 4),
        kp=vec(-1, 5),
        kd=vec(-1, 3),
        uncertainty=draw(st.floats(0.0, 2.0)),
        noise_power=draw(st.sampled_from([0.0, 0.1, 10.0, 1e3])),
        noise_sample_time=dt * draw(st.sampled_from([1, 10, 100])),  # a whole multiple of dt (validated)
        friction=robot == "puma560" and draw(st.booleans()),
        saturate=draw(st.booleans()),
        q_noise=draw(st.sampled_from([0.0, 1e-4, 1e-2])) if sampled else 0.0,
        velocity=draw(st.sampled_from(["exact", "filtered"])) if sampled else "exact",
        velocity_cutoff=draw(st.sampled_from([5.0, 50.0, 500.0])),
        seed=draw(st.integers(0, 2**31 - 1)),
        duration=draw(st.sampled_from([0.2, 0.5, 1.0])),
        dt=dt,
        control=control,
    )


TRIED = {"runs": 0, "status": {}}


@settings(max_examples=int(os.environ.get("TSMC_HYPOTHESIS_EXAMPLES", "150")), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_any_scenario_finishes_or_stops_cleanly(sc):
    res = simulate(sc)
    TRIED["runs"] += 1
    TRIED["status"][res.status] = TRIED["status"].get(res.status, 0) + 1
    assert res.status in ("ok", "diverged"), res.message
    if res.status == "diverged":
        assert res.message.startswith("diverged at t = ")
    for name in ("q", "v", "q_ref", "e", "ed", "sigma", "tau_cmd", "tau"):
        assert np.all(np.isfinite(getattr(res, name))), name
    if len(res.t):
        for m in res.metrics:
            for key, value in m.items():
                assert not math.isnan(value), key
                if key in ("iae", "tv", "l2", "max_tau", "at_limit", "v_ratio"):
                    assert math.isfinite(value), key
        idx = thin(len(res.t))
        assert np.all(np.isfinite(res.q[idx]))
        for table in (full_table(res), metric_row_html(res)):
            assert "nan" not in table.lower()


def teardown_module(module):
    print(f"\nproperty runs: {TRIED['runs']}, statuses: {TRIED['status']}")
