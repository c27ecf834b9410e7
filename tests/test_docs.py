"""The documentation site: docs/ builds with mkdocs (material theme) with warnings as errors, its
code blocks run as pasted, and the README stays a page a newcomer reads (issue 36): at most 300
lines, the app's and the tests' commands and a picture near the top, its links into docs/ whole."""
import os
import pathlib
import re
import subprocess
import sys

import pytest
from test_packaging import TEST_CMD
from test_readme_api import python_blocks, run_python_block

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
RUNNABLE = re.compile(r"<!-- runnable -->\n```bash\n(.*?)```", re.S)  # the convention for a shell block a test runs


def test_the_site_builds_strictly_and_asks_no_other_host(tmp_path):
    """``mkdocs build --strict``: a broken link, a missing anchor or a page left out of the nav
    fails. The theme loads no Google font (``font: false``): the build and the pages need no network."""
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    built = [p.relative_to(tmp_path / "site").parts[0] for p in (tmp_path / "site").glob("*/index.html")]
    assert {"architecture", "science", "speed", "serving", "security", "teaching"} <= set(built), built
    html = "".join(p.read_text() for p in (tmp_path / "site").rglob("*.html"))
    assert "fonts.googleapis" not in html and "fonts.gstatic" not in html


@pytest.mark.parametrize("page", [p.name for p in PAGES if python_blocks(p)])
def test_the_python_blocks_of_a_page_run_as_pasted(page):
    for block in python_blocks(DOCS / page):
        run_python_block(block, f"docs/{page}")


@pytest.mark.parametrize("page", [p.name for p in PAGES if RUNNABLE.search(p.read_text())])
def test_the_runnable_shell_blocks_of_a_page_run(page):
    """A ```bash block right after ``<!-- runnable -->`` runs in the checkout, with this Python's
    environment first on PATH (``python`` is the one running the tests)."""
    env = dict(os.environ, PATH=f"{pathlib.Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    for block in RUNNABLE.findall((DOCS / page).read_text()):
        done = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, f"{block}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"


def test_some_block_of_the_docs_runs():
    assert sum(len(python_blocks(p)) for p in PAGES) >= 1 and any(RUNNABLE.search(p.read_text()) for p in PAGES)


def test_the_readme_is_short_with_the_commands_and_a_picture_near_the_top():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300, len(lines)
    top = "\n".join(lines[:60])
    assert "python -m app" in top and TEST_CMD in top
    pictures = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", top)
    assert pictures and all((ROOT / p).is_file() for p in pictures), pictures


def test_every_link_of_the_readme_into_docs_exists():
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\((docs/[^)#\s]*)(#[^)\s]*)?\)", text)
    assert len(links) >= 6, links
    missing = [path for path, _ in links if not (ROOT / path).exists()]
    assert not missing, missing


def test_the_docs_images_are_small():
    images = list((DOCS / "img").glob("*.png"))
    assert len(images) >= 2
    assert all(p.stat().st_size < 300_000 for p in images), [(p.name, p.stat().st_size) for p in images]


def test_the_architecture_page_names_every_module():
    """Each module of app/core and app/ui has its line in the tree (a new module needs one)."""
    text = (DOCS / "architecture.md").read_text()
    modules = [p for folder in ("core", "ui") for p in (ROOT / "app" / folder).rglob("*.py") if p.name != "__init__.py"]
    assert len(modules) > 50
    missing = [str(p.relative_to(ROOT)) for p in modules if not re.search(rf"(?m)^\s+{re.escape(p.name)}\s", text)]
    assert not missing, missing
