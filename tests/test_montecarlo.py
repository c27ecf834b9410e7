"""Robustness studies: cases, statistics, and a run through dask on a LocalCluster (2 workers)."""
import dataclasses

import numpy as np
import pytest
from deadlines import DEADLINE, wait

from app.core import paper_scenario
from app.core.run.cluster import connect, local_client
from app.core.studies.montecarlo import draw_cases, run_case, study

BASE = dataclasses.replace(paper_scenario("planar_rr"), duration=1.0, surface="inverse")
CONTROLLERS = {"TSM": BASE, "SMC": dataclasses.replace(BASE, controller="smc")}


def test_cases_are_seeded_and_hit_the_bounds():
    a, b = draw_cases(BASE, 50, seed=3), draw_cases(BASE, 50, seed=3)
    assert a == b and draw_cases(BASE, 50, seed=4) != a
    assert all(0.0 <= c.uncertainty <= 2.0 for c in a)
    assert {c.uncertainty_mix for c in a} <= {tuple(float(x) for x in v) for v in np.ndindex(2, 2, 2)}
    assert len({c.uncertainty_mix for c in a}) >= 6 and len({c.seed for c in a}) == 50
    with pytest.raises(ValueError, match="count: must be 1 to"):
        draw_cases(BASE, 0)


def test_local_study_and_statistics():
    st = study(BASE, CONTROLLERS, count=6, seed=1)
    assert st.labels == ["TSM", "SMC"] and all(len(r) == 6 for r in st.rows.values())
    # the same situations for both controllers
    assert [r["seed"] for r in st.rows["TSM"]] == [r["seed"] for r in st.rows["SMC"]] == [c.seed for c in st.cases]
    s = st.stats("TSM", "iae")
    assert s["q1"] <= s["median"] <= s["q3"] <= s["p95"] <= s["max"] and 0 < s["finite"] <= 1
    assert st.values("TSM", "iae")[0] == pytest.approx(run_case(st.cases[0])["iae"])


@pytest.mark.slow
def test_study_through_dask_on_a_local_cluster_with_two_workers():
    client = local_client(workers=2)
    try:
        assert len(client.scheduler_info()["workers"]) == 2
        seen = []
        st = study(BASE, CONTROLLERS, count=8, seed=2, client=client, progress=seen.append)
        local = study(BASE, CONTROLLERS, count=8, seed=2)
        for label in CONTROLLERS:
            np.testing.assert_allclose(st.values(label, "iae"), local.values(label, "iae"), rtol=1e-12)
        assert seen[-1] == 1.0
        workers = {w["id"] for w in client.scheduler_info()["workers"].values()}
        assert len(workers) == 2
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def test_scheduler_address_is_checked():
    with pytest.raises(ValueError, match="scheduler: expected an address like tcp://host:8786"):
        connect("http://example.org")


@pytest.mark.slow
def test_the_app_sends_a_study_to_its_dask_cluster():
    import time

    from app.ui.server.app import App
    from app.ui.tab.session import Session

    app = App(port=0)
    try:
        s = Session(app.server, scheduler=app.scheduler, study_client=app.study_client)
        s.controls.duration.value = 1.0
        assert s.wait_idle(DEADLINE)
        robust = s.longjobs.robust
        robust.count.value = 10
        robust.run.value = True
        assert wait(lambda: robust.study is not None)
        assert robust.study is not None and len(robust.study.cases) == 10
        assert app._dask is not None and len(app._dask.scheduler_info()["workers"]) == app.scheduler.workers
        s.close()
    finally:
        app.stop()
