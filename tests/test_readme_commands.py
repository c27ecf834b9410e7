"""A newcomer's first ten minutes: the README's "Run and test" commands, as written, in a copy
of this checkout with a fresh virtual environment."""
import pathlib
import re
import shutil
import subprocess

import pytest
from serving import READY, ROOT, Served, free_port, wait_http


def readme_commands() -> list[str]:
    """The indented command lines of the README's "Run and test" section, in order."""
    text = (ROOT / "README.md").read_text()
    section = re.search(r"^## Run and test.*?$(.*?)^## ", text, re.M | re.S).group(1)
    return [line[4:] for line in section.splitlines() if line.startswith("    ") and line.strip()]


def copy_of_checkout(where: pathlib.Path) -> pathlib.Path:
    """The files git tracks or would track (the working tree's, not a commit's), without the
    developer's own .venv, caches and outputs."""
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=ROOT,
                            check=True, capture_output=True, text=True).stdout.split("\0")
    dest = where / "tsmc-lab"
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file() and not name.startswith(".venv/"):
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def bash(script: str, cwd: pathlib.Path, timeout: float = 900) -> str:
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{script}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def test_the_readme_has_a_venv_line_then_the_run_and_test_commands():
    venv, run, test = readme_commands()
    assert venv.startswith("python3 -m venv .venv") and ". .venv/bin/activate" in venv
    assert run.endswith("python -m app") and test.endswith("python -m pytest")


@pytest.mark.slow
def test_the_readme_commands_work_in_a_fresh_checkout(tmp_path):
    """Runs the venv line and the two commands literally, with two changes, each needed: the
    app is started with ``--port`` of a free port (8080 may be taken here) and stopped once it
    answers; of the test command only its install part runs, followed by
    ``python -m pytest --collect-only -q`` and one fast test file, since the whole suite inside
    a test of the suite would run itself again (and again)."""
    venv, run, test = readme_commands()
    repo = copy_of_checkout(tmp_path)
    install_app, start_app = (part.strip() for part in run.split("&&"))
    install_tests, run_tests = (part.strip() for part in test.split("&&"))
    assert start_app == "python -m app" and run_tests == "python -m pytest"

    bash(f"{venv} && {install_app}", repo)  # makes repo/.venv; later lines activate it again
    port = free_port()
    served = Served(["bash", "-c", f". .venv/bin/activate && exec {start_app} --port {port}"], cwd=repo)
    try:
        served.wait_for(READY)
        served.wait_for(f"http://127.0.0.1:{port}/")  # (the banner's next line: read by another thread)
        assert b"<html" in wait_http(f"http://127.0.0.1:{port}/", served).lower()
    finally:
        assert served.stop() == 0, served.stderr

    out = bash(f". .venv/bin/activate && {install_tests} && python -m pytest --collect-only -q", repo)
    collected = re.search(r"(\d+) tests? collected", out)
    assert collected and int(collected.group(1)) > 100, out[-2000:]
    bash(". .venv/bin/activate && python -m pytest -q -p no:cacheprovider tests/test_packaging.py", repo)
