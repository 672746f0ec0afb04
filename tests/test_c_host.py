"""Our FMUs in a non-Python host: tests/c_host/fmi2_host.c, compiled here with gcc.

(a) the C plant needs nothing; (b) a Python FMU (our FMI layer, components/pyfmu) needs the
Python it was built with: its library links that Python's libpython (run path), starts the
interpreter and never finalises it; an FMU that imports numpy needs the environment's
site-packages on PYTHONPATH (docs/python_fmus.md, "C hosts"). Every run exits 0: no exit-time
abort.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from helpers import wine_or_none

from quadrotor_cosim.components.common.interface import HOVER_THRUST
from quadrotor_cosim.system.engine import ComponentConfig, Master

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]
HOST_C = Path(__file__).parent / "c_host" / "fmi2_host.c"
FREE_FALL = {}                                   # inputs all 0
HOVER = {"thrust": HOVER_THRUST}                 # m g of the paper's Table 1 (N)


def libpython() -> Path:
    return Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")


def bare_env() -> dict:
    return {"PATH": os.environ["PATH"]}


def python_env() -> dict:
    """What a C host needs to run a Python FMU of this project that imports numpy: the
    environment's site-packages (no LD_PRELOAD, no PYTHONHOME: the layer links libpython)."""
    import numpy
    env = bare_env()
    env["PYTHONPATH"] = str(Path(numpy.__file__).parents[1])     # the venv's site-packages
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc")
    import fmpy
    inc = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(inc), str(HOST_C),
                    "-o", str(exe), "-ldl", "-lm"], check=True, capture_output=True, text=True)
    return exe


def run_host(host, fmu: Path, tmp: Path, stop: float, outputs, inputs=None, env=None):
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = tmp / fmu.stem
    if not unzip.exists():
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(unzip)
    args = [str(host), str(unzip), md.coSimulation.modelIdentifier, md.guid, repr(stop), "0.01"]
    for name, value in (inputs or {}).items():
        args += ["-s", f"{vr[name]}={value!r}"]
    for name in outputs:
        args += ["-o", str(vr[name])]
    if str(host).endswith(".exe"):  # the win64 host runs under wine
        args = [WINE] + args
    p = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    rows = [[float(x) for x in line.split()] for line in p.stdout.splitlines() if line.strip()]
    return p, rows


def same_rows(a, b):
    """Values bit for bit (printed with %.17g); times to 1e-12 (the host computes k * 0.01,
    the master the exact decimal t_k)."""
    return len(a) == len(b) and all(abs(ra[0] - rb[0]) < 1e-12 and ra[1:] == rb[1:]
                                    for ra, rb in zip(a, b))


def master_rows(fmu: Path, stop: float, outputs, inputs=None):
    m = Master([ComponentConfig("plant", fmu, dict(inputs or {}))], [], record=[f"plant.{n}" for n in outputs])
    rows = []
    m.run(stop, rows.append)
    return rows


@pytest.mark.parametrize("inputs", [FREE_FALL, HOVER], ids=["free_fall", "hover"])
def test_c_plant_in_the_c_host_matches_the_python_master(host, project_fmus, tmp_path, inputs):
    fmu = project_fmus["QuadrotorC"]
    p, rows = run_host(host, fmu, tmp_path, 1.0, ["z", "vz"], inputs, env={"PATH": os.environ["PATH"]})
    assert p.returncode == 0, p.stderr
    ref = master_rows(fmu, 1.0, ["z", "vz"], inputs)
    assert len(rows) == 101 and same_rows(rows, ref)
    if inputs is FREE_FALL:
        assert -4.91 < rows[-1][1] < -4.89             # z(1 s) = -g/2 less the drag
    else:
        assert abs(rows[-1][1]) < 1e-9


@pytest.mark.parametrize("inputs", [FREE_FALL, HOVER], ids=["free_fall", "hover"])
def test_python_plant_in_the_c_host_matches_the_python_master(host, project_fmus, tmp_path, inputs):
    """The plant imports no third-party package: a bare environment is enough."""
    fmu = project_fmus["Quadrotor"]
    p, rows = run_host(host, fmu, tmp_path, 1.0, ["z", "vz"], inputs, env=bare_env())
    assert p.returncode == 0, p.stderr[-2000:]
    assert "fmi2_host: done" in p.stderr
    ref = master_rows(fmu, 1.0, ["z", "vz"], inputs)
    assert len(rows) == 101 and same_rows(rows, ref)
    c_rows = master_rows(project_fmus["QuadrotorC"], 1.0, ["z", "vz"], inputs)
    assert max(abs(a - b) for ra, rb in zip(rows, c_rows) for a, b in zip(ra, rb)) < 1e-12


def test_python_fmu_whose_python_cannot_start_fails_at_instantiate_with_the_reason(host, project_fmus,
                                                                                   tmp_path):
    """A Python that cannot start (its standard library broken): fmi2Instantiate returns NULL
    with Python's reason in the FMI log (status fatal), and the host exits with its error status
    instead of Python aborting the process. The broken installation: libpython found through
    LD_LIBRARY_PATH in a folder whose standard library is an empty os.py (the layer takes the
    installation around the libpython loaded, and ignores PYTHONHOME: tests/test_pyfmu_host.py)."""
    lib = tmp_path / "broken" / "lib"
    lib.mkdir(parents=True)
    shutil.copy2(os.path.realpath(libpython()), lib / sysconfig.get_config_var("INSTSONAME"))
    real = os.path.realpath
    stdlib = tmp_path / "broken" / os.path.relpath(real(os.path.dirname(os.__file__)), real(sys.base_prefix))
    stdlib.mkdir(parents=True, exist_ok=True)
    (stdlib / "os.py").write_text("")
    env = dict(bare_env(), LD_LIBRARY_PATH=str(lib))
    p, rows = run_host(host, project_fmus["Quadrotor"], tmp_path, 0.1, ["z"], env=env)
    assert p.returncode == 1 and not rows, p.stderr[-2000:]
    assert "[fatal]" in p.stderr and "fmi2Instantiate: cannot initialise Python" in p.stderr, p.stderr[-2000:]
    assert "fmi2Instantiate returned NULL" in p.stderr


def test_python_noise_generator_in_the_c_host(host, project_fmus, tmp_path):
    """numpy inside the interpreter the layer started: the same noise as in the Python master,
    and a clean exit (pythonfmu 0.7.0's binary aborted here at exit: docs/python_fmus.md)."""
    fmu = project_fmus["DisturbanceGenerator"]
    names = ["w_x", "w_z", "v_z", "v_psi_dot"]
    p, rows = run_host(host, fmu, tmp_path, 0.5, names, env=python_env())
    m = Master([ComponentConfig("plant", fmu, {"seed": 1})], [], record=[f"plant.{n}" for n in names])
    ref = []
    m.run(0.5, ref.append)
    # the host runs with the FMU's default seed (0); compare against a master run with seed 0
    m0 = Master([ComponentConfig("plant", fmu, {})], [], record=[f"plant.{n}" for n in names])
    ref0 = []
    m0.run(0.5, ref0.append)
    assert same_rows(rows, ref0) and not same_rows(rows, ref)
    assert "fmi2_host: done" in p.stderr                # every FMI call returned
    assert p.returncode == 0, p.stderr[-2000:]          # and the process exited cleanly


@pytest.mark.slow
def test_closed_loop_container_in_the_c_host(host, tmp_path):
    out = tmp_path / "containers"
    subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.containers", "--out", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=120)
    fmu = out / "ClosedLoop.fmu"
    p, rows = run_host(host, fmu, tmp_path, 1.0, ["plant.z"], env=python_env())
    # six of our FMUs in one interpreter inside fmpy's container: each FMU adds its own packed
    # package (qcosim_<model>_<digest>, system/build/python_fmu.py) to the path, so every one is found
    assert "fmi2_host: done" in p.stderr, p.stderr[-2000:]   # every FMI call returned
    assert len(rows) == 101
    assert p.returncode == 0, p.stderr[-2000:]


# ---------------------------------------------------------------------------- win64 under wine
WINE = wine_or_none()
MINGW = shutil.which("x86_64-w64-mingw32-gcc")


@pytest.fixture(scope="module")
def win64_host(tmp_path_factory):
    if MINGW is None or WINE is None:
        pytest.skip("needs x86_64-w64-mingw32-gcc (gcc-mingw-w64-x86-64) and wine (wine64)")
    import fmpy
    inc = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path_factory.mktemp("c_host_win64") / "fmi2_host.exe"
    subprocess.run([MINGW, "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(inc), str(HOST_C),
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


@pytest.mark.slow
@pytest.mark.parametrize("inputs", [HOVER, {"thrust": 5.5, "tau_roll": 1e-3, "tau_yaw": 2e-4}],
                         ids=["hover", "manoeuvre"])
def test_win64_c_plant_in_the_win64_c_host_under_wine(host, win64_host, tmp_path, inputs):
    """The win64 DLL inside the same FMU, loaded by a win64 build of the C host under wine, gives
    the linux64 numbers (sin/cos of the angles included), bit for bit."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    fmu = build_native(source("QuadrotorC"), tmp_path / "QuadrotorC.fmu", platforms=["linux64", "win64"])
    names = ["x", "z", "phi", "psi"]
    p_lin, rows_lin = run_host(host, fmu, tmp_path, 2.0, names, inputs, env={"PATH": os.environ["PATH"]})
    env = dict(os.environ, WINEDEBUG="-all")
    import time
    t0 = time.perf_counter()
    p_win, rows_win = run_host(win64_host, fmu, tmp_path, 2.0, names, inputs, env=env)
    print(f"\nwine run of the win64 host: {time.perf_counter() - t0:.1f} s wall (includes wine's start)")
    assert p_lin.returncode == 0 and p_win.returncode == 0, p_win.stderr[-2000:]
    assert "fmi2_host: done" in p_win.stderr and "resources at " in p_win.stderr
    assert len(rows_win) == 201 and rows_win == rows_lin
    if inputs is not HOVER:
        assert rows_win[-1][3] != 0.0 and rows_win[-1][4] != 0.0   # it rolled and yawed
