"""The test tiers (docs/contributing.md, "Tests"): the markers pyproject.toml registers are the ones
tests/conftest.py checks, a test with no tier or two is found, the documented table names every
marker, and `make.py test --fast` selects the fast tiers."""
from __future__ import annotations

import re
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from conftest import TIERS, tier_problems

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]


def _registered() -> dict[str, str]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib
    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "--strict-markers" in ini["addopts"].split()
    return dict(line.split(":", 1) for line in ini["markers"])


def test_the_registered_markers_are_the_tiers_and_slow():
    assert list(_registered()) == [*TIERS, "slow"]


class _Item(SimpleNamespace):
    def iter_markers(self):
        return iter(SimpleNamespace(name=n) for n in self.marks)


def test_a_test_without_a_tier_or_with_two_is_named():
    items = [_Item(nodeid="t.py::ok", marks=["unit", "parametrize"]),
             _Item(nodeid="t.py::ok_slow", marks=["system", "slow", "system"]),   # module and function alike
             _Item(nodeid="t.py::none", marks=["slow", "skipif"]),
             _Item(nodeid="t.py::two", marks=["fmu", "interop"])]
    assert tier_problems(items) == ["t.py::none: no tier marker", "t.py::two: tiers fmu, interop"]


def test_this_session_collected_only_tiered_tests(request):
    """The conftest check has already passed for every selected test of this run."""
    assert tier_problems(request.session.items) == []


def test_contributing_tables_every_marker_and_the_fast_command():
    text = (ROOT / "docs" / "contributing.md").read_text()
    section = text.split("\n## Tests\n", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([a-z]+)` \|", section, re.M)
    assert rows == list(_registered())
    assert "python3 make.py test --fast" in section
    assert "python3 make.py test --fast" in (ROOT / "README.md").read_text()


def test_make_test_fast_selects_the_fast_tiers():
    sys.path.insert(0, str(ROOT))
    try:
        import make
    finally:
        sys.path.remove(str(ROOT))
    assert make.FAST_SELECTION == "not slow and not interop"
    assert make.pytest_arguments([]) == ["-q"]                         # what CI runs: everything
    assert make.pytest_arguments(["tests/test_filter.py", "-x"]) == ["-q", "tests/test_filter.py", "-x"]
    assert make.pytest_arguments(["--fast", "-x"]) == ["-q", "-m", "not slow and not interop", "-x"]
