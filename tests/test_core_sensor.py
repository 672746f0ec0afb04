"""C core of the sensor (components/sensor/model.c) against the Python FMU class
(components/sensor/shell.py) driven in-process: the recorded closed loop of the default
scenario, random faults and input sequences bit-identical; the fault grammar and Python's
float() grammar accepted and rejected alike; FMU state as a byte copy; invalid parameters named.

The fixture tests/fixtures/closed_loop_sensor.npz holds the first 10 s of the default
scenario (sensor inputs plant.* and disturbance.v_*, and the Python sensor's outputs):
``python system/run.py --out OUT`` then ``python -m tests.test_core_sensor --record
OUT/results.csv``.
"""
from __future__ import annotations

import ctypes
import math
import sys
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadrotor_cosim.components.common.interface import STATE_NAMES
from quadrotor_cosim.components.sensor.model import FAULT_KINDS, FaultSpecError, parse_faults
from quadrotor_cosim.components.sensor.shell import Sensor
from native_core import ROOT, STRICT_COMPILERS, CCore, PyShell, compile_strict, load_core

pytestmark = pytest.mark.unit

SOURCES = ("components/sensor/model.c", "components/native/parse_float.c")
FIXTURE = ROOT / "tests" / "fixtures" / "closed_loop_sensor.npz"
TEXT_MAX = 1024
H = 0.01


class Params(ctypes.Structure):
    """ctypes mirror of SensorParams (model.h); CCore checks its size against C."""
    _fields_ = [("fault", (ctypes.c_char * TEXT_MAX) * 4), ("fault_onset", ctypes.c_double * 4)]


def c_params(values):
    p = Params()
    for i, kind in enumerate(FAULT_KINDS):
        raw = values.get("fault_" + kind, "").encode("ascii")
        # a text that does not fit: the buffer full, no terminating NUL (the core rejects it)
        dst = ctypes.addressof(p) + Params.fault.offset + i * TEXT_MAX
        ctypes.memmove(dst, raw[:TEXT_MAX] + b"\0" * (len(raw) < TEXT_MAX),
                       min(len(raw) + 1, TEXT_MAX))
        p.fault_onset[i] = values.get(f"fault_{kind}_onset", 0.0)
    return p


@pytest.fixture(scope="module")
def core():
    return CCore(load_core(SOURCES), "sensor", Params, 24, 12)


@pytest.fixture(scope="module")
def lib():
    lib = load_core(SOURCES)
    lib.parse_python_float.argtypes = [ctypes.c_char_p, ctypes.c_size_t,
                                       ctypes.POINTER(ctypes.c_double)]
    return lib


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def run_both(core, values, t0, h, inputs):
    """Outputs of C and Python for the input rows, a master stepping from t_k = t0 + k h
    (exact rational, rounded once, as the master's TimeBase.time_at, system/engine/timebase.py). The FMU's own time after doStep(t_k, h)
    is t_k + h (components/common/fmi.py); outputs and onsets use it, on both sides.
    Returns (C outputs, Python outputs, the master's t_k)."""
    py = PyShell(Sensor, values, start_time=t0)
    assert py.error is None, py.error
    m = core.new(c_params(values))
    out_c, out_py, times = [], [], []
    t_fmu = t0
    for k, u in enumerate(inputs):
        t_k = float(Fraction(repr(t0)) + k * Fraction(repr(h)))
        times.append(t_k)
        out_c.append(core.outputs(m, t_fmu, u))
        out_py.append(py.outputs(u))
        if k + 1 < len(inputs):
            core.step(m, t_k, h, u)
            py.step(t_k, h)
            t_fmu = t_k + h
    return np.array(out_c), np.array(out_py), times


# ---------------------------------------------------------------- recorded closed loop
def record_fixture(results_csv):
    """Write the fixture from a default-scenario results.csv (first 10 s)."""
    import csv
    cols_in = [f"plant.{n}" for n in STATE_NAMES] + [f"disturbance.v_{n}" for n in STATE_NAMES]
    cols_out = [f"sensor.{n}_meas" for n in STATE_NAMES]
    rows = []
    with open(results_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            if float(row["time"]) > 10.0 + 1e-9:
                break
            rows.append(row)
    np.savez_compressed(FIXTURE, time=np.array([float(r["time"]) for r in rows]),
                        inputs=np.array([[float(r[c]) for c in cols_in] for r in rows]),
                        outputs=np.array([[float(r[c]) for c in cols_out] for r in rows]))


def test_recorded_closed_loop_bit_identical(core):
    """Default scenario, first 10 s: C outputs equal the recorded Python FMU's and the class's."""
    data = np.load(FIXTURE)
    c, py, times = run_both(core, {}, 0.0, H, data["inputs"].tolist())
    assert times == data["time"].tolist() and len(c) == 1001
    assert np.array_equal(bits(c), bits(data["outputs"]))
    assert np.array_equal(bits(c), bits(py))


def test_recorded_closed_loop_with_faults(core):
    """The same recorded inputs through every fault kind, onsets inside the run."""
    data = np.load(FIXTURE)
    values = {"fault_scale": "x=1.5@2, phi=0.9", "fault_bias": "vx=0.25@1, z=-0.1@4.005",
              "fault_stuck": "theta=0.05@3", "fault_dropout": "psi_dot@2.5, y",
              "fault_dropout_onset": 6.0}
    c, py, _ = run_both(core, values, 0.0, H, data["inputs"].tolist())
    assert np.array_equal(bits(c), bits(py))
    assert not np.array_equal(bits(c), bits(data["outputs"]))   # the faults act


# ---------------------------------------------------------------- random faults and inputs
channel = st.sampled_from(STATE_NAMES)
number = st.floats(-100.0, 100.0, allow_nan=False).map(repr)
onset = st.none() | st.floats(-0.5, 1.5).map(repr)


@st.composite
def fault_texts(draw):
    values = {}
    for kind in FAULT_KINDS:
        chans = draw(st.lists(channel, unique=True, max_size=4))
        entries = []
        for ch in chans:
            e = ch if kind == "dropout" else f"{ch}={draw(number)}"
            on = draw(onset)
            entries.append(e if on is None else f"{e}@{on}")
        sep = draw(st.sampled_from([", ", ",", ";", " ", " ; ", "\t"]))
        values["fault_" + kind] = sep.join(entries)
        values[f"fault_{kind}_onset"] = draw(st.floats(-0.5, 1.5))
    return values


signal = st.floats(-1e3, 1e3) | st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0])


@pytest.mark.slow
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=fault_texts(), h=st.sampled_from([0.01, 0.003, 0.1]), t0=st.floats(-0.5, 0.5),
       inputs=st.lists(st.lists(signal, min_size=24, max_size=24), min_size=2, max_size=120))
def test_random_faults_and_inputs_bit_identical(core, values, h, t0, inputs):
    c, py, _ = run_both(core, values, t0, h, inputs)
    assert np.array_equal(bits(c), bits(py))
    assert np.all(np.isfinite(c))


# ---------------------------------------------------------------- grammars
fault_alphabet = st.sampled_from(list("xvyzphietasd_=@,; .-+0123456789") + ["phi_dot", "1e3",
                                                                           "nan", "inf", "\t"])


@settings(max_examples=400, deadline=None)
@given(kind=st.sampled_from(FAULT_KINDS),
       text=st.lists(fault_alphabet, max_size=30).map("".join), default=st.floats(-1.0, 1.0))
def test_fault_grammar_same_verdict(core, kind, text, default):
    """Random texts: the C core rejects exactly what parse_faults rejects, naming the parameter;
    accepted texts give the same faults (probed through the outputs)."""
    try:
        parse_faults(kind, text, default)
        ok_py = True
    except FaultSpecError:
        ok_py = False
    values = {"fault_" + kind: text, f"fault_{kind}_onset": default}
    rc, msg = core.check(c_params(values))
    assert (rc == 0) == ok_py, (text, msg)
    if ok_py:
        inputs = [[0.1 * (i + k) for i in range(24)] for k in range(7)]
        c, py, _ = run_both(core, values, -1.0, 0.5, inputs)
        assert np.array_equal(bits(c), bits(py))
    else:
        assert f"'fault_{kind}'" in msg


number_alphabet = st.sampled_from(list("0123456789_.eE+- ") + ["inf", "nan", "Infinity", "x"])


@settings(max_examples=1000, deadline=None)
@given(text=st.lists(number_alphabet, max_size=14).map("".join))
def test_python_float_grammar(lib, text):
    """parse_python_float accepts exactly what float() accepts, with the same value."""
    try:
        ref = float(text)
    except ValueError:
        ref = None
    out = ctypes.c_double()
    raw = text.encode()
    rc = lib.parse_python_float(raw, len(raw), ctypes.byref(out))
    assert (rc == 0) == (ref is not None), text
    if ref is not None:
        assert out.value == ref or (math.isnan(ref) and math.isnan(out.value)), text


@pytest.mark.parametrize("text", ["1_000.5", "-.5e-3", "+7.", "  12  ", "1e308", "1e-320",
                                  "0.1000000000000000055511151231257827", "inFINity", "-nan"])
def test_python_float_examples(lib, text):
    out = ctypes.c_double()
    assert lib.parse_python_float(text.encode(), len(text), ctypes.byref(out)) == 0
    ref = float(text)
    assert out.value == ref or (math.isnan(ref) and math.isnan(out.value))


# ---------------------------------------------------------------- FMU state and checks
def test_state_byte_copy_replays(core):
    """The held values (dropout, NaN hold) live in the struct: a byte copy replays exactly."""
    values = {"fault_dropout": "x@0.3, vz", "fault_dropout_onset": 0.6, "fault_bias": "phi=0.1"}
    m = core.new(c_params(values))
    rng = np.random.default_rng(5)
    seq = rng.normal(size=(200, 24)).tolist()
    seq[120][3] = math.nan
    for k in range(50):
        core.step(m, k * H, H, seq[k])
    saved = core.copy_state(m)
    runs = []
    for _ in range(2):
        ctypes.memmove(m, saved, core.size)
        out = []
        for k in range(50, 200):
            out.append(core.outputs(m, k * H, seq[k]))
            core.step(m, k * H, H, seq[k])
        runs.append(np.array(out))
    assert np.array_equal(bits(runs[0]), bits(runs[1]))


@pytest.mark.parametrize("name, text", [
    ("fault_bias", "x=abc"), ("fault_scale", "q=1"), ("fault_stuck", "x"),
    ("fault_dropout", "x=1"), ("fault_bias", "x=1, x=2"), ("fault_scale", "x=inf"),
    ("fault_stuck", "=3"), ("fault_bias", "x=1, " * 250),
])
def test_invalid_fault_named(core, name, text):
    rc, msg = core.check(c_params({name: text}))
    assert rc != 0 and f"'{name}'" in msg, msg
    py = PyShell(Sensor, {name: text})
    assert py.error is not None and name in py.error   # the Python FMU rejects it too


def test_invalid_onset_named(core):
    rc, msg = core.check(c_params({"fault_stuck_onset": math.nan}))
    assert rc != 0 and "'fault_stuck_onset'" in msg, msg


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--record":
        record_fixture(sys.argv[2])
    else:
        sys.exit("usage: python -m tests.test_core_sensor --record OUT/results.csv")


@pytest.mark.parametrize("cc", STRICT_COMPILERS or [pytest.param("cc", marks=pytest.mark.skip(
    reason="no C compiler"))])
def test_builds_as_strict_c99(cc):
    """The core is plain C99: no warning with -Wall -Wextra -Wpedantic (native and win64)."""
    rc, messages = compile_strict(SOURCES, cc)
    assert rc == 0 and not messages.strip(), messages


def test_reset_is_a_fresh_init(core):
    """init on a used struct (an FMU reset) forgets the held values."""
    p = c_params({"fault_dropout": "x@0.5"})
    used = core.new(p)
    for k in range(100):
        core.step(used, k * H, H, [1.0 + k] * 24)
    core._init(used, ctypes.byref(p))
    fresh = core.new(p)
    u = [0.5] * 24
    assert core.outputs(used, 1.0, u) == core.outputs(fresh, 1.0, u)
    assert core.outputs(fresh, 1.0, u)[0] == 0.0   # dropout holds the initial 0.0
