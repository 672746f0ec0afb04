"""Shared test fixtures: project FMUs (built once, content-hashed) and test-fixture FMUs; the
tiers every test belongs to; a hermetic session (docs/contributing.md, "Tests").

Tiers: every collected test carries exactly one of TIERS (registered in pyproject.toml, which runs
with --strict-markers), and `slow` as well when it takes about 2 s or more; a run with a test
that has none, or two, stops before any test runs.

Hermetic: before anything is collected, the per-user caches point into this session's folder
under pytest's basetemp (`<basetemp>/session`): the project's cache (system/engine/paths.py),
pip's, matplotlib's and Hypothesis' data, wine's prefix and the temporary folder of this process
and of every process the tests start (they inherit os.environ). The checkout's build/ (the
content-hashed FMU and C builds) stays the shared build cache.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).parent / "fixtures"

TIERS = ("unit", "fmu", "system", "interop")
PROJECT_CACHE_VARIABLE = "QUADROTOR_COSIM_CACHE"   # paths.cache_root's override (the distribution's name)


def tier_problems(items) -> list[str]:
    """One line per test that does not carry exactly one tier marker."""
    problems = []
    for item in items:
        tiers = sorted({m.name for m in item.iter_markers() if m.name in TIERS})
        if len(tiers) != 1:
            problems.append(f"{item.nodeid}: " + ("no tier marker" if not tiers else "tiers " + ", ".join(tiers)))
    return problems


@pytest.hookimpl(tryfirst=True)   # before -m deselects: every collected test is checked
def pytest_collection_modifyitems(session, config, items):
    problems = tier_problems(items)
    if problems:
        # pytest.exit, not UsageError: its message is printed before pytest_unconfigure leaves
        pytest.exit(f"{len(problems)} test(s) without exactly one tier marker ({', '.join(TIERS)}; "
                    "docs/contributing.md, \"Tests\"):\n  " + "\n  ".join(problems), returncode=4)


def session_environment(folder: Path) -> dict[str, str]:
    """The variables that point the per-user caches and temporary files into folder."""
    return {
        "XDG_CACHE_HOME": str(folder / "cache"),      # the project's cache (platformdirs), pip's cache
        "XDG_DATA_HOME": str(folder / "data"),
        "XDG_STATE_HOME": str(folder / "state"),
        "MPLCONFIGDIR": str(folder / "matplotlib"),  # matplotlib's font cache and config
        "HYPOTHESIS_STORAGE_DIRECTORY": str(folder / "hypothesis"),   # else .hypothesis/ in the checkout
        "WINEPREFIX": str(folder / "wine"),          # else ~/.wine (made on wine's first start)
        "TMPDIR": str(folder / "tmp"),               # tempfile here and in every child process
    }


@pytest.hookimpl(trylast=True)    # after pytest's tmpdir plugin has made its factory
def pytest_configure(config):
    """Point every per-user cache of this process and of its children into the session folder."""
    folder = config._tmp_path_factory.mktemp("session", numbered=False)
    env = session_environment(folder)
    os.environ.pop(PROJECT_CACHE_VARIABLE, None)   # a developer's override would point outside
    os.environ.pop("PIP_CACHE_DIR", None)
    os.environ.update(env)
    # wine's menu builder writes desktop entries into ~/.config and ~/.local on a new prefix
    os.environ["WINEDLLOVERRIDES"] = ";".join(filter(None, [os.environ.get("WINEDLLOVERRIDES"),
                                                             "winemenubuilder.exe=d"]))
    for key in ("TMPDIR", "MPLCONFIGDIR"):
        Path(env[key]).mkdir(parents=True, exist_ok=True)
    tempfile.tempdir = env["TMPDIR"]
    try:
        from hypothesis.configuration import set_hypothesis_home_dir
        set_hypothesis_home_dir(env["HYPOTHESIS_STORAGE_DIRECTORY"])
    except ImportError:
        pass
    try:   # matplotlib's font cache once, here: a child process would say it builds it on stderr
        import matplotlib.font_manager  # noqa: F401
    except ImportError:
        pass


@pytest.fixture(scope="session")
def project_fmus():
    """model name -> FMU path for every project FMU (built if missing or stale)."""
    from quadrotor_cosim.system.build.library import ensure_built
    return ensure_built()


@pytest.fixture(scope="session")
def fixture_fmus(tmp_path_factory):
    """FxRamp, FxGain, FxFaulty, FxVendorPlant (tests/fixtures/fx) built into a temporary folder."""
    from quadrotor_cosim.system.build.library import build_fixture
    return build_fixture(FIXTURES / "fx", tmp_path_factory.mktemp("fixture_fmus"))


@pytest.fixture(autouse=True)
def _safe_fmpy_logger():
    """fmpy's logger proxy calls the Python logger registered last, process-wide; a test that
    registers a local one would leave it dangling once the test's objects are freed."""
    yield
    from quadrotor_cosim.system.engine import reset_fmpy_logger
    reset_fmpy_logger()


def pytest_sessionfinish(session, exitstatus):
    session.config._qcosim_exitstatus = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Leave with pytest's own status once everything has run and been reported.

    Native destructors of the FMU libraries loaded into this process (pythonfmu 0.7.0's
    exit-time finaliser, libcosim's static objects) have been seen to abort the interpreter at
    exit ("corrupted double-linked list"), after all tests had passed; docs/reliability.md.
    Our own temporary folders are removed first, as atexit would.
    """
    import os
    import sys
    status = getattr(config, "_qcosim_exitstatus", None)
    if status is None:
        return
    try:
        from helpers import cleanup
        from quadrotor_cosim.system.engine.archives import remove_extracted
        cleanup()
        remove_extracted()
    except Exception:
        pass
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
