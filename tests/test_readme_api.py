"""The README's Python API block runs as pasted (a notebook user copies it). The helpers also run
the docs pages' blocks (tests/test_docs.py)."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def python_blocks(path: pathlib.Path = ROOT / "README.md") -> list[str]:
    """The ```python blocks of a Markdown file, in order."""
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def run_python_block(block: str, name: str) -> dict:
    """Run one block as pasted into a fresh namespace; a ``res`` it makes must have run to the end."""
    scope: dict = {}
    exec(compile(block, name, "exec"), scope)  # noqa: S102 (our own README and docs)
    assert "res" not in scope or scope["res"].status == "ok", name
    return scope


def test_the_readme_python_blocks_run_as_pasted():
    blocks = python_blocks()
    assert blocks, "the README shows the API"
    for block in blocks:
        run_python_block(block, "README.md")
