"""The native glue on every variable type: a probe model (tests/c_host/probe/adapter.c) with a
direct-feedthrough output, Integer, Boolean, String and Enumeration variables, a model-specific
parameter rule and a step that fails. Both FMI versions."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from native_driver import Driver, log_collector  # noqa: E402

pytestmark = [pytest.mark.fmu, pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")]


PROBE_FOLDER = Path(__file__).parent / "c_host" / "probe"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from quadrotor_cosim.system.build.declarations import read_folder
    from quadrotor_cosim.system.build.native_fmu import build_native
    out = tmp_path_factory.mktemp("glue")
    return {s.fmi_version: build_native(s, out / f"{s.name}.fmu", platforms=["linux64"])
            for s in read_folder(PROBE_FOLDER)}


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    Driver.cleanup()


def probe(fmus, version, params=None, logger=None):
    return Driver(fmus[version], "probe", {} if params is None else params, ["u"], ["y", "integral"],
                  logger=logger)


@pytest.mark.parametrize("version", [2, 3])
def test_validates_with_every_type(fmus, version):
    assert validate_fmu(str(fmus[version])) == []
    md = fmpy.read_model_description(str(fmus[version]))
    types = {v.name: v.type for v in md.modelVariables}
    if version == 2:
        assert types["n"] == "Integer" and types["mode"] == "Enumeration" and types["invert"] == "Boolean"
    else:
        assert types["n"] == "Int32" and types["mode"] == "Enumeration" and types["label"] == "String"
    assert float(md.defaultExperiment.stopTime) == 2.5
    y = next(u for u in md.outputs if u.variable.name == "y")
    assert [d.name for d in y.dependencies] == ["u"]


@pytest.mark.parametrize("version", [2, 3])
def test_feedthrough_output_follows_the_input_without_a_step(fmus, version):
    d = probe(fmus, version, {"gain": 3.0})
    for u in (1.0, -2.5, 7.0):
        d.set("u", u)
        assert d.get("y") == 3.0 * u
    d.do_step(0.5)
    assert d.get("integral") == 3.5
    d.close()


@pytest.mark.parametrize("version", [2, 3])
def test_integer_boolean_string_enumeration(fmus, version):
    d = probe(fmus, version, {"n": 5, "invert": False, "label": "h\u00e9llo %s", "mode": "c"})
    assert d.get("n") == 5 and d.get("invert") in (False, 0)
    assert d.get("label") == "h\u00e9llo %s"
    assert d.get("mode") == 3 and d.get("mode_out") == 3
    assert d.get("label_length") == len("h\u00e9llo %s".encode())
    d.set("flag_in", True)
    assert d.get("flag_out") in (True, 1)
    d.set("increment", 4)
    d.do_step(0.1)
    d.do_step(0.1)
    assert d.get("steps") == 8
    if version == 3:  # an Enumeration is Int64, an Integer Int32: the wrong function is refused
        with pytest.raises(FMICallException):
            d.fmu.getInt32([d.vars["mode"].valueReference])
        with pytest.raises(FMICallException):
            d.fmu.getInt64([d.vars["n"].valueReference])
    d.close()


@pytest.mark.parametrize("version", [2, 3])
def test_bad_values_name_the_variable(fmus, version):
    messages = []
    cb = log_collector(version == 3, messages)
    cases = [("gain", 101.0, "'gain' = 101 is above its maximum 100"),
             ("n", 0, "'n' = 0 is outside [1, 5]"),
             ("mode", 4, "'mode' = 4 is not an item of its enumeration (1 to 3)"),
             ("label", "forbidden", "parameter 'label' must not be 'forbidden'")]
    for name, value, text in cases:
        messages.clear()
        d = Driver(fmus[version], "bad", None, ["u"], ["y"], logger=cb)
        d.enter()
        d.set(name, value)
        with pytest.raises(FMICallException):
            d.fmu.exitInitializationMode()
        assert text in messages[-1][2].replace("%%", "%"), (name, messages)
        d.fmu.freeInstance()
    messages.clear()
    d = Driver(fmus[version], "long", None, ["u"], ["y"], logger=cb)
    d.enter()
    with pytest.raises(FMICallException):
        d.set("label", "x" * 5000)
    assert "'label': 5000 bytes, at most 4095 allowed" in messages[-1][2]
    if version == 3:  # Int64 values beyond the 32-bit storage are refused, naming the variable
        with pytest.raises(FMICallException):
            d.fmu.setInt64([d.vars["mode"].valueReference], [2**40])
        assert "'mode' = 1099511627776 does not fit a 32-bit integer" in messages[-1][2]
    with pytest.raises(FMICallException):
        (d.fmu.setInt32 if version == 3 else d.fmu.setInteger)([9999], [1])
    assert "fmi2SetInteger: unknown Integer or Enumeration value reference 9999" in messages[-1][2] if version == 2 \
        else "fmi3SetInt32: unknown Integer value reference 9999" in messages[-1][2]
    d.fmu.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_failed_step_and_restart_from_a_stored_state(fmus, version):
    messages = []
    d = probe(fmus, version, logger=log_collector(version == 3, messages))
    d.set("u", 1.0)
    d.do_step(1.0)
    good = d.get_state()
    d.set("u", math.nan)
    with pytest.raises(FMICallException):
        d.do_step(1.0)
    assert "input 'u' is NaN" in messages[-1][2]
    with pytest.raises(FMICallException):  # error mode: no more steps
        d.fmu.doStep(2.0, 1.0)
    assert "not allowed in error mode" in messages[-1][2]
    assert d.get("integral") == 1.0  # values stay readable
    d.set_state(good)  # FMI 2.0 / 3.0: a master may restart from a state stored before the error
    d.set("u", 2.0)
    d.t = 1.0
    d.do_step(1.0)
    assert d.get("integral") == 3.0
    blob = d.serialize(good)
    d.free_state(good)
    d.close()
    e = probe(fmus, version, {"label": "other"})
    s = e.deserialize(blob)
    e.set_state(s)
    assert e.get("integral") == 1.0 and e.get("label") == "probe"
    e.free_state(s)
    e.close()
