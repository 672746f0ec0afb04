"""Issue 16: the built wheel, installed (not editable) into a fresh virtual environment, runs
from another folder: scenarios, SSDs and C sources come from the package, FMUs are built into
the per-user cache, results go beside the user; nothing is installed under a generic name."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    dest = tmp_path_factory.mktemp("wheel")
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(dest)],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and "Could not find a version" in p.stderr:
        pytest.skip("the build backend (setuptools>=77) cannot be fetched here")
    assert p.returncode == 0, p.stderr
    (whl,) = dest.glob("quadrotor_cosim-*.whl")
    return whl


def test_wheel_has_one_top_level_package_with_the_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"quadrotor_cosim"}, tops
    for need in ("quadrotor_cosim/scenarios/default.toml", "quadrotor_cosim/system/quadrotor/quadrotor.ssd",
                 "quadrotor_cosim/components/plant/model.c", "quadrotor_cosim/components/native/native.h",
                 "quadrotor_cosim/system/cli.py"):
        assert need in names, need
    assert "quadrotor_cosim/make.py" not in names
    entry = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    assert "quadrotor-cosim = quadrotor_cosim.system.cli:console" in entry


def test_installed_command_runs_from_another_folder(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # the dependencies come from this environment (no download); the package itself is the wheel
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    p = subprocess.run([str(venv / "bin" / "quadrotor-cosim"), "run", "--stop-time", "1", "--no-plots"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    out = work / "out" / "default"
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] and info["steps"] == 100
    man = json.loads((out / "manifest.json").read_text())
    fmus = {c["fmu"] for c in man["components"].values()}
    assert all(f.startswith(str(tmp_path / "xdg" / "quadrotor-cosim" / "fmus")) for f in fmus), fmus
    assert str(ROOT) not in json.dumps(man["files"])          # the package's own scenario, not ours
    assert not list(Path(site, "quadrotor_cosim").rglob("*.fmu"))   # nothing built into site-packages
    assert not list(Path(site, "quadrotor_cosim").rglob("*.so"))
    p = subprocess.run([str(venv / "bin" / "quadrotor-cosim"), "nonsense"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "unknown command" in p.stderr
