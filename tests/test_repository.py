"""The repository itself: no machine-specific path and no stale name in any tracked text file."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]

# absolute paths of one machine (home folders, scratch and work areas) and the name of the
# removed pinning mechanism of the FMU entry scripts; built from pieces so that this file does
# not match itself
_DIRS = "|".join(("work", "root", "home", "tmp", "Users"))
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:" + _DIRS + r")/[\w.-]")
STALE = re.compile(r"\b_" + "PINS" + r"\b")

# (file, text on the line) that must stay as they are, with the reason
ALLOWED = {
    # a test that an archive member with an absolute name is refused
    ("tests/test_reliability.py", "absolute_member.txt"),
}


def _tracked_text_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    for name in out.stdout.decode().split("\0"):
        path = ROOT / name
        if not name or not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:      # binary (figures, archives)
            continue
        yield name, data.decode("utf-8", errors="replace")


def test_no_machine_paths_or_stale_names():
    found = []
    for name, text in _tracked_text_files():
        for lineno, line in enumerate(text.splitlines(), start=1):
            if not (MACHINE_PATH.search(line) or STALE.search(line)):
                continue
            if any(name == f and marker in line for f, marker in ALLOWED):
                continue
            found.append(f"{name}:{lineno}: {line.strip()[:120]}")
    assert not found, "machine-specific paths or stale names:\n" + "\n".join(found)


def test_the_check_finds_what_it_looks_for():
    assert MACHINE_PATH.search("run " + "/" + "work/venv/bin/python")
    assert MACHINE_PATH.search("(" + "/" + "root/.pyenv/versions)")
    assert STALE.search("plus _" + "PINS")
    assert not MACHINE_PATH.search("python -m quadrotor_cosim.system.run --out out/x")
    assert not MACHINE_PATH.search("https://example.org/home/page")
