"""The README and the documentation pages: their code blocks run as written,
their commands are commands of this package, their links resolve, their
tables are what results/ gives, and no file of the repository points
outside it."""

from __future__ import annotations

from extras import requires

requires("sim")

import re
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
# The pages a user reads (the lab notebook is a record of measurements: its
# commands name the scripts of their day).
PAGES = [README, *sorted(p for p in (ROOT / "docs").rglob("*.md") if p.name != "notebook.md")]


def blocks(lang: str) -> list[tuple[Path, int, str]]:
    out = []
    for page in PAGES:
        for i, code in enumerate(re.findall(rf"```{lang}\n(.*?)```", page.read_text(), flags=re.S)):
            out.append((page, i, code))
    return out


def _id(item: tuple[Path, int, str]) -> str:
    return f"{item[0].relative_to(ROOT)}#{item[1] + 1}"


PYTHON = blocks("python")
SHELL = blocks("sh")


def test_the_pages_have_examples():
    assert len([b for b in PYTHON if b[0] == README]) >= 3
    assert len(PYTHON) >= 8 and len(SHELL) >= 10


@pytest.mark.parametrize("block", PYTHON, ids=[_id(b) for b in PYTHON])
def test_python_block_runs(block, capsys, monkeypatch):
    page, index, code = block
    monkeypatch.chdir(ROOT)  # the examples name files relative to the repository root
    exec(compile(code, f"{page.name} example {index + 1}", "exec"), {"__name__": "docs"})


def _commands(code: str) -> list[str]:
    """The command lines of a shell block (comments dropped, continuations
    joined)."""
    joined = code.replace("\\\n", " ")
    return [line.split(" #")[0].strip() for line in joined.splitlines() if line.strip() and not line.startswith("#")]


def _inline_commands(page: Path) -> list[str]:
    return re.findall(r"`((?:adaptmpc|python bench/|make) [^`]*)`", page.read_text())


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([a-z][a-z0-9-]*):", text, flags=re.M))


def _check_command(line: str, where: str, parse: bool) -> None:
    from adaptmpc.experiments.cli import build_parser

    line = re.sub(r"\$\([^)]*\)", "x.toml", line)  # a substitution stands for a value
    line = re.sub(r"\s\[[^\]]*\]", "", line)     # [--optional] parts
    words = shlex.split(line)
    if words[0] == "adaptmpc":
        parser = build_parser()
        if not parse:  # prose may use placeholders: the command itself must exist
            sub = next(a for a in parser._actions if a.dest == "command")
            assert words[1] in sub.choices, f"{where}: no command 'adaptmpc {words[1]}'"  # type: ignore[operator]
            return
        try:
            parser.parse_args(words[1:])
        except SystemExit:
            pytest.fail(f"{where}: 'adaptmpc {' '.join(words[1:])}' does not parse")
    elif words[0] == "python":
        assert (ROOT / words[1]).is_file(), f"{where}: no script {words[1]}"
    elif words[0] == "make":
        assert all(t in _make_targets() for t in words[1:]), f"{where}: no make target in {line!r}"


@pytest.mark.parametrize("block", SHELL, ids=[_id(b) for b in SHELL])
def test_documented_commands_are_the_packages(block):
    page, index, code = block
    for line in _commands(code):
        _check_command(line, f"{page.name} block {index + 1}", parse=True)


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_commands_named_in_prose_exist(page):
    for line in _inline_commands(page):
        _check_command(line, page.name, parse=False)


def test_the_readmes_links_resolve():
    """(mkdocs --strict checks the pages' own links and anchors.)"""
    for target in re.findall(r"\]\(([^)]+)\)", README.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        assert (ROOT / target.split("#")[0]).exists(), f"README links to {target}, which does not exist"


def test_the_readme_is_one_screen_of_purpose():
    assert len(README.read_text().splitlines()) <= 350


def test_the_registry_table_is_the_registrys():
    from adaptmpc.experiments.table import render_methods

    text = (ROOT / "docs" / "evaluation.md").read_text()
    listed = text[text.index("<!-- methods -->") + len("<!-- methods -->\n"):text.index("<!-- /methods -->")]
    assert listed == render_methods()


def test_the_published_tables_are_what_results_gives():
    """The tables of the README and docs/ and the demo's rates files equal
    what ``adaptmpc results render`` makes of results/*.csv."""
    from adaptmpc.experiments.results import stale_files

    stale = stale_files(ROOT)
    assert not stale, f"differ from results/ (run 'adaptmpc results render'): {[str(p) for p in stale]}"


# Paths outside the repository: the planning folder beside the checkout, a
# developer's machine, the temporary folder.
OUTSIDE = re.compile(r"\.\./shared|/work/|(?<![\w.])/tmp/|SPEC(\.md| section| ?§)")


def tracked_text_files() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.fail("git ls-files failed: this test reads the repository's tracked files")
    out = []
    for name in names.splitlines():
        path = ROOT / name
        if path.suffix in (".png", ".pt", ".npz", ".gif", ".mp4") or not path.is_file():
            continue
        out.append(path)
    return out


def test_no_file_refers_to_a_path_outside_the_repository():
    found = []
    for path in tracked_text_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        if path == Path(__file__):
            text = text.replace(OUTSIDE.pattern, "")
        for number, line in enumerate(text.splitlines(), start=1):
            if OUTSIDE.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}")
    assert not found, "\n".join(found)
