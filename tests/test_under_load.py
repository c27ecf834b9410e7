"""The suite on a busy machine (a student's laptop with a browser and a video call): tests that
once waited on a wall clock, run in a child pytest while two busy processes per core compete for
the CPU. They wait on events with one deadline (tests/deadlines.py), so load makes them slower,
never red. docs/install.md ("The tests") says how to run the whole suite this way."""
import os
import subprocess
import sys
import pathlib

import pytest
from deadlines import DEADLINE

ROOT = pathlib.Path(__file__).resolve().parents[1]
TESTS = (
    "tests/test_ui_session.py::test_first_run_is_the_opening_case_with_a_line_on_why",
    "tests/test_ui_session.py::test_changing_beta_runs_and_the_metric_row_follows_with_its_change",
    "tests/test_isolated.py::test_reporter_and_stream_carry_a_run_as_deltas",
    "tests/test_server.py::test_sigterm_stops_the_app_gracefully",
    "tests/test_server.py::test_sigterm_with_six_tabs_ends_within_dockers_grace",
)


@pytest.mark.slow
def test_load_sensitive_tests_pass_on_a_busy_machine():
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 * (os.cpu_count() or 1))]
    try:
        out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS], cwd=ROOT,
                             capture_output=True, text=True, timeout=4 * DEADLINE)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert f"{len(TESTS)} passed" in out.stdout
