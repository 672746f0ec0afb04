"""``python -m quadrotor_cosim.system.interop export --native``: the archive holds the native FMUs the scenario
resolves to (system.project.select_native); configured by default, so that each FMU with bound
parameters starts from the scenario's values (docs/interoperability.md, "Configured FMUs").

Checked on the configured default scenario: the configured FMUs' modelDescription starts and
their C defaults (instantiated, nothing set, read back) are the scenario's values, their GUIDs
differ from the library's, ``fmpy validate`` is clean, and fmpy's ``simulate_ssp`` (which applies
no SSD parameter binding) and libcosim (which applies them) run the scenario.
"""
from __future__ import annotations

import importlib.util
import zipfile
from pathlib import Path

import numpy as np
import pytest

from helpers import NATIVE_OF
from quadrotor_cosim.system.build.library import BUILD_DIR
from quadrotor_cosim.system.engine import algorithms as alg
from quadrotor_cosim.system.engine.checks import check_parameters
from quadrotor_cosim.system.engine.ssp import read_ssd
from quadrotor_cosim.system.interop import NativeConfigurer, compare_with_master, export_ssp, load, main
from quadrotor_cosim.system.project import load_scenario, resolve

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"
TOLERANCE = 1e-9   # issue 13 item 5


def _scenario_values(sc) -> dict[str, dict]:
    """component -> {parameter: checked value} (an Enumeration as its item's integer)."""
    r = resolve(sc)
    return {c.name: {p.name: p.value for p in check_parameters(r.descriptions[c.name], c)}
            for c in r.components}


def _md(fmu: Path):
    from fmpy import read_model_description
    return read_model_description(str(fmu))


def _starts(md) -> dict:
    """Parameter starts of a modelDescription, typed as the checked values are."""
    out = {}
    for v in md.modelVariables:
        if v.causality != "parameter" or v.start is None:
            continue
        out[v.name] = {"Real": float, "Integer": int, "Enumeration": int,
                       "Boolean": lambda s: s in ("true", "1", True)}.get(v.type, str)(v.start)
    return out


@pytest.fixture(scope="module")
def configured(tmp_path_factory):
    """The default scenario exported with ``--native`` (configured: the default), unpacked."""
    tmp = tmp_path_factory.mktemp("configured")
    out = tmp / "default.ssp"
    assert main(["export", str(DEFAULT), str(out), "--native"]) == 0
    sd = read_ssd(out)
    fmus = {}
    with zipfile.ZipFile(out) as zf:
        for name, comp in sd.components.items():
            fmus[name] = tmp / f"{name}.fmu"
            fmus[name].write_bytes(zf.read(comp.source))
    sc = load(str(DEFAULT), native=True)
    return {"ssp": out, "ssd": sd, "fmus": fmus, "sc": sc,
            "library": {c.name: Path(c.fmu) for c in resolve(sc).components},
            "values": _scenario_values(sc)}


def test_native_selection_is_select_native():
    sc = load(str(DEFAULT), native=True)
    python = {c.name: Path(c.fmu).stem for c in resolve(load_scenario(DEFAULT)).components}
    for cfg in resolve(sc).components:
        assert Path(cfg.fmu) == BUILD_DIR / f"{NATIVE_OF[python[cfg.name]]}.fmu", cfg.name


def test_export_native_no_configure_packs_the_library_fmus(tmp_path):
    out = tmp_path / "native.ssp"
    assert main(["export", str(DEFAULT), str(out), "--native", "--no-configure"]) == 0
    resolved = {c.name: Path(c.fmu) for c in resolve(load(str(DEFAULT), native=True)).components}
    sd = read_ssd(out)
    assert set(sd.components) == set(resolved)
    with zipfile.ZipFile(out) as zf:
        for name, comp in sd.components.items():
            assert zf.read(comp.source) == resolved[name].read_bytes(), name
    assert sd.components["plant"].source == "resources/QuadrotorC.fmu"
    assert resolved["plant"] == BUILD_DIR / "QuadrotorC.fmu"
    # the scenario's parameters went with the swapped FMUs
    assert sd.components["disturbance"].parameters["seed"] == 1


def test_configured_fmus_start_from_the_scenario_values(configured):
    sd, values = configured["ssd"], configured["values"]
    baked = [n for n, v in values.items() if v]
    assert set(baked) == {"disturbance", "filter", "controller"}
    for name, fmu in configured["fmus"].items():
        lib = configured["library"][name]
        assert sd.components[name].parameters == values[name], name   # the SSD keeps the set
        if not values[name]:   # nothing bound: the library's FMU as it is
            assert fmu.read_bytes() == lib.read_bytes(), name
            continue
        md, md_lib = _md(fmu), _md(lib)
        assert md.guid != md_lib.guid and md.modelName == md_lib.modelName, name
        assert "configured build" in md.description and "'default'" in md.description \
            and f"component {name!r}" in md.description, md.description
        starts, lib_starts = _starts(md), _starts(md_lib)
        for p, v in values[name].items():
            assert starts[p] == v, (name, p, starts[p], v)
        assert set(starts) == set(lib_starts)   # the other parameters keep the declared starts
        for p in set(starts) - set(values[name]):
            assert starts[p] == lib_starts[p], (name, p)
    # the scenario changes some values: a test of the starts that could not pass unconfigured
    changed = {(n, p) for n in baked for p, v in values[n].items()
               if _starts(_md(configured["library"][n]))[p] != v}
    assert ("disturbance", "seed") in changed and ("filter", "Q_x") in changed, changed


def _read_back(fmu: Path, names) -> dict:
    """Instantiate, nothing set, and read the parameters back (in initialisation mode, after
    it, and after fmi2Reset)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    md = _md(fmu)
    byname = {v.name: v for v in md.modelVariables}
    unzip = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="readback")
    s.instantiate()

    def get():
        out = {}
        for n in names:
            v = byname[n]
            vr = [v.valueReference]
            out[n] = {"Real": lambda: s.getReal(vr)[0], "Boolean": lambda: bool(s.getBoolean(vr)[0]),
                      "String": lambda: s.getString(vr)[0].decode()}.get(v.type, lambda: s.getInteger(vr)[0])()
        return out
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        reads = [get()]
        s.exitInitializationMode()
        reads.append(get())
        s.reset()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        reads.append(get())
        s.terminate()
    finally:
        s.freeInstance()
    return reads


def test_configured_c_defaults_are_the_scenario_values(configured):
    for name, values in configured["values"].items():
        if not values:
            continue
        for read in _read_back(configured["fmus"][name], list(values)):
            assert read == values, (name, {k: (read[k], v) for k, v in values.items() if read[k] != v})
    # the library's disturbance FMU reads back its own defaults (seed differs): the test discriminates
    lib = _read_back(configured["library"]["disturbance"], ["seed"])[0]
    assert lib["seed"] != configured["values"]["disturbance"]["seed"]


def test_configured_fmus_validate(configured):
    from fmpy.validation import validate_fmu
    for name, fmu in configured["fmus"].items():
        assert validate_fmu(str(fmu)) == [], name


class _FmpySspStart(alg.Jacobi):
    """fmpy's simulate_ssp: no exchange at t_0, every connector starts at 0.0 (notes.md section 5)."""

    def initial_values(self, comps, table, t0, fail):
        pass


def _simulate_ssp_difference(ssp: Path, sc, stop: float):
    """fmpy simulate_ssp (no .ssv, no parameter set) against our Jacobi master started as it
    starts: fmpy's row k holds the values after its step k, our row k + 1."""
    from fmpy.ssp.simulation import simulate_ssp
    theirs = simulate_ssp(str(ssp), stop_time=stop, step_size=sc.step)
    master = resolve(sc).master(algorithm="jacobi")
    master.method = _FmpySspStart("single-pass")
    ours = []
    master.run(stop, ours.append)
    ours = np.array(ours)[1:]
    n = len(ours)
    # fmpy accumulates time += h: one step more when the sum falls short of the stop time (10 s:
    # 1001 steps; 2 s: 200)
    assert len(theirs) in (n, n + 1), (len(theirs), n)
    cols = [j for j, name in enumerate(master.record_names, start=1) if name in theirs.dtype.names]
    assert len(cols) == 88
    rel = {master.record_names[j - 1]: float(np.max(np.abs(ours[:, j] - theirs[master.record_names[j - 1]][:n]))
                                            / max(np.max(np.abs(ours[:, j])), 1e-300)) for j in cols}
    return rel, ours, master.record_names


def test_simulate_ssp_without_ssv_runs_the_configured_scenario(configured, tmp_path):
    sc = load(str(DEFAULT), native=True, stop_time=2.0)
    rel, ours, names = _simulate_ssp_difference(configured["ssp"], sc, 2.0)
    worst = max(rel, key=rel.get)
    print(f"\nsimulate_ssp, configured .ssp, 2 s: max relative difference {rel[worst]:.3e} ({worst})")
    assert rel[worst] < TOLERANCE, (worst, rel[worst])
    moved = np.hypot(*(ours[-1, 1 + names.index(f"plant.{c}")] for c in "xy"))
    assert moved > 0.1, moved   # the vehicle flew toward the helix
    # the same archive unconfigured: simulate_ssp ignores the SSD's bindings, the FMUs' defaults run
    plain = export_ssp(sc, tmp_path / "plain.ssp")
    rel_plain, _, _ = _simulate_ssp_difference(plain, sc, 2.0)
    assert max(v for n, v in rel_plain.items() if n.startswith("disturbance.")) > 1e-3


@pytest.mark.skipif(importlib.util.find_spec("libcosimpy") is None, reason="libcosimpy is not installed")
def test_libcosim_on_the_configured_archive_matches_our_jacobi_master():
    sc = load(str(DEFAULT), native=True)
    names, rel, _, _ = compare_with_master(sc, stop_time=2.0, configure=NativeConfigurer(sc.name))
    worst = max(range(len(names)), key=lambda i: rel[i])
    assert rel[worst] < TOLERANCE, (names[worst], rel[worst])


def test_configure_takes_the_python_fmus_too(tmp_path, capsys):
    """Issue 26: the Python FMUs of an export are configured as the native ones are (a configured
    build per component with bound parameters; tests/test_interop_configured.py runs them)."""
    out = tmp_path / "python.ssp"
    assert main(["export", str(DEFAULT), str(out), "--configure"]) == 0
    err = capsys.readouterr().err
    assert "configured ('default'): disturbance, filter, controller" in err, err
    import io
    with zipfile.ZipFile(out) as zf:
        inner = zipfile.ZipFile(io.BytesIO(zf.read("resources/DisturbanceGenerator.fmu")))
    md = inner.read("modelDescription.xml").decode()
    assert "configured build" in md and "resources/slavemodule.txt" in inner.namelist()


def test_bad_input_exits_2_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "never.ssp"
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{DEFAULT.as_posix()}"\n[parameters.plant]\nm = -1.0\n')
    assert main(["export", str(bad), str(out), "--native"]) == 2
    err = capsys.readouterr().err
    assert "'m'" in err and "minimum" in err and not out.exists()
    assert main(["export", str(tmp_path / "missing.toml"), str(out)]) == 2
    assert not out.exists()


def test_a_configured_declaration_is_checked_and_its_guid_content_derived():
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    from quadrotor_cosim.system.build import c_interface
    from quadrotor_cosim.system.build import description as interface
    conf = interface.Configuration("default", "controller", (("law", "conventional"),))
    cls = interface.configure(BacksteppingController, conf)
    law = next(v for v in cls.VARIABLES if v.name == "law")
    assert law.start == "conventional" and cls.__name__ == BacksteppingController.__name__
    g = interface.guid(cls, "BacksteppingControllerC", 2)
    assert g == interface.guid(interface.configure(BacksteppingController, conf), "BacksteppingControllerC", 2)
    assert g != interface.guid(BacksteppingController, "BacksteppingControllerC", 2)
    # the same values from another scenario: another FMU, another GUID
    other = interface.Configuration("other", "controller", conf.starts)
    assert g != interface.guid(interface.configure(BacksteppingController, other), "BacksteppingControllerC", 2)
    assert "start = 2;" not in c_interface.c_table(BacksteppingController, "controller/shell.py:BacksteppingController")
    assert "v->law = 2;" in c_interface.c_table(cls, "controller/shell.py:BacksteppingController")   # conventional is item 2
    assert 'start="2"' in interface.model_description_fmi2(cls, "BacksteppingControllerC").split('name="law"')[1] \
        .split("</ScalarVariable>")[0]
    for starts, words in (((("law", "bogus"),), ("law", "bogus")), ((("nope", 1.0),), ("nope",)),
                          ((("thrust", 1.0),), ("thrust", "causality")), ((("m", -1.0),), ("m", "range"))):
        with pytest.raises(ValueError) as e:
            interface.configure(BacksteppingController, interface.Configuration("s", "c", starts))
        assert all(w in str(e.value) for w in words), str(e.value)


def test_a_configured_fmi3_build_starts_from_its_configuration(tmp_path):
    """The same configuration in an FMI 3.0 build: modelDescription starts and C defaults."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    from quadrotor_cosim.components.disturbance.shell import PROFILES
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    from quadrotor_cosim.system.build.description import Configuration
    conf = Configuration("test", "disturbance", (("profile", "dryden"), ("seed", 7), ("Q_x", 2.5e-6)))
    fmu = build_native(source("DisturbanceGeneratorC_FMI3"), tmp_path / "d.fmu", ["linux64"], conf)
    md = _md(fmu)
    v = {x.name: x for x in md.modelVariables}
    assert (int(v["profile"].start), int(v["seed"].start), float(v["Q_x"].start)) == \
        (PROFILES.index("dryden") + 1, 7, 2.5e-6)
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmi3")
    s.instantiate()
    try:
        s.enterInitializationMode(startTime=0.0)
        assert s.getInt64([v["profile"].valueReference])[0] == PROFILES.index("dryden") + 1
        assert s.getInt32([v["seed"].valueReference])[0] == 7
        assert s.getFloat64([v["Q_x"].valueReference])[0] == 2.5e-6
        s.exitInitializationMode()
        s.terminate()
    finally:
        s.freeInstance()
