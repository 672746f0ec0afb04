"""Every native FMU against its Python FMU, at FMU level (fmpy, FMI 2.0 and FMI 3.0 builds).

For each model of components/native/models.py the native FMU and the pythonfmu FMU get the same
parameters and the same input sequence; each output must be bit-identical or within RTOL relative
per step (the measured maximum is printed with ``-s``). Input sequences: random (hypothesis:
parameters, start time, step size, inputs with NaN/inf for the sensor), and recorded closed-loop
sequences of the default scenario (tests/fixtures: the sensor's, the filter's and the
controller's inputs). FMU state get/set/serialise and reset are compared to a fresh run; the same
seed gives the same noise in both. Last, the default scenario (63 s) with every block native
against every block Python in our master: every plant state within 1e-9.
"""
from __future__ import annotations

import gzip
import csv
import math
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

fmpy = pytest.importorskip("fmpy")

from quadrotor_cosim.components.common.interface import ACC_CMD_NAMES, REFERENCE_NAMES, STATE_NAMES  # noqa: E402
from helpers import NATIVE, PYTHON_MODEL, declaration, identifier  # noqa: E402
from native_driver import Driver  # noqa: E402
from conftest import FIXTURES  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

H = 0.01
RTOL = 1e-12          # relative, per output and step (issue 13)
PLANT_ATOL = 1e-9     # every plant state, default scenario, 63 s (issue 13)
VERSIONS = (2, 3)
NATIVE = NATIVE
HYPO = settings(max_examples=12, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
MEASURED: dict[str, float] = {}   # model -> largest relative difference seen


@pytest.fixture(scope="module")
def fmus():
    from quadrotor_cosim.system.build.library import ensure_built
    names = [PYTHON_MODEL[n] for n in NATIVE] + [identifier(n, v) for n in NATIVE for v in VERSIONS]
    yield ensure_built(names)
    Driver.cleanup()
    for model, rel in sorted(MEASURED.items()):
        print(f"\n{model}: largest relative difference native vs Python {rel:.3g}")


def io_names(native: str) -> tuple[list[str], list[str]]:
    cls = declaration(native)
    ins = [v.name for v in cls.VARIABLES if v.causality == "input"]
    outs = [v.name for v in cls.VARIABLES if v.causality == "output"]
    return ins, outs


class Run(Driver):
    """A Driver that starts at t0 and steps with h from the master's t_k = t0 + k h."""

    def __init__(self, path, native, params, t0=0.0, name="inst"):
        self.t0 = t0
        ins, outs = io_names(native)
        super().__init__(path, name, None, ins, outs)
        self.init(params)
        self.t = t0

    def enter(self):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=self.t0)
        else:
            self.fmu.setupExperiment(startTime=self.t0)
            self.fmu.enterInitializationMode()


def trace(d: Run, inputs, n, h=H, k0=0):
    """Outputs at t_k0 .. t_{k0+n}: set the row's inputs, read the outputs, step."""
    out = []
    for k in range(k0, k0 + n + 1):
        if d.in_vr:
            d.set_reals(d.in_vr, list(inputs[k]))
        out.append(d.outputs())
        if k < k0 + n:
            d.fmu.doStep(d.t, h)
            d.t = d.t0 + (k + 1) * h
    return np.array(out, dtype=float)


def assert_equivalent(py, nat, what) -> float:
    """Bit-identical (NaN matches NaN) or within RTOL relative; returns the largest relative gap."""
    py, nat = np.asarray(py, dtype=float), np.asarray(nat, dtype=float)
    assert py.shape == nat.shape, what
    same = (py == nat) | (np.isnan(py) & np.isnan(nat))
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(same, 0.0, np.abs(py - nat) / np.maximum(np.abs(py), np.abs(nat)))
    rel = np.where(np.isnan(rel), np.inf, rel)
    if (rel > RTOL).any():
        k, j = np.unravel_index(np.argmax(rel), rel.shape)
        raise AssertionError(f"{what}: step {k}, output {j}: Python {py[k, j]!r} vs native {nat[k, j]!r} "
                             f"(relative {rel[k, j]:.3g} > {RTOL})")
    return float(rel.max()) if rel.size else 0.0


def compare(fmus, native, params, inputs, n, t0=0.0, h=H):
    """The Python FMU and both native builds on the same parameters and inputs."""
    py = Run(fmus[PYTHON_MODEL[native]], native, params, t0, "py")
    ref = trace(py, inputs, n, h)
    py.close()
    for v in VERSIONS:
        d = Run(fmus[identifier(native, v)], native, params, t0, "c")
        got = trace(d, inputs, n, h)
        d.close()
        rel = assert_equivalent(ref, got, f"{native} FMI {v}.0, params {params}")
        MEASURED[native] = max(MEASURED.get(native, 0.0), rel)
    return ref


def no_inputs(n):
    return [()] * (n + 1)


# ---------------------------------------------------------------- random property tests
finite = st.floats(-5.0, 5.0, allow_nan=False)
times = st.sampled_from([0.0, 0.37, 12.5])
steps = st.sampled_from([0.01, 0.005, 0.02])


@st.composite
def trajectory_params(draw):
    from quadrotor_cosim.components.trajectory.model import PROFILES
    p = {n: draw(finite) for n in ("center_x", "center_y", "center_z", "psi0", "yaw_rate", "climb_rate",
                                   "step_x", "step_y", "step_z", "step_psi")}
    p.update(radius=draw(st.floats(0.0, 10.0)), omega=draw(st.floats(-1.0, 1.0)),
             t_step=draw(st.floats(0.0, 1.5)), profile=draw(st.sampled_from(PROFILES)))
    if p["profile"] == "waypoints":
        n = draw(st.integers(2, 5))
        ts = sorted(set(draw(st.lists(st.floats(0.0, 2.0), min_size=n, max_size=n))))
        rows = [[t] + [draw(finite) for _ in range(4)] for t in ts]
        if len(rows) >= 2:
            p["waypoints"] = "; ".join(" ".join(repr(x) for x in r) for r in rows)
    return p


@pytest.mark.fmu
@given(params=trajectory_params(), t0=times, h=steps)
@HYPO
def test_trajectory_random(fmus, params, t0, h):
    compare(fmus, "TrajectoryC", params, no_inputs(150), 150, t0, h)


@st.composite
def sensor_case(draw):
    from quadrotor_cosim.components.sensor.model import FAULT_KINDS
    p = {}
    for kind in FAULT_KINDS:
        chans = draw(st.lists(st.sampled_from(STATE_NAMES), max_size=3, unique=True))
        parts = []
        for c in chans:
            onset = draw(st.sampled_from(["", "@0.2", "@0.555", "@1e-3"]))
            parts.append(c + onset if kind == "dropout" else f"{c}={draw(finite)!r}{onset}")
        p["fault_" + kind] = ", ".join(parts)
        p[f"fault_{kind}_onset"] = draw(st.sampled_from([0.0, 0.1, 0.33]))
    seed = draw(st.integers(0, 2**32 - 1))
    return p, seed


@pytest.mark.fmu
@given(case=sensor_case(), t0=times, h=steps)
@HYPO
def test_sensor_random(fmus, case, t0, h):
    params, seed = case
    rng = np.random.default_rng(seed)
    rows = rng.normal(0.0, 2.0, (101, 24))
    rows[rng.random(rows.shape) < 0.03] = np.nan    # non-finite inputs: the last good value holds
    rows[rng.random(rows.shape) < 0.01] = np.inf
    compare(fmus, "SensorC", params, rows.tolist(), 100, t0, h)


@st.composite
def disturbance_params(draw):
    from quadrotor_cosim.components.disturbance.model import GUST_SHAPES, PROFILES
    p = {"profile": draw(st.sampled_from(PROFILES)), "scale": draw(st.floats(0.0, 5.0)),
         "onset": draw(st.floats(0.0, 0.5)), "gust_shape": draw(st.sampled_from(GUST_SHAPES)),
         "gust_rise_time": draw(st.floats(0.05, 1.0)), "seed": draw(st.integers(0, 2**31 - 1)),
         "process_noise": draw(st.booleans()), "measurement_noise": draw(st.booleans()),
         "dryden_airspeed": draw(st.floats(1.0, 20.0))}
    for a in ("x", "y", "z"):
        p["gust_" + a] = draw(finite)
        p["drag_" + a] = draw(st.floats(0.0, 1.0))
        p["dryden_sigma_" + a] = draw(st.floats(0.0, 3.0))
        p["dryden_length_" + a] = draw(st.floats(1.0, 500.0))
    for n in ("d_x", "d_y", "d_z", "d_phi", "d_theta", "d_psi"):
        p[n + "_value"] = draw(finite)
    q = draw(st.floats(1e-8, 1e-2))
    for n in STATE_NAMES:
        p["Q_" + n] = q
        p["R_" + n] = 2.0 * q
    return p


@pytest.mark.fmu
@given(params=disturbance_params(), t0=times, h=steps)
@HYPO
def test_disturbance_random(fmus, params, t0, h):
    compare(fmus, "DisturbanceGeneratorC", params, no_inputs(150), 150, t0, h)


@st.composite
def controller_case(draw):
    from quadrotor_cosim.components.controller.model import LAWS, XI_D_DOT_READINGS, default_gains
    factor = draw(st.floats(0.5, 2.0))
    p = {n: g * factor for n, g in default_gains().items()}
    p.update(law=draw(st.sampled_from(LAWS)), xi_d_dot=draw(st.sampled_from(XI_D_DOT_READINGS)),
             tau_xi_d=draw(st.floats(0.01, 1.0)), omega_max=draw(st.sampled_from([0.0, 2000.0])))
    return p, draw(st.integers(0, 2**32 - 1))


def controller_inputs(seed, n):
    """References along a helix plus noise, states near them (the controller's 24 inputs)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n + 1):
        t = k * H
        ref = [1 + 8 * math.sin(0.1 * t), 0.8 * math.cos(0.1 * t), -0.08 * math.sin(0.1 * t),
               -8 + 8 * math.cos(0.1 * t), -0.8 * math.sin(0.1 * t), -0.08 * math.cos(0.1 * t),
               2 + 0.2 * t, 0.2, 0.0, 0.2, 0.0, 0.0]
        state = list(rng.normal(0.0, [2, 1, 2, 1, 2, 1, 0.2, 0.5, 0.2, 0.5, 0.3, 0.5]))
        rows.append(ref + state)
    return rows


@pytest.mark.fmu
@given(case=controller_case(), t0=times, h=steps)
@HYPO
def test_controller_random(fmus, case, t0, h):
    params, seed = case
    compare(fmus, "BacksteppingControllerC", params, controller_inputs(seed, 100), 100, t0, h)


@st.composite
def filter_case(draw, adaptive):
    from quadrotor_cosim.components.filter.model import RULES
    p = {}
    for n in STATE_NAMES:
        p["Q_" + n] = draw(st.floats(1e-9, 1e-2))
        p["R_" + n] = draw(st.floats(1e-9, 1e-2))
        p["P0_" + n] = draw(st.floats(0.0, 1.0))
        p[n + "_0"] = draw(st.floats(-1.0, 1.0))
    if adaptive:
        p.update(rule=draw(st.sampled_from(RULES)), gamma=draw(st.floats(0.5, 10.0)),
                 window=draw(st.integers(1, 40)))
    return p, draw(st.integers(0, 2**32 - 1))


def filter_inputs(seed, n):
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.normal(0.0, 0.01, (n + 1, 12)), axis=0)
    meas = truth + rng.normal(0.0, 0.03, truth.shape)
    meas[rng.random(meas.shape) < 0.02] += 1.0            # outliers: the ASIF's boundary layer acts
    acc = rng.normal(0.0, 0.5, (n + 1, len(ACC_CMD_NAMES)))
    return np.hstack([meas, acc]).tolist()


@pytest.mark.fmu
@given(case=filter_case(False), t0=times, h=steps)
@HYPO
def test_kalman_filter_random(fmus, case, t0, h):
    params, seed = case
    compare(fmus, "KalmanFilterC", params, filter_inputs(seed, 100), 100, t0, h)


@pytest.mark.fmu
@given(case=filter_case(True), t0=times, h=steps)
@HYPO
def test_asif_random(fmus, case, t0, h):
    params, seed = case
    compare(fmus, "ASIFC", params, filter_inputs(seed, 100), 100, t0, h)


# ---------------------------------------------------------------- recorded closed-loop sequences
@pytest.mark.fmu
def test_sensor_recorded_closed_loop(fmus):
    """Default scenario, first 10 s: the sensor's recorded inputs; both equal the recorded outputs."""
    data = np.load(FIXTURES / "closed_loop_sensor.npz")
    n = len(data["time"]) - 1
    ref = compare(fmus, "SensorC", {}, data["inputs"].tolist(), n)
    assert assert_equivalent(data["outputs"], ref, "recorded sensor outputs") == 0.0


@pytest.mark.fmu
@pytest.mark.parametrize("native", ["KalmanFilterC", "ASIFC"])
def test_filter_recorded_closed_loop(fmus, native):
    """Default scenario, first 6 s: the filter's recorded inputs (sensor.<s>_meas, acc_cmd_*)."""
    rows = np.load(FIXTURES / "filter_closed_loop_inputs.npy")
    from test_core_filter import Q_SCENARIO
    params = {**{"Q_" + s: q for s, q in zip(STATE_NAMES, Q_SCENARIO)},
              **{"R_" + s: q for s, q in zip(STATE_NAMES, Q_SCENARIO)}}
    compare(fmus, native, params, rows.tolist(), len(rows) - 1)


@pytest.mark.fmu
def test_controller_recorded_closed_loop(fmus):
    """Default scenario: the controller's recorded inputs (trajectory.*, filter.<s>)."""
    with gzip.open(FIXTURES / "controller_default_loop.csv.gz", "rt") as fh:
        reader = csv.DictReader(fh)
        cols = [f"trajectory.{n}" for n in REFERENCE_NAMES] + [f"filter.{n}" for n in STATE_NAMES]
        rows = [[float(r[c]) for c in cols] for r in reader]
    compare(fmus, "BacksteppingControllerC", {}, rows, len(rows) - 1)


# ---------------------------------------------------------------- FMU state, reset, seeds
STATE_CASES = {
    "TrajectoryC": ({"profile": "figure_eight"}, lambda n: no_inputs(n)),
    "SensorC": ({"fault_dropout": "x@0.3", "fault_bias": "vz=0.5@0.1"},
                lambda n: np.random.default_rng(3).normal(0, 1, (n + 1, 24)).tolist()),
    "DisturbanceGeneratorC": ({"profile": "dryden", "seed": 11}, lambda n: no_inputs(n)),
    "BacksteppingControllerC": ({"xi_d_dot": "filtered", "tau_xi_d": 0.05}, lambda n: controller_inputs(5, n)),
    "KalmanFilterC": ({}, lambda n: filter_inputs(7, n)),
    "ASIFC": ({"rule": "switching", "window": 5}, lambda n: filter_inputs(8, n)),
    "QuadrotorC": ({}, lambda n: np.hstack([np.full((n + 1, 1), 4.77), np.zeros((n + 1, 21))]).tolist()),
    "TemplateLagC": ({"tau": 0.2, "gain": 1.5, "method": "euler"},
                     lambda n: [[math.sin(0.1 * k)] for k in range(n + 1)]),
}


@pytest.mark.fmu
@pytest.mark.parametrize("native", NATIVE)
def test_state_serialise_and_reset(fmus, native):
    """Run 40 steps, store (and serialise) the FMU state, run 40 more; restoring the state (also
    from its serialised bytes) and re-running gives the same 40 steps, equal to the Python FMU's;
    after Reset and a new initialisation the FMU repeats a fresh run."""
    params, make = STATE_CASES[native]
    rows = make(80)
    py = Run(fmus[PYTHON_MODEL[native]], native, params, 0.0, "py")
    ref = trace(py, rows, 80)
    py.close()
    for v in VERSIONS:
        d = Run(fmus[identifier(native, v)], native, params, 0.0, "c")
        first = trace(d, rows, 40)
        state, t_mid = d.get_state(), d.t
        blob = d.serialize(state)
        second = trace(d, rows, 40, k0=40)
        assert_equivalent(ref, np.vstack([first, second[1:]]), f"{native} FMI {v}.0 straight run")
        d.set_state(state)
        d.t = t_mid
        again = trace(d, rows, 40, k0=40)
        assert np.array_equal(again, second, equal_nan=True), f"{native} FMI {v}.0: restored state"
        d.free_state(state)
        restored = d.deserialize(blob)
        d.set_state(restored)
        d.t = t_mid
        assert np.array_equal(trace(d, rows, 40, k0=40), second, equal_nan=True), \
            f"{native} FMI {v}.0: deserialised state"
        d.free_state(restored)
        d.fmu.reset()
        d.init(params)
        d.t = 0.0
        assert np.array_equal(trace(d, rows, 80), np.vstack([first, second[1:]]), equal_nan=True), \
            f"{native} FMI {v}.0: after reset"
        d.close()


@pytest.mark.fmu
@pytest.mark.parametrize("seed", [0, 1, 12345, 2**31 - 1])
def test_same_seed_same_noise(fmus, seed):
    """The noise streams w, v of DisturbanceGeneratorC equal the Python FMU's bit for bit for the
    same seed; another seed gives another sequence."""
    n = 300
    ref = compare(fmus, "DisturbanceGeneratorC", {"seed": seed}, no_inputs(n), n)
    _, outs = io_names("DisturbanceGeneratorC")
    noise = [j for j, name in enumerate(outs) if name[:2] in ("w_", "v_")]
    other = Run(fmus["DisturbanceGeneratorC"], "DisturbanceGeneratorC", {"seed": (seed + 1) % 2**31})
    got = trace(other, no_inputs(n), n)
    other.close()
    assert (ref[:, noise] != 0.0).all()          # the noise is on (declared defaults)
    assert not np.array_equal(ref[:, noise], got[:, noise])


@pytest.mark.fmu
def test_invalid_parameter_refused_naming_it(fmus):
    """A parameter the core rejects: the native FMU refuses initialisation naming it."""
    from fmpy.fmi1 import FMICallException
    for v in VERSIONS:
        for native, params, name in (("SensorC", {"fault_bias": "nowhere=1"}, "fault_bias"),
                                     ("BacksteppingControllerC", {"xi_d_dot": "filtered", "tau_xi_d": 0.0},
                                      "tau_xi_d"),
                                     ("TrajectoryC", {"profile": "waypoints", "waypoints": "0 1 2"},
                                      "waypoints")):
            messages = []
            from native_driver import log_collector
            ins, outs = io_names(native)
            d = Driver(fmus[identifier(native, v)], "c", None, ins, outs,
                       logger=log_collector(v == 3, messages))
            d.enter()
            for k, x in params.items():
                d.set(k, x)
            with pytest.raises(FMICallException):
                d.fmu.exitInitializationMode()
            assert any(name in m for _, _, m in messages), (native, v, messages)
            d.fmu.freeInstance()


# ---------------------------------------------------------------- the whole loop
@pytest.fixture(scope="module")
def python_loop():
    """The default scenario, 63 s, every block Python: (recorded names, rows)."""
    return _run_default(False)


def _run_default(native):
    from quadrotor_cosim.system.project import load_scenario, resolve
    sc = load_scenario(None, native=native)
    assert sc.stop_time == 63.0
    master = resolve(sc).master()
    rows = []
    master.run(sc.stop_time, rows.append)
    return master.record_names, np.array(rows)


@pytest.mark.system
@pytest.mark.parametrize("version", VERSIONS)
def test_default_scenario_all_native_vs_all_python(python_loop, version):
    """scenarios/default.toml, 63 s: every block native (FMI 2.0, or FMI 3.0 in the master's FMI 3.0
    path) against every block Python in our master; every plant state within 1e-9, and the largest
    difference of every recorded output printed."""
    names_py, py = python_loop
    names_c, nat = _run_default(version)
    assert names_py == names_c and py.shape == nat.shape
    assert len(py) == 6301
    off = py.shape[1] - len(names_py)          # a leading time column
    diff = np.abs(py - nat).max(axis=0)[off:]
    plant = [j for j, n in enumerate(names_py) if n.startswith("plant.") and n[6:] in STATE_NAMES]
    assert len(plant) == 12
    print(f"\nFMI {version}.0: largest |difference| over 63 s: plant states {diff[plant].max():.3g}, "
          f"every recorded output {diff.max():.3g} ({len(names_py)} outputs)")
    assert diff[plant].max() <= PLANT_ATOL
