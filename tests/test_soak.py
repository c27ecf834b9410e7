"""Load: 5 browserless sessions × 200 rapid parameter changes on one shared scheduler."""
import gc
import threading

import pytest
from deadlines import DEADLINE

from app.ui.server.app import App
from app.ui.tab.session import Session


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def live(prefix):
    return [t for t in threading.enumerate() if t.name.startswith(prefix) and t.is_alive()]


@pytest.mark.slow
def test_soak_five_sessions_two_hundred_changes_each():
    app = App(port=0)
    try:
        others = set(live("animate"))  # another test's leftover thread is that test's failure, not this one's
        sessions = [Session(app.server, scheduler=app.scheduler) for _ in range(5)]
        for s in sessions:
            assert s.wait_idle(DEADLINE)
        app.warmup.join(60)  # the one-time parse of every robot's display URDF is not growth
        assert not app.warmup.is_alive()
        gc.collect()
        before = rss_mb()
        for i in range(200):
            for j, s in enumerate(sessions):
                s.controls.k1[0].value = round(1.0 + 0.1 * ((i * 7 + j) % 97), 3)
        for j, s in enumerate(sessions):
            assert s.wait_idle(DEADLINE), (j, s.results.status.content, app.scheduler.busy(s), s.result and s.result.scenario.k1,
                                      s.runs.wanted.k1, app.scheduler.running(), app.scheduler.failed)
            assert s.result.scenario.k1[0] == round(1.0 + 0.1 * ((199 * 7 + j) % 97), 3)
            assert s.result.status == "ok"
        assert len(live("sim-")) == app.scheduler.workers <= len(sessions)
        mine = {s.playback.thread for s in sessions}
        assert set(live("animate")) - others == mine and len(mine) == len(sessions)  # one each, no more
        assert app.scheduler.peak_running <= app.scheduler.workers
        assert app.scheduler.failed == 0
        gc.collect()
        growth = rss_mb() - before
        print(f"\nsoak: 5 sessions x 200 changes, memory growth {growth:.1f} MB, runs started {app.scheduler.started}, cancelled {app.scheduler.cancelled}")
        assert growth < 50.0, f"memory grew by {growth:.1f} MB"
        for s in sessions:
            s.close()
            assert not app.scheduler.busy(s) and not app.scheduler.busy(s, "check")
            assert s.scene.robot is None  # its scene nodes are gone
        assert not any(t.is_alive() for t in mine)
    finally:
        app.stop()
