"""Before the first test: build the compiled kernel (as the app does at its start), so that the
suite runs the kernel a user gets; ``TSMC_LAB_KERNEL=python`` runs the whole suite on the Python
fallback instead. A build that fails is said, and the compiled kernel's own tests then fail."""
import os
import sys

import pytest


def pytest_sessionstart(session):
    if os.environ.get("TSMC_LAB_KERNEL", "").strip().lower() == "python":
        return
    from app.core.sim.kernel.build import Unavailable, build

    try:
        build(quiet=False)
    except Unavailable as exc:
        print(f"\nthe compiled kernel could not be built, the Python kernel serves: {exc}", file=sys.stderr)


@pytest.fixture()
def session():
    """A browserless tab: a Session on an App's own GUI and scene, its first run done."""
    from deadlines import DEADLINE

    from app.ui.server.app import App
    from app.ui.tab.session import Session

    app = App(port=0)
    s = Session(app.server)
    assert s.wait_idle(DEADLINE)
    yield s
    s.close()
    app.stop()
