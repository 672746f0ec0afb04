"""C core of the disturbance and noise generator (components/disturbance/model.c) against the
Python FMU class (components/disturbance/shell.py) driven in-process: same seed, same noise
(numpy's SeedSequence/PCG64/ziggurat replicated bit for bit), same profiles; Dryden within
1e-12 of the signal scale; FMU state as a byte copy; invalid parameters named."""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tomllib

import numpy as np
import pytest
from helpers import wine_or_none
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from quadrotor_cosim.components.common.interface import DISTURBANCE_NAMES, STATE_NAMES
from quadrotor_cosim.components.disturbance.model import GUST_SHAPES, PROFILES
from quadrotor_cosim.components.disturbance.shell import DisturbanceGenerator
from native_core import (
    ROOT, STRICT_COMPILERS, CCore, PyShell, choice_code, compile_strict, defaults, load_core,
)

SOURCES = ("components/disturbance/model.c", "components/disturbance/noise_rng.c")
H = 0.01
AXES = ("x", "y", "z")


class Params(ctypes.Structure):
    """ctypes mirror of DisturbanceParams (model.h); CCore checks its size against C."""
    _fields_ = [
        ("profile", ctypes.c_int), ("scale", ctypes.c_double), ("onset", ctypes.c_double),
        ("value", ctypes.c_double * 6), ("gust_amplitude", ctypes.c_double * 3),
        ("gust_rise_time", ctypes.c_double), ("gust_shape", ctypes.c_int),
        ("drag_ratio", ctypes.c_double * 3), ("dryden_sigma", ctypes.c_double * 3),
        ("dryden_length", ctypes.c_double * 3), ("dryden_airspeed", ctypes.c_double),
        ("seed", ctypes.c_int), ("process_noise", ctypes.c_int),
        ("measurement_noise", ctypes.c_int), ("Q", ctypes.c_double * 12),
        ("R", ctypes.c_double * 12),
    ]


class Rng(ctypes.Structure):
    _fields_ = [(n, ctypes.c_uint64) for n in ("state_hi", "state_lo", "inc_hi", "inc_lo")]


class Model(ctypes.Structure):
    """ctypes mirror of Disturbance (model.h), to read the Dryden discretisation."""
    _fields_ = [
        ("p", Params), ("scaled_value", ctypes.c_double * 6), ("sq", ctypes.c_double * 12),
        ("sr", ctypes.c_double * 12), ("rng", Rng * 3), ("w", ctypes.c_double * 12),
        ("v", ctypes.c_double * 12), ("turb_x", ctypes.c_double * 5),
        ("turb_c", ctypes.c_double * 5), ("disc_h", ctypes.c_double), ("ad_u", ctypes.c_double),
        ("lq_u", ctypes.c_double), ("ad_v", ctypes.c_double * 4), ("lq_v", ctypes.c_double * 4),
        ("ad_w", ctypes.c_double * 4), ("lq_w", ctypes.c_double * 4),
    ]


def c_params(values):
    """DisturbanceParams from {parameter name: value} over the declared defaults."""
    v = defaults(DisturbanceGenerator)
    v.update(values)
    p = Params()
    p.profile = choice_code(DisturbanceGenerator, "profile", v["profile"])
    p.gust_shape = choice_code(DisturbanceGenerator, "gust_shape", v["gust_shape"])
    p.scale, p.onset = v["scale"], v["onset"]
    p.value[:] = [v[n + "_value"] for n in DISTURBANCE_NAMES]
    p.gust_amplitude[:] = [v["gust_" + a] for a in AXES]
    p.gust_rise_time = v["gust_rise_time"]
    p.drag_ratio[:] = [v["drag_" + a] for a in AXES]
    p.dryden_sigma[:] = [v["dryden_sigma_" + a] for a in AXES]
    p.dryden_length[:] = [v["dryden_length_" + a] for a in AXES]
    p.dryden_airspeed = v["dryden_airspeed"]
    p.seed = v["seed"]
    p.process_noise, p.measurement_noise = int(v["process_noise"]), int(v["measurement_noise"])
    p.Q[:] = [v["Q_" + n] for n in STATE_NAMES]
    p.R[:] = [v["R_" + n] for n in STATE_NAMES]
    return p


@pytest.fixture(scope="module")
def core():
    c = CCore(load_core(SOURCES), "disturbance", Params, 0, 30)
    assert ctypes.sizeof(Model) == c.size
    return c


def run_both(core, values, steps, h=H):
    """Outputs of the C core and of the Python FMU class at t_0 .. t_steps (t += h)."""
    py = PyShell(DisturbanceGenerator, values)
    assert py.error is None, py.error
    m = core.new(c_params(values))
    t, out_c, out_py = 0.0, [], []
    for k in range(steps + 1):
        out_c.append(core.outputs(m, t))
        out_py.append(py.outputs())
        if k < steps:
            core.step(m, t, h)
            py.step(t, h)
            t += h
    return np.array(out_c), np.array(out_py)


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


# ---------------------------------------------------------------- the generator itself
@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("portable", [False, True], ids=["int128", "portable-c99"])
def test_streams_bit_identical_to_numpy(portable):
    """10^5 standard normals of every stream (w, v, Dryden) equal numpy's, for several seeds,
    with the __int128 fast path and with the portable two-halves arithmetic."""
    lib = load_core(("components/disturbance/noise_rng.c",),
                    ("NOISE_RNG_PORTABLE_128",) if portable else ())
    lib.noise_rng_standard_normal.restype = ctypes.c_double
    lib.noise_rng_next_u64.restype = ctypes.c_uint64
    normal = lib.noise_rng_standard_normal
    for seed in (0, 1, 7, 12345, 2**31 - 1):
        children = np.random.SeedSequence(seed).spawn(3)
        for stream, child in enumerate(children):
            g = Rng()
            lib.noise_rng_seed(ctypes.byref(g), ctypes.c_uint32(seed), ctypes.c_uint32(stream))
            ref = np.random.Generator(np.random.PCG64(child)).standard_normal(100_000)
            got = np.array([normal(ctypes.byref(g)) for _ in range(100_000)])
            assert np.array_equal(bits(got), bits(ref)), (seed, stream)
        # raw 64-bit outputs too (numpy's PCG64.random_raw)
        g = Rng()
        lib.noise_rng_seed(ctypes.byref(g), ctypes.c_uint32(seed), ctypes.c_uint32(1))
        raw = np.random.PCG64(children[1]).random_raw(1000)
        assert [lib.noise_rng_next_u64(ctypes.byref(g)) for _ in range(1000)] == raw.tolist()


WIN_DUMP = r"""
#include <stdio.h>
#include "noise_rng.h"
int main(void) {
    const unsigned seeds[3] = {0u, 1u, 2147483647u};
    int si, s, i;
    for (si = 0; si < 3; si++)
        for (s = 0; s < 3; s++) {
            NoiseRng g;
            noise_rng_seed(&g, seeds[si], (uint32_t)s);
            for (i = 0; i < 100000; i++)
                printf("%.17g\n", noise_rng_standard_normal(&g));
        }
    return 0;
}
"""


@pytest.mark.interop
@pytest.mark.slow
@pytest.mark.skipif(not (shutil.which("x86_64-w64-mingw32-gcc") and wine_or_none()),
                    reason="needs mingw-w64 (x86_64-w64-mingw32-gcc) and wine")
@pytest.mark.parametrize("portable", [False, True], ids=["int128", "portable-c99"])
def test_win64_build_under_wine(tmp_path, portable):
    """The win64 (mingw-w64) build under wine: the integer part (SeedSequence, PCG64) is
    exact, so a draw can differ from numpy only through the C library's exp/log1p. Asserted:
    every difference is a ziggurat tail draw (|x| > r = 3.654, log1p path) off by <= 1 ulp,
    and the streams never fall out of step. The count is printed (measured: 1 of 900,000)."""
    src = tmp_path / "dump.c"
    src.write_text(WIN_DUMP)
    exe = tmp_path / "dump.exe"
    folder = ROOT / "components" / "disturbance"
    cmd = ["x86_64-w64-mingw32-gcc", "-O2", "-std=c99", "-ffp-contract=off", f"-I{folder}",
           str(src), str(folder / "noise_rng.c"), "-o", str(exe)]
    if portable:
        cmd.insert(1, "-DNOISE_RNG_PORTABLE_128")
    subprocess.run(cmd, check=True, capture_output=True)
    run = subprocess.run([wine_or_none(), str(exe)], capture_output=True, text=True, timeout=600)
    if run.returncode != 0 or not run.stdout.strip():
        pytest.skip(f"wine did not run the program (exit {run.returncode})")
    got = np.array([float(x) for x in run.stdout.split()])
    ref = np.concatenate([
        np.random.Generator(np.random.PCG64(child)).standard_normal(100_000)
        for seed in (0, 1, 2**31 - 1) for child in np.random.SeedSequence(seed).spawn(3)])
    assert got.shape == ref.shape
    diff = np.flatnonzero(got != ref)
    print(f"win64 under wine: {diff.size} of {ref.size} draws differ from numpy")
    assert np.all(np.abs(ref[diff]) > 3.6541528853610087)
    assert np.all(np.abs(bits(got[diff]).astype(np.int64) - bits(ref[diff]).astype(np.int64)) <= 1)


# ---------------------------------------------------------------- against the Python FMU
@pytest.mark.unit
def test_default_scenario_noise_bit_identical(core):
    """The default scenario's disturbance parameters (seed 1, its Q and R), 63 s: all 30
    outputs bit-identical at every step."""
    scenario = tomllib.loads((ROOT / "scenarios" / "default.toml").read_text())
    values = dict(scenario["parameters"]["disturbance"])
    values["seed"] = scenario["seed"]
    c, py = run_both(core, values, 6300)
    assert np.array_equal(bits(c), bits(py))
    assert np.count_nonzero(c[:, 6:]) == c[:, 6:].size   # the noise is on


@pytest.mark.unit
def test_recorded_closed_loop_noise(core):
    """The measurement noise the default scenario's closed loop recorded (first 10 s,
    tests/fixtures/closed_loop_sensor.npz) is what the C core draws for its seed."""
    scenario = tomllib.loads((ROOT / "scenarios" / "default.toml").read_text())
    values = dict(scenario["parameters"]["disturbance"])
    values["seed"] = scenario["seed"]
    recorded = np.load(ROOT / "tests" / "fixtures" / "closed_loop_sensor.npz")["inputs"][:, 12:]
    m = core.new(c_params(values))
    got = []
    for k in range(len(recorded)):
        got.append(core.outputs(m, k * H)[18:])
        core.step(m, k * H, H)
    assert np.array_equal(bits(np.array(got)), bits(recorded))


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@pytest.mark.unit
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(profile=st.sampled_from([p for p in PROFILES if p != "dryden"]),
       scale=finite, onset=st.floats(-1.0, 2.0), values=st.lists(finite, min_size=6, max_size=6),
       gust=st.lists(finite, min_size=3, max_size=3), rise=st.floats(1e-3, 2.0),
       shape=st.sampled_from(GUST_SHAPES), drag=st.lists(st.floats(0.0, 1.0), min_size=3,
                                                          max_size=3),
       seed=st.integers(0, 2**31 - 1), process=st.booleans(), measurement=st.booleans(),
       variances=st.lists(st.floats(0.0, 10.0), min_size=24, max_size=24),
       h=st.sampled_from([0.01, 0.005, 0.1, 0.0125]))
def test_profiles_and_noise_bit_identical(core, profile, scale, onset, values, gust, rise,
                                          shape, drag, seed, process, measurement, variances, h):
    p = {"profile": profile, "scale": scale, "onset": onset, "gust_rise_time": rise,
         "gust_shape": shape, "seed": seed, "process_noise": process,
         "measurement_noise": measurement}
    p.update({n + "_value": x for n, x in zip(DISTURBANCE_NAMES, values)})
    p.update({"gust_" + a: x for a, x in zip(AXES, gust)})
    p.update({"drag_" + a: x for a, x in zip(AXES, drag)})
    p.update({"Q_" + n: x for n, x in zip(STATE_NAMES, variances[:12])})
    p.update({"R_" + n: x for n, x in zip(STATE_NAMES, variances[12:])})
    c, py = run_both(core, p, 300, h)
    assert np.array_equal(bits(c), bits(py))


def dryden_tolerance(py, p):
    """1e-12 of each d entry's scale: scale * drag * sigma (its stationary standard deviation)."""
    v = defaults(DisturbanceGenerator)
    v.update(p)
    s = [abs(v["scale"]) * v["drag_" + a] * v["dryden_sigma_" + a] for a in AXES]
    return 1e-12 * np.array(s + [0.0] * 3 + [0.0] * 24)


@pytest.mark.unit
@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sigma=st.lists(st.just(0.0) | st.floats(1e-6, 5.0), min_size=3, max_size=3),
       length=st.lists(st.floats(0.5, 500.0), min_size=3, max_size=3),
       airspeed=st.floats(0.1, 50.0), scale=st.floats(-10.0, 10.0),
       drag=st.lists(st.floats(1e-4, 1.0), min_size=3, max_size=3),
       seed=st.integers(0, 2**31 - 1), h=st.sampled_from([0.01, 0.001, 0.05, 0.5]))
def test_dryden_within_1e12(core, sigma, length, airspeed, scale, drag, seed, h):
    """Dryden: the C core's closed-form discretisation against scipy's expm (Van Loan) and
    solve_continuous_lyapunov: every d within 1e-12 of its scale at every step; the noise
    w, v bit-identical. Steps up to the filters' time constant (h <= T = L/V; 0.01 s flight
    values give h/T <= 0.05): beyond, scipy's normwise-accurate expm loses relative accuracy in
    the small entries (3.6e-13 in chol(Qd) at h/T = 14 against 60 digits), so there the C core
    is checked against 60-digit arithmetic instead (test_dryden_discretisation_exact)."""
    assume(all(h <= L / airspeed for L in length))
    p = {"profile": "dryden", "scale": scale, "seed": seed, "dryden_airspeed": airspeed}
    p.update({"dryden_sigma_" + a: x for a, x in zip(AXES, sigma)})
    p.update({"dryden_length_" + a: x for a, x in zip(AXES, length)})
    p.update({"drag_" + a: x for a, x in zip(AXES, drag)})
    c, py = run_both(core, p, 400, h)
    tol = dryden_tolerance(py, p)
    assert np.all(np.abs(c - py) <= tol), np.max(np.abs(c - py)[:, :3] / np.maximum(tol[:3], 1e-300))
    assert np.array_equal(bits(c[:, 3:]), bits(py[:, 3:]))


def exact_discretisation(sigma, T, h, second_order):
    """(Ad, chol(Qd)) of a Dryden shaping filter in decimal arithmetic, by the integrals of
    exp(A s) B (independent of the C code's formulas and of scipy). Qd_12 = I_1 - a I_2 cancels
    about 2h/T / ln 10 digits, so the precision is 60 digits beyond that."""
    from decimal import Decimal, localcontext
    with localcontext() as ctx:
        ctx.prec = 60 + int(2.0 * h / T / math.log(10.0))
        T, h, sigma = Decimal(T), Decimal(h), Decimal(sigma)
        a = 1 / T
        b = 2 * a
        e, e2 = (-a * h).exp(), (-b * h).exp()
        if not second_order:
            q = sigma * sigma * 2 / T * (1 - e2) / b
            return [float(e)], [float(q.sqrt())]
        # I_k = integral_0^h s^k e^(-b s) ds, by parts
        i0 = (1 - e2) / b
        i1 = (i0 - h * e2) / b
        i2 = (2 * i1 - h * h * e2) / b
        q11, q12, q22 = i2, i1 - a * i2, i0 - 2 * a * i1 + a * a * i2
        l11 = q11.sqrt()
        l21 = q12 / l11
        l22 = (q22 - l21 * l21).sqrt()
        ad = [e * (1 + h / T), e * h, -e * h / (T * T), e * (T - h) / T]
        return [float(x) for x in ad], [float(l11), 0.0, float(l21), float(l22)]


@pytest.mark.unit
@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(length=st.floats(0.01, 1e4), airspeed=st.floats(0.01, 100.0), h=st.floats(1e-4, 2.0),
       sigma=st.floats(1e-3, 10.0))
def test_dryden_discretisation_exact(core, length, airspeed, h, sigma):
    """Ad and chol(Qd) of every axis within 1e-14 relative of exact arithmetic, times the
    condition number 1 + 2h/T of exp(-2h/T) (the last-bit rounding of h/T in doubles alone
    gives a relative error of about (2h/T) 1.1e-16), for step to time-constant ratios h/T from
    1e-8 to 2e4 (the series/closed-form switch included). Entries that underflow the normal
    double range (e^(-2h/T) below 1e-308 at large h/T) keep only absolute precision: 1e-300."""
    values = {"profile": "dryden", "dryden_airspeed": airspeed}
    values.update({"dryden_length_" + a: length for a in AXES})
    values.update({"dryden_sigma_" + a: sigma for a in AXES})
    m = core.new(c_params(values))
    core.step(m, 0.0, h)
    model = Model.from_buffer(m)
    assert model.disc_h == h
    T = length / airspeed
    ad, lq = exact_discretisation(sigma, T, h, False)
    got = [(model.ad_u, ad[0]), (model.lq_u, lq[0])]
    for axis in ("v", "w"):
        ad, lq = exact_discretisation(1.0, T, h, True)
        got += list(zip(getattr(model, "ad_" + axis), ad)) + list(zip(getattr(model, "lq_" + axis), lq))
    for c_value, exact in got:
        tol = 1e-14 * (1.0 + 2.0 * h / T) * abs(exact) + 1e-300
        assert abs(c_value - exact) <= tol, (c_value, exact, h / T)


@pytest.mark.unit
def test_dryden_default_long_run(core):
    """Default Dryden turbulence, 63 s at 0.01 s: within 1e-12 of the scale, the measured
    worst error reported."""
    p = {"profile": "dryden", "seed": 3}
    c, py = run_both(core, p, 6300)
    tol = dryden_tolerance(py, p)
    err = np.abs(c - py)[:, :3] / tol[:3] * 1e-12
    print(f"Dryden default 63 s: max |C - Python| / (scale drag sigma) = {err.max():.3g}")
    assert np.all(np.abs(c - py) <= tol)
    assert np.any(c[:, :3] != 0.0)


# ---------------------------------------------------------------- FMU state and checks
@pytest.mark.unit
@pytest.mark.parametrize("profile", ["paper", "dryden", "gust"])
def test_state_byte_copy_replays(core, profile):
    """Copying the struct (the FMU state) and restoring it replays the same outputs."""
    m = core.new(c_params({"profile": profile, "seed": 11, "onset": 0.2}))
    t = 0.0
    for _ in range(50):
        core.step(m, t, H)
        t += H
    saved, t_saved = core.copy_state(m), t
    first = []
    for _ in range(80):
        core.step(m, t, H)
        t += H
        first.append(core.outputs(m, t))
    ctypes.memmove(m, saved, core.size)
    t = t_saved
    again = []
    for _ in range(80):
        core.step(m, t, H)
        t += H
        again.append(core.outputs(m, t))
    assert np.array_equal(bits(np.array(first)), bits(np.array(again)))


@pytest.mark.unit
@pytest.mark.parametrize("name, value, extra", [
    ("Q_vx", -1.0, {}), ("R_psi_dot", math.nan, {}), ("Q_theta", math.inf, {}),
    ("gust_rise_time", 0.0, {"profile": "gust"}), ("dryden_airspeed", 0.0, {"profile": "dryden"}),
    ("dryden_length_y", -2.0, {"profile": "dryden"}), ("dryden_sigma_z", -0.1, {"profile": "dryden"}),
    ("seed", -1, {}), ("scale", math.nan, {}), ("onset", math.inf, {}), ("d_theta_value", math.nan, {}),
])
def test_invalid_parameter_named(core, name, value, extra):
    p = c_params(extra)
    field = {"Q_vx": ("Q", 1), "R_psi_dot": ("R", 11), "Q_theta": ("Q", 8),
             "dryden_length_y": ("dryden_length", 1), "dryden_sigma_z": ("dryden_sigma", 2),
             "d_theta_value": ("value", 4)}.get(name)
    if field:
        getattr(p, field[0])[field[1]] = value
    else:
        setattr(p, name, value)
    rc, msg = core.check(p)
    assert rc != 0 and f"'{name}'" in msg, msg


@pytest.mark.unit
@pytest.mark.parametrize("name, code", [("profile", 0), ("profile", 7), ("gust_shape", 3)])
def test_invalid_choice_code_named(core, name, code):
    p = c_params({})
    setattr(p, name, code)
    rc, msg = core.check(p)
    assert rc != 0 and f"'{name}'" in msg, msg


@pytest.mark.unit
def test_declared_defaults_accepted(core):
    assert core.check(c_params({})) == (0, "")
    assert core.check(c_params({"profile": "dryden"})) == (0, "")


@pytest.mark.unit
@pytest.mark.parametrize("cc", STRICT_COMPILERS or [pytest.param("cc", marks=pytest.mark.skip(
    reason="no C compiler"))])
def test_builds_as_strict_c99(cc):
    """The core is plain C99: no warning with -Wall -Wextra -Wpedantic (native and win64)."""
    rc, messages = compile_strict(SOURCES, cc)
    assert rc == 0 and not messages.strip(), messages


@pytest.mark.unit
def test_reset_is_a_fresh_init(core):
    """init on a used struct (an FMU reset) gives exactly the outputs of a fresh one."""
    p = c_params({"profile": "dryden", "seed": 5})
    used = core.new(p)
    for k in range(300):
        core.step(used, k * H, H)
    core._init(used, ctypes.byref(p))
    fresh = core.new(p)
    for k in range(100):
        assert core.outputs(used, k * H) == core.outputs(fresh, k * H)
        core.step(used, k * H, H)
        core.step(fresh, k * H, H)
