"""Kalman filter and ASIF (components/filter): core, full-form agreement, FMUs."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from helpers import Instance, description

import json
from pathlib import Path

from quadrotor_cosim.components.common.interface import ACC_CMD_NAMES as ACC_NAMES, STATE_NAMES
from quadrotor_cosim.components.filter.model import (
    GAMMA_DEFAULT, N, Q_DEFAULT, R_DEFAULT, RULES, WINDOW_DEFAULT, WINDOW_MAX,
    DiagonalFilter, fixed_boundary, full_predict, full_update, gaussian_two_sided_tail,
    riccati_steady_state,
)

DT = 0.01
FIXTURES = Path(__file__).parent / "fixtures"
# Table 3 covariances (docs/filter.md candidate B), the scenarios' Q = R
Q_TABLE3 = (1e-6, 1e-5, 1e-6, 1e-5, 1e-6, 1e-5, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6)


def scalar_channel_filter(q, r, adaptive=False, p0=1.0, **kw):
    """A 12-channel filter with the same (q, r) on every channel."""
    return DiagonalFilter((q,) * N, (r,) * N, (0.0,) * N, (p0,) * N, adaptive=adaptive, **kw)


def nominal_run(Q, R, steps, seed, acc_scale=0.3):
    """Truth x_{k+1} = x_k + dt u_k + w_k with the filter's own model; z = x + v."""
    rng = random.Random(seed)
    x = [0.0] * N
    for _ in range(steps):
        acc = [rng.gauss(0.0, acc_scale) for _ in range(6)]
        z = [a + rng.gauss(0.0, math.sqrt(r)) for a, r in zip(x, R)]
        yield x, z, acc
        u = (x[1], acc[0], x[3], acc[1], x[5], acc[2], x[7], acc[3], x[9], acc[4], x[11], acc[5])
        x = [a + DT * b + rng.gauss(0.0, math.sqrt(q)) for a, b, q in zip(x, u, Q)]


@pytest.mark.unit
def test_state_names_match_plant():
    from quadrotor_cosim.components.plant.model import STATE_NAMES as PLANT_NAMES
    assert STATE_NAMES == PLANT_NAMES


@pytest.mark.unit
@pytest.mark.parametrize("q,r", [(1e-6, 1e-6), (1e-5, 1e-7), (2e-8, 3e-6), (1.0, 0.25)])
def test_kf_steady_state_equals_riccati(q, r):
    p_prior, k_ss, p_post = riccati_steady_state(q, r)
    f = scalar_channel_filter(q, r, p0=1e3 * r)
    rng = random.Random(1)
    post = None
    for _ in range(3000):
        post = f.step([rng.gauss(0, 1) for _ in range(N)], [0.0] * 6, DT)
    for i in range(N):
        assert post.gain[i] == pytest.approx(k_ss, rel=1e-9, abs=0)
        assert post.P[i] == pytest.approx(p_post, rel=1e-9, abs=0)
        assert f.P[i] == pytest.approx(p_prior, rel=1e-9, abs=0)
    # the Riccati fixed point itself: P- = P+ + q, P+ = (1-K)^2 P- + K^2 r
    assert p_prior == pytest.approx(p_post + q, rel=1e-12)
    assert p_post == pytest.approx((1 - k_ss) ** 2 * p_prior + k_ss ** 2 * r, rel=1e-12)


@pytest.mark.unit
def test_kf_error_variance_matches_riccati_monte_carlo():
    """Empirical error variance of the KF on a random walk = closed form (sampling tolerance)."""
    q = r = 1e-6
    _, _, p_post = riccati_steady_state(q, r)
    f = scalar_channel_filter(q, r, p0=r)
    Q = R = (q,) * N
    err2 = 0.0
    n = 0
    for k, (x, z, acc) in enumerate(nominal_run(Q, R, 20000, seed=3)):
        post = f.step(z, acc, DT)
        if k >= 200:
            err2 += sum((a - b) ** 2 for a, b in zip(post.x, x))
            n += N
    # 0.786 sigma for q = r (notes section 2)
    assert math.sqrt(p_post / r) == pytest.approx(math.sqrt((math.sqrt(5) - 1) / 2), rel=1e-12)
    # 2.4e5 correlated samples: relative standard error of the variance is about 0.5 %;
    # 3 % is 6 standard errors
    assert err2 / n == pytest.approx(p_post, rel=0.03)


@pytest.mark.unit
@pytest.mark.parametrize("adaptive,rule", [(False, "variable_boundary"), (True, "variable_boundary"),
                                           (True, "switching")])
def test_diagonal_core_equals_full_matrix_form(adaptive, rule):
    """Decoupling: the scalar core equals the 12x12 form of eq 49-57 (KF and both ASIF rules)."""
    rng = random.Random(7)
    Q = [rng.uniform(1e-8, 1e-5) for _ in range(N)]
    R = [rng.uniform(1e-8, 1e-5) for _ in range(N)]
    P0 = [rng.uniform(1e-7, 1e-4) for _ in range(N)]
    f = DiagonalFilter(Q, R, [0.0] * N, P0, adaptive=adaptive, rule=rule)
    xf, Pf = np.zeros(N), np.diag(P0)
    vbl = adaptive and rule == "variable_boundary"
    above_kf = 0
    for k, (x, z, acc) in enumerate(nominal_run(Q, R, 400, seed=11)):
        if k % 50 == 25:   # an outlier on one channel so the ASIF's gain rises sometimes
            z = list(z)
            z[k % N] += 50 * math.sqrt(R[k % N] + Pf[k % N, k % N])
        if k % 50 == 40:   # a moderate one: between the KF's boundary and the fixed one
            z = list(z)
            z[k % N] += 8 * math.sqrt(R[k % N] + Pf[k % N, k % N])
        post = f.update(z)
        xp, Pp, K, e, S = full_update(xf, Pf, z, np.diag(R), adaptive=adaptive,
                                      switched=post.switched if rule == "switching" else None,
                                      rho_fixed=f.rho_fixed if vbl else None)
        assert np.allclose(np.diag(K), post.gain, rtol=1e-12, atol=0)
        assert np.allclose(xp, post.x, rtol=1e-12, atol=1e-15)
        assert np.allclose(np.diag(Pp), post.P, rtol=1e-12, atol=0)
        off = Pp - np.diag(np.diag(Pp))
        assert np.all(off == 0.0)   # P stays diagonal
        kf_gain = np.diag(Pf) / (np.diag(Pf) + np.asarray(R))
        above_kf += int(np.sum(np.diag(K) > kf_gain * (1 + 1e-9)))
        f.predict(post, acc, DT)
        xf, Pf = full_predict(xp, Pp, acc, DT, np.diag(Q))
        assert np.allclose(xf, f.x, rtol=1e-12, atol=1e-15)
        assert np.allclose(np.diag(Pf), f.P, rtol=1e-12, atol=0)
    if adaptive:   # the comparison covered steps where the gain is above the KF's
        assert sum(f.switch_count) >= 1 and above_kf == sum(f.switch_count)
    else:
        assert above_kf == 0


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("rule", RULES)
def test_asif_equals_kf_on_nominal_run(rule):
    """Innovations consistent with S: the ASIF is the KF on every step (both rules)."""
    for Q in (Q_DEFAULT, Q_TABLE3):
        R = Q
        kf = DiagonalFilter(Q, R, [0.0] * N, R, adaptive=False)
        asif = DiagonalFilter(Q, R, [0.0] * N, R, adaptive=True, rule=rule)
        worst_nu = 0.0
        steps = 6300
        for x, z, acc in nominal_run(Q, R, steps, seed=5):
            pk = kf.step(z, acc, DT)
            pa = asif.step(z, acc, DT)
            worst_nu = max(worst_nu, max(abs(v) for v in pa.nis))
            if rule == "variable_boundary":   # the gain is the KF's expression: bit-identical
                assert pa.x == pk.x and pa.gain == pk.gain and pa.P == pk.P
            else:
                for i in range(N):
                    assert abs(pa.x[i] - pk.x[i]) <= 1e-12
                    assert abs(pa.gain[i] - pk.gain[i]) <= 1e-12
                    assert abs(pa.P[i] - pk.P[i]) <= 1e-12 * pk.P[i]
        assert sum(asif.switch_count) == 0
        assert worst_nu > 3.0   # the run does contain ordinary large innovations
    # the false-alarm budget of gamma: 12 channels x 6300 steps (x 2 tests for switching)
    assert 2 * N * steps * gaussian_two_sided_tail(GAMMA_DEFAULT) < 0.01


@pytest.mark.unit
@pytest.mark.parametrize("q,r", [(1e-6, 1e-6), (1e-5, 1e-7), (2e-8, 3e-6)])
def test_variable_boundary_gain_rises_from_kf_to_one(q, r):
    """SVSF-VBL gain: the KF's inside gamma sqrt(S), then |e| / rho_fixed, continuous, <= 1."""
    p_ss, k_ss, _ = riccati_steady_state(q, r)
    f = scalar_channel_filter(q, r, adaptive=True, p0=p_ss)   # at steady state from the start
    kf = scalar_channel_filter(q, r, p0=p_ss)
    s_ss = p_ss + r
    rho_f = fixed_boundary(q, r, GAMMA_DEFAULT)
    assert f.rho_fixed == (rho_f,) * N
    assert k_ss * rho_f == pytest.approx(GAMMA_DEFAULT * math.sqrt(s_ss), rel=1e-14)
    # innovations from 0 to 3 rho_fixed, same on every channel
    mults = [0.0, 0.5, 1.0, 4.0, 0.999 * GAMMA_DEFAULT, 1.001 * GAMMA_DEFAULT,
             2 * GAMMA_DEFAULT, 0.5 * rho_f / math.sqrt(s_ss), 0.999 * rho_f / math.sqrt(s_ss),
             rho_f / math.sqrt(s_ss), 3 * rho_f / math.sqrt(s_ss)]
    mults.sort()
    gains = []
    for m in mults:
        e = m * math.sqrt(s_ss)
        for sign in (1.0, -1.0):
            post = f.update([sign * e] * N)
            pk = kf.update([sign * e] * N)
            g = post.gain[0]
            assert all(v == g for v in post.gain)
            assert k_ss * (1 - 1e-12) <= g <= 1.0           # never below the KF, never above 1
            assert pk.gain[0] == pytest.approx(k_ss, rel=1e-12)
            if m <= 0.999 * GAMMA_DEFAULT:                   # consistent: the KF exactly
                assert post.gain == pk.gain and post.x == pk.x and post.P == pk.P
                assert not any(post.switched)
            elif e < rho_f:                                  # between: the fixed boundary
                assert g == pytest.approx(e / rho_f, rel=1e-14) and g > k_ss
                assert all(post.switched)
                # Joseph form with this gain
                assert post.P[0] == pytest.approx((1 - g) ** 2 * p_ss + g * g * r, rel=1e-14)
            else:                                            # beyond rho_fixed: saturated
                assert g == 1.0 and post.x[0] == sign * e and post.P[0] == r
        gains.append(g)
    assert gains == sorted(gains)                            # monotone in |e|
    # continuity at the departure point: the gain just above it is the KF's to 0.1 %
    i = mults.index(1.001 * GAMMA_DEFAULT)
    assert gains[i] == pytest.approx(k_ss, rel=1.01e-3)


@pytest.mark.unit
def test_fixed_boundary_constants():
    """rho_fixed: its units and limits (docs/filter.md "ASIF constants")."""
    # q = r: K_ss = (sqrt 5 - 1)/2, S_ss = P-_ss + r with P-_ss = r (1 + sqrt 5)/2
    r = 1e-6
    golden = (1 + math.sqrt(5)) / 2
    want = GAMMA_DEFAULT * math.sqrt(r * (golden + 1)) / (golden - 1)
    assert fixed_boundary(r, r, GAMMA_DEFAULT) == pytest.approx(want, rel=1e-12)
    assert want / math.sqrt(r) == pytest.approx(GAMMA_DEFAULT * golden ** 2, rel=1e-12)  # 14.4 sqrt(R)
    # scales with sqrt(R) for a fixed q/r ratio: a length in the state's unit
    assert fixed_boundary(4e-6, 4e-6, 5.5) == pytest.approx(2 * fixed_boundary(1e-6, 1e-6, 5.5),
                                                            rel=1e-12)
    assert fixed_boundary(0.0, 1e-6, 5.5) == math.inf
    f = DiagonalFilter(Q=(0.0,) * N, P0=(0.0,) * N, adaptive=True)
    post = f.update([1.0] * N)
    assert post.gain == (0.0,) * N    # no process noise and P0 = 0: the model is trusted


@pytest.mark.unit
def test_switching_rule_reproduces_previous_model():
    """rule = "switching" is the project's earlier ASIF: same switched channel-steps and
    posteriors as the model before the variable boundary layer (fixture, commit 185afcb)."""
    ref = json.loads((FIXTURES / "filter_switching_reference.json").read_text())
    Q, seq = switching_reference_sequence()
    f = DiagonalFilter(Q, Q, [0.0] * N, Q, adaptive=True, rule="switching")
    switched = []
    posts = {}
    for k, (z, acc) in enumerate(seq):
        post = f.step(z, acc, DT)
        switched += [[k, i] for i in range(N) if post.switched[i]]
        posts[k] = post
    assert switched == ref["switched"] and len(switched) > 20
    for k, x, P in ref["posteriors"]:
        assert posts[k].x == pytest.approx(x, rel=1e-12, abs=1e-18)
        assert posts[k].P == pytest.approx(P, rel=1e-12, abs=0)


def switching_reference_sequence(steps=1500, seed=21):
    """Random walk on the Table 3 covariances + outliers + a ramp bias on phi_dot (the fixture's
    input; the fixture was written by the pre-change model on exactly this sequence)."""
    rng = random.Random(seed)
    Q = list(Q_TABLE3)
    x = [0.0] * N
    out = []
    for k in range(steps):
        acc = [rng.gauss(0.0, 0.3) for _ in range(6)]
        z = [a + rng.gauss(0.0, math.sqrt(q)) for a, q in zip(x, Q)]
        if k % 97 == 13:
            z[k % N] += 40 * math.sqrt(Q[k % N])
        if 600 <= k < 700:
            z[7] += 2.0 * math.sqrt(Q[7]) * (k - 600) / 10
        out.append((z, acc))
        u = (x[1], acc[0], x[3], acc[1], x[5], acc[2], x[7], acc[3], x[9], acc[4], x[11], acc[5])
        x = [a + DT * b + rng.gauss(0.0, math.sqrt(q)) for a, b, q in zip(x, u, Q)]
    return Q, out


@pytest.mark.unit
def test_invalid_parameters_name_the_parameter():
    cases = [(dict(R=(1e-6,) * 3 + (0.0,) + (1e-6,) * 8), "R_vy"),
             (dict(Q=(1e-6,) * 7 + (-1.0,) + (1e-6,) * 4), "Q_phi_dot"),
             (dict(P0=(1e-6,) * 11 + (-1.0,)), "P0_psi_dot"),
             (dict(x0=(0.0,) * 2 + (math.nan,) + (0.0,) * 9), "y_0"),
             (dict(adaptive=True, rule="bogus"), "rule"),
             (dict(adaptive=True, window=WINDOW_MAX + 1), "window"),
             (dict(adaptive=True, gamma=0.0), "gamma")]
    for kw, name in cases:
        with pytest.raises(ValueError, match=name):
            DiagonalFilter(**kw)


@pytest.mark.unit
def test_switching_gain_saturates_beyond_threshold_kf_does_not():
    q, r = 1e-6, 1e-6
    kf = scalar_channel_filter(q, r, p0=r)
    asif = scalar_channel_filter(q, r, adaptive=True, p0=r, rule="switching")
    rng = random.Random(2)
    for _ in range(200):  # settle on consistent innovations (tiny, no switching)
        z = [rng.gauss(0, 0.1 * math.sqrt(r)) for _ in range(N)]
        kf.step(z, [0.0] * 6, DT)
        asif.step(z, [0.0] * 6, DT)
    s = asif.P[0] + r
    k_ss = riccati_steady_state(q, r)[1]
    # single-sample test: innovation just below / just above gamma sqrt(S)
    below = [asif.x[i] + 0.999 * GAMMA_DEFAULT * math.sqrt(s) for i in range(N)]
    above = [asif.x[i] + 1.001 * GAMMA_DEFAULT * math.sqrt(s) for i in range(N)]
    pb, pa, pk = asif.update(below), asif.update(above), kf.update(above)
    assert all(g == pytest.approx(k_ss, rel=1e-9) for g in pb.gain)
    assert all(g == 1.0 for g in pa.gain)
    assert all(a == b for a, b in zip(pa.x, above))        # posterior = measurement (C+ z)
    assert all(p == r for p in pa.P)                        # Joseph form with K = 1: P+ = R
    assert all(g == pytest.approx(k_ss, rel=1e-9) for g in pk.gain)
    # windowed test: a bias of 1.5 sqrt(S) per sample is never caught by the single-sample
    # test, but the window's mean is (1.5 sqrt(20) = 6.7 > gamma)
    f = scalar_channel_filter(q, r, adaptive=True, p0=riccati_steady_state(q, r)[0],
                              rule="switching")
    hit = None
    for k in range(WINDOW_DEFAULT + 5):
        sk = f.P[0] + r
        z = [f.x[i] + 1.5 * math.sqrt(sk) for i in range(N)]
        post = f.update(z)
        assert max(abs(v) for v in post.nis) < GAMMA_DEFAULT
        if post.gain[0] == 1.0 and hit is None:
            hit = k
        f.predict(post, [0.0] * 6, DT)
    expected = math.ceil((GAMMA_DEFAULT / 1.5) ** 2) - 1   # first k with 1.5 sqrt(k+1) > gamma
    assert hit == expected


@pytest.mark.unit
@pytest.mark.slow
def test_covariance_spd_long_noisy_run():
    """1e5 steps, heavy-tailed noise, ASIF gain rising: P finite, > 0; full form symmetric PD."""
    rng = random.Random(9)
    Q, R = Q_DEFAULT, R_DEFAULT
    f = DiagonalFilter(Q, R, [0.0] * N, R, adaptive=True)
    xs = [0.0] * N
    for k in range(100000):
        scale = 30.0 if rng.random() < 0.01 else 1.0
        z = [a + scale * rng.gauss(0, math.sqrt(r)) for a, r in zip(xs, R)]
        post = f.step(z, [rng.gauss(0, 1.0) for _ in range(6)], DT)
        for p in post.P:
            assert 0.0 < p < math.inf
        for p in f.P:
            assert 0.0 < p < math.inf
        assert all(math.isfinite(v) for v in post.x)
    assert sum(f.switch_count) > 0
    # the general matrix form with a full (correlated) P0 over a long run
    A = np.random.default_rng(0).normal(size=(N, N))
    P = A @ A.T * 1e-6 + np.diag(R)
    x = np.zeros(N)
    rngn = np.random.default_rng(1)
    for k in range(20000):
        z = rngn.normal(size=N) * np.sqrt(R) * (30.0 if k % 97 == 0 else 1.0)
        nu = (z - x) / np.sqrt(np.diag(P) + np.asarray(R))
        x, P, K, e, S = full_update(x, P, z, np.diag(R), adaptive=True,
                                    switched=np.abs(nu) > GAMMA_DEFAULT)
        x, P = full_predict(x, P, rngn.normal(size=6), DT, np.diag(Q))
        assert np.allclose(P, P.T, rtol=1e-12, atol=0)
        if k % 1000 == 0:
            assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(np.linalg.eigvalsh(P) > 0)


@pytest.mark.unit
def test_no_nan_for_extreme_finite_inputs():
    big = 1.7e308
    for adaptive, rule in ((False, RULES[0]), (True, RULES[0]), (True, "switching")):
        f = DiagonalFilter(adaptive=adaptive, rule=rule)
        rng = random.Random(4)
        for k in range(300):
            z = [rng.choice((big, -big, 0.0, 1e-300, rng.gauss(0, 1e6))) for _ in range(N)]
            acc = [rng.choice((big, -big, 0.0)) for _ in range(6)]
            post = f.step(z, acc, rng.choice((DT, 1e10)))
            for seq in (post.x, post.P, post.gain, f.x, f.P):
                assert not any(math.isnan(v) for v in seq)
            assert all(0.0 < p < math.inf for p in f.P)


# ---------------------------------------------------------------------- FMUs
@pytest.fixture(scope="module")
def fmus():
    from quadrotor_cosim.system.build.library import ensure_built
    return ensure_built(["KalmanFilter", "ASIF"])


@pytest.mark.fmu
@pytest.mark.parametrize("name", ["KalmanFilter", "ASIF"])
def test_fmu_validates(fmus, name):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.fmu
@pytest.mark.parametrize("name,adaptive,rule", [("KalmanFilter", False, None),
                                               ("ASIF", True, None), ("ASIF", True, "switching")])
def test_fmu_matches_core_and_timing(fmus, name, adaptive, rule):
    path = str(fmus[name])
    md = description(path)
    # outputs depend on the meas inputs only, never on acc_cmd
    by_index = {i + 1: v.name for i, v in enumerate(md.modelVariables)}
    for out in md.outputs:
        deps = {d.name for d in out.dependencies}
        assert not any(d.startswith("acc_cmd") for d in deps)
        assert all(d.endswith("_meas") for d in deps)
        if out.variable.name in STATE_NAMES:
            assert deps == {out.variable.name + "_meas"}
    assert by_index  # model structure read
    Q = [1e-6 * (i + 1) for i in range(N)]
    R = [2e-6 * (N - i) for i in range(N)]
    x0 = [0.01 * i for i in range(N)]
    P0 = [3e-6] * N
    names = ([f"Q_{n}" for n in STATE_NAMES] + [f"R_{n}" for n in STATE_NAMES]
             + [f"{n}_0" for n in STATE_NAMES] + [f"P0_{n}" for n in STATE_NAMES])
    params = dict(zip(names, Q + R + x0 + P0))
    if rule is not None:
        params["rule"] = rule
    fmu = Instance(path, "f", params)
    core = DiagonalFilter(Q, R, x0, P0, adaptive=adaptive, rule=rule or RULES[0])
    out_names = (list(STATE_NAMES) + [f"innov_{n}" for n in STATE_NAMES]
                 + [f"nis_{n}" for n in STATE_NAMES] + [f"gain_{n}" for n in STATE_NAMES] + ["trace_P"])
    z_names = [n + "_meas" for n in STATE_NAMES]
    rng = random.Random(8)
    t = 0.0
    for k in range(300):
        z = [rng.gauss(0, 1e-3) + (0.5 if k == 150 and i == 3 else 0.0) for i in range(N)]
        acc = [rng.gauss(0, 1.0) for _ in range(6)]
        fmu.set_real(z_names, z)
        got = fmu.get_real(out_names)
        # acc_cmd set after the outputs were read must not change them (no feedthrough)
        fmu.set_real(ACC_NAMES, acc)
        got2 = fmu.get_real(out_names)
        post = core.update(z)
        want = list(post.x) + list(post.innov) + list(post.nis) + list(post.gain) + [sum(post.P)]
        assert got == want
        assert got2 == want
        fmu.step(DT, t)
        core.predict(post, acc, DT)
        t += DT
    if adaptive:
        assert core.switch_count[3] >= 1
    fmu.close()


@pytest.mark.fmu
def test_asif_fmu_rejects_unknown_rule(fmus):
    """rule is an Enumeration: a value that is no item is an error, never NaN rows."""
    from fmpy.fmi1 import FMICallException

    path = str(fmus["ASIF"])
    var = {v.name: v for v in description(path).modelVariables}["rule"]
    assert var.type == "Enumeration"
    assert tuple(it.name for it in var.declaredType.items) == RULES
    # no such item: refused by fmi2SetInteger itself (the Python FMUs' FMI layer, docs/python_fmus.md)
    with pytest.raises(FMICallException, match="fmi2SetInteger failed with status 3"):
        Instance(path, "bad", {"rule": len(RULES) + 1})
