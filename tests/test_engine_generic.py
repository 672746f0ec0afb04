"""The engine knows FMI and SSP, not quadrotors: its imports and its text, and a run of a system
that is not a quadrotor (the test fixture FMUs) through system/run.py."""
from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from quadrotor_cosim.components.common import interface

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "system" / "engine"
ALLOWED_TOP = {"__future__", "fmpy", "lxml", "numpy", "scipy", "h5py", "platformdirs", "tomllib", "tomli", "dask",
               "distributed",
               "matplotlib", "tqdm", "libcosimpy", "orjson"}


CONTRACT_LISTS = ("STATE_NAMES", "CONTROL_NAMES", "DISTURBANCE_NAMES", "REFERENCE_NAMES", "ACC_CMD_NAMES",
                  "MEASURED_NAMES", "PROCESS_NOISE_NAMES", "MEASUREMENT_NOISE_NAMES", "TABLE1")


def _contract_names() -> set[str]:
    """The quadrotor contract's name lists (components/common/interface.py), the component names
    of system/quadrotor/quadrotor.ssd and the application's name."""
    names = set()
    for attr in CONTRACT_LISTS:
        names |= set(getattr(interface, attr))
    from quadrotor_cosim.system.engine.ssp import read_ssd
    names |= set(read_ssd(ROOT / "system" / "quadrotor" / "quadrotor.ssd").components)
    # one- to three-letter names (x, vx, phi, m, g, l, ...) are ordinary words in generic code
    return {n for n in names if len(n) > 3 or "_" in n} | {"quadrotor", "FlightStack", "FLIGHT_STACK"}


def _modules():
    files = sorted(ENGINE.rglob("*.py"))
    assert len(files) >= 12, files     # the engine is split by concern
    return files


@pytest.mark.unit
def test_engine_imports_only_itself_and_third_party_libraries():
    bad = []
    for path in _modules():
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:          # relative: inside the engine
                    continue
                mods = [node.module or ""]
            else:
                continue
            for m in mods:
                top = m.split(".")[0]
                if m.startswith("quadrotor_cosim.system.engine"):
                    continue
                if top in ("components", "system", "studies", "tests", "benchmarks") or \
                        (top not in sys.stdlib_module_names and top not in ALLOWED_TOP):
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: import {m}")
    assert not bad, "\n".join(bad)


@pytest.mark.unit
def test_engine_contains_no_quadrotor_name():
    names = _contract_names()
    assert {"theta_dot", "tau_roll", "thrust", "plant", "quadrotor"} <= names   # the list is real
    pattern = re.compile(r"\b(" + "|".join(sorted(map(re.escape, names), key=len, reverse=True)) + r")\b",
                         re.IGNORECASE)
    hits = []
    for path in _modules():
        for i, line in enumerate(path.read_text().splitlines(), start=1):
            for m in pattern.finditer(line):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {m.group(0)!r} in {line.strip()!r}")
    assert not hits, "\n".join(hits)


@pytest.mark.unit
def test_engine_modules_are_small():
    sizes = {p.name: len(p.read_text().splitlines()) for p in _modules()}
    assert max(sizes.values()) <= 420, sizes    # about 400 lines at most (issue 12)


@pytest.mark.unit
def test_nothing_outside_the_engine_uses_its_underscore_names():
    """No module outside system/engine imports or reads a private name of it."""
    engine_mods = {"system.engine." + p.stem for p in _modules()} | {"quadrotor_cosim.system.engine"}
    bad = []
    for path in sorted(list((ROOT / "system").rglob("*.py")) + list((ROOT / "tests").rglob("*.py"))
                       + list((ROOT / "benchmarks").rglob("*.py"))):
        if ENGINE in path.parents:
            continue
        tree = ast.parse(path.read_text(), str(path))
        aliases = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module in engine_mods:
                for a in node.names:
                    if a.name.startswith("_"):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: from {node.module} import {a.name}")
                    if a.name in {m.rsplit(".", 1)[-1] for m in engine_mods}:
                        aliases.add(a.asname or a.name)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in engine_mods:
                        aliases.add(a.asname or a.name)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                base = node.value
                if isinstance(base, ast.Name) and base.id in aliases:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {base.id}.{node.attr}")
    assert not bad, "\n".join(bad)


@pytest.fixture
def fixture_system(tmp_path, fixture_fmus):
    """A ramp feeding a gain: an SSD and a scenario of the test fixture FMUs (no application)."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    ssd = tmp_path / "chain.ssd"
    write_ssd(ssd, "chain",
              [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")],
                "parameters": [("a", "Real", 2.0)]},
               {"name": "gain", "source": str(fixture_fmus["FxGain"]),
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")],
                "parameters": [("k", "Real", -1.5)]}],
              [("src", "y", "gain", "u")])
    scen = tmp_path / "chain.toml"
    scen.write_text('description = "ramp into gain"\nssd = "chain.ssd"\nstop_time = 2.0\n'
                    'outputs = ["src.y", "gain.y", "gain.s"]\n[bounds]\n"gain.y" = [-100.0, 100.0]\n')
    return scen


@pytest.mark.system
def test_run_py_runs_a_system_that_is_not_a_quadrotor(tmp_path, fixture_system):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "system" / "run.py"), str(fixture_system), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0] == "time,src.y,gain.y,gain.s"
    assert len(lines) == 1 + 201
    t, y, gy, _ = map(float, lines[-1].split(","))
    assert t == 2.0 and gy == -1.5 * y           # feedthrough resolved at t_k (Gauss-Seidel)
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is True and info["steps"] == 200 and info["application"] is None
    quad = {"tracking_rmse", "estimation_rmse", "control_total_variation", "peaks", "transient_s", "plots"}
    assert not quad & set(info), sorted(quad & set(info))
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "metrics.json", "results.csv",
                                                    "results.units.json"]   # no plots


@pytest.mark.system
def test_metrics_table_without_an_application_is_refused_before_anything_is_written(tmp_path, fixture_system):
    fixture_system.write_text(fixture_system.read_text() + "[metrics]\ntransient = 1.0\n")
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "system" / "run.py"), str(fixture_system), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2
    assert "[metrics] is given but no 'application'" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists() or not any(out.iterdir())
