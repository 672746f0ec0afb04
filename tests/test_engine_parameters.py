"""A scenario is resolved once and every parameter is checked against its FMU's declaration
before anything is instantiated: a bad parameter is exit status 2 with nothing written."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.checks import check_parameter
from quadrotor_cosim.system.engine.description import describe

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"

# a modelDescription with an Enumeration, an Integer, a Real with a range and a String parameter;
# packed without binaries: nothing here is ever instantiated
MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Choices" guid="{0b8e0d4e-0000-0000-0000-000000000001}">
  <CoSimulation modelIdentifier="Choices"/>
  <TypeDefinitions>
    <SimpleType name="Choices.mode"><Enumeration><Item name="slow" value="1"/><Item name="fast" value="2"/></Enumeration></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="mode" valueReference="0" causality="parameter" variability="fixed">
      <Enumeration declaredType="Choices.mode" start="1"/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="1" causality="parameter" variability="fixed">
      <Real start="1.0" min="0.0" max="10.0"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="2" causality="parameter" variability="fixed">
      <Integer start="1" min="1" max="5"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="3" causality="parameter" variability="fixed">
      <String start="a"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output" variability="continuous">
      <Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="5"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def choices(tmp_path_factory) -> Path:
    fmu = tmp_path_factory.mktemp("choices") / "Choices.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", MD)
    return fmu


@pytest.mark.unit
def test_enumeration_takes_an_item_name_and_sets_its_integer(choices):
    d = describe(choices, "test")
    s = check_parameter(d, "c", "mode", "fast")
    assert (s.kind, s.value, s.value_reference) == ("Integer", 2, 0)
    assert check_parameter(d, "c", "mode", 1).value == 1          # an item's value is accepted too
    with pytest.raises(ConfigurationError, match=r"component c: parameter 'mode' = 'fsat' is not one of its "
                                                 r"allowed values: 'slow', 'fast'; did you mean 'fast'"):
        check_parameter(d, "c", "mode", "fsat")
    with pytest.raises(ConfigurationError, match=r"'mode' = 3 is not one of its allowed values"):
        check_parameter(d, "c", "mode", 3)


@pytest.mark.unit
def test_types_and_ranges_follow_the_declaration(choices):
    d = describe(choices, "test")
    assert check_parameter(d, "c", "gain", 2).value == 2.0
    assert check_parameter(d, "c", "label", "b").kind == "String"
    for name, value, message in [
            ("gain", 11.0, r"'gain' = 11.0 is above its declared maximum 10.0"),
            ("gain", -1, r"'gain' = -1.0 is below its declared minimum 0.0"),
            ("gain", "2", r"'gain' expects a number \(Real\), got '2'"),
            ("gain", float("nan"), r"'gain' must be finite"),
            ("count", 0, r"'count' = 0 is below its declared minimum 1"),
            ("count", 2.0, r"'count' expects an integer"),
            ("label", 1, r"'label' expects a string"),
            ("y", 1.0, r"'y' has causality 'output'"),
            ("gian", 1.0, r"no parameter 'gian'; did you mean 'gain'")]:
        with pytest.raises(ConfigurationError, match=message):
            check_parameter(d, "c", name, value)


def _run(tmp_path, text: str, *args):
    scen = tmp_path / "s.toml"
    scen.write_text(f'extends = "{DEFAULT}"\nstop_time = 0.5\n' + text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "system" / "run.py"), str(scen), "--out", str(out), *args],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    return p, out


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.parametrize("text, message", [
    ('[parameters.controller]\nlaw = "bioinspird"\n',
     r"component controller: parameter 'law' = 'bioinspird' is not one of its allowed values: "
     r"'bioinspired', 'conventional'; did you mean 'bioinspired'"),
    ('[parameters.plant]\nm = -1.0\n', r"component plant: parameter 'm' = -1.0 is below its declared minimum"),
    ('[parameters.disturbance]\nprofile = 2.5\n', r"component disturbance: parameter 'profile' = 2.5 is not one of"),
    ('[parameters.filter]\nQ_x = "small"\n', r"component filter: parameter 'Q_x' expects a number"),
    ('[metrics]\ntransinet = 1.0\n', r"\[metrics\]: unknown keys \['transinet'\]"),
], ids=["misspelt_enumeration", "below_minimum", "enumeration_number", "real_as_text", "metrics_key"])
def test_bad_parameter_exits_2_with_nothing_written(tmp_path, project_fmus, text, message):
    p, out = _run(tmp_path, text)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr
    import re
    assert re.search(message, p.stderr), p.stderr
    assert not out.exists() or not any(out.iterdir()), sorted(x.name for x in out.iterdir())


@pytest.mark.system
@pytest.mark.slow
def test_choice_parameter_of_the_c_plant_is_an_enumeration(tmp_path, project_fmus):
    """QuadrotorC's 'model' is an Enumeration (its interface is generated from the Python
    declaration): an item name runs, anything else is refused before the run (exit 2)."""
    swap = '[components.plant]\nfmu = "QuadrotorC"\n[parameters.plant]\nmodel = "paper"\n'
    p, out = _run(tmp_path, swap, "--no-plots")
    assert p.returncode == 0, p.stderr[-2000:]
    p, out = _run(tmp_path, swap.replace('"paper"', "3"), "--no-plots")
    assert p.returncode == 2 and "parameter 'model' = 3 is not one of its allowed values: 'paper'" in p.stderr


@pytest.mark.system
def test_each_model_description_is_parsed_once_per_run(tmp_path, monkeypatch, project_fmus):
    import fmpy

    from quadrotor_cosim.system.engine.description import forget_descriptions
    from quadrotor_cosim.system.engine.execution import run_scenario
    from quadrotor_cosim.system.project import load_scenario
    calls = []
    real = fmpy.read_model_description
    monkeypatch.setattr(fmpy, "read_model_description", lambda f, **kw: calls.append(Path(f).name) or real(f, **kw))
    forget_descriptions()
    sc = load_scenario(DEFAULT, {"stop_time": 0.1, "plots": False})
    run_scenario(sc, tmp_path / "out")
    assert sorted(calls) == sorted({Path(str(c)).name for c in calls}) and len(calls) == 6, calls
