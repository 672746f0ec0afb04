"""The docs' tables of the tree against the tree: every module of system/engine/ and system/build/,
every folder of the repository, and nothing that is gone.

* system/engine/__init__.py's docstring and docs/master.md's module table name every module of
  system/engine/ (its C sources too, in master.md);
* docs/contributing.md's table of system/build/ and system/build/__init__.py's docstring name every
  module of system/build/;
* docs/contributing.md's layout table names every folder of the repository (two levels deep), and
  every path in its first column exists.
"""
from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "system" / "engine"
BUILD = ROOT / "system" / "build"
DOCS = ROOT / "docs"

TICKED = re.compile(r"`([^`]+)`")
DOC_LINE = re.compile(r"^  ([\w]+/?)\s{2,}\S")   # "  module       what it does" in a docstring


def modules(folder: Path) -> set[str]:
    """The Python modules of a package folder, by file name (``__init__.py`` left out)."""
    return {p.name for p in folder.glob("*.py") if p.name != "__init__.py"}


def c_sources(folder: Path) -> set[str]:
    """The C sources and headers under a folder, relative to it."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.suffix in (".c", ".h")}


def differences(named: set[str], present: set[str], where: str) -> list[str]:
    """What a table misses and what it names that does not exist, one line each."""
    return ([f"{where}: {name} is missing" for name in sorted(present - named)]
            + [f"{where}: names {name}, which does not exist" for name in sorted(named - present)])


def section(path: Path, heading: str) -> str:
    """The text of a Markdown section, from its heading line to the next heading of any level."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.strip() == heading), None)
    assert start is not None, f"{path.relative_to(ROOT)} has no heading {heading!r}"
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("#")), len(lines))
    return "\n".join(lines[start + 1:end])


def table_rows(text: str) -> list[list[str]]:
    """The body rows of the first Markdown table in text, as lists of cells."""
    rows = [line for line in text.splitlines() if line.startswith("|")]
    assert len(rows) > 2, "no table"
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def first_column_names(text: str) -> set[str]:
    return {name for row in table_rows(text) for name in TICKED.findall(row[0])}


def engine_docstring_names() -> set[str]:
    doc = ast.get_docstring(ast.parse((ENGINE / "__init__.py").read_text(encoding="utf-8")))
    return {m.group(1) for line in doc.splitlines() if (m := DOC_LINE.match(line))}


def test_the_engine_docstring_names_every_module():
    present = {name[:-3] for name in modules(ENGINE)}
    present |= {p.name + "/" for p in ENGINE.iterdir() if p.is_dir() and c_sources(p)}
    problems = differences(engine_docstring_names(), present, "system/engine/__init__.py")
    assert not problems, "\n".join(problems)


def test_docs_master_names_every_module_of_the_engine():
    named = first_column_names(section(DOCS / "master.md", "## Where things are"))
    problems = differences({n for n in named if n.endswith(".py")}, modules(ENGINE), "docs/master.md")
    problems += differences({n for n in named if n.endswith((".c", ".h"))}, c_sources(ENGINE),
                            "docs/master.md (C sources of system/engine/)")
    assert not problems, "\n".join(problems)


def test_the_build_tables_name_every_module_of_the_build():
    named = first_column_names(section(DOCS / "contributing.md", "### The build's modules (`system/build/`)"))
    problems = differences(named, modules(BUILD), "docs/contributing.md")
    doc = ast.get_docstring(ast.parse((BUILD / "__init__.py").read_text(encoding="utf-8")))
    in_doc = set(re.findall(r"\b(\w+\.py)\b", doc))
    problems += [f"system/build/__init__.py: {name} is missing" for name in sorted(modules(BUILD) - in_doc)]
    assert not problems, "\n".join(problems)


def tracked_folders() -> set[str]:
    """The folders of the repository's tracked files, one and two levels deep (``a/``, ``a/b/``)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    folders = set()
    for name in out.stdout.decode().split("\0"):
        parts = name.split("/")[:-1]
        for depth in (1, 2):
            if len(parts) >= depth:
                folders.add("/".join(parts[:depth]) + "/")
    return folders


def test_the_layout_table_names_every_folder_and_only_paths_that_exist():
    text = section(DOCS / "contributing.md", "## Layout")
    ticked = {name for row in table_rows(text) for cell in row for name in TICKED.findall(cell)}
    problems = []
    for folder in sorted(tracked_folders()):
        area = folder.startswith("components/") and (ROOT / folder / "component.toml").is_file()
        if folder not in ticked and not (area and "components/<area>/" in ticked):
            problems.append(f"docs/contributing.md, Layout: the folder {folder} is missing")
    for name in sorted(first_column_names(text)):
        if not any(ROOT.glob(name.replace("<area>", "*").rstrip("/"))):
            problems.append(f"docs/contributing.md, Layout: {name} does not exist")
    assert not problems, "\n".join(problems)


def test_the_checks_find_a_missing_and_a_gone_module():
    assert differences({"a.py", "gone.py"}, {"a.py", "new.py"}, "t") == [
        "t: new.py is missing", "t: names gone.py, which does not exist"]
    assert DOC_LINE.match("  csvtext        the CSV text").group(1) == "csvtext"
    assert DOC_LINE.match("  cstep/         the C core").group(1) == "cstep/"
    assert not DOC_LINE.match("Stepping")
    rows = table_rows("| module | job |\n|---|---|\n| `x.py`, `y/z.c` | one |\n")
    assert rows == [["`x.py`, `y/z.c`", "one"]]
