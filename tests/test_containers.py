"""The loop as one block: fmpy container FMUs of the flight stack and of the whole closed loop.

See docs/interoperability.md. fmpy's container exchanges values in one pass over its connection
list after every step; system.containers orders that list so that the container reproduces our
master's Gauss-Seidel algorithm (default) or its Jacobi algorithm.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from quadrotor_cosim.system.engine.containers import split
from quadrotor_cosim.system.quadrotor.containers import FLIGHT_STACK, build_closed_loop
from quadrotor_cosim.system.engine import Master
from quadrotor_cosim.system.project import build_system, load_scenario

pytestmark = [pytest.mark.system, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "default.toml"
STOP = 63.0


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def containers(tmp_path_factory, project_fmus):
    """FlightStack.fmu and ClosedLoop.fmu built by the project command."""
    out = tmp_path_factory.mktemp("containers")
    subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.containers", "--out", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=120)
    built = {"FlightStack": out / "FlightStack.fmu", "ClosedLoop": out / "ClosedLoop.fmu"}
    for fmu in built.values():
        probe(fmu)
    return built


def probe(fmu: Path) -> None:
    """Run the container briefly in a child process first: when a nested FMU fails to
    instantiate, fmpy's container runtime panics (a Rust todo!()) and aborts the whole process,
    which would take the test session with it."""
    code = ("from fmpy import simulate_fmu; "
            f"simulate_fmu({str(fmu)!r}, stop_time=0.02, output_interval=0.01); "
            "print('simulated', flush=True)")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    # an exit-time abort after a complete simulation is the native-destructor defect of
    # docs/reliability.md, not a failure of the container
    if "simulated" not in p.stdout:
        pytest.fail(f"{fmu.name} does not run (exit status {p.returncode}, stdout {p.stdout.strip()!r}):\n"
                    + p.stderr[-3000:])


def _master(sc, algorithm, stop=STOP, **kw):
    configs, links = build_system(sc)
    m = Master(configs, links, step=sc.step, algorithm=algorithm, **kw)
    rows = []
    m.run(stop, rows.append)
    return m.record_names, np.array(rows)


def _container(fmu, names, stop=STOP, **kw):
    r = simulate_fmu(str(fmu), stop_time=stop, output_interval=0.01, output=names, **kw)
    return np.column_stack([r["time"]] + [r[n] for n in names])


def _rel(a, b):
    scale = np.maximum(np.max(np.abs(a), axis=0), 1e-300)
    return np.max(np.abs(a - b), axis=0) / scale


def enum_value(cfg, name, value):
    """An Enumeration parameter as the integer of its item (the container's parameter is an Integer)."""
    from quadrotor_cosim.system.engine.description import describe
    d = describe(cfg.fmu, cfg.name)
    v = d.vars[name]
    return d.enumeration_items(v)[value] if v.type == "Enumeration" else value


def test_containers_validate_and_carry_the_scenario_parameters(containers, sc):
    configs, _ = build_system(sc)
    for name, fmu in containers.items():
        assert validate_fmu(str(fmu)) == [], name
        md = read_model_description(str(fmu))
        params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
        members = FLIGHT_STACK if name == "FlightStack" else [c.name for c in configs]
        expected = {f"{c.name}.{p}": enum_value(c, p, val) for c in configs if c.name in members
                    for p, val in c.parameters.items()}
        assert set(params) == set(expected), name
        for pname, val in expected.items():          # SSD bindings, scenario values and seed
            v = params[pname]
            if v.type == "Real":
                assert float(v.start) == float(val), pname
            elif v.type == "Boolean":
                assert v.start == ("true" if val else "false"), pname
            else:
                assert str(v.start) == str(val), pname
    fs = read_model_description(str(containers["FlightStack"]))
    assert sorted(v.name for v in fs.modelVariables if v.causality == "input") == sorted(
        n + "_meas" for n in ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot",
                              "psi", "psi_dot"))
    assert [v.name for v in fs.modelVariables if v.causality == "output"] == [
        "thrust", "tau_roll", "tau_pitch", "tau_yaw"]
    # through the container the outputs do not depend directly on the inputs (values cross the
    # container's inner connections only in doStep), and the ModelStructure says so
    assert all(u.dependencies == [] for u in fs.outputs)
    cl = read_model_description(str(containers["ClosedLoop"]))
    assert not [v for v in cl.modelVariables if v.causality == "input"]


def test_container_writes_the_parameter_values_into_the_components(containers):
    """Read back through the container: the values come from the nested instances."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    fmu = containers["ClosedLoop"]
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="container_fmu", instanceName="cl")
    s.instantiate()
    try:
        assert s.getInteger([vr["controller.law"]]) == [1]          # Enumeration item 'bioinspired'
        assert s.getInteger([vr["disturbance.profile"]]) == [1]     # Enumeration item 'none'
        assert s.getInteger([vr["disturbance.seed"]]) == [1]
        q = [v for v in md.modelVariables if v.name == "filter.Q_x"][0]
        assert s.getReal([q.valueReference]) == [float(q.start)]
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 0.01)
        s.terminate()
    finally:
        s.freeInstance()


def test_closed_loop_container_matches_our_gauss_seidel_master(containers, sc):
    """Default exchange (the scenario's algorithm, gauss-seidel): the same run to round-off."""
    names, ours = _master(sc, "gauss-seidel")
    theirs = _container(containers["ClosedLoop"], names)
    assert ours.shape == theirs.shape == (6301, len(names) + 1)
    assert np.max(np.abs(ours[:, 0] - theirs[:, 0])) < 1e-12
    rel = _rel(ours[:, 1:], theirs[:, 1:])
    worst = int(np.argmax(rel))
    assert rel[worst] < 1e-12, (names[worst], rel[worst])   # measured 4.7e-14 over 63 s
    z = ours[:, 1 + names.index("plant.z")]
    assert z[-1] > 10.0                                     # the helix was flown


def test_jacobi_container_against_our_jacobi_master(tmp_path, sc, project_fmus):
    fmu = build_closed_loop(sc, tmp_path / "ClosedLoopJacobi.fmu", exchange="jacobi")
    probe(fmu)
    names, ours = _master(sc, "jacobi")
    theirs = _container(fmu, names)
    plant = [i for i, n in enumerate(names) if n.startswith("plant.")]
    d = np.abs(ours[:, 1:] - theirs[:, 1:])[:, plant] / np.max(np.abs(ours[:, 1:]), axis=0)[plant]
    d = d.max(axis=1)
    # (1) initialisation: the container does one exchange pass, our master iterates to the
    # consistent t_0 values; the plant then flies [0, h] on a different u_0. The closed loop
    # contracts the difference (measured with xi_d_dot = "filtered": 6.6e-2 at 0.01 s, 1.5e-3 at
    # 10 s, 1.3e-10 at 63 s; with the default "difference" reading, whose backward difference
    # passes the initial jump on undamped: 2.3e-3 at 10 s, 2.1e-4 at 63 s)
    assert 1e-3 < d[1] < 0.1
    assert d[-1] < d[1000] < 5e-3 and d[-1] < 1e-3
    # (2) with the container's initialisation (one get-all / set-all pass, no iteration) our
    # Jacobi master gives the same dynamics
    names2, ours2 = _master(sc, "jacobi", initial_exchange="single-pass")
    assert names2 == names
    rel = _rel(ours2[:, 1:], theirs[:, 1:])
    for i, n in enumerate(names):
        comp = n.split(".")[0]
        if comp in ("trajectory", "disturbance", "plant"):        # outputs without feedthrough
            assert rel[i] < 1e-12, (n, rel[i])
    # (3) outputs with direct feedthrough read from outside the container are computed from the
    # inputs of the container's last exchange, our Jacobi master records them before their
    # inputs are refreshed: the stateless sensor is exactly one step ahead
    sensor = [i for i, n in enumerate(names) if n.startswith("sensor.")]
    shifted = _rel(ours2[2:, 1:], theirs[1:-1, 1:])
    assert max(shifted[i] for i in sensor) < 1e-12


def _stack_master(sc, algorithm, meas: dict[str, float], stop):
    configs, links = build_system(sc)
    inside, internal, _, outs = split(configs, links, FLIGHT_STACK)
    for c in inside:
        if c.name == "filter":
            c.parameters.update(meas)   # the master sets unconnected inputs like parameters
    m = Master(inside, internal, step=sc.step, algorithm=algorithm,
               record=[f"{c}.{v}" for _, c, v in outs])
    rows = []
    m.run(stop, rows.append)
    return np.array(rows)


@pytest.mark.parametrize("meas", [{}, {"z_meas": -0.5, "x_meas": 0.3, "vz_meas": 0.2, "phi_meas": 0.05}],
                         ids=["at_rest", "displaced"])
def test_flight_stack_alone_matches_our_master_for_held_measurements(containers, sc, meas):
    """FlightStack.fmu run by simulate_fmu alone, measurements held (start values / inputs)."""
    stop = 20.0
    ours = _stack_master(sc, "gauss-seidel", meas, stop)
    theirs = _container(containers["FlightStack"], ["thrust", "tau_roll", "tau_pitch", "tau_yaw"], stop,
                        start_values=meas)
    rel = _rel(ours[:, 1:], theirs[:, 1:])
    assert rel.max() < 1e-12, rel
    assert np.ptp(ours[:, 1]) > 0.1       # the controller really worked (helix reference)


def test_flight_stack_closes_the_loop_in_our_master(containers, sc):
    """Our master runs disturbance, plant, sensor and FlightStack.fmu as four components.

    The block boundary adds one step of measurement delay: a measurement set on the container's
    input reaches the controller only in the container's next exchange (after the inner steps),
    so the filter's estimate that the controller uses at t_k+1 is updated with z_k. The loop
    still flies the helix; the difference to the six-component run is that of the delay.
    """
    from quadrotor_cosim.system.engine import ComponentConfig, Link
    configs, links = build_system(sc)
    outer = [c for c in configs if c.name not in FLIGHT_STACK]
    outer.append(ComponentConfig("stack", containers["FlightStack"]))
    new_links = []
    for ln in links:
        if ln.src in FLIGHT_STACK and ln.dst in FLIGHT_STACK:
            continue
        src = "stack" if ln.src in FLIGHT_STACK else ln.src
        dst = "stack" if ln.dst in FLIGHT_STACK else ln.dst
        new_links.append(Link(src, ln.src_var, dst, ln.dst_var, label=ln.label))
    plant_vars = ["x", "y", "z"]
    m = Master(outer, new_links, step=sc.step, record=[f"plant.{v}" for v in plant_vars])
    rows = []
    m.run(STOP, rows.append)
    block = np.array(rows)
    names, ours = _master(sc, "gauss-seidel")
    ref = ours[:, [1 + names.index(f"plant.{v}") for v in plant_vars]]
    dev = np.max(np.abs(block[:, 1:] - ref))
    assert block[-1, 3] > 10.0          # helix flown to the top
    assert 1e-6 < dev < 0.05, dev       # a real but small difference (measured 1.9e-2 m, x)
