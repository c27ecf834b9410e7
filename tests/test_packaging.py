"""The README's commands, .ci/run and the package metadata agree."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
VENV_CMD = "python3 -m venv .venv && . .venv/bin/activate"
TEST_CMD = 'pip install -e ".[test]" && python -m pytest'
RUN_CMD = "pip install -e . && python -m app"


def test_readme_has_the_venv_line_then_the_two_commands_and_ci_runs_the_test_one():
    """tests/test_readme_commands.py runs these lines; here: their text, order, and .ci/run."""
    readme = (ROOT / "README.md").read_text()
    at = [readme.find(f"    {cmd}\n") for cmd in (VENV_CMD, RUN_CMD, TEST_CMD)]
    assert -1 not in at and at == sorted(at), at
    ci = (ROOT / ".ci" / "run").read_text()
    assert TEST_CMD.replace("pip install", "pip install -q") in ci
    assert "python3 -m venv .venv" in ci and ". .venv/bin/activate" in ci


def test_apt_get_update_comes_before_installing_chromium():
    for path in (ROOT / "README.md", ROOT / ".ci" / "run"):
        text = path.read_text()
        update, install = text.find("apt-get update"), text.find("apt-get install -y")
        assert -1 < update < install and "chromium" in text[install:install + 60], path


def test_dependencies_are_declared():
    text = (ROOT / "pyproject.toml").read_text()  # no tomllib: it needs Python 3.11
    deps = re.search(r"^dependencies = \[\n(.*?)\n\]", text, re.S | re.M).group(1)
    for name in ("viser[urdf]", "numpy", "scipy", '"pin', "example-robot-data", "dask[distributed]", "matplotlib", "nbformat"):
        assert name in deps, name
    assert 'requires-python = ">=3.10"' in text
    test = re.search(r"^test = \[(.*?)\]", text, re.M).group(1)
    assert all(name in test for name in ("pytest", "hypothesis", "playwright", "nbclient", "ipykernel", "mkdocs", "mkdocs-material"))
