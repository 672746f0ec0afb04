"""The native controller core (components/controller/model.[ch]) against the Python model
(components/controller/model.py): bit-identical outputs per step, the FMU-state byte copy,
parameter checks naming the parameter, and the parameter table against the Python
declarations (docs/controller.md section 6).

The recorded closed-loop fixture was made from the default scenario:

    python system/run.py --out out/default --no-plots
    python tests/test_core_controller.py --record out/default/results.csv
"""
from __future__ import annotations

import ctypes
import gzip
import math
import random
import struct
import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pytest  # noqa: E402
from hypothesis import given, settings, strategies as st  # noqa: E402

from quadrotor_cosim.components.controller.model import (  # noqa: E402
    LAWS, OUTPUT_NAMES, XI_D_DOT_READINGS, BacksteppingModel, ControllerParams, default_gains,
    gain_names,
)

pytestmark = pytest.mark.unit

FIXTURE = Path(__file__).parent / "fixtures" / "controller_default_loop.csv.gz"
FIXTURE_STEPS = 1000            # 10 s at 0.01 s: take-off transient and the helix start
DT = 0.01
N_IN, N_OUT, N_REAL, N_GAINS = 24, 25, 65, 48

D = ctypes.c_double


class CParams(ctypes.Structure):
    _fields_ = [("A", D * 12), ("B", D * 12), ("D", D * 12), ("K", D * 12)] + \
        [(n, D) for n in ControllerParams.real_names()] + \
        [("law", ctypes.c_int), ("xi_d_dot", ctypes.c_int)]


class CController(ctypes.Structure):
    _fields_ = [("p", CParams), ("V", D * 12), ("e", D * 12), ("xi_d", D * 2), ("q", D * 2),
                ("q_valid", ctypes.c_int), ("xi_prev", D * 2), ("h_prev", D),
                ("prev_valid", ctypes.c_int), ("out", D * N_OUT)]


PROBE = """
#include <stddef.h>
size_t probe_sizeof_params(void) { return sizeof(ControllerParams); }
size_t probe_sizeof_controller(void) { return sizeof(Controller); }
size_t probe_offset_out(void) { return offsetof(Controller, out); }
size_t probe_offset_law(void) { return offsetof(ControllerParams, law); }
"""


@pytest.fixture(scope="module")
def lib():
    from native_core import load_core
    lib = load_core("controller", extra_c=PROBE)
    P, C = ctypes.POINTER(CParams), ctypes.POINTER(CController)
    arr = ctypes.POINTER(D)
    lib.controller_real_param.argtypes = [P, ctypes.c_int]
    lib.controller_real_param.restype = arr
    lib.controller_real_param_name.argtypes = [ctypes.c_int]
    lib.controller_real_param_name.restype = ctypes.c_char_p
    lib.controller_real_param_unit.argtypes = [ctypes.c_int]
    lib.controller_real_param_unit.restype = ctypes.c_char_p
    lib.controller_real_param_min.argtypes = [ctypes.c_int]
    lib.controller_real_param_min.restype = D
    lib.controller_check.argtypes = [P, ctypes.c_char_p, ctypes.c_size_t]
    lib.controller_check.restype = ctypes.c_int
    lib.controller_init.argtypes = [C, P]
    lib.controller_outputs.argtypes = [C, arr, arr]
    lib.controller_step.argtypes = [C, D, D, arr]
    for n in ("probe_sizeof_params", "probe_sizeof_controller", "probe_offset_out",
              "probe_offset_law"):
        getattr(lib, n).restype = ctypes.c_size_t
    return lib


# ------------------------------------------------------------------ helpers
def declared_params(lib) -> CParams:
    """The declaration's starts (shell.py VARIABLES: Tables 1 and 2), as the native FMU's
    generated native_set_starts sets them: the C core keeps no defaults of its own."""
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    decl = [v for v in BacksteppingController.VARIABLES if v.causality == "parameter"]
    p = CParams()
    for k, v in enumerate(v for v in decl if v.kind == "Real"):
        lib.controller_real_param(ctypes.byref(p), k)[0] = v.start
    starts = {v.name: v.start for v in decl if v.choices}
    p.law = LAWS.index(starts["law"]) + 1
    p.xi_d_dot = XI_D_DOT_READINGS.index(starts["xi_d_dot"]) + 1
    return p


def c_params(lib, gains: dict, params: ControllerParams, law: str) -> CParams:
    p = declared_params(lib)
    gains = {**default_gains(), **gains}
    for k in range(N_REAL):
        name = lib.controller_real_param_name(k).decode()
        value = gains[name] if k < N_GAINS else getattr(params, name)
        lib.controller_real_param(ctypes.byref(p), k)[0] = value
    p.law = LAWS.index(law) + 1
    p.xi_d_dot = XI_D_DOT_READINGS.index(params.xi_d_dot) + 1
    return p


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


class Pair:
    """The Python model and the C core driven with the same inputs."""

    def __init__(self, lib, gains, params, law):
        self.lib = lib
        self.py = BacksteppingModel(params, gains, law)
        self.cp = c_params(lib, gains, params, law)
        msg = ctypes.create_string_buffer(512)
        assert lib.controller_check(ctypes.byref(self.cp), msg, 512) == 0, msg.value
        self.c = CController()
        lib.controller_init(ctypes.byref(self.c), ctypes.byref(self.cp))
        self.inp = (D * N_IN)()
        self.out = (D * N_OUT)()

    def outputs(self, r, s):
        u_py = self.py.compute(r, s)
        self.inp[:] = list(r) + list(s)
        self.lib.controller_outputs(ctypes.byref(self.c), self.inp, self.out)
        return u_py, list(self.out)

    def step(self, t, h, with_inputs=True):
        self.py.advance(h)
        self.lib.controller_step(ctypes.byref(self.c), t, h, self.inp if with_inputs else None)


def assert_same(u_py, u_c, where):
    for name, a, b in zip(OUTPUT_NAMES, u_py, u_c):
        assert bits(a) == bits(b), f"{where}: {name} python {a!r} C {b!r}"


# ------------------------------------------------------------------ layout and table
def test_struct_layout_matches_ctypes(lib):
    assert lib.probe_sizeof_params() == ctypes.sizeof(CParams)
    assert lib.probe_sizeof_controller() == ctypes.sizeof(CController)
    assert lib.probe_offset_out() == CController.out.offset
    assert lib.probe_offset_law() == CParams.law.offset


def test_parameter_table_is_the_python_declaration(lib):
    """Names, order, units and minima of the C table = shell.py VARIABLES (the starts are generated from them)."""
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    decl = [v for v in BacksteppingController.VARIABLES if v.causality == "parameter"]
    real = [v for v in decl if v.kind == "Real"]
    assert len(real) == N_REAL
    for k, v in enumerate(real):
        assert lib.controller_real_param_name(k).decode() == v.name
        assert lib.controller_real_param_unit(k).decode() == v.unit, v.name
        assert lib.controller_real_param_min(k) == v.min, v.name
    choices = {v.name: v for v in decl if v.kind in ("String", "Enumeration")}
    assert choices["law"].choices == LAWS and choices["xi_d_dot"].choices == XI_D_DOT_READINGS
    # the gains land in the model's error order (level-major, axis)
    g = {n: float(i) for i, n in enumerate(gain_names())}
    cp = c_params(lib, g, ControllerParams(), "bioinspired")
    py = BacksteppingModel(ControllerParams(), g, "bioinspired")
    assert (tuple(cp.A), tuple(cp.B), tuple(cp.D), tuple(cp.K)) == (py.A, py.B, py.D, py.K)


# ------------------------------------------------------------------ random property tests
def _scaled(default):
    return st.floats(min_value=0.5, max_value=2.0).map(lambda f: default * f)


_defaults = ControllerParams()
params_st = st.builds(
    ControllerParams,
    **{n: _scaled(getattr(_defaults, n)) for n in
       ("m", "g", "Ixx", "Iyy", "Izz", "Ir", "l", "k_d", "k_p", "c_dx", "c_dy", "c_dz")},
    k_dx=st.floats(0.0, 1e-4), k_dy=st.floats(0.0, 1e-4), k_dz=st.floats(0.0, 1e-4),
    omega_max=st.one_of(st.just(0.0), st.floats(150.0, 1000.0)),
    tau_xi_d=st.floats(0.005, 1.0),
    xi_d_dot=st.sampled_from(XI_D_DOT_READINGS),
)
gains_st = st.fixed_dictionaries(
    {n: st.one_of(st.just(0.0), st.floats(0.0, 20.0)) if n[0] == "A"
     else st.floats(0.01, 20.0) for n in gain_names()})
value = st.floats(-5.0, 5.0)
# psi and psi_d beyond +-pi exercise the yaw-error wrap
input_st = st.lists(value, min_size=N_IN, max_size=N_IN).map(
    lambda v: v[:9] + [v[9] * 3.0] + v[10:22] + [v[22] * 3.0] + v[23:])
seq_st = st.lists(st.tuples(input_st, st.sampled_from((0.01, 0.01, 0.02, 0.001, 0.05))),
                  min_size=1, max_size=25)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(params=params_st, gains=gains_st, law=st.sampled_from(LAWS), seq=seq_st,
       with_inputs=st.booleans())
def test_random_sequences_bit_identical(lib, params, gains, law, seq, with_inputs):
    """Random parameters (both laws, all three xi_d_dot readings, with and without limits)
    and random input sequences and steps: every output bit-identical at every step."""
    pair = Pair(lib, gains, params, law)
    t = 0.0
    for k, (inp, h) in enumerate(seq):
        u_py, u_c = pair.outputs(inp[:12], inp[12:])
        assert_same(u_py, u_c, f"step {k}")
        pair.step(t, h, with_inputs)
        t += h
    assert [bits(v) for v in pair.py.V] == [bits(v) for v in pair.c.V]


def test_saturation_paths_are_exercised(lib):
    """The limit branch (saturated = 1) and the clipped conventional branches are reached
    by bit-identical runs (the property test could miss them by chance)."""
    rnd = random.Random(5)
    seen = set()
    for law in LAWS:
        pair = Pair(lib, {n: v for n, v in zip(gain_names(), [1.0] * N_GAINS)},
                    ControllerParams(omega_max=420.0), law)
        for k in range(200):
            inp = [rnd.uniform(-3.0, 3.0) for _ in range(N_IN)]
            u_py, u_c = pair.outputs(inp[:12], inp[12:])
            assert_same(u_py, u_c, f"{law} step {k}")
            seen.add((law, u_c[12]))
            if law == "conventional":
                seen.update(("clip", v) for v in u_c[13:] if abs(v) == 1.0)
            pair.step(k * DT, DT)
    assert {("bioinspired", 1.0), ("bioinspired", 0.0), ("conventional", 1.0),
            ("conventional", 0.0), ("clip", 1.0)} <= seen


# ------------------------------------------------------------------ recorded closed loop
def _fixture():
    with gzip.open(FIXTURE, "rt") as f:
        head = f.readline().strip().split(",")
        rows = [[float(x) for x in line.split(",")] for line in f]
    return head, rows


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("reading", XI_D_DOT_READINGS)
def test_recorded_closed_loop_sequence(lib, law, reading):
    """Inputs recorded from the default scenario's closed loop (trajectory and ASIF
    outputs, 1000 steps): C = Python bit for bit, for both laws and all readings; with the
    default configuration both also reproduce the recorded thrust and torques."""
    head, rows = _fixture()
    assert len(rows) == FIXTURE_STEPS
    default = law == "bioinspired" and reading == "difference"
    pair = Pair(lib, {}, ControllerParams(xi_d_dot=reading), law)
    for k, row in enumerate(rows):
        u_py, u_c = pair.outputs(row[1:13], row[13:25])
        assert_same(u_py, u_c, f"step {k}")
        if default:
            assert u_c[:4] == row[25:29], f"step {k}: recorded thrust/torques"
        pair.step(row[0], DT)


# ------------------------------------------------------------------ FMU state (byte copy)
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("reading", XI_D_DOT_READINGS)
def test_state_byte_copy_reproduces(lib, law, reading):
    """memcpy of the struct at step 300 (FMU get state), run on, restore the copy (set
    state), re-run: the same outputs bit for bit; a byte copy into a second instance runs
    the same as the original."""
    _, rows = _fixture()
    pair = Pair(lib, {}, ControllerParams(xi_d_dot=reading), law)
    inp, out = pair.inp, pair.out
    size = ctypes.sizeof(CController)

    def run(c, rows_part):
        got = []
        for row in rows_part:
            inp[:] = row[1:25]
            lib.controller_outputs(ctypes.byref(c), inp, out)
            got.append([bits(v) for v in out])
            lib.controller_step(ctypes.byref(c), row[0], DT, inp)
        return got

    c = pair.c
    run(c, rows[:300])
    saved = ctypes.create_string_buffer(size)
    ctypes.memmove(saved, ctypes.byref(c), size)
    first = run(c, rows[300:600])
    run(c, rows[600:700])
    ctypes.memmove(ctypes.byref(c), saved, size)
    assert run(c, rows[300:600]) == first
    other = CController()
    ctypes.memmove(ctypes.byref(other), saved, size)
    assert run(other, rows[300:600]) == first


def test_init_resets(lib):
    _, rows = _fixture()
    pair = Pair(lib, {}, ControllerParams(), "bioinspired")
    c, inp, out = pair.c, pair.inp, pair.out
    seqs = []
    for _ in range(2):
        lib.controller_init(ctypes.byref(c), ctypes.byref(pair.cp))
        got = []
        for row in rows[:200]:
            inp[:] = row[1:25]
            lib.controller_outputs(ctypes.byref(c), inp, out)
            got.append(list(out))
            lib.controller_step(ctypes.byref(c), row[0], DT, inp)
        seqs.append(got)
    assert seqs[0] == seqs[1]


# ------------------------------------------------------------------ invalid parameters
def _check(lib, p):
    msg = ctypes.create_string_buffer(512)
    rc = lib.controller_check(ctypes.byref(p), msg, 512)
    return rc, msg.value.decode()


def test_invalid_parameters_rejected_with_their_name(lib):
    for k in range(N_REAL):
        name = lib.controller_real_param_name(k).decode()
        for bad in (-1.0, math.nan, math.inf):
            p = declared_params(lib)
            lib.controller_real_param(ctypes.byref(p), k)[0] = bad
            rc, msg = _check(lib, p)
            assert rc != 0 and f"'{name}'" in msg, (name, bad, msg)
    for field, bad in (("law", 0), ("law", 3), ("xi_d_dot", 0), ("xi_d_dot", 4)):
        p = declared_params(lib)
        setattr(p, field, bad)
        rc, msg = _check(lib, p)
        assert rc != 0 and f"'{field}'" in msg and "not one of" in msg, msg
    p = declared_params(lib)
    p.xi_d_dot, p.tau_xi_d = 2, 0.0
    rc, msg = _check(lib, p)
    assert rc != 0 and "'tau_xi_d'" in msg and "filtered" in msg
    p = declared_params(lib)
    assert _check(lib, p) == (0, "")


def test_same_parameter_named_as_the_python_fmu(lib):
    """With several bad parameters at once, C names the same one as the Python FMU."""
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    rnd = random.Random(11)
    real = [v.name for v in BacksteppingController.VARIABLES
            if v.causality == "parameter" and v.kind == "Real"]
    for trial in range(40):
        bad = rnd.sample(real, 3)
        fmu = BacksteppingController(instance_name=f"bad{trial}")
        p = declared_params(lib)
        for n in bad:
            fmu.set_real([fmu.vr[n]], [-1.0])
            lib.controller_real_param(ctypes.byref(p), real.index(n))[0] = -1.0
        fmu.exit_initialization_mode()
        rc, msg = _check(lib, p)
        named = [n for n in real if f"'{n}'" in fmu._error]
        assert rc != 0 and len(named) == 1 and f"'{named[0]}'" in msg, (fmu._error, msg)


# ------------------------------------------------------------------ fixture recording
def record(results_csv: Path, steps: int = FIXTURE_STEPS) -> None:
    """Write the fixture from a default-scenario results.csv: time, the controller's 24
    inputs (trajectory.*, filter.*) and the recorded thrust and torques."""
    import csv
    refs = ("x_d", "vx_d", "ax_d", "y_d", "vy_d", "ay_d", "z_d", "vz_d", "az_d",
            "psi_d", "psi_dot_d", "psi_ddot_d")
    states = ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot",
              "psi", "psi_dot")
    cols = (["time"] + [f"trajectory.{n}" for n in refs] + [f"filter.{n}" for n in states]
            + [f"controller.{n}" for n in ("thrust", "tau_roll", "tau_pitch", "tau_yaw")])
    with open(results_csv, newline="") as f:
        reader = csv.reader(f)
        head = next(reader)
        idx = [head.index(c) for c in cols]
        lines = [",".join(cols)]
        for k, row in enumerate(reader):
            if k == steps:
                break
            lines.append(",".join(repr(float(row[i])) for i in idx))
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    with gzip.GzipFile(FIXTURE, "wb", mtime=0) as f:
        f.write(("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(description="record the closed-loop fixture")
    ap.add_argument("--record", type=Path, required=True, help="results.csv of the default scenario")
    a = ap.parse_args()
    if not a.record.is_file():
        print(f"error: {a.record}: no such results file (run python system/run.py first)",
              file=sys.stderr)
        sys.exit(2)
    record(a.record)
    print(f"wrote {FIXTURE.relative_to(Path.cwd()) if FIXTURE.is_relative_to(Path.cwd()) else FIXTURE}")
