"""FMI 3.0 co-simulation in our master, beside FMI 2.0 (issue 13 item 2, master side).

* The default scenario with ``QuadrotorC_FMI3`` (FMI 3.0) swapped in for the plant gives exactly
  the rows of ``QuadrotorC`` (FMI 2.0, itself bit-identical to the Python plant): both
  algorithms, every recorded column, the time grid included.
* An FMI 3.0-only system runs: parameters of every kind the plant declares (Float64, Int32,
  Enumeration), inputs held, outputs recorded; identical to the FMI 2.0 build in our master and
  to a plain fmpy FMU3Slave loop written here.
* The checks read the FMI 3.0 modelDescription as they read FMI 2.0: dependencies from
  ModelStructure, units, causality, ranges, Enumeration items.

Runs are subprocesses: pythonfmu FMUs of the rest of the loop abort some processes at exit
(docs/reliability.md).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.checks import check_parameter
from quadrotor_cosim.system.engine.description import describe

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]

_RUN = r"""
import json, sys
import numpy as np
from quadrotor_cosim.system.project import load_scenario, resolve
fmu, algorithm, stop, out = sys.argv[1:5]
sc = load_scenario(None, {"stop_time": float(stop), "algorithm": algorithm,
                          "components": {"plant": {"fmu": fmu}}})
m = resolve(sc).master()
rows = []
m.run(sc.stop_time, rows.append)
np.save(out, np.array(rows))
with open(out + ".json", "w") as f:
    json.dump({"names": m.record_names, "version": m.descriptions["plant"].fmi_version}, f)
from quadrotor_cosim.system.engine import exit_process
exit_process(0)
"""


@pytest.fixture(scope="module")
def plants(tmp_path_factory) -> dict[int, Path]:
    """FMI version -> the native plant FMU, both from components/native."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    out = tmp_path_factory.mktemp("fmi3_plants")
    return {2: build_native(source("QuadrotorC"), out / "QuadrotorC.fmu"),
            3: build_native(source("QuadrotorC_FMI3"), out / "QuadrotorC_FMI3.fmu")}


def _run(fmu: Path, algorithm: str, stop: float, out: Path):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run([sys.executable, "-c", _RUN, str(fmu), algorithm, repr(stop), str(out)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    meta = json.loads(Path(str(out) + ".json").read_text())
    return meta, np.load(out)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm, stop", [("gauss-seidel", 63.0), ("jacobi", 20.0)])
def test_default_scenario_with_the_fmi3_plant_is_bit_identical(plants, tmp_path, algorithm, stop):
    m2, rows2 = _run(plants[2], algorithm, stop, tmp_path / "fmi2.npy")
    m3, rows3 = _run(plants[3], algorithm, stop, tmp_path / "fmi3.npy")
    assert (m2["version"], m3["version"]) == ("2.0", "3.0")
    assert m2["names"] == m3["names"] and any(n.startswith("plant.") for n in m3["names"])
    assert rows3.shape == (round(stop / 0.01) + 1, len(m3["names"]) + 1)
    assert np.isfinite(rows3).all()
    assert np.array_equal(rows2, rows3), \
        f"max abs difference {np.max(np.abs(rows2 - rows3)):.3e} ({algorithm})"


HOVER = {"thrust": 9.81, "m": 1.0, "substeps": 3, "model": "rigid_body", "phi_0": 0.1,
         "tau_roll": 1e-3}


def _plant_alone(fmu: Path, stop: float = 2.0):
    from quadrotor_cosim.system.engine.configuration import ComponentConfig
    from quadrotor_cosim.system.engine.master import Master
    d = describe(fmu, "plant")
    params = {k: v for k, v in HOVER.items() if k in d.vars}
    assert set(params) == set(HOVER), f"the plant declares no {set(HOVER) - set(params)}"
    outputs = [v.name for v in d.md.modelVariables if v.causality == "output"]
    m = Master([ComponentConfig("plant", fmu, params)], [], record=[f"plant.{v}" for v in outputs])
    rows = []
    m.run(stop, rows.append)
    return outputs, np.array(rows)


@pytest.mark.slow
def test_an_fmi3_only_system_runs_and_matches_fmi2_and_fmpy(plants):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave
    outputs, ours3 = _plant_alone(plants[3])
    _, ours2 = _plant_alone(plants[2])
    assert ours3.shape == (201, len(outputs) + 1) and np.isfinite(ours3).all()
    assert np.array_equal(ours2, ours3)
    assert abs(ours3[-1, 1 + outputs.index("phi")] - ours3[0, 1 + outputs.index("phi")]) > 1e-3
    # the same run written against fmpy's FMU3Slave, as a user would
    d = describe(plants[3], "plant")
    vr = {n: v.valueReference for n, v in d.vars.items()}
    s = FMU3Slave(guid=d.guid, unzipDirectory=extract(str(plants[3])),
                  modelIdentifier=d.model_identifier, instanceName="plant")
    s.instantiate()
    s.enterInitializationMode(startTime=0.0, stopTime=2.0)
    for k in ("thrust", "m", "phi_0", "tau_roll"):
        s.setFloat64([vr[k]], [HOVER[k]])
    s.setInt32([vr["substeps"]], [3])
    s.setInt64([vr["model"]], [d.enumeration_items(d.vars["model"])["rigid_body"]])
    s.exitInitializationMode()
    out_vrs = [vr[n] for n in outputs]
    ref = [[0.0, *s.getFloat64(out_vrs)]]
    for k in range(200):
        s.doStep(k * 0.01, 0.01)
        ref.append([(k + 1) / 100, *s.getFloat64(out_vrs)])
    s.terminate()
    s.freeInstance()
    ref = np.array(ref)
    assert np.array_equal(ref[:, 1:], ours3[:, 1:])
    assert np.max(np.abs(ref[:, 0] - ours3[:, 0])) == 0.0


@pytest.mark.slow
def test_the_checks_read_fmi3_as_fmi2(plants):
    d2, d3 = describe(plants[2], "plant"), describe(plants[3], "plant")
    assert (d2.fmi_version, d3.fmi_version) == ("2.0", "3.0")
    assert d3.feedthrough == d2.feedthrough and d3.ft_inputs == d2.ft_inputs
    for name, v2 in d2.vars.items():
        v3 = d3.vars[name]
        assert (v3.type, v3.causality, d3.unit(v3), v3.min, v3.max) == \
            (v2.type, v2.causality, d2.unit(v2), v2.min, v2.max), name
    assert d3.fmi3_types["thrust"] == "Float64" and d3.fmi3_types["substeps"] == "Int32"
    assert d3.enumeration_items(d3.vars["model"]) == d2.enumeration_items(d2.vars["model"])
    with pytest.raises(ConfigurationError, match=r"parameter 'm' = -1\.0 is below"):
        check_parameter(d3, "plant", "m", -1.0)
    with pytest.raises(ConfigurationError, match=r"'bogus' is not one of its allowed values"):
        check_parameter(d3, "plant", "model", "bogus")
    with pytest.raises(ConfigurationError, match=r"expects an integer"):
        check_parameter(d3, "plant", "substeps", 1.5)
