"""The README's Python API block runs as pasted (a notebook user copies it)."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def test_the_readme_python_blocks_run_as_pasted():
    blocks = python_blocks()
    assert blocks, "the README shows the API"
    for block in blocks:
        scope: dict = {}
        exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 (our own README)
        assert "res" not in scope or scope["res"].status == "ok"
