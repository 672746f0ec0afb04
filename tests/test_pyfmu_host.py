"""Which Python a C host gets for our Python FMUs (components/pyfmu/pyfmu.c, ensure_python;
docs/python_fmus.md, "Which Python a host gets").

The project's C host (tests/c_host/fmi2_host.c) loads the Trajectory and the Quadrotor FMU and
steps them under environments a user's host may have, each against the run under the test
runner's own environment: an ordinary system PATH and nothing else; an empty environment; a PATH
whose first python3 is another installation (Debian's /usr/bin/python3 where there is one, and
a fake installation whose standard library raises); a wrong PYTHONHOME with the working
directory elsewhere; a PYTHONPATH holding another Python's standard library; a python3 in the
working directory through a relative PATH entry. Each must instantiate, step and print the same
rows. Before the layer set its home, every one of them but the empty environment failed at
fmi2Instantiate (the first python3 on PATH chose the standard library; PYTHONHOME and PYTHONPATH
were taken as they were).

A probe FMU (FxWhichPython, a plain pythonfmu slave with our layer) logs sys.prefix,
sys.executable, the standard library's folder, sys.path and numpy's file, so the tests also check
that it is this installation's Python: the environment's site-packages come from PYTHONPATH or
from an activated venv of the same installation; a libpython moved with its installation is used
where it is, one copied away alone falls back to the prefix recorded at build time.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from hostile import with_our_layer
from quadrotor_cosim.system.build.layer import unavailable
from quadrotor_cosim.system.build.library import ensure_built

HOST_C = Path(__file__).parent / "c_host" / "fmi2_host.c"
SYSTEM_PATH = "/usr/local/bin:/usr/bin:/bin"
STOP = 0.2                                         # 20 steps of 0.01 s
# (model, inputs, outputs): the trajectory needs no input; the plant gets a thrust below hover
RUNS = [("Trajectory", {}, ["x_d", "z_d", "vz_d", "psi_d"]),
        ("Quadrotor", {"thrust": 5.0}, ["z", "vz"])]
STDLIB_REL = os.path.relpath(os.path.realpath(os.path.dirname(os.__file__)), os.path.realpath(sys.base_prefix))

pytestmark = [pytest.mark.interop,
              pytest.mark.skipif(unavailable() is not None or shutil.which("gcc") is None,
                                 reason=f"our FMI layer is not built here ({unavailable() or 'no gcc'})")]

PROBE = textwrap.dedent('''
    """Test probe: logs which Python the FMI layer started when initialisation ends."""
    import json
    import os
    import sys

    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class FxWhichPython(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.y = 0.0
            self.register_variable(Real("y", causality=Fmi2Causality.output))

        def exit_initialization_mode(self):
            facts = {"prefix": sys.prefix, "base_prefix": sys.base_prefix, "executable": sys.executable,
                     "stdlib": os.path.dirname(os.__file__), "path": sys.path}
            try:
                import numpy
                facts["numpy"] = numpy.__file__
            except ImportError as e:
                facts["numpy"] = f"ImportError: {e}"
            self.log("WHICH-PYTHON " + json.dumps(facts))
            return True

        def do_step(self, current_time, step_size):
            self.y = current_time + step_size
            return True
''')


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    import fmpy
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(Path(fmpy.__file__).parent / "c-code"),
                    str(HOST_C), "-o", str(exe), "-ldl", "-lm"], check=True, capture_output=True, text=True)
    return exe


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return dest


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory) -> dict[str, Path]:
    """The two project FMUs and the probe, each extracted once."""
    tmp = tmp_path_factory.mktemp("fmus")
    out = {name: _unzip(fmu, tmp / name) for name, fmu in ensure_built([m for m, _, _ in RUNS]).items()}
    src = tmp / "probe_src"
    src.mkdir()
    (src / "FxWhichPython.py").write_text(PROBE)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "FxWhichPython.py", "-d", str(src)],
                   check=True, capture_output=True, cwd=src, timeout=300)
    with_our_layer(src / "FxWhichPython.fmu", "FxWhichPython")
    out["FxWhichPython"] = _unzip(src / "FxWhichPython.fmu", tmp / "FxWhichPython")
    return out


def run_host(host: Path, unzip: Path, inputs: dict, outputs: list[str], env: dict, cwd=None):
    md = read_model_description(str(unzip / "modelDescription.xml"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(host), str(unzip), md.coSimulation.modelIdentifier, md.guid, repr(STOP), "0.01"]
    for name, value in inputs.items():
        args += ["-s", f"{vr[name]}={value!r}"]
    for name in outputs:
        args += ["-o", str(vr[name])]
    p = subprocess.run(args, capture_output=True, text=True, env=env, cwd=cwd, timeout=120)
    rows = [[float(x) for x in line.split()] for line in p.stdout.splitlines() if line.strip()]
    return p, rows


@pytest.fixture(scope="module")
def reference(host, unzipped) -> dict[str, list]:
    """Every run under the test runner's own environment: the normal run."""
    out = {}
    for model, inputs, outputs in RUNS:
        p, rows = run_host(host, unzipped[model], inputs, outputs, dict(os.environ))
        assert p.returncode == 0 and "fmi2_host: done" in p.stderr, p.stderr[-2000:]
        assert len(rows) == round(STOP / 0.01) + 1, p.stdout[-500:]
        out[model] = rows
    return out


def _raising(folder: Path, *modules: str) -> Path:
    """folder with modules (and packages, for names ending in '/') that raise when imported."""
    for m in modules:
        f = folder / (m + "__init__.py" if m.endswith("/") else m + ".py")
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(f"raise ImportError('{m} of {folder.name}: not the standard library of this Python')\n")
    return folder


def fake_installation(root: Path) -> Path:
    """Another Python installation as an embedded Python's path search sees one: bin/python3
    and a standard library (its landmark os.py) that raises."""
    (root / "bin").mkdir(parents=True)
    exe = root / "bin" / "python3"
    exe.write_text("#!/bin/sh\necho 'not this Python' >&2\nexit 3\n")
    exe.chmod(0o755)
    _raising(root / STDLIB_REL, "os", "encodings/", "math")
    return root


def other_python3_first(tmp: Path) -> dict:
    """PATH whose first python3 is another installation: Debian's /usr/bin/python3 where there
    is one (another installation than ours), else a fake one."""
    system = Path("/usr/bin/python3")
    if system.exists() and os.path.realpath(sys.base_prefix) != os.path.realpath("/usr"):
        (tmp / "other").mkdir()
        (tmp / "other" / "python3").symlink_to(system)
        first = tmp / "other"
    else:
        first = fake_installation(tmp / "other") / "bin"
    return {"PATH": f"{first}:{SYSTEM_PATH}"}


def environment(case: str, tmp: Path) -> tuple[dict, Path | None]:
    """(env, working directory) of one case."""
    if case == "system-PATH":
        return {"PATH": SYSTEM_PATH}, None
    if case == "empty":
        return {}, None
    if case == "other-python3-first":
        return other_python3_first(tmp), None
    if case == "fake-installation-first":
        return {"PATH": f"{fake_installation(tmp / 'fake') / 'bin'}:{SYSTEM_PATH}"}, None
    if case == "wrong-PYTHONHOME-elsewhere":
        # if the working directory ever reached sys.path, its os, encodings and math would raise
        elsewhere = _raising(tmp / "elsewhere", "os", "encodings/", "math")
        return {"PATH": SYSTEM_PATH, "PYTHONHOME": str(tmp / "no python here")}, elsewhere
    if case == "foreign-PYTHONPATH":
        return {"PATH": SYSTEM_PATH, "PYTHONPATH": str(_raising(tmp / "foreign_lib", "encodings/", "math"))}, None
    if case == "python3-in-working-directory":
        # a relative PATH entry: the host's working directory is another installation's bin
        return {"PATH": f".:{SYSTEM_PATH}"}, fake_installation(tmp / "cwd") / "bin"
    raise AssertionError(case)


CASES = ["system-PATH", "empty", "other-python3-first", "fake-installation-first",
         "wrong-PYTHONHOME-elsewhere", "foreign-PYTHONPATH", "python3-in-working-directory"]


def which_python(host, unzipped, env, cwd=None) -> dict:
    p, rows = run_host(host, unzipped["FxWhichPython"], {}, ["y"], env, cwd)
    assert p.returncode == 0 and len(rows) == round(STOP / 0.01) + 1, p.stderr[-3000:]
    (line,) = [ln for ln in p.stderr.splitlines() if "WHICH-PYTHON " in ln]
    return json.loads(line.split("WHICH-PYTHON ", 1)[1])


def same_file(a: str, b: str) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_python_fmus_step_in_a_c_host_whatever_its_environment(host, unzipped, reference, tmp_path, case):
    env, cwd = environment(case, tmp_path)
    for model, inputs, outputs in RUNS:
        p, rows = run_host(host, unzipped[model], inputs, outputs, env, cwd)
        assert p.returncode == 0 and "fmi2_host: done" in p.stderr, f"{model} under {case}:\n{p.stderr[-2000:]}"
        assert rows == reference[model], f"{model} under {case}"
    facts = which_python(host, unzipped, env, cwd)
    assert same_file(facts["base_prefix"], sys.base_prefix), facts
    assert same_file(facts["stdlib"], os.path.dirname(os.__file__)), facts
    # sys.executable: this installation's python, never the python3 that PATH put first
    assert same_file(facts["executable"], getattr(sys, "_base_executable", sys.executable)), facts
    if case == "foreign-PYTHONPATH":   # honoured, but after the standard library
        path = facts["path"]
        assert path.index(env["PYTHONPATH"]) > path.index(facts["stdlib"]), path


def test_numpy_comes_from_the_environment_named_by_pythonpath(host, unzipped, tmp_path):
    """An FMU that imports numpy, in a host that names the environment's site-packages on
    PYTHONPATH (a wrong PYTHONHOME beside it, an ordinary PATH): numpy from there, and the
    DisturbanceGenerator's noise as under the runner's environment."""
    import numpy
    site = str(Path(numpy.__file__).parents[1])
    env = {"PATH": SYSTEM_PATH, "PYTHONPATH": site, "PYTHONHOME": str(tmp_path / "nowhere")}
    facts = which_python(host, unzipped, env)
    assert same_file(facts["numpy"], numpy.__file__), facts
    assert same_file(facts["stdlib"], os.path.dirname(os.__file__)), facts
    unzip = _unzip(ensure_built(["DisturbanceGenerator"])["DisturbanceGenerator"], tmp_path / "dg")
    names = ["w_x", "w_z", "d_x"]
    p, rows = run_host(host, unzip, {}, names, env)
    assert p.returncode == 0 and "fmi2_host: done" in p.stderr, p.stderr[-2000:]
    p0, ref = run_host(host, unzip, {}, names, dict(os.environ, PYTHONPATH=site))
    assert p0.returncode == 0, p0.stderr[-2000:]
    assert len(rows) == round(STOP / 0.01) + 1 and rows == ref
    assert any(r[1] != 0.0 for r in rows)              # noise, not a silent zero


@pytest.mark.skipif(sys.prefix == sys.base_prefix, reason="the tests do not run in a virtual environment")
def test_an_activated_venv_of_the_same_installation_is_used(host, unzipped):
    """The first python3 on PATH is a venv of this installation (an activated venv): the
    embedded Python is that venv, as its python3 would be (sys.prefix, site-packages, numpy)."""
    import numpy
    facts = which_python(host, unzipped, {"PATH": f"{Path(sys.prefix) / 'bin'}:{SYSTEM_PATH}"})
    assert same_file(facts["prefix"], sys.prefix) and same_file(facts["base_prefix"], sys.base_prefix), facts
    assert same_file(facts["numpy"], numpy.__file__), facts
    assert same_file(os.path.dirname(facts["executable"]), Path(sys.prefix) / "bin"), facts


def _libpython() -> Path:
    return Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")


def _place_libpython(lib: Path) -> None:
    """libpython into lib/ as a file of its own (a hard link where the file system allows)."""
    lib.mkdir(parents=True)
    src = Path(os.path.realpath(_libpython()))
    try:
        os.link(src, lib / _libpython().name)
    except OSError:
        shutil.copy2(src, lib / _libpython().name)


@pytest.mark.skipif(not sysconfig.get_config_var("Py_ENABLE_SHARED"), reason="a static Python: no libpython")
def test_a_moved_installation_is_used_where_its_libpython_is(host, unzipped, reference, tmp_path):
    """libpython found through LD_LIBRARY_PATH in another folder (the library's RUNPATH yields to
    it): with the standard library beside it (linked in), that is the installation, as dladdr
    finds it; alone, the prefix recorded at build time is used."""
    moved = tmp_path / "moved"
    _place_libpython(moved / "lib")
    stdlib = moved / STDLIB_REL
    stdlib.parent.mkdir(parents=True, exist_ok=True)
    stdlib.symlink_to(os.path.realpath(os.path.dirname(os.__file__)), target_is_directory=True)
    env = {"PATH": SYSTEM_PATH, "LD_LIBRARY_PATH": str(moved / "lib")}
    facts = which_python(host, unzipped, env)
    assert same_file(facts["base_prefix"], moved), facts
    assert Path(facts["stdlib"]) == Path(os.path.realpath(moved)) / STDLIB_REL, facts
    model, inputs, outputs = RUNS[1]
    p, rows = run_host(host, unzipped[model], inputs, outputs, env)
    assert p.returncode == 0 and rows == reference[model], p.stderr[-2000:]

    alone = tmp_path / "alone"
    _place_libpython(alone / "lib")
    facts = which_python(host, unzipped, dict(env, LD_LIBRARY_PATH=str(alone / "lib")))
    assert same_file(facts["base_prefix"], sys.base_prefix), facts
