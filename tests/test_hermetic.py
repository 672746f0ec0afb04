"""The suite writes nothing outside its temporary folders: tests/conftest.py points the per-user
caches, wine's prefix and the temporary folder into the session folder (<basetemp>/session), in
this process and in every process a test starts (docs/contributing.md, "Tests")."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import PROJECT_CACHE_VARIABLE

pytestmark = pytest.mark.unit

PROBE = r"""
import json, os, tempfile
import matplotlib
from hypothesis.configuration import storage_directory
from platformdirs import user_cache_dir
from quadrotor_cosim.system.engine import paths
from quadrotor_cosim.system import project  # noqa: F401  (names the distribution, as a run does)
examples = storage_directory("examples")      # Hypothesis' example database
print(json.dumps({"cache_root": str(paths.cache_root()), "tmp": tempfile.gettempdir(),
                  "matplotlib": matplotlib.get_cachedir(), "hypothesis": str(getattr(examples, "path", examples)),
                  "pip": user_cache_dir("pip"), "wine": os.environ["WINEPREFIX"]}))
"""


@pytest.fixture(scope="module")
def session_folder(tmp_path_factory) -> Path:
    return tmp_path_factory.getbasetemp() / "session"


def _inside(path, folder: Path) -> bool:
    return Path(path).resolve().is_relative_to(folder.resolve())


def test_the_project_cache_is_in_the_session_folder(session_folder):
    from quadrotor_cosim.system import project  # noqa: F401
    from quadrotor_cosim.system.engine import paths
    assert paths.distribution() == "quadrotor-cosim"
    assert PROJECT_CACHE_VARIABLE not in os.environ
    root = paths.cache_root()
    assert _inside(root, session_folder), root
    assert not _inside(root, Path.home())


def test_temporary_files_are_in_the_session_folder(session_folder, tmp_path):
    assert _inside(tempfile.gettempdir(), session_folder)
    with tempfile.TemporaryDirectory() as d:
        assert _inside(d, session_folder)
    assert not _inside(tmp_path, session_folder)     # pytest's own folders stay where they were


def test_a_child_process_gets_the_same_folders(session_folder):
    p = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""            # matplotlib's font cache was made before: nothing said
    got = json.loads(p.stdout)
    assert {k: _inside(v, session_folder) for k, v in got.items()} == dict.fromkeys(got, True), got
