"""C core of the Kalman filter and the ASIF (components/filter/model.[ch]) against the Python model.

Bit-identical per step: outputs of filter_outputs against DiagonalFilter.update, prior after
filter_step against DiagonalFilter.predict, on random parameters and input sequences
(hypothesis) and on a recorded closed-loop input sequence; FMU-state copy (memcpy); invalid
parameters rejected with the parameter's name, the same as the Python model and FMU reject.

Fixture tests/fixtures/filter_closed_loop_inputs.npy: the filter's 18 inputs (sensor.<s>_meas,
controller.acc_cmd_*) of the first RECORDED_STEPS rows of the default scenario, written by

    python system/run.py --out out/default --no-plots
    python tests/test_core_filter.py --record out/default/results.csv
"""
from __future__ import annotations

import ctypes
import math
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from quadrotor_cosim.components.filter.shell import ASIF, KalmanFilter  # noqa: E402
from quadrotor_cosim.components.common.interface import ACC_CMD_NAMES as ACC_NAMES, STATE_NAMES  # noqa: E402
from quadrotor_cosim.components.filter.model import (  # noqa: E402
    GAMMA_DEFAULT, N, RULES, WINDOW_DEFAULT, WINDOW_MAX, DiagonalFilter,
)
from native_core import load_core, warnings_of  # noqa: E402

pytestmark = pytest.mark.unit

FIXTURE = Path(__file__).parent / "fixtures" / "filter_closed_loop_inputs.npy"
RECORDED_STEPS = 600
HEADER = ROOT / "components" / "filter" / "model.h"
N_IN = N + len(ACC_NAMES)
N_OUT = 5 * N + 1   # estimates, innov, nis, gain, trace_P, var
WINDOW_SLOTS = WINDOW_MAX - 1
# the default scenario's Q = R (scenarios/default.toml, docs/filter.md candidate B)
Q_SCENARIO = (1e-6, 1e-5, 1e-6, 1e-5, 1e-6, 1e-5, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6)
DT = 0.01


class Params(ctypes.Structure):
    _fields_ = [("Q", ctypes.c_double * N), ("R", ctypes.c_double * N),
                ("x0", ctypes.c_double * N), ("P0", ctypes.c_double * N),
                ("adaptive", ctypes.c_int), ("rule", ctypes.c_int),
                ("gamma", ctypes.c_double), ("window", ctypes.c_int)]


class Filter(ctypes.Structure):
    _fields_ = [("p", Params), ("rho_fixed", ctypes.c_double * N),
                ("x", ctypes.c_double * N), ("P", ctypes.c_double * N),
                ("ring", (ctypes.c_double * N) * WINDOW_SLOTS), ("wsum", ctypes.c_double * N),
                ("pos", ctypes.c_int), ("count", ctypes.c_int), ("commits", ctypes.c_longlong),
                ("switch_count", ctypes.c_longlong * N)]


@pytest.fixture(scope="module")
def lib():
    lib = load_core("filter")
    P, F = ctypes.POINTER(Params), ctypes.POINTER(Filter)
    dp = ctypes.POINTER(ctypes.c_double)
    lib.filter_check.argtypes = [P, ctypes.c_char_p, ctypes.c_size_t]
    lib.filter_check.restype = ctypes.c_int
    lib.filter_init.argtypes = [F, P]
    lib.filter_init.restype = None
    lib.filter_outputs.argtypes = [F, dp, dp]
    lib.filter_outputs.restype = None
    lib.filter_step.argtypes = [F, ctypes.c_double, ctypes.c_double, dp]
    lib.filter_step.restype = None
    return lib


def make_params(Q, R, x0, P0, adaptive, rule=RULES[0], gamma=GAMMA_DEFAULT, window=WINDOW_DEFAULT):
    arr = ctypes.c_double * N
    return Params(arr(*Q), arr(*R), arr(*x0), arr(*P0), int(adaptive), RULES.index(rule) + 1,
                  gamma, window)


class Pair:
    """The C core and the Python model side by side on the same parameters."""

    def __init__(self, lib, Q, R, x0, P0, adaptive, rule=RULES[0], gamma=GAMMA_DEFAULT,
                 window=WINDOW_DEFAULT):
        self.lib = lib
        self.params = make_params(Q, R, x0, P0, adaptive, rule, gamma, window)
        msg = ctypes.create_string_buffer(256)
        assert lib.filter_check(ctypes.byref(self.params), msg, 256) == 0, msg.value
        self.c = Filter()
        lib.filter_init(ctypes.byref(self.c), ctypes.byref(self.params))
        self.py = DiagonalFilter(Q, R, x0, P0, adaptive=adaptive, gamma=gamma, window=window,
                                 rule=rule)
        self._in = (ctypes.c_double * N_IN)()
        self._out = (ctypes.c_double * N_OUT)()

    def c_outputs(self, inputs):
        self._in[:] = inputs
        self.lib.filter_outputs(ctypes.byref(self.c), self._in, self._out)
        return list(self._out)

    def c_step(self, inputs, h):
        self._in[:] = inputs
        self.lib.filter_step(ctypes.byref(self.c), 0.0, h, self._in)

    def step_and_compare(self, inputs, h):
        """One communication step of both; asserts bit-identical outputs and priors."""
        z, acc = inputs[:N], inputs[N:]
        post = self.py.update(z)
        want = (list(post.x) + list(post.innov) + list(post.nis) + list(post.gain) + [sum(post.P)]
                + list(post.P))
        got = self.c_outputs(inputs)
        assert bits(got) == bits(want)
        self.py.predict(post, acc, h)
        self.c_step(inputs, h)
        assert bits(self.c.x) == bits(self.py.x)
        assert bits(self.c.P) == bits(self.py.P)
        return got


def bits(values) -> bytes:
    """Exact bit pattern (so -0.0 != 0.0 and every last bit counts)."""
    return struct.pack(f"{len(values)}d", *values)


# ---------------------------------------------------------------------- interface
def test_io_order_matches_the_fmu_declaration():
    """The core's flat input/output arrays are in the order of the FMUs' VARIABLES."""
    for cls in (KalmanFilter, ASIF):
        ins = [v.name for v in cls.VARIABLES if v.causality == "input"]
        outs = [v.name for v in cls.VARIABLES if v.causality == "output"]
        assert ins == [s + "_meas" for s in STATE_NAMES] + list(ACC_NAMES)
        assert outs == (list(STATE_NAMES) + [f"innov_{s}" for s in STATE_NAMES]
                        + [f"nis_{s}" for s in STATE_NAMES] + [f"gain_{s}" for s in STATE_NAMES]
                        + ["trace_P"] + [f"var_{s}" for s in STATE_NAMES])
    text = HEADER.read_text()
    defines = dict(re.findall(r"#define (FILTER_\w+) (\S+)", text))
    assert int(defines["FILTER_N"]) == N
    assert int(defines["FILTER_N_ACC"]) == len(ACC_NAMES)
    assert int(defines["FILTER_WINDOW_MAX"]) == WINDOW_MAX
    enum = re.search(r"enum \{ FILTER_RULE_VARIABLE_BOUNDARY = 1, FILTER_RULE_SWITCHING = 2 \}", text)
    assert enum and RULES == ("variable_boundary", "switching")
    rule = next(v for v in ASIF.VARIABLES if v.name == "rule")
    assert rule.choices == RULES


def test_core_compiles_cleanly_as_strict_c99():
    assert warnings_of("filter") == ""


def test_struct_layout(lib):
    """The ctypes mirror is the C struct: init fills the fields where the mirror expects them."""
    rng = np.random.default_rng(0)
    Q, R, P0 = (tuple(rng.uniform(1e-7, 1e-5, N)) for _ in range(3))
    x0 = tuple(rng.normal(size=N))
    pair = Pair(lib, Q, R, x0, P0, True, "switching", 4.0, 7)
    assert tuple(pair.c.x) == x0 and tuple(pair.c.P) == P0
    assert tuple(pair.c.rho_fixed) == pair.py.rho_fixed
    assert pair.c.p.window == 7 and pair.c.p.gamma == 4.0 and pair.c.p.rule == 2
    for k in range(50):
        z = list(rng.normal(size=N) * 1e-3 + (0.05 if k % 9 == 0 else 0.0))
        pair.step_and_compare(z + list(rng.normal(size=6)), DT)
    assert list(pair.c.switch_count) == pair.py.switch_count and sum(pair.py.switch_count) > 0
    assert pair.c.count == pair.py._count and pair.c.pos == pair.py._pos
    assert bits(pair.c.wsum) == bits(pair.py._wsum)


# ---------------------------------------------------------------------- equivalence
variances = st.one_of(st.floats(-10.0, -1.0).map(lambda e: 10.0 ** e), st.just(1e-6))


@st.composite
def scenarios(draw):
    adaptive = draw(st.booleans())
    rule = draw(st.sampled_from(RULES))
    Q = tuple(draw(st.one_of(variances, st.just(0.0))) for _ in range(N))
    R = tuple(draw(variances) for _ in range(N))
    P0 = tuple(draw(st.one_of(variances, st.just(0.0))) for _ in range(N))
    x0 = tuple(draw(st.floats(-1.0, 1.0)) for _ in range(N))
    gamma = draw(st.floats(0.5, 8.0))
    window = draw(st.integers(1, 40))
    steps = draw(st.integers(1, 120))
    h = draw(st.sampled_from((DT, 0.001, 0.05)))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    return dict(Q=Q, R=R, P0=P0, x0=x0, adaptive=adaptive, rule=rule, gamma=gamma,
                window=window), steps, h, seed


def random_inputs(seed, steps, R):
    """Measurements: a random walk with noise of R, outliers and a ramp bias; random acc."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=N) * 0.1
    sd = np.sqrt(np.asarray(R))
    for k in range(steps):
        z = x + rng.normal(size=N) * sd
        if rng.random() < 0.1:
            z[rng.integers(N)] += rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(0, 3) * sd[0]
        if k > steps // 2:
            z[7] += 0.5 * sd[7] * (k - steps // 2)
        acc = rng.normal(size=6) * rng.choice((0.0, 1.0, 10.0))
        yield [float(v) for v in z] + [float(v) for v in acc]
        x = x + rng.normal(size=N) * 0.01


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_core_equals_python_model_on_random_sequences(lib, case):
    kw, steps, h, seed = case
    pair = Pair(lib, **kw)
    for inputs in random_inputs(seed, steps, kw["R"]):
        pair.step_and_compare(inputs, h)
    assert list(pair.c.switch_count) == pair.py.switch_count


def test_window_resum_after_1000_commits(lib):
    """The switching rule's periodic re-summation of the window (every 1000 commits) matches."""
    pair = Pair(lib, Q_SCENARIO, Q_SCENARIO, (0.0,) * N, Q_SCENARIO, True, "switching", 3.0, 37)
    for inputs in random_inputs(5, 2600, Q_SCENARIO):
        pair.step_and_compare(inputs, DT)
        assert bits(pair.c.wsum) == bits(pair.py._wsum)   # running sums, re-summed or not
    assert pair.c.commits == 2600 and sum(pair.py.switch_count) > 0


def test_extreme_inputs_stay_identical(lib):
    big = 1.7e308
    rng = np.random.default_rng(4)
    for adaptive, rule in ((False, RULES[0]), (True, RULES[0]), (True, "switching")):
        pair = Pair(lib, (1e-6,) * N, (1e-6,) * N, (0.0,) * N, (1e-6,) * N, adaptive, rule)
        for _ in range(300):
            z = [float(rng.choice((big, -big, 0.0, 1e-300, rng.normal() * 1e6))) for _ in range(N)]
            acc = [float(rng.choice((big, -big, 0.0))) for _ in range(6)]
            pair.step_and_compare(z + acc, float(rng.choice((DT, 1e10))))


def recorded_inputs() -> np.ndarray:
    if not FIXTURE.is_file():
        pytest.fail(f"missing fixture {FIXTURE.relative_to(ROOT)} (see this module's docstring)")
    data = np.load(FIXTURE)
    assert data.shape == (RECORDED_STEPS, N_IN) and np.all(np.isfinite(data))
    return data


@pytest.mark.parametrize("adaptive,rule", [(False, RULES[0]), (True, "variable_boundary"),
                                           (True, "switching")])
def test_core_equals_python_model_on_recorded_closed_loop(lib, adaptive, rule):
    """The default scenario's filter inputs (take-off transient included), its Q = R."""
    data = recorded_inputs()
    pair = Pair(lib, Q_SCENARIO, Q_SCENARIO, (0.0,) * N, Q_SCENARIO, adaptive, rule)
    for row in data:
        pair.step_and_compare([float(v) for v in row], DT)
    if adaptive:   # the take-off transient raises the gain on vx: the non-KF branch is covered
        assert pair.py.switch_count[1] > 0


# ---------------------------------------------------------------------- FMU state
@pytest.mark.parametrize("adaptive,rule", [(False, RULES[0]), (True, "variable_boundary"),
                                           (True, "switching")])
def test_state_copy_and_rerun_reproduces(lib, adaptive, rule):
    """FMU state = a byte copy of the struct: restoring it replays the same outputs bit for bit."""
    data = recorded_inputs()
    pair = Pair(lib, Q_SCENARIO, Q_SCENARIO, (0.0,) * N, Q_SCENARIO, adaptive, rule)
    for row in data[:200]:
        pair.c_step([float(v) for v in row], DT)
    saved = ctypes.create_string_buffer(ctypes.sizeof(Filter))
    ctypes.memmove(saved, ctypes.byref(pair.c), ctypes.sizeof(Filter))

    def run_rest():
        outs = []
        for row in data[200:]:
            inputs = [float(v) for v in row]
            outs.append(bits(pair.c_outputs(inputs)))
            pair.c_step(inputs, DT)
        return outs

    first = run_rest()
    after = bytes(ctypes.string_at(ctypes.byref(pair.c), ctypes.sizeof(Filter)))
    ctypes.memmove(ctypes.byref(pair.c), saved, ctypes.sizeof(Filter))
    second = run_rest()
    assert first == second
    assert bytes(ctypes.string_at(ctypes.byref(pair.c), ctypes.sizeof(Filter))) == after
    # and into a fresh struct: the copy carries everything (no pointers inside)
    other = Filter()
    ctypes.memmove(ctypes.byref(other), saved, ctypes.sizeof(Filter))
    pair.c = other
    assert run_rest() == first


# ---------------------------------------------------------------------- invalid parameters
def _bad_cases():
    """(field, index, value, parameter name): each just outside the FMU declaration's range."""
    decl = {v.name: v for v in ASIF.VARIABLES}
    cases = []
    for field, fmt in (("Q", "Q_{}"), ("R", "R_{}"), ("P0", "P0_{}"), ("x0", "{}_0")):
        for i in (0, 7, 11):
            name = fmt.format(STATE_NAMES[i])
            var = decl[name]
            cases.append((field, i, math.nan, name))
            cases.append((field, i, math.inf, name))
            if var.min is not None:
                cases.append((field, i, -1.0 if var.min == 0.0 else var.min / 2, name))
            if var.max is not None:
                cases.append((field, i, var.max * 2, name))
    g = decl["gamma"]
    cases += [("gamma", None, g.min / 2, "gamma"), ("gamma", None, g.max * 2, "gamma"),
              ("gamma", None, math.nan, "gamma"),
              ("window", None, decl["window"].min - 1, "window"),
              ("window", None, decl["window"].max + 1, "window"),
              ("rule", None, 0, "rule"), ("rule", None, len(RULES) + 1, "rule")]
    return cases


@pytest.mark.parametrize("field,index,value,name", _bad_cases())
def test_invalid_parameters_rejected_with_the_name(lib, field, index, value, name):
    p = make_params((1e-6,) * N, (1e-6,) * N, (0.0,) * N, (1e-6,) * N, True)
    if index is None:
        setattr(p, field, value)
    else:
        getattr(p, field)[index] = value
    msg = ctypes.create_string_buffer(256)
    assert lib.filter_check(ctypes.byref(p), msg, 256) != 0
    assert f"'{name}'" in msg.value.decode()
    # the boundary values themselves are accepted (the declaration's min and max are inclusive)
    ok = make_params((1e-6,) * N, (1e-6,) * N, (0.0,) * N, (1e-6,) * N, True)
    decl = {v.name: v for v in ASIF.VARIABLES}[name]
    for bound in (decl.min, decl.max):
        if bound is None or field == "rule":
            continue
        if index is None:
            setattr(ok, field, bound)
        else:
            getattr(ok, field)[index] = bound
        assert lib.filter_check(ctypes.byref(ok), msg, 256) == 0, msg.value


def test_kalman_filter_ignores_asif_parameters(lib):
    """adaptive = 0 (FMU KalmanFilter) has no rule/gamma/window: they are not checked."""
    p = make_params((1e-6,) * N, (1e-6,) * N, (0.0,) * N, (1e-6,) * N, False, gamma=0.0, window=0)
    p.rule = 0
    msg = ctypes.create_string_buffer(256)
    assert lib.filter_check(ctypes.byref(p), msg, 256) == 0
    p.adaptive = 2
    assert lib.filter_check(ctypes.byref(p), msg, 256) != 0 and b"adaptive" in msg.value


def record(csv_path: str, out: Path = FIXTURE, steps: int = RECORDED_STEPS) -> None:
    """Write the fixture from a results.csv of the default scenario."""
    import csv

    cols = [f"sensor.{s}_meas" for s in STATE_NAMES] + [f"controller.{a}" for a in ACC_NAMES]
    with open(csv_path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        idx = [header.index(c) for c in cols]
        rows = [[float(row[i]) for i in idx] for _, row in zip(range(steps), reader)]
    np.save(out, np.asarray(rows, dtype=np.float64))
    print(f"wrote {out.relative_to(ROOT)}: {steps} steps x {len(cols)} inputs")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--record":
        record(sys.argv[2])
    else:
        sys.exit("usage: python tests/test_core_filter.py --record RESULTS_CSV")
