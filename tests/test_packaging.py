"""The README's commands, .ci/run and the package metadata agree."""
import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[1]
TEST_CMD = 'pip install -e ".[test]" && python -m pytest'
RUN_CMD = "pip install -e . && python -m app"


def test_readme_has_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    assert f"    {TEST_CMD}\n" in readme and f"    {RUN_CMD}\n" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert TEST_CMD.replace("pip install", "pip install -q") in ci


def test_dependencies_are_declared():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    deps = " ".join(meta["dependencies"])
    for name in ("viser", "numpy", "scipy", "pin", "example-robot-data"):
        assert name in deps
    assert meta["requires-python"] == ">=3.10"
    assert {"pytest", "hypothesis", "playwright"} <= {d.split(">")[0] for d in meta["optional-dependencies"]["test"]}
