"""DisturbanceGenerator: profiles, scale, onset, gust shape, Dryden PSD, noise statistics and
reproducibility; core model and the built FMU (fmpy FMU2Slave, steps of 0.01 s)."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from scipy.signal import welch

from quadrotor_cosim.components.common.interface import (
    DISTURBANCE_NAMES, MEASUREMENT_NOISE_NAMES, PROCESS_NOISE_NAMES, STATE_NAMES,
)
from quadrotor_cosim.components.disturbance.model import (
    DRAG_RATIO_DEFAULT, PAPER_VARIANCES,
    DisturbanceProfile, DrydenTurbulence, NoiseSource, dryden_autocorrelation, dryden_psd,
    mil_low_altitude, noise_generators,
)
from helpers import Instance
from quadrotor_cosim.system.build.library import ensure_built

H = 0.01
TIMES = (0.0, 0.01, 0.37, 1.0, 2.5, math.pi / 2, 5.5, 10.0, 31.41)


def paper_formula(t):
    """Sec 4.2 as printed: d_phi = d_theta = 0.4, d_psi = 0.4 sin t, d_x = d_y = 0.1 sin t,
    d_z = 0.1 cos t."""
    return (0.1 * math.sin(t), 0.1 * math.sin(t), 0.1 * math.cos(t), 0.4, 0.4, 0.4 * math.sin(t))


# ---------------------------------------------------------------- FMU helpers
@pytest.fixture(scope="module")
def fmu_path():
    return str(ensure_built(["DisturbanceGenerator"])["DisturbanceGenerator"])


class Fmu(Instance):
    """An initialised DisturbanceGenerator instance (tests/helpers.py)."""

    def __init__(self, path, **params):
        super().__init__(path, "dist", params)

    def get(self, names):
        return self.get_real(names)

    def step(self):
        super().step(H)   # the base sets its time to current_time + step_size


def run_fmu(path, n, names, **params):
    """Outputs at t_0 .. t_n and the times (FMU time after each doStep)."""
    fmu = Fmu(path, **params)
    times, rows = [fmu.t], [fmu.get(names)]
    for _ in range(n):
        fmu.step()
        times.append(fmu.t)
        rows.append(fmu.get(names))
    fmu.close()
    return times, rows


W_NAMES = list(PROCESS_NOISE_NAMES)
V_NAMES = list(MEASUREMENT_NOISE_NAMES)


# ---------------------------------------------------------------- interface
@pytest.mark.unit
def test_state_order_is_the_plant_contract():
    from quadrotor_cosim.components.plant.model import DISTURBANCE_NAMES as PLANT_D, STATE_NAMES as PLANT_S
    assert STATE_NAMES == PLANT_S
    assert DISTURBANCE_NAMES == PLANT_D


@pytest.mark.fmu
def test_fmu_validates(fmu_path):
    assert validate_fmu(fmu_path) == []


@pytest.mark.fmu
def test_fmu_has_no_inputs_and_declared_outputs(fmu_path):
    md = read_model_description(fmu_path)
    assert not [v for v in md.modelVariables if v.causality == "input"]
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outs == list(DISTURBANCE_NAMES) + W_NAMES + V_NAMES
    assert all(not u.dependencies for u in md.outputs)


@pytest.mark.unit
def test_default_variances_are_sec41_literal_order():
    expected = [1e-6 * c for c in (0.1, 1, 0.01, 0.1, 0.01, 0.1, 1, 10, 1, 10, 1, 10)]
    assert list(PAPER_VARIANCES) == expected


# ---------------------------------------------------------------- profiles (core)
@pytest.mark.unit
def test_none_profile_is_zero():
    p = DisturbanceProfile("none", scale=4.0)
    assert all(p.at(t) == (0.0,) * 6 for t in TIMES)


@pytest.mark.unit
def test_paper_profile_core():
    p = DisturbanceProfile("paper")
    for t in TIMES:
        assert p.at(t) == pytest.approx(paper_formula(t), rel=1e-15, abs=0.0)
    assert p.at(math.pi / 2)[0] == pytest.approx(0.1, rel=1e-15)
    assert p.at(0.0)[2] == 0.1


@pytest.mark.unit
def test_constant_and_step_profiles_core():
    vals = (0.3, -0.2, 0.05, 0.4, -0.4, 0.1)
    c = DisturbanceProfile("constant", values=vals)
    for t in TIMES:
        assert c.at(t) == vals
    s = DisturbanceProfile("step", values=vals, onset=2.0)
    assert s.at(0.0) == (0.0,) * 6
    assert s.at(1.99) == (0.0,) * 6
    assert s.at(2.0) == vals
    assert s.at(7.3) == vals


@pytest.mark.unit
def test_onset_gates_every_profile():
    for prof in ("paper", "constant", "gust"):
        p = DisturbanceProfile(prof, onset=1.5, values=(1.0,) * 6, gust_amplitude=(3.0, 2.0, 1.0),
                               gust_rise_time=0.5)
        for t in (0.0, 0.5, 1.49):
            assert p.at(t) == (0.0,) * 6, prof
        assert any(x != 0.0 for x in p.at(1.9)), prof


@pytest.mark.unit
@pytest.mark.parametrize("prof", ["paper", "constant", "step", "gust", "dryden"])
def test_scale_multiplies_exactly(prof):
    kw = dict(values=(0.3, -0.2, 0.05, 0.4, -0.4, 0.1), gust_amplitude=(3.0, -2.0, 1.5),
              gust_rise_time=0.7, gust_shape="pulse", onset=0.2)
    one = DisturbanceProfile(prof, scale=1.0, **kw)
    four = DisturbanceProfile(prof, scale=4.0, **kw)
    odd = DisturbanceProfile(prof, scale=2.7, **kw)
    wind = (1.3, -0.4, 0.25)
    nonzero = 0
    for t in TIMES + (0.3, 0.55, 0.9, 1.2):
        a = one.at(t, wind)
        b = four.at(t, wind)
        assert b == tuple(4.0 * x for x in a)  # bitwise: 4x is exact in binary floating point
        if t >= 0.2:
            assert odd.at(t, wind) == tuple(2.7 * x for x in one.base(t, wind))
            assert a == one.base(t, wind)
            nonzero += any(a)
        else:
            assert odd.at(t, wind) == (0.0,) * 6
    assert nonzero >= 5


@pytest.mark.unit
def test_gust_ramp_shape_mil_f_8785c():
    t0, tm, V = 1.0, 0.8, (4.0, -2.0, 1.0)
    p = DisturbanceProfile("gust", onset=t0, gust_amplitude=V, gust_rise_time=tm, gust_shape="ramp")
    k = DRAG_RATIO_DEFAULT
    peak = tuple(ki * vi for ki, vi in zip(k, V))
    assert p.at(t0) == (0.0,) * 6
    half = p.at(t0 + tm / 2)
    for i in range(3):
        assert half[i] == pytest.approx(0.5 * peak[i], rel=1e-12)
    top = p.at(t0 + tm)
    for i in range(3):
        assert top[i] == pytest.approx(peak[i], rel=1e-15)
    # held at V_m after the rise, rotational axes untouched
    for t in (t0 + tm + 0.01, t0 + 3 * tm, 100.0):
        d = p.at(t)
        assert d[:3] == pytest.approx(peak, rel=1e-15) and d[3:] == (0.0, 0.0, 0.0)
    # monotone rise, first reaches the peak at t0 + tm (grid 1 ms)
    ts = np.arange(0.0, t0 + 2 * tm, 0.001)
    dx = np.array([p.at(t)[0] for t in ts])
    assert np.all(np.diff(dx) >= 0.0)
    first = ts[np.argmax(dx >= peak[0] * (1 - 1e-12))]
    assert first == pytest.approx(t0 + tm, abs=1.5e-3)


@pytest.mark.unit
def test_gust_pulse_shape_full_one_minus_cosine():
    t0, tm, V = 0.5, 1.2, (3.0, 0.0, -1.0)
    p = DisturbanceProfile("gust", onset=t0, gust_amplitude=V, gust_rise_time=tm, gust_shape="pulse")
    ts = np.arange(0.0, 6.0, 0.001)
    dx = np.array([p.at(t)[0] for t in ts])
    peak = DRAG_RATIO_DEFAULT[0] * 3.0
    assert dx.max() == pytest.approx(peak, rel=1e-9)
    assert ts[np.argmax(dx)] == pytest.approx(t0 + tm, abs=1e-3)
    nz = ts[dx > 0.0]
    assert nz.min() == pytest.approx(t0, abs=1.5e-3)       # starts at onset
    assert nz.max() == pytest.approx(t0 + 2 * tm, abs=1.5e-3)  # lasts 2 t_m
    assert np.all(dx[ts > t0 + 2 * tm + 1e-9] == 0.0)
    # symmetric about the peak
    for tau in (0.1, 0.4, 0.9):
        assert p.at(t0 + tm - tau)[0] == pytest.approx(p.at(t0 + tm + tau)[0], rel=1e-9)
    assert all(np.array([p.at(t)[1] for t in ts]) == 0.0)
    assert min(p.at(t)[2] for t in ts) == pytest.approx(DRAG_RATIO_DEFAULT[2] * -1.0, rel=1e-9)


@pytest.mark.unit
def test_gust_default_drag_ratio_is_table1():
    assert DRAG_RATIO_DEFAULT == (5.56e-4 / 0.486, 5.56e-4 / 0.486, 6.35e-4 / 0.486)


# ---------------------------------------------------------------- Dryden
@pytest.mark.unit
def test_mil_low_altitude_parameters():
    (su, sv, sw), (lu, lv, lw) = mil_low_altitude(10.0, 7.0)
    h = 10.0 / 0.3048
    assert lw == pytest.approx(10.0)
    assert lu == lv == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert sw == pytest.approx(0.7)
    assert su == sv == pytest.approx(0.7 / (0.177 + 0.000823 * h) ** 0.4)


@pytest.mark.unit
def test_dryden_psd_form_integrates_to_variance():
    om = np.linspace(0.0, 2e4, 2_000_001)
    for c in ("u", "v"):
        phi = dryden_psd(om, 1.7, 4.0, 10.0, c)
        # tail of both forms ~ 1/om^2: add the analytic remainder
        tail = phi[-1] * om[-1]
        assert np.trapezoid(phi, om) + tail == pytest.approx(1.7 ** 2, rel=1e-4)


def _discrete_psd(f, sigma, L, V, comp, h):
    """Exact one-sided PSD [per Hz] of the sampled process from its correlation function."""
    K = int(80 * L / V / h) + 1
    k = np.arange(1, K)
    R0 = float(dryden_autocorrelation(0.0, sigma, L, V, comp))
    Rk = dryden_autocorrelation(k * h, sigma, L, V, comp)
    return 2.0 * h * (R0 + 2.0 * np.cos(2.0 * np.pi * np.outer(f, k) * h) @ Rk)


@pytest.mark.unit
@pytest.mark.slow
def test_dryden_psd_matches_analytic_form():
    """Welch PSD (Hann, 1024 samples, 2e5 steps: ~390 averaged segments) averaged over 7 bands
    of at least 8 bins each, against (a) the exact PSD of the sampled Dryden process over
    0.1-49 Hz and (b) the continuous MIL-F-8785C form below 5 Hz (aliasing < 1 % there).
    Per-bin relative standard error is about 1/sqrt(390/2) = 7 %, a band of >= 8 bins about
    3 % or less, so the 10 % bound is > 3 standard errors."""
    sig, L, V = (1.0, 2.0, 0.5), (5.0, 5.0, 3.0), 10.0
    turb = DrydenTurbulence(noise_generators(3)[2], sig, L, V)
    N = 200_000
    out = np.empty((N, 3))
    for k in range(N):
        out[k] = turb.velocity()
        turb.advance(H)
    edges = (0.1, 0.9, 1.8, 3.5, 7.0, 14.0, 28.0, 49.0)
    for i, comp in enumerate("uvw"):
        f, P = welch(out[:, i], fs=1.0 / H, nperseg=1024)
        ref_d = _discrete_psd(f, sig[i], L[i], V, comp, H)
        ref_c = 2.0 * np.pi * dryden_psd(2.0 * np.pi * f, sig[i], L[i], V, comp)
        for a, b in zip(edges[:-1], edges[1:]):
            m = (f >= a) & (f < b)
            assert m.sum() >= 8
            assert P[m].mean() / ref_d[m].mean() == pytest.approx(1.0, abs=0.10), (comp, a, b)
            if b <= 5.0:
                assert P[m].mean() / ref_c[m].mean() == pytest.approx(1.0, abs=0.10), (comp, a, b)


@pytest.mark.unit
@pytest.mark.slow
def test_dryden_is_reproducible_and_starts_stationary():
    a = DrydenTurbulence(noise_generators(9)[2], airspeed=5.0)
    b = DrydenTurbulence(noise_generators(9)[2], airspeed=5.0, block=3)
    for _ in range(50):
        assert a.velocity() == b.velocity()
        a.advance(H)
        b.advance(H)
    # starting values over many seeds have the stationary spread sigma
    sig, L = (1.0, 2.0, 0.5), (5.0, 5.0, 3.0)
    v0 = np.array([DrydenTurbulence(noise_generators(s)[2], sig, L, 10.0).velocity()
                   for s in range(3000)])
    assert v0.std(axis=0) == pytest.approx(sig, rel=0.08)  # 3000 samples: se ~ 1.3 %


# ---------------------------------------------------------------- noise statistics
def _noise_block(n, **kw):
    src = NoiseSource(**kw)
    w = np.empty((n, 12))
    v = np.empty((n, 12))
    for k in range(n):
        w[k] = src.w
        v[k] = src.v
        src.advance()
    return w, v


@pytest.fixture(scope="module")
def long_noise():
    return _noise_block(100_000, seed=2024)


@pytest.mark.unit
def test_noise_covariance_within_3_percent(long_noise):
    """N = 1e5: the relative standard error of a sample variance is sqrt(2/N) = 0.45 %, so 3 %
    is a real check (6.7 standard errors) of the scaling by sqrt(Q), sqrt(R)."""
    w, v = long_noise
    q = np.array(PAPER_VARIANCES)
    for x, var in ((w, q), (v, q)):
        cov = np.cov(x, rowvar=False)
        rel = np.abs(np.diag(cov) / var - 1.0)
        assert rel.max() < 0.03, rel
        # mean zero: |mean| < 4 standard errors
        assert np.all(np.abs(x.mean(axis=0)) < 4.0 * np.sqrt(var / x.shape[0]))


@pytest.mark.unit
@pytest.mark.slow
def test_noise_cross_and_lag_correlations_near_zero(long_noise):
    """Under independence a sample correlation is ~ N(0, 1/N); |r| < 4/sqrt(N) = 0.0126 is a
    4-sigma bound per pair (fixed seed, so the outcome is deterministic)."""
    w, v = long_noise
    N = w.shape[0]
    bound = 4.0 / math.sqrt(N)
    r = np.corrcoef(np.hstack([w, v]), rowvar=False)
    off = r[~np.eye(24, dtype=bool)]
    assert np.abs(off).max() < bound, np.abs(off).max()
    for x in (w, v):  # whiteness: lag-1 autocorrelation per channel
        xs = x - x.mean(axis=0)
        lag1 = (xs[1:] * xs[:-1]).sum(axis=0) / (xs * xs).sum(axis=0)
        assert np.abs(lag1).max() < bound


# ---------------------------------------------------------------- reproducibility
@pytest.mark.unit
def test_same_seed_identical_different_seed_different():
    a = _noise_block(3000, seed=7)
    b = _noise_block(3000, seed=7)
    c = _noise_block(3000, seed=8)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.any(a[0] == c[0]) and not np.any(a[1] == c[1])


@pytest.mark.unit
def test_sequence_independent_of_block_size():
    ref = _noise_block(2500, seed=11)
    for block in (1, 7, 1000, 4096):
        other = _noise_block(2500, seed=11, block=block)
        assert np.array_equal(ref[0], other[0]) and np.array_equal(ref[1], other[1]), block


@pytest.mark.unit
def test_changing_R_leaves_w_unchanged_and_Q_only_rescales():
    base_w, base_v = _noise_block(2000, seed=5)
    R2 = [4.0 * r for r in PAPER_VARIANCES]
    w2, v2 = _noise_block(2000, seed=5, R=R2)
    assert np.array_equal(w2, base_w)
    assert np.array_equal(v2, 2.0 * base_v)  # sqrt(4 R) = 2 sqrt(R) exactly
    Q3 = [9.0 * q for q in PAPER_VARIANCES]
    w3, v3 = _noise_block(2000, seed=5, Q=Q3)
    assert np.array_equal(v3, base_v)
    assert np.allclose(w3, 3.0 * base_w, rtol=1e-15, atol=0.0)
    Qx = list(PAPER_VARIANCES)
    Qx[4] = 0.5
    w4, _ = _noise_block(2000, seed=5, Q=Qx)
    keep = [i for i in range(12) if i != 4]
    assert np.array_equal(w4[:, keep], base_w[:, keep])


@pytest.mark.unit
def test_noise_switches():
    base_w, base_v = _noise_block(500, seed=5)
    w, v = _noise_block(500, seed=5, process=False)
    assert not w.any() and np.array_equal(v, base_v)
    w, v = _noise_block(500, seed=5, measurement=False)
    assert not v.any() and np.array_equal(w, base_w)


def _hex(x):
    return struct.pack(">d", x).hex()


@pytest.mark.unit
def test_golden_values_pin_the_stream():
    """Standard normals of seed 12345 (Q = R = 1), step 0 and 1500 (second block). A failure
    means the stream changed (numpy's PCG64/ziggurat or SeedSequence): runs are no longer
    reproducible against earlier results."""
    src = NoiseSource(seed=12345, Q=[1.0] * 12, R=[1.0] * 12)
    got0 = (_hex(src.w[0]), _hex(src.w[11]), _hex(src.v[0]), _hex(src.v[11]))
    for _ in range(1500):
        src.advance()
    got1 = (_hex(src.w[3]), _hex(src.v[7]))
    assert (got0, got1) == GOLDEN


GOLDEN = (("3ffc99ae5861f90b", "bff1d50e74d69eb6", "bf97d2310cad0c8d", "bffe981027aa4860"),
          ("3ff1825ff1e95f84", "bfc3dca3da1d982a"))  # numpy 2.4.6


# ---------------------------------------------------------------- FMU
@pytest.mark.fmu
def test_fmu_paper_profile_and_scale(fmu_path):
    n = 700
    times, rows = run_fmu(fmu_path, n, list(DISTURBANCE_NAMES), profile="paper")
    _, rows4 = run_fmu(fmu_path, n, list(DISTURBANCE_NAMES), profile="paper", scale=4.0)
    for t, d, d4 in zip(times, rows, rows4):
        assert tuple(d) == pytest.approx(paper_formula(t), rel=1e-15, abs=0.0)
        assert d4 == [4.0 * x for x in d]
    assert times[-1] == pytest.approx(7.0, abs=1e-9)


@pytest.mark.fmu
def test_fmu_constant_step_onset(fmu_path):
    vals = dict(d_x_value=0.3, d_y_value=-0.2, d_z_value=0.05,
                d_phi_value=0.4, d_theta_value=-0.4, d_psi_value=0.1)
    vec = [vals[n + "_value"] for n in DISTURBANCE_NAMES]
    times, rows = run_fmu(fmu_path, 300, list(DISTURBANCE_NAMES), profile="step",
                          onset=1.5, **vals)
    for t, d in zip(times, rows):
        assert d == (vec if t >= 1.5 - 1e-9 else [0.0] * 6), t
    assert sum(1 for t in times if t >= 1.5 - 1e-9) == 151  # from t = 1.50 on
    times, rows = run_fmu(fmu_path, 50, list(DISTURBANCE_NAMES), profile="constant", **vals)
    assert all(d == vec for d in rows)
    _, rows = run_fmu(fmu_path, 50, list(DISTURBANCE_NAMES), profile="none")
    assert all(d == [0.0] * 6 for d in rows)


@pytest.mark.fmu
def test_fmu_gust_matches_core(fmu_path):
    par = dict(profile="gust", onset=0.5, gust_x=5.0, gust_y=-3.0, gust_z=2.0,
               gust_rise_time=0.6, gust_shape="pulse", drag_x=0.3, drag_y=0.2, drag_z=0.4)
    times, rows = run_fmu(fmu_path, 250, list(DISTURBANCE_NAMES), **par)
    core = DisturbanceProfile("gust", onset=0.5, gust_amplitude=(5.0, -3.0, 2.0), gust_rise_time=0.6,
                              gust_shape="pulse", drag_ratio=(0.3, 0.2, 0.4))
    for t, d in zip(times, rows):
        assert tuple(d) == core.at(t)
    k = int(np.argmax([d[0] for d in rows]))
    assert rows[k][0] == pytest.approx(0.3 * 5.0, rel=1e-12)
    assert times[k] == pytest.approx(1.1, abs=1e-9)


@pytest.mark.fmu
def test_fmu_dryden_matches_core(fmu_path):
    par = dict(profile="dryden", seed=42, dryden_airspeed=8.0, drag_x=0.3, drag_y=0.3, drag_z=0.3,
               scale=2.0)
    times, rows = run_fmu(fmu_path, 300, list(DISTURBANCE_NAMES), **par)
    from quadrotor_cosim.components.disturbance.model import DRYDEN_LENGTH_DEFAULT, DRYDEN_SIGMA_DEFAULT
    turb = DrydenTurbulence(noise_generators(42)[2], DRYDEN_SIGMA_DEFAULT, DRYDEN_LENGTH_DEFAULT, 8.0)
    prof = DisturbanceProfile("dryden", scale=2.0, drag_ratio=(0.3, 0.3, 0.3))
    for t, d in zip(times, rows):
        assert tuple(d) == prof.at(t, turb.velocity())
        turb.advance(H)
    assert np.std([d[0] for d in rows]) > 0.0


@pytest.mark.fmu
def test_fmu_noise_equals_core_and_ignores_reads(fmu_path):
    n = 1500  # crosses a block boundary (1024)
    names = W_NAMES + V_NAMES
    R = {"R_" + s: 3e-6 for s in STATE_NAMES}
    fmu = Fmu(fmu_path, seed=99, **R)
    core = NoiseSource(seed=99, R=[3e-6] * 12)
    for k in range(n + 1):
        if k % 3 == 0:          # not read at every step ...
            got = fmu.get(names)
            assert got == list(core.w) + list(core.v), k
        if k % 5 == 0:          # ... and sometimes read twice
            assert fmu.get(names) == list(core.w) + list(core.v)
        if k < n:
            fmu.step()
            core.advance()
    fmu.close()


@pytest.mark.fmu
def test_fmu_noise_switch_and_seed(fmu_path):
    _, rows = run_fmu(fmu_path, 20, W_NAMES + V_NAMES, seed=3, process_noise=False)
    assert all(r[:12] == [0.0] * 12 and any(r[12:]) for r in rows)
    _, a = run_fmu(fmu_path, 20, W_NAMES, seed=3)
    _, b = run_fmu(fmu_path, 20, W_NAMES, seed=3)
    _, c = run_fmu(fmu_path, 20, W_NAMES, seed=4)
    assert a == b and a != c


@pytest.mark.fmu
def test_fmu_rejects_bad_profile(fmu_path):
    """Through a real master: an Enumeration item is checked before anything is instantiated
    (issue 16), with a message naming the parameter."""
    from quadrotor_cosim.system.engine import ComponentConfig, ConfigurationError, Master
    with pytest.raises(ConfigurationError, match=r"parameter 'profile' = 'hurricane' is not one of"):
        Master([ComponentConfig("dist", fmu_path, {"profile": "hurricane"})], []).run(0.02, lambda r: None)


@pytest.mark.fmu
def test_fmu_state_restore_replays_the_same_noise(fmu_path):
    fmu = Fmu(fmu_path, seed=21, profile="dryden")
    names = list(DISTURBANCE_NAMES) + W_NAMES + V_NAMES
    for _ in range(1020):
        fmu.step()
    state = fmu.fmu.getFMUstate()
    t_saved = fmu.t
    first = []
    for _ in range(10):  # crosses the 1024-row block boundary
        fmu.step()
        first.append(fmu.get(names))
    fmu.fmu.setFMUstate(state)
    fmu.t = t_saved
    again = []
    for _ in range(10):
        fmu.step()
        again.append(fmu.get(names))
    fmu.fmu.freeFMUstate(state)
    fmu.close()
    assert again == first
