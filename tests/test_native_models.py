"""Every native model of components/native/models.py as a component vendor ships it.

Each model built by system/build.py as FMI 2.0 (``<Model>C``) and FMI 3.0 (``<Model>C_FMI3``):
``fmpy validate`` clean; its C sources inside (``fmpy compile`` rebuilds a binary that gives the
same numbers); a ``documentation/index.html`` listing every variable with its unit and the paper
equations, in every native and every Python FMU; the adapters' assumptions about the cores
(parameter order); the selection (``--native``, scenarios/native.toml).
"""
from __future__ import annotations

import html
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from helpers import NATIVE, NATIVE_OF, PYTHON_MODEL, declaration, identifier  # noqa: E402
from quadrotor_cosim.system.build.declarations import FMI3_SUFFIX, source  # noqa: E402
from test_native_equivalence import STATE_CASES, Run, trace  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

ROOT = Path(__file__).resolve().parents[1]
NATIVE_BUILDS = [identifier(n, v) for n in NATIVE for v in (2, 3)]


@pytest.fixture(scope="module")
def built():
    from quadrotor_cosim.system.build.library import ensure_built
    return ensure_built()


def native_of(build: str) -> str:
    return build[: -len(FMI3_SUFFIX)] if build.endswith(FMI3_SUFFIX) else build


@pytest.mark.fmu
@pytest.mark.slow
@pytest.mark.parametrize("build", NATIVE_BUILDS)
def test_validates(built, build):
    assert validate_fmu(str(built[build])) == []


@pytest.mark.fmu
@pytest.mark.parametrize("build", NATIVE_BUILDS)
def test_sources_inside(built, build):
    """sources/: the glue, the adapter, the core, the generated files; FMI 3.0 its buildDescription."""
    src = source(build)
    version = src.fmi_version
    with zipfile.ZipFile(built[build]) as zf:
        names = set(zf.namelist())
        md = zf.read("modelDescription.xml").decode()
    want = {"native.c", "native.h", "adapter.c", "adapter.h", "variables.c", "variables.h",
            f"fmi{version}Functions.c"} | {f.name for f in src.sources}
    assert {f"sources/{f}" for f in want} <= names
    c_files = sorted(f for f in want if f.endswith(".c"))
    if version == 2:
        for f in c_files:
            assert f'<File name="{f}"' in md, f
    else:
        assert "sources/buildDescription.xml" in names
    assert any(n.startswith("binaries/") for n in names)


def _strip_binaries(src: Path, dest: Path) -> Path:
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as b:
        for name in a.namelist():
            if not name.startswith("binaries/"):
                b.writestr(name, a.read(name))
    return dest


@pytest.mark.interop
@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compile needs cmake")
@pytest.mark.parametrize("build", NATIVE_BUILDS)
def test_fmpy_compile_rebuilds_every_model(built, build, tmp_path):
    """Binaries removed, `fmpy compile` (CMake, -Wall -Wextra -Wpedantic -Werror) from the packed
    sources; the rebuilt FMU gives the same outputs as ours, bit for bit, over 60 steps."""
    src = _strip_binaries(built[build], tmp_path / built[build].name)
    res = subprocess.run([sys.executable, "-m", "fmpy.cli", "compile", "--all-warnings", "--warning-as-error",
                          str(src)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    native = native_of(build)
    params, make = STATE_CASES[native]
    rows = make(60)
    ours = Run(built[build], native, params)
    rebuilt = Run(src, native, params)
    a, b = trace(ours, rows, 60), trace(rebuilt, rows, 60)
    ours.close()
    rebuilt.close()
    assert np.array_equal(a, b, equal_nan=True)


def _documentation(path: Path) -> str:
    with zipfile.ZipFile(path) as zf:
        return zf.read("documentation/index.html").decode("utf-8")


@pytest.mark.fmu
def test_documentation_in_every_fmu(built):
    """Every project FMU, Python and native: documentation/index.html names each declared
    variable with its unit, and the paper equations of the class (EQUATIONS)."""
    from quadrotor_cosim.system.build.declarations import discover
    sources = discover()
    checked = 0
    for name, path in built.items():
        cls = declaration(name)
        text = _documentation(path)
        for var in cls.VARIABLES:
            assert f"<td>{html.escape(var.name)}</td>" in text, (name, var.name)
            if var.kind == "Real":
                assert f"<td>{html.escape(var.unit)}</td>" in text, (name, var.name, var.unit)
        equations = getattr(cls, "EQUATIONS", "")
        if not name.startswith("TemplateLag"):   # the template is not a model of the paper
            assert equations and html.escape(equations) in text, name
        checked += 1
    assert checked == len(sources)


@pytest.mark.unit
def test_every_native_model_offers_a_python_model_with_equations():
    for native, py in PYTHON_MODEL.items():
        cls = declaration(native)
        assert cls.__name__ == py and native == py + "C"
        if native == "TemplateLagC":   # ours, not the paper's (components/template/model.py)
            continue
        assert "eq " in cls.EQUATIONS or "Sec " in cls.EQUATIONS, native


@pytest.mark.unit
def test_controller_parameter_order_is_the_cores():
    """The adapter hands the core the Real parameters in declaration order
    (native_real_parameters): that order must be controller_real_param_name's."""
    import ctypes
    from native_core import load_core
    lib = load_core("controller")
    lib.controller_real_param_name.restype = ctypes.c_char_p
    cls = declaration("BacksteppingControllerC")
    declared = [v.name for v in cls.VARIABLES if v.causality == "parameter" and v.kind == "Real"]
    core = [lib.controller_real_param_name(k).decode() for k in range(len(declared))]
    assert declared == core


# ---------------------------------------------------------------- selection
def _fmus_of(sc):
    from quadrotor_cosim.system.project import resolve
    return {c.name: c.fmu.stem for c in resolve(sc).components}


@pytest.mark.fmu
def test_native_selection_picks_every_block():
    from quadrotor_cosim.system.project import load_scenario
    python = _fmus_of(load_scenario(None))
    native = _fmus_of(load_scenario(None, native=True))
    assert set(python.values()) <= set(NATIVE_OF)
    assert native == {c: NATIVE_OF[m] for c, m in python.items()}
    assert _fmus_of(load_scenario(ROOT / "scenarios" / "native.toml")) == native
    native3 = _fmus_of(load_scenario(None, native=3))
    assert native3 == {c: NATIVE_OF[m] + FMI3_SUFFIX for c, m in python.items()}


@pytest.mark.fmu
def test_native_selection_keeps_an_fmu_file(built, tmp_path):
    """A component given as an .fmu path stays that file under --native."""
    from quadrotor_cosim.system.project import load_scenario
    scenario = tmp_path / "file.toml"
    scenario.write_text(f'extends = "{(ROOT / "scenarios" / "default.toml").as_posix()}"\n'
                        f'[components.plant]\nfmu = "{built["Quadrotor"].as_posix()}"\n')
    fmus = _fmus_of(load_scenario(scenario, native=True))
    assert fmus["plant"] == "Quadrotor" and fmus["controller"] == "BacksteppingControllerC"


@pytest.mark.system
def test_run_native_from_the_command_line(tmp_path):
    res = subprocess.run([sys.executable, "system/run.py", "--native", "--stop-time", "0.5", "--no-plots",
                          "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    import json
    fmus = json.loads((tmp_path / "out" / "metrics.json").read_text())["fmus"]
    assert sorted(Path(f).stem for f in fmus.values()) == sorted(
        ["ASIFC", "BacksteppingControllerC", "DisturbanceGeneratorC", "QuadrotorC", "SensorC", "TrajectoryC"])
