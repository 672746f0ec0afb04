"""Our closed loop, packed as a standard .ssp, in a real third-party master: libcosim (libcosimpy).

The archive carries the step size as the OSP annotation, so libcosim runs it with
``CosimExecution.from_ssp_file(path)`` and no step-size argument (without the annotation that
call crashes libcosimpy 0.0.6, notes.md section 7).
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("libcosimpy")

from quadrotor_cosim.system.engine.interop import OSP_NS  # noqa: E402
from quadrotor_cosim.system.interop import compare_with_master, export_ssp, load  # noqa: E402
from quadrotor_cosim.system.project import load_scenario, resolve  # noqa: E402

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"


def test_exported_ssp_is_self_contained(tmp_path):
    sc = load_scenario(DEFAULT)
    ssp = export_ssp(sc, tmp_path / "default.ssp")
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        text = zf.read("SystemStructure.ssd")
    assert "SystemStructure.ssd" in names
    assert {f"resources/{m}.fmu" for m in ("Trajectory", "DisturbanceGenerator", "Quadrotor", "Sensor",
                                             "ASIF", "BacksteppingController")} <= names
    from quadrotor_cosim.system.engine.ssp import read_ssd
    sd = read_ssd(ssp)                       # valid SSP 1.0, scenario parameters inline
    assert sd.components["disturbance"].parameters["seed"] == 1
    # an Enumeration goes as its item's integer (ssv:Integer): libcosim sets it with fmi2SetInteger
    from quadrotor_cosim.system.engine.description import describe
    controller = describe(next(c.fmu for c in resolve(sc).components if c.name == "controller"), "controller")
    items = controller.enumeration_items(controller.vars["law"])
    assert sd.components["controller"].parameters["law"] == items["bioinspired"]
    assert sd.components["controller"].parameter_types["law"] == "Integer"
    # the OSP annotation, its namespace on the root element, one parameter set for all
    from lxml import etree
    root = etree.fromstring(text)
    assert root.nsmap.get("osp") == OSP_NS
    fixed = root.findall(f".//{{{OSP_NS}}}FixedStepAlgorithm")
    assert len(fixed) == 1 and float(fixed[0].get("baseStepSize")) == sc.step
    assert fixed[0].getparent().getparent().getparent().getparent().tag.endswith("DefaultExperiment")
    sets = {ps.get("name") for ps in root.iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}ParameterSet")}
    assert sets == {"default"}


@pytest.mark.slow
@pytest.mark.parametrize("native", [False, True], ids=["python", "native"])
def test_libcosim_without_step_size_matches_our_jacobi_master(native):
    sc = load(str(DEFAULT), native)
    plant = next(c.fmu for c in resolve(sc).components if c.name == "plant")
    assert (Path(plant).stem == "QuadrotorC") == native
    names, rel, ours, theirs = compare_with_master(sc)    # from_ssp_file(path): no step size
    assert ours.shape == theirs.shape and ours[-1, 0] == 63.0
    worst = int(np.argmax(rel))
    assert rel[worst] < 1e-9, (names[worst], rel[worst])
    # the run is not trivial: the vehicle flew the helix
    z = ours[:, 1 + names.index("plant.z")]
    assert z[-1] > 10.0
