"""C core of the trajectory (components/trajectory/model.c) against the Python FMU class
(components/trajectory/shell.py) driven in-process: every profile bit-identical over random
parameters and times, the default scenario's 63 s at the master's communication points, the
waypoints grammar accepted and rejected alike, FMU state as a byte copy, invalid parameters
named."""
from __future__ import annotations

import ctypes
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadrotor_cosim.components.trajectory.model import PROFILES, parse_waypoints
from quadrotor_cosim.components.trajectory.shell import Trajectory
from native_core import (
    STRICT_COMPILERS, CCore, PyShell, choice_code, compile_strict, defaults, load_core,
)

pytestmark = pytest.mark.unit

SOURCES = ("components/trajectory/model.c", "components/native/parse_float.c")
TEXT_MAX = 8192
REALS = ("center_x", "center_y", "center_z", "radius", "omega", "climb_rate", "psi0",
         "yaw_rate", "step_x", "step_y", "step_z", "step_psi", "t_step")


class Params(ctypes.Structure):
    """ctypes mirror of TrajectoryParams (model.h); CCore checks its size against C."""
    _fields_ = ([("profile", ctypes.c_int)] + [(n, ctypes.c_double) for n in REALS]
                + [("waypoints", ctypes.c_char * TEXT_MAX)])


def c_params(values):
    v = defaults(Trajectory)
    v.update(values)
    p = Params()
    p.profile = choice_code(Trajectory, "profile", v["profile"])
    for n in REALS:
        setattr(p, n, v[n])
    raw = v["waypoints"].encode("ascii")
    dst = ctypes.addressof(p) + Params.waypoints.offset
    ctypes.memmove(dst, raw[:TEXT_MAX] + b"\0" * (len(raw) < TEXT_MAX),
                   min(len(raw) + 1, TEXT_MAX))
    return p


@pytest.fixture(scope="module")
def core():
    lib = load_core(SOURCES)
    return CCore(lib, "trajectory", Params, 0, 12)


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def master_time(k, h, t0=0.0):
    """The master's t_k (TimeBase.time_at, system/engine/timebase.py): exact rational t0 + k h, rounded once."""
    return float(Fraction(repr(t0)) + k * Fraction(repr(h)))


def run_both(core, values, steps, h=0.01, t0=0.0):
    """C and Python outputs at the FMU's times: t0, then t_k + h after doStep(t_k, h)."""
    py = PyShell(Trajectory, values, start_time=t0)
    assert py.error is None, py.error
    m = core.new(c_params(values))
    out_c, out_py = [core.outputs(m, t0)], [py.outputs()]
    for k in range(steps):
        t_k = master_time(k, h, t0)
        core.step(m, t_k, h)
        py.step(t_k, h)
        out_c.append(core.outputs(m, t_k + h))
        out_py.append(py.outputs())
    return np.array(out_c), np.array(out_py)


def test_default_helix_63s_bit_identical(core):
    """The paper's helix (the default scenario's reference), 6300 steps of 0.01 s."""
    c, py = run_both(core, {}, 6300)
    assert np.array_equal(bits(c), bits(py))
    assert c[0].tolist()[:3] == [1.0, 0.8, -0.0]


real = st.floats(-50.0, 50.0, allow_nan=False)


@st.composite
def waypoint_text(draw):
    n = draw(st.integers(1, 8))
    t = draw(st.floats(-5.0, 5.0))
    rows = []
    for _ in range(n):
        rows.append([t] + [draw(real) for _ in range(4)])
        t += draw(st.floats(0.01, 4.0))
    sep = draw(st.sampled_from(["; ", ";", "\n", " ;\n "]))
    inner = draw(st.sampled_from([" ", ", ", "\t", ",  "]))
    return sep.join(inner.join(repr(x) for x in r) for r in rows)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(profile=st.sampled_from(PROFILES), reals=st.lists(real, min_size=13, max_size=13),
       waypoints=waypoint_text(), h=st.sampled_from([0.01, 0.05, 0.003]),
       t0=st.floats(-6.0, 6.0))
def test_every_profile_bit_identical(core, profile, reals, waypoints, h, t0):
    values = dict(zip(REALS, reals), profile=profile, waypoints=waypoints)
    c, py = run_both(core, values, 400, h, t0)
    assert np.array_equal(bits(c), bits(py))


@settings(max_examples=50, deadline=None)
@given(waypoints=waypoint_text(), times=st.lists(st.floats(-10.0, 40.0), max_size=50))
def test_waypoints_at_arbitrary_times(core, waypoints, times):
    """Segment boundaries, holds before and after: C equals TrajectoryModel at any time."""
    values = {"profile": "waypoints", "waypoints": waypoints}
    m = core.new(c_params(values))
    py = PyShell(Trajectory, values)
    wp_times = [w[0] for w in parse_waypoints(waypoints)]
    for t in times + wp_times:
        ref = py.fmu.model.at(t)
        assert bits(core.outputs(m, t)).tolist() == bits(ref).tolist(), t


wp_alphabet = st.sampled_from(list("0123456789 .,;\n-e_") + ["nan", "inf", "x", "\t", "1 2 3 4 5"])


@settings(max_examples=500, deadline=None)
@given(text=st.lists(wp_alphabet, max_size=40).map("".join))
def test_waypoints_grammar_same_verdict(core, text):
    """Random texts: C rejects exactly what parse_waypoints rejects, naming 'waypoints'."""
    try:
        parse_waypoints(text)
        ok_py = True
    except ValueError:
        ok_py = False
    rc, msg = core.check(c_params({"profile": "waypoints", "waypoints": text}))
    assert (rc == 0) == ok_py, (text, msg)
    if not ok_py:
        assert "'waypoints'" in msg
    else:
        c, py = run_both(core, {"profile": "waypoints", "waypoints": text}, 30, 0.37, -3.0)
        assert np.array_equal(bits(c), bits(py))


def test_waypoints_ignored_unless_selected(core):
    """As TrajectoryModel: the waypoints text is read only by the waypoints profile."""
    assert core.check(c_params({"profile": "helix", "waypoints": "bogus"}))[0] == 0
    assert PyShell(Trajectory, {"profile": "helix", "waypoints": "bogus"}).error is None


def test_state_byte_copy(core):
    values = {"profile": "waypoints", "waypoints": "0 0 0 0 0; 2 1 2 3 0.5; 3 0 0 1 0"}
    m = core.new(c_params(values))
    saved = core.copy_state(m)
    before = [core.outputs(m, t) for t in (0.5, 2.5)]
    ctypes.memset(m, 0, core.size)
    ctypes.memmove(m, saved, core.size)
    assert [core.outputs(m, t) for t in (0.5, 2.5)] == before


@pytest.mark.parametrize("values, name", [
    ({"profile": "waypoints", "waypoints": ""}, "waypoints"),
    ({"profile": "waypoints", "waypoints": "0 1 2 3"}, "waypoints"),
    ({"profile": "waypoints", "waypoints": "0 0 0 0 0; 0 1 1 1 1"}, "waypoints"),
    ({"profile": "waypoints", "waypoints": "0 0 0 0 abc"}, "waypoints"),
    ({"profile": "waypoints", "waypoints": "0 0 0 0 nan"}, "waypoints"),
    ({"profile": "waypoints", "waypoints": "; ".join(f"{k} 0 0 0 0" for k in range(300))},
     "waypoints"),
    ({"profile": "waypoints", "waypoints": "0 0 0 0 0;" * 900}, "waypoints"),
    ({"radius": math.nan}, "radius"), ({"t_step": math.inf}, "t_step"),
])
def test_invalid_parameter_named(core, values, name):
    rc, msg = core.check(c_params(values))
    assert rc != 0 and f"'{name}'" in msg, msg


@pytest.mark.parametrize("code", [0, 7])
def test_invalid_profile_code_named(core, code):
    p = c_params({})
    p.profile = code
    rc, msg = core.check(p)
    assert rc != 0 and "'profile'" in msg, msg


@pytest.mark.parametrize("cc", STRICT_COMPILERS or [pytest.param("cc", marks=pytest.mark.skip(
    reason="no C compiler"))])
def test_builds_as_strict_c99(cc):
    """The core is plain C99: no warning with -Wall -Wextra -Wpedantic (native and win64)."""
    rc, messages = compile_strict(SOURCES, cc)
    assert rc == 0 and not messages.strip(), messages
