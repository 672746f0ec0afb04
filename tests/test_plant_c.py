"""QuadrotorC (FMI 2.0) and QuadrotorC_FMI3, the native plant, against the Python plant.

Builds both native FMUs (components/native) into a temporary folder (needs a C compiler),
validates them, and compares them through fmpy with the Python ``Quadrotor`` FMU. The C core
(components/plant/model.c) repeats components/plant/model.py operation by operation and is
compiled without -ffast-math and without FMA contraction, so on one machine (same libm) the two
agree to the last bit; the tests ask for 1e-12 relative and print the measured maximum
difference (0.0 where the arithmetic is identical).
"""
from __future__ import annotations

import json
import math
import shutil
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from quadrotor_cosim.components.plant.model import STATE_NAMES  # noqa: E402
from native_driver import Driver, log_collector  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")]

H = 0.01
N_STEPS = 500  # 5 s
RTOL = 1e-12
ROTORS = [f"rotor_speed_{i}" for i in range(1, 5)]
OUTPUTS = list(STATE_NAMES) + ROTORS
CONTROLS = ["thrust", "tau_roll", "tau_pitch", "tau_yaw"]
DISTURBANCES = ["d_x", "d_y", "d_z", "d_phi", "d_theta", "d_psi"]
NOISE = ["w_" + n for n in STATE_NAMES]
INPUTS = CONTROLS + DISTURBANCES + NOISE
VERSIONS = [2, 3]


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory):
    """FMI version -> the native plant FMU (system/build/native_fmu.py), built into a folder of
    the test's own."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    out = tmp_path_factory.mktemp("plant_c")
    return {v: build_native(source(n), out / f"{n}.fmu") for v, n in ((2, "QuadrotorC"), (3, "QuadrotorC_FMI3"))}


@pytest.fixture(scope="module")
def c_fmu(native_fmus):
    return native_fmus[2]


@pytest.fixture(scope="module")
def py_fmu():
    from quadrotor_cosim.system.build.library import ensure_built
    return ensure_built(["Quadrotor"])["Quadrotor"]


def Plant(path, name="plant", params=None, logger=None):
    """One plant instance driven by variable names."""
    return Driver(path, name, params if params is not None else {}, INPUTS, OUTPUTS, logger=logger)


def input_profile(seed=1, n=N_STEPS, aggressive=False):
    """Time-varying thrust, torques, disturbances and process noise (all 22 inputs)."""
    rng = np.random.default_rng(seed)
    hover = 0.486 * 9.81
    rows = []
    for k in range(n):
        t = k * H
        thrust = hover * (1.0 + 0.2 * math.sin(1.3 * t) + 0.05 * math.sin(7.0 * t))
        tr = 2e-3 * math.sin(2.1 * t) + 5e-4 * math.cos(5.3 * t)
        tp = 1.5e-3 * math.cos(1.7 * t) - 4e-4 * math.sin(4.1 * t)
        ty = 2e-4 * math.sin(0.9 * t)
        if aggressive and 150 <= k < 260:  # drive rotors into both clamps of eq 15
            thrust = hover * (0.05 if k < 200 else 3.0)
            tr, ty = 0.05 * math.sin(3.0 * t), 5e-3
        d = [0.3 * math.sin(0.5 * t), -0.2 * math.cos(0.7 * t), 0.1 * math.sin(0.3 * t),
             0.05 * math.sin(1.1 * t), -0.04 * math.cos(0.8 * t), 0.02 * math.sin(0.6 * t)]
        w = list(rng.normal(0.0, 1e-4, 12))
        if k % 7 == 0:
            w = [0.0] * 12  # steps without process noise (Python skips the addition)
        rows.append([thrust, tr, tp, ty] + d + w)
    return rows


def rel_diff(a, b):
    """Max over variables of max|a-b| / max|b| (scale of the variable over the run)."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return float(np.max(np.max(np.abs(a - b), axis=0) / scale)), float(np.max(np.abs(a - b)))


def run(plant, rows):
    out = [plant.outputs()]
    for u in rows:
        out.append(plant.step(u))
    return np.array(out)


INIT = {"x_0": 0.3, "vx_0": -0.1, "z_0": 1.0, "phi_0": 0.05, "phi_dot_0": 0.02,
        "theta_0": -0.04, "theta_dot_0": 0.01, "psi_0": 0.3, "psi_dot_0": -0.05}


@pytest.fixture(scope="module", autouse=True)
def _remove_extracted():
    yield
    Driver.cleanup()


# ---------------------------------------------------------------------------- model description
@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_validates(native_fmus, version):
    fmu = native_fmus[version]
    assert validate_fmu(str(fmu)) == []
    ident = "QuadrotorC" if version == 2 else "QuadrotorC_FMI3"
    lib = f"binaries/linux64/{ident}.so" if version == 2 else f"binaries/x86_64-linux/{ident}.so"
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", lib, "sources/model.c", "sources/adapter.c", "sources/native.c",
            "documentation/index.html", f"resources/{ident}.txt"} <= names
    md = read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier == ident and md.modelName == ident
    from quadrotor_cosim.components.plant.shell import Quadrotor
    assert md.defaultExperiment.stepSize == "0.01"
    assert float(md.defaultExperiment.stopTime) == Quadrotor.default_stop_time   # as the Python FMU


# ---------------------------------------------------------------------------- numerics
CASES = [
    ("paper", {}, False),
    ("rigid_body", {}, False),
    ("paper", dict(INIT, substeps=3, k_dx=1e-6, k_dy=2e-6, k_dz=3e-6, omega_max=300.0), True),
    ("rigid_body", dict(INIT, substeps=7, k_dx=1e-6, k_dy=2e-6, k_dz=3e-6, omega_max=300.0), True),
]


@pytest.mark.fmu
@pytest.mark.parametrize("model,params,aggressive", CASES,
                         ids=["paper", "rigid_body", "paper-clamped", "rigid_body-clamped"])
def test_open_loop_matches_python(native_fmus, py_fmu, model, params, aggressive):
    params = dict(params, model=model)
    rows = input_profile(seed=len(model) + aggressive, aggressive=aggressive)
    p = Plant(py_fmu, "py", params)
    yp = run(p, rows)
    p.close()
    assert np.all(np.isfinite(yp))
    if aggressive:  # the clamp branch was exercised: some rotor hit 0 or omega_max
        r = yp[1:, 12:]
        assert np.any(r == 0.0) and np.any(np.isclose(r, 300.0, rtol=0, atol=1e-9))
    for version, fmu in native_fmus.items():
        c = Plant(fmu, f"c{version}", params)
        yc = run(c, rows)
        c.close()
        rel, absd = rel_diff(yc, yp)
        print(f"\nFMI {version} {model}{' clamped' if aggressive else ''}: max rel diff {rel:.3e}, "
              f"max abs diff {absd:.3e}")
        assert rel <= RTOL


@pytest.mark.fmu
def test_closed_loop_matches_python(native_fmus, py_fmu):
    """A PD hover loop closed around each plant (outputs fed back): same trajectory."""
    def controller(y, k):
        x, vx, yy, vy, z, vz, phi, dphi, th, dth, psi, dpsi = y[:12]
        zr = 1.0 + 0.5 * math.sin(0.4 * k * H)
        thrust = 0.486 * (9.81 + 4.0 * (zr - z) - 3.0 * vz) / (math.cos(phi) * math.cos(th))
        th_ref = 0.2 * (0.5 - x) - 0.3 * vx
        ph_ref = -0.2 * (-0.2 - yy) + 0.3 * vy
        tr = 4.856e-3 * (25.0 * (ph_ref - phi) - 8.0 * dphi)
        tp = 4.856e-3 * (25.0 * (th_ref - th) - 8.0 * dth)
        ty = 8.801e-3 * (4.0 * (0.2 - psi) - 3.0 * dpsi)
        return [thrust, tr, tp, ty]

    for model in ("paper", "rigid_body"):
        noise = input_profile(seed=5)
        res = []
        for path in (py_fmu, native_fmus[2], native_fmus[3]):
            pl = Plant(path, "cl", {"model": model})
            y = pl.outputs()
            traj = [y]
            for k in range(N_STEPS):
                y = pl.step(controller(y, k) + noise[k][4:])
                traj.append(y)
            pl.close()
            res.append(np.array(traj))
        for version, traj in zip(VERSIONS, res[1:]):
            rel, absd = rel_diff(traj, res[0])
            print(f"\nclosed loop FMI {version} {model}: max rel diff {rel:.3e}, max abs diff {absd:.3e}")
            assert rel <= 1e-9
        assert abs(res[0][-1, 4] - (1.0 + 0.5 * math.sin(0.4 * N_STEPS * H))) < 0.5  # it flew


# ---------------------------------------------------------------------------- FMI behaviour
@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_two_instances_in_one_process(native_fmus, version):
    fmu = native_fmus[version]
    rows_a, rows_b = input_profile(seed=11), input_profile(seed=12, aggressive=True)
    pa = {"model": "paper"}
    pb = dict(INIT, model="rigid_body", omega_max=300.0, substeps=4)
    alone = []
    for name, params, rows in (("a0", pa, rows_a), ("b0", pb, rows_b)):
        pl = Plant(fmu, name, params)
        alone.append(run(pl, rows))
        pl.close()
    alone_a, alone_b = alone
    a, b = Plant(fmu, "a", pa), Plant(fmu, "b", pb)
    ya, yb = [a.outputs()], [b.outputs()]
    for ua, ub in zip(rows_a, rows_b):  # interleaved
        ya.append(a.step(ua))
        yb.append(b.step(ub))
    a.close(), b.close()
    assert np.array_equal(np.array(ya), alone_a)
    assert np.array_equal(np.array(yb), alone_b)
    assert not np.array_equal(alone_a, alone_b)


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_reset_and_reinitialise_repeat_the_trajectory(native_fmus, version):
    rows = input_profile(seed=3, aggressive=True)
    params = dict(INIT, model="rigid_body", omega_max=300.0)
    pl = Plant(native_fmus[version], "r", params)
    first = run(pl, rows)
    pl.fmu.reset()
    # after reset every variable is back at its start value
    checked = 0
    for v in pl.md.modelVariables:
        if v.start is None or v.causality == "independent":
            continue
        got = pl.get(v.name)
        if v.type in ("Real", "Float64"):
            assert got == float(v.start), v.name
        elif v.type == "Boolean":
            assert bool(got) == (v.start in (True, "true", "1")), v.name
        elif v.type == "String":
            assert got == v.start, v.name
        else:
            assert got == int(v.start), v.name
        checked += 1
    assert checked == 4 + 6 + 12 + 16 + 2 + 12
    pl.init(params)
    second = run(pl, rows)
    pl.close()
    assert np.array_equal(first, second)


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_state_round_trip(native_fmus, version):
    fmu = native_fmus[version]
    rows = input_profile(seed=4, n=300, aggressive=False)
    pl = Plant(fmu, "s", dict(INIT, model="rigid_body"))
    for u in rows[:100]:
        pl.step(u)
    state = pl.get_state()
    t0 = pl.t
    ref = np.array([pl.step(u) for u in rows[100:200]])
    blob = pl.serialize(state)
    pl.set_state(state)
    pl.t = t0
    again = np.array([pl.step(u) for u in rows[100:200]])
    assert np.array_equal(ref, again)
    # serialised copy, restored into a second instance with other parameters
    other = Plant(fmu, "s2", {"model": "paper"})
    st2 = other.deserialize(blob)
    other.set_state(st2)
    other.t = t0
    third = np.array([other.step(u) for u in rows[100:200]])
    assert np.array_equal(ref, third)
    other.free_state(st2)
    pl.free_state(state)
    with pytest.raises(FMICallException):
        other.deserialize(bytes(blob[:-1]))
    with pytest.raises(FMICallException):  # a state of the other FMI version is refused
        wrong = bytearray(blob)
        wrong[12] ^= 1  # the FMI version field of the header
        other.deserialize(bytes(wrong))
    pl.close(), other.close()


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_bad_calls_return_error_and_log(native_fmus, version):
    fmu = native_fmus[version]
    messages = []
    cb = log_collector(version == 3, messages)
    pl = Plant(fmu, "bad", {"model": "paper"}, logger=cb)
    with pytest.raises(FMICallException):  # an output is not settable
        pl.set("x", 1.0)
    with pytest.raises(FMICallException):  # parameters are fixed after initialisation
        pl.set("m", 1.0)
    with pytest.raises(FMICallException):
        pl.set("model", "rigid_body")
    with pytest.raises(FMICallException):
        pl.set("substeps", 3)
    with pytest.raises(FMICallException):  # unknown value reference
        pl.get_reals([9999])
    with pytest.raises(FMICallException):  # no Boolean variables
        pl.fmu.getBoolean([0])
    with pytest.raises(FMICallException):
        pl.fmu.doStep(0.0, -0.01)
    assert any(s == 3 and "cannot be set" in m and "'x'" in m for s, _, m in messages), messages
    assert any(s == 3 and "'m' cannot be set after initialisation" in m for s, _, m in messages), messages
    pl.close()

    # a bad parameter value is reported when initialisation ends, naming the parameter
    for name, value, text in (("model", 3, "'model' = 3 is not an item"), ("m", -1.0, "'m' = -1 is below its minimum 1e-06"),
                              ("substeps", 0, "'substeps' = 0 is outside"), ("l", math.nan, "'l' must be finite"),
                              ("x_0", math.inf, "'x_0' must be finite")):
        messages.clear()
        d = Driver(fmu, "badpar", None, INPUTS, OUTPUTS, logger=cb)
        d.enter()
        d.set(name, value)
        with pytest.raises(FMICallException):
            d.fmu.exitInitializationMode()
        assert messages and messages[-1][0] == 3 and text in messages[-1][2], (name, messages)
        assert "QuadrotorC" in messages[-1][2] and "badpar" in messages[-1][2]
        d.fmu.freeInstance()

    # a wrong GUID / instantiation token is refused at instantiation
    messages.clear()
    md = read_model_description(str(fmu))
    unzip = [u for k, (m, u) in Driver._dirs.items() if k == str(fmu)][0]
    if version == 2:
        from fmpy.fmi2 import FMU2Slave
        f = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzip,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="guid")
        with pytest.raises(Exception):
            f.instantiate(callbacks=cb, loggingOn=True)
    else:
        from fmpy.fmi3 import FMU3Slave
        f = FMU3Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzip,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="guid")
        with pytest.raises(Exception):
            f.instantiate(loggingOn=True, logMessage=cb)
    assert "does not match" in messages[-1][2]


# ---------------------------------------------------------------------------- the real loop
_RUN_LOOP = r"""
import json, sys
import numpy as np
from quadrotor_cosim.system.engine import Master, exit_process
from quadrotor_cosim.system.project import build_system, load_scenario
toml, model, fmu, out = sys.argv[1:5]
over = {"parameters": {"plant": {"model": int(model) if model.isdigit() else model}}}
if fmu:
    over["components"] = {"plant": {"fmu": fmu}}
sc = load_scenario(toml, over)
configs, links = build_system(sc)
m = Master(configs, links, step=sc.step, algorithm=sc.algorithm, order=sc.order, record=sc.outputs)
rows = []
m.run(sc.stop_time, rows.append)
np.save(out, np.array(rows))
with open(out + ".json", "w") as f:
    json.dump(m.record_names, f)
exit_process(0)   # results written; see docs/reliability.md, exit-time aborts
"""


@pytest.mark.system
@pytest.mark.parametrize("model", ["paper", "rigid_body"])
def test_closed_loop_through_master_matches_python(c_fmu, tmp_path, model):
    """The full SSD loop (trajectory, disturbance, sensor, filter, controller) run by the
    project master, once with the Python plant and once with QuadrotorC swapped in by a
    scenario: every recorded signal agrees to 1e-9 relative.

    Each run is a subprocess: pythonfmu FMUs instantiated again in a process where a
    previous master run freed them fail to load (observed with ASIF.fmu)."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    ssd = root / "system" / "quadrotor" / "quadrotor.ssd"
    if not ssd.is_file():
        pytest.skip("system/quadrotor/quadrotor.ssd not present")
    toml = tmp_path / "loop.toml"
    toml.write_text(f'ssd = "{ssd.as_posix()}"\nstop_time = 5.0\nseed = 3\nplots = false\n')
    results = {}
    from quadrotor_cosim.components.plant.model import MODELS
    # the native plant declares the choice parameter 'model' an Enumeration (values 1..n); the
    # Python plant on this branch still a String: each gets the value its type takes
    for label, fmu, value in (("py", "", model), ("c", str(c_fmu), str(MODELS.index(model) + 1))):
        out = str(tmp_path / f"{label}.npy")
        env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        res = subprocess.run([sys.executable, "-c", _RUN_LOOP, str(toml), value, fmu, out],
                             cwd=root, env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        with open(out + ".json") as f:
            results[label] = (json.load(f), np.load(out))
    (na, a), (nb, b) = results["py"], results["c"]
    assert na == nb and a.shape == b.shape and a.shape[0] == 501
    assert any(n.startswith("plant.") for n in na) and any(n.startswith("controller.") for n in na)
    rel, absd = rel_diff(b, a)
    print(f"\nmaster closed loop {model} ({len(na)} signals): max rel diff {rel:.3e}, "
          f"max abs diff {absd:.3e}")
    assert rel <= 1e-9
