"""The README's commands, .ci/run and the package metadata agree."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
TEST_CMD = 'pip install -e ".[test]" && python -m pytest'
RUN_CMD = "pip install -e . && python -m app"


def test_readme_has_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    assert f"    {TEST_CMD}\n" in readme and f"    {RUN_CMD}\n" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert TEST_CMD.replace("pip install", "pip install -q") in ci


def test_dependencies_are_declared():
    text = (ROOT / "pyproject.toml").read_text()  # no tomllib: it needs Python 3.11
    deps = re.search(r"^dependencies = \[\n(.*?)\n\]", text, re.S | re.M).group(1)
    for name in ("viser[urdf]", "numpy", "scipy", '"pin', "example-robot-data", "dask[distributed]"):
        assert name in deps, name
    assert 'requires-python = ">=3.10"' in text
    test = re.search(r"^test = \[(.*?)\]", text, re.M).group(1)
    assert all(name in test for name in ("pytest", "hypothesis", "playwright"))
