"""The one deadline of the tests' waits on events that must come (a run's result, its check, a
stop): generous, so that a busy machine (a student's laptop running a browser and a video call)
is slow, not red; ``TSMC_LAB_TEST_DEADLINE`` (s) sets it. A wait returns as soon as its event
comes: the deadline only bounds a failure."""
import os
import time

DEADLINE = float(os.environ.get("TSMC_LAB_TEST_DEADLINE", "300"))


def wait(cond, timeout=DEADLINE) -> bool:
    """Whether ``cond()`` became true within ``timeout`` s (polled every 20 ms)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False
