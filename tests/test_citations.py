"""Every file the code, the tests, the notes and the README cite exists in the repository
(users have the repository, nothing beside it)."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
CITED = re.compile(r"(?<![\w/.-])((?:app|bench|docs|robots|tests)/[\w./-]*\w\.(?:py|md|json|urdf|png))")


def sources():
    yield ROOT / "README.md"
    for folder in ("app", "bench", "docs", "tests", "robots"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".md", ".json") and ".venv" not in path.parts:
                yield path


def test_every_cited_file_exists():
    missing = []
    count = 0
    for path in sources():
        for name in CITED.findall(path.read_text(errors="replace")):
            count += 1
            if not (ROOT / name).exists():
                missing.append(f"{path.relative_to(ROOT)} cites {name}")
    assert count > 20, "the pattern finds the citations"
    assert not missing, "\n".join(missing)


def test_nothing_cites_a_file_outside_the_repository():
    for path in sources():
        if path == pathlib.Path(__file__).resolve():
            continue
        text = path.read_text(errors="replace")
        assert "../shared" not in text and "NOTES.md" not in text, path
