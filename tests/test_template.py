"""The template component (components/template) built and run through fmpy; the Enumeration shape
of choice parameters on every project FMU; what each FMU packs (system/build)."""
from __future__ import annotations

import importlib
import math
import zipfile
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from quadrotor_cosim.components.template.model import METHODS, LagModel
from helpers import Instance, description
from quadrotor_cosim.system.build.declarations import COMPONENTS, discover
from quadrotor_cosim.system.build.library import ensure_built
from quadrotor_cosim.system.build.python_fmu import packed_package

ROOT = COMPONENTS.parent

H = 0.01


@pytest.fixture(scope="module")
def lag_fmu():
    return ensure_built(["TemplateLag"])["TemplateLag"]


@pytest.mark.unit
def test_model_exact_step_is_the_closed_form():
    m = LagModel(tau=0.5, gain=2.0, y0=1.0)
    y = m.advance(3.0, 0.2)
    assert y == pytest.approx(6.0 + (1.0 - 6.0) * math.exp(-0.4), rel=1e-15)


@pytest.mark.fmu
def test_fmu_validates(lag_fmu):
    assert validate_fmu(str(lag_fmu)) == []


@pytest.mark.fmu
@pytest.mark.parametrize("method", METHODS)
def test_fmu_matches_the_model(lag_fmu, method):
    params = {"tau": 0.3, "gain": 1.5, "y0": -0.2, "method": method}
    core = LagModel(0.3, 1.5, -0.2, method)
    with Instance(lag_fmu, "lag", params) as fmu:
        assert fmu.value("method") == METHODS.index(method) + 1
        for k in range(200):
            u = math.sin(0.05 * k)
            assert fmu.get_real(["y"]) == [core.y]
            fmu.set_real(["u"], [u])
            fmu.step(H)
            core.advance(u, H)
    assert method != "euler" or core.y != LagModel(0.3, 1.5, -0.2, "exact").y


@pytest.mark.fmu
def test_out_of_range_enumeration_is_logged_and_stops_the_run(lag_fmu):
    """fmi2SetInteger returns fmi2Error with the error logged (our FMI layer, components/pyfmu)
    and every later doStep is refused; no value of the bad setting is ever computed."""
    log = []
    fmu = Instance(lag_fmu, "bad", init=False, log=log)
    try:
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.fmu.enterInitializationMode()
        with pytest.raises(FMICallException, match="fmi2SetInteger failed with status 3"):
            fmu.fmu.setInteger([fmu.vr["method"]], [3])
        fmu.fmu.exitInitializationMode()
        errors = [m for _, s, m in log if s >= 3]
        assert errors and "'method' = 3 is not an item of TemplateLag.method (1 = exact, 2 = euler)" in errors[0]
        with pytest.raises(FMICallException):
            fmu.step(H)
    finally:
        fmu.close()


@pytest.mark.fmu
def test_every_choice_parameter_is_an_enumeration(project_fmus):
    """Every str_par(..., choices=...) of every Python FMU: an Enumeration whose declared type is
    <Model>.<param> with items 1..n in declared order and the declared start."""
    checked = 0
    for name, src in discover().items():
        if src.native:
            continue
        cls = getattr(importlib.import_module(f"quadrotor_cosim.components.{src.folder.name}.{src.module}"), src.cls)
        md = description(project_fmus[name])
        mv = {v.name: v for v in md.modelVariables}
        assert float(md.defaultExperiment.startTime) == 0.0 and float(md.defaultExperiment.stepSize) == 0.01, name
        assert float(md.defaultExperiment.stopTime) == cls.default_stop_time, name
        for var in cls.VARIABLES:
            v = mv[var.name]
            if var.choices:
                assert v.type == "Enumeration", (name, var.name)
                assert v.declaredType.name == f"{name}.{var.name}"
                assert [(it.name, it.value) for it in v.declaredType.items] == \
                    [(c, str(k)) for k, c in enumerate(var.choices, start=1)]
                assert v.start == str(var.choices.index(var.start) + 1)
                checked += 1
            else:
                assert v.type != "Enumeration", (name, var.name)
    assert checked >= 6   # law, model, two profiles, gust_shape, method


@pytest.mark.fmu
def test_each_fmu_packs_only_its_folder_and_common(project_fmus):
    for name, src in discover().items():
        if src.native:
            continue
        assert [p.name for p in src.packages] == ["common", src.folder.name], (name, src.packages)
        top = f"resources/{packed_package(src)}/"
        with zipfile.ZipFile(project_fmus[name]) as zf:
            packed = {n.split("/")[2] for n in zf.namelist()
                      if n.startswith(top) and n.count("/") >= 3 and "/__pycache__/" not in n}
        assert packed == {"common", src.folder.name}, (name, packed)
    ctl = discover()["BacksteppingController"]
    assert not [f for f in ctl.files() if f.parts[-2] in ("plant", "trajectory")]


@pytest.mark.fmu
def test_editing_the_plant_model_marks_only_the_plant_stale():
    plant_model = COMPONENTS / "plant" / "model.py"
    users = sorted(n for n, src in discover().items() if plant_model in src.files())
    # the native plant's interface is generated from the plant package's declaration (shell.py
    # imports model.py's defaults), so its two builds count the package too (docs/native.md)
    assert users == ["Quadrotor", "QuadrotorC", "QuadrotorC_FMI3"]
    assert (ROOT / "studies" / "closed_loop.py").is_file()


@pytest.mark.fmu
def test_build_of_an_unknown_model_is_exit_2_naming_it():
    import subprocess
    import sys
    res = subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.build", "NoSuchModel"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "'NoSuchModel'" in res.stderr and "TemplateLag" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.unit
def test_an_edited_source_changes_the_digest_within_one_process():
    """library.digest is computed once per process for the same inputs (path, mtime, size):
    an edit in between must still give a new digest."""
    import os
    import tempfile
    from quadrotor_cosim.system.build.declarations import FmuSource
    from quadrotor_cosim.system.build.library import digest
    (ROOT / "build").mkdir(exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="digest_", dir=ROOT / "build"))   # digests name files by repo path
    src_file = folder / "model.py"
    src_file.write_text("x = 1\n")

    class Source(FmuSource):
        def files(self):
            return [src_file]
    s = Source("Probe", folder, "model", "Probe")
    first = digest(s)
    assert digest(s) == first
    src_file.write_text("x = 2\n")                      # same size, new content
    st = src_file.stat()
    os.utime(src_file, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))   # a later mtime, as an editor gives
    second = digest(s)
    assert second != first and digest(s) == second
    src_file.write_text("x = 1\n")
    os.utime(src_file, ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000))
    assert digest(s) == first                         # the content decides, not the mtime
    import shutil
    shutil.rmtree(folder)


@pytest.mark.system
@pytest.mark.slow
def test_a_copy_of_the_template_builds_and_runs_in_a_system(tmp_path, fixture_fmus):
    """What docs/contributing.md tells a newcomer: copy components/template, rename its models and
    class, adapt it (here its units). The copy, outside components/, builds as a Python FMU and as
    native FMI 2.0 and FMI 3.0 FMUs from the one declaration, each passes fmpy's validation, and
    each runs in a system (ramp -> lag -> gain, an SSD and a scenario, our master) with the
    Python model's numbers bit for bit."""
    import shutil

    from quadrotor_cosim.system.build.library import build_fixture
    from quadrotor_cosim.system.engine.ssp import write_ssd
    from quadrotor_cosim.system.project import load_scenario, resolve
    folder = tmp_path / "gimbal"
    shutil.copytree(COMPONENTS / "template", folder, ignore=shutil.ignore_patterns("__pycache__"))
    for f in folder.iterdir():
        text = f.read_text().replace("TemplateLag", "GimbalLag")
        if f.name == "shell.py":   # an angle in m, for the test's ramp source
            text = text.replace('real_in("u", "1"', 'real_in("u", "m"').replace('real_out("y", "1"', 'real_out("y", "m"')
            text = text.replace('real_par("y0", "1"', 'real_par("y0", "m"')
        f.write_text(text)
    built = build_fixture(folder, tmp_path / "fmus")
    assert sorted(built) == ["GimbalLag", "GimbalLagC", "GimbalLagC_FMI3"]
    params = {"tau": 0.3, "gain": 1.5, "y0": 0.25, "method": "euler"}
    results = {}
    for name, fmu in built.items():
        assert validate_fmu(str(fmu)) == [], name
        ssd = tmp_path / f"{name}.ssd"
        write_ssd(ssd, "template copy",
                  [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")]},
                   {"name": "lag", "source": str(fmu),
                    "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]},
                   {"name": "amp", "source": str(fixture_fmus["FxGain"]),
                    "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]}],
                  [("src", "y", "lag", "u"), ("lag", "y", "amp", "u")])
        scenario = tmp_path / f"{name}.toml"
        scenario.write_text(f'ssd = "{ssd.name}"\nstop_time = 2.0\noutputs = ["src.y", "lag.y", "amp.y"]\n'
                            "[parameters.lag]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in params.items()))
        rows = []
        master = resolve(load_scenario(scenario)).master()
        master.run(2.0, rows.append)
        results[name] = [dict(zip(["time", *master.record_names], row)) for row in rows]
    assert results["GimbalLag"] == results["GimbalLagC"] == results["GimbalLagC_FMI3"]
    model = LagModel(params["tau"], params["gain"], params["y0"], params["method"])
    for k, row in enumerate(results["GimbalLag"]):
        assert (row["lag.y"], row["amp.y"]) == (model.y, 2.0 * model.y), k   # FxGain's default k = 2
        model.advance(row["src.y"], H)
    assert len(results["GimbalLag"]) == 201
