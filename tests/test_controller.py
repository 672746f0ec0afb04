"""Tests of the backstepping controller (components/controller), docs/controller.md."""
import math
import random

import pytest
from hypothesis import given, settings, strategies as st

from quadrotor_cosim.components.common.interface import CONTROL_NAMES, HOVER_THRUST, REFERENCE_NAMES, STATE_NAMES, TABLE1
from helpers import Instance
from quadrotor_cosim.studies.closed_loop import linear_x_axis_poles, simulate
from quadrotor_cosim.components.controller.model import (
    OUTPUT_NAMES, SHUNT_NAMES, TABLE2, BacksteppingModel, ControllerParams,
    default_gains, shunt_rate, shunt_step,
)
from quadrotor_cosim.components.plant.model import QuadrotorParams, rotor_speeds

DT = 0.01
T_HELIX = 63.0          # one revolution of the helix, 2 pi / 0.1 s

pos = st.floats(min_value=1e-3, max_value=1e3)
huge = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False)
step_h = st.floats(min_value=0.0, max_value=1e6)


# ---------------------------------------------------------------- shunting model (eq 16-18)
@pytest.mark.unit
@settings(max_examples=400, deadline=None)
@given(A=pos, B=pos, D=pos, frac=st.floats(min_value=0.0, max_value=1.0),
       es=st.lists(huge, min_size=1, max_size=20), hs=st.lists(step_h, min_size=1, max_size=20))
def test_shunt_state_stays_in_closed_bounds_for_any_input(A, B, D, frac, es, hs):
    """Any error sequence (up to 1e300), any step (up to 1e6 s): V in [-D, B]."""
    V = -D + frac * (B + D)
    for e, h in zip(es, hs):
        V = shunt_step(V, e, A, B, D, h)
        assert math.isfinite(V)
        assert -D <= V <= B


@pytest.mark.unit
@settings(max_examples=400, deadline=None)
@given(A=st.floats(min_value=0.1, max_value=1e3), B=pos, D=pos,
       frac=st.floats(min_value=0.01, max_value=0.99),
       es=st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=1, max_size=20),
       hs=st.lists(step_h, min_size=1, max_size=20))
def test_shunt_state_stays_strictly_inside_for_bounded_input(A, B, D, frac, es, hs):
    """Open interval (-D, B) for |e| <= 1e6, A >= 0.1 (where A/|e| is far above the float
    resolution; for |e|/A > 1e16 the steady state B e / (A + e) rounds to B itself)."""
    V = -D + frac * (B + D)
    for e, h in zip(es, hs):
        V = shunt_step(V, e, A, B, D, h)
        assert -D < V < B


@pytest.mark.unit
@settings(max_examples=200, deadline=None)
@given(A=pos, B=pos, D=pos, V0=st.floats(min_value=-0.99, max_value=0.99),
       e=st.floats(min_value=-50.0, max_value=50.0), h=st.floats(min_value=1e-4, max_value=0.05))
def test_shunt_exact_step_matches_fine_rk4(A, B, D, V0, e, h):
    """The closed-form step solves eq 16 with e held (checked against RK4 on the ODE)."""
    V0 = V0 * (B if V0 > 0 else D)
    # the RK4 reference must resolve the fastest rate A + |e| (the ODE is stiff for large
    # A + |e|): at most 0.02 of a time constant per RK4 step, so its own error is ~1e-10
    import math
    n = max(200, math.ceil((A + abs(e)) * h / 0.02))
    dt = h / n
    V = V0
    for _ in range(n):
        k1 = shunt_rate(V, e, A, B, D)
        k2 = shunt_rate(V + 0.5 * dt * k1, e, A, B, D)
        k3 = shunt_rate(V + 0.5 * dt * k2, e, A, B, D)
        k4 = shunt_rate(V + dt * k3, e, A, B, D)
        V += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert shunt_step(V0, e, A, B, D, h) == pytest.approx(V, rel=1e-8, abs=1e-10 * (B + D))


@pytest.mark.unit
def test_shunt_rate_is_eq16():
    A, B, D = 2.0, 3.0, 5.0
    for V, e in ((0.3, 1.7), (-1.2, -0.4), (2.0, 0.0)):
        eq16 = -A * V + (B - V) * max(e, 0.0) - (D + V) * max(-e, 0.0)
        assert shunt_rate(V, e, A, B, D) == pytest.approx(eq16, rel=1e-14)


@pytest.mark.unit
@given(A=pos, B=pos, D=pos, h=step_h)
def test_zero_error_keeps_zero_state(A, B, D, h):
    assert shunt_step(0.0, 0.0, A, B, D, h) == 0.0


@pytest.mark.unit
def test_zero_error_controller_stays_at_zero_and_hovers():
    """At the hover reference with zero error: all V_s stay exactly 0, thrust = m g,
    zero torques and zero commanded accelerations, for both laws."""
    for law in ("bioinspired", "conventional"):
        c = BacksteppingModel(ControllerParams(), law=law)
        r = (1.0, 0.0, 0.0, -2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.2, 0.0, 0.0)
        s = (1.0, 0.0, -2.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0)
        for _ in range(100):
            u = c.compute(r, s)
            c.advance(DT)
        assert all(v == 0.0 for v in c.V)
        assert all(v == 0.0 for v in u[13:25])
        assert u[0] == pytest.approx(HOVER_THRUST, rel=1e-12)
        assert u[1:13] == pytest.approx((0.0,) * 12, abs=1e-15)


@pytest.mark.unit
def test_conventional_uses_clipped_raw_errors():
    c = BacksteppingModel(ControllerParams(), law="conventional")
    s = (0.0,) * 12
    r = (0.5, 0.0, 0.0, -7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u = dict(zip(OUTPUT_NAMES, c.compute(r, s)))
    assert u["Vs1_x"] == 0.5                   # inside (-D1, B1) = (-2, 2): raw error
    assert u["Vs1_y"] == -2.0                  # clipped at -D1
    assert u["Vs2_x"] == pytest.approx(0.1 * 0.5)   # e_v = K1 sat(e_p) with zero velocities


# ---------------------------------------------------------------- closed loop (model level)
@pytest.mark.unit
@pytest.mark.parametrize("law", ["bioinspired", "conventional"])
@pytest.mark.parametrize("plant_model", ["paper", "rigid_body"])
def test_model_loop_tracks_helix(law, plant_model):
    res = simulate(law, T=T_HELIX, plant_model=plant_model, t_settle=40.0)
    assert not res["diverged"]
    assert res["final_pos_err"] < 0.01
    assert res["max_after_settle"] < 0.01
    assert res["max_yaw_after_settle"] < 1e-3
    assert abs(res["final_yaw_err"]) < 1e-3


@pytest.mark.unit
def test_published_reading_without_xi_d_dot_diverges():
    """The stability finding (docs/controller.md): Table 2 with xi_d_dot of phi_d, theta_d
    dropped from alpha2 (eq 36, not the paper's reading) diverges on the helix."""
    res = simulate("bioinspired", default_gains(TABLE2), T_HELIX,
                   ctrl_params=ControllerParams(xi_d_dot="dropped"))
    assert res["diverged"] or res["final_pos_err"] > 1.0


@pytest.mark.unit
@pytest.mark.parametrize("reading", ["difference", "filtered"])
def test_published_gains_track_with_xi_d_dot_kept(reading):
    """Table 2 with xi_d_dot kept (eq 36): the helix is tracked to below 1 mm after the
    transient with perfect feedback (docs/controller.md 3)."""
    res = simulate("bioinspired", default_gains(TABLE2), T_HELIX, t_settle=30.0,
                   ctrl_params=ControllerParams(xi_d_dot=reading))
    assert not res["diverged"]
    assert res["max_after_settle"] < 1e-3


@pytest.mark.unit
def test_xi_d_dot_difference_is_the_backward_difference():
    """"difference": (xi_d(t_k) - xi_d(t_k-1)) / h in alpha2, 0 at the first step; checked
    through e_mu = alpha2 - rate, whose V_s4 is sat(e_mu) in the conventional law."""
    rnd = random.Random(3)
    hs = (0.01, 0.02, 0.005, 0.01)
    c = BacksteppingModel(ControllerParams(xi_d_dot="difference"), law="conventional")
    ref = BacksteppingModel(ControllerParams(xi_d_dot="dropped"), law="conventional")
    prev, prev_h = None, None
    r0 = [rnd.uniform(-0.3, 0.3) for _ in range(12)]
    s0 = [rnd.uniform(-0.3, 0.3) for _ in range(12)]
    for k, h in enumerate(hs):
        # small changes per step keep e_mu inside the saturation bounds (-D4, B4)
        r = tuple(v + rnd.uniform(-1e-3, 1e-3) for v in r0)
        s = tuple(v + rnd.uniform(-1e-3, 1e-3) for v in s0)
        u = dict(zip(OUTPUT_NAMES, c.compute(r, s)))
        u0 = dict(zip(OUTPUT_NAMES, ref.compute(r, s)))   # same law, xi_d_dot = 0
        for ax in ("phi", "theta"):
            d = 0.0 if prev is None else (u[ax + "_d"] - prev[ax + "_d"]) / prev_h
            assert abs(u0["Vs4_" + ax] + d) < 10.0
            if prev is not None:
                assert d != 0.0
            assert u["Vs4_" + ax] == pytest.approx(u0["Vs4_" + ax] + d, rel=1e-12, abs=1e-15)
        prev, prev_h = u, h
        c.advance(h)
        ref.advance(h)


@pytest.mark.unit
@pytest.mark.parametrize("kw,name", [({"xi_d_dot": "raw"}, "xi_d_dot"),
                                     ({"xi_d_dot": "filtered", "tau_xi_d": 0.0}, "tau_xi_d")])
def test_bad_xi_d_dot_options_rejected(kw, name):
    with pytest.raises(ValueError, match=name):
        BacksteppingModel(ControllerParams(**kw))


@pytest.mark.unit
def test_linearised_cascade_explains_the_finding():
    """Linearised x/pitch cascade with Table 2: unstable pair (Re > 0) when xi_d_dot is
    dropped, all poles in the left half plane with the default tau_xi_d."""
    assert max(p.real for p in linear_x_axis_poles(tau_xi_d=0.0)) > 0.1
    assert max(p.real for p in linear_x_axis_poles(tau_xi_d=ControllerParams().tau_xi_d)) < -0.3


@pytest.mark.unit
@pytest.mark.parametrize("law", ["bioinspired", "conventional"])
def test_wrong_mass_gives_predicted_static_height_offset(law):
    """Controller mass 20 % high (no integral action): the loop stays bounded and the
    final z error is the static offset where the law's commanded acceleration balances
    the thrust excess, U_z(e) = -g (1 - m/m_c), with the steady shunting states
    V1 = B1 e/(A1+|e|), V2 = B2 e_v/(A2+|e_v|), e_v = K1 V1 (sat(e) for conventional)."""
    ratio = 1.2
    res = simulate(law, T=T_HELIX, ctrl_params=ControllerParams(m=TABLE1["m"] * ratio))
    assert not res["diverged"]
    A1, B1, _, K1 = TABLE2[1]
    A2, B2, _, K2 = TABLE2[2]

    def uz(e):
        if law == "bioinspired":
            v1 = B1 * e / (A1 + abs(e))
            ev = K1 * v1
            return e + K2 * B2 * ev / (A2 + abs(ev))
        v1 = max(-B1, min(B1, e))
        return e + K2 * max(-B2, min(B2, K1 * v1))

    target = -9.81 * (1.0 - 1.0 / ratio)
    lo, hi = -10.0, 0.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if uz(mid) < target else (lo, mid)
    ex, ey, ez = res["final_err_xyz"]
    assert ez == pytest.approx(lo, rel=0.02)
    assert math.hypot(ex, ey) < 0.05


# ---------------------------------------------------------------- limits
@pytest.mark.unit
def test_thrust_and_torque_limits_hold():
    wmax = 400.0
    cp = ControllerParams(omega_max=wmax)
    pp = QuadrotorParams()
    rnd = random.Random(4)
    n_sat = n_free = 0
    for _ in range(3000):
        c = BacksteppingModel(cp, law=rnd.choice(["bioinspired", "conventional"]))
        c.V = [rnd.uniform(-1, 1) for _ in range(12)]
        scale = 10.0 ** rnd.uniform(-3, 1)
        r = tuple(rnd.gauss(0, scale) for _ in range(12))
        s = tuple(rnd.gauss(0, scale) for _ in range(12))
        u = c.compute(r, s)
        T, tr, tp, ty, sat = u[0], u[1], u[2], u[3], u[12]
        assert 0.0 <= T <= 4 * cp.k_d * wmax ** 2 * (1 + 1e-12)
        # squared rotor speeds of eq 15 stay within [0, wmax^2] (up to rounding)
        a, b = T / pp.k_d, ty / pp.k_p
        U2, U3 = tr / pp.l, tp / pp.l
        sq = ((a + b) / 4 - U3 / (2 * pp.k_d), (a - b) / 4 + U2 / (2 * pp.k_d),
              (a + b) / 4 + U3 / (2 * pp.k_d), (a - b) / 4 - U2 / (2 * pp.k_d))
        tol = 1e-9 * wmax ** 2
        assert all(-tol <= q <= wmax ** 2 + tol for q in sq)
        # the unlimited command, to check the flag
        c2 = BacksteppingModel(ControllerParams(), law=c.law)
        c2.V = list(c.V)
        u0 = c2.compute(r, s)
        w = rotor_speeds(QuadrotorParams(omega_max=wmax), *u0[:4])
        if w[4]:
            assert sat == 1.0
            n_sat += 1
        else:
            assert sat == 0.0
            assert u[:4] == u0[:4]
            n_free += 1
    assert n_sat > 100 and n_free > 100


@pytest.mark.unit
def test_no_limit_when_omega_max_zero():
    c = BacksteppingModel(ControllerParams(omega_max=0.0))
    u = c.compute((100.0,) * 12, (0.0,) * 12)
    assert u[12] == 0.0 and u[0] > 4 * TABLE1["k_d"] * 1000.0 ** 2


@pytest.mark.unit
def test_limited_helix_flags_saturation_in_transient():
    """A tight rotor limit (thrust margin 1.3 x hover) saturates during the transient."""
    w_hover = math.sqrt(HOVER_THRUST / (4 * TABLE1["k_d"]))
    res = simulate("bioinspired", T=20.0,
                   ctrl_params=ControllerParams(omega_max=1.14 * w_hover), t_settle=0.0)
    assert res["saturated_steps"] > 0
    assert not res["diverged"]


# ---------------------------------------------------------------- through the FMUs
def _fmus():
    from quadrotor_cosim.system.build.library import ensure_built
    return ensure_built(["Trajectory", "BacksteppingController", "Quadrotor"])


@pytest.mark.fmu
@pytest.mark.slow
@pytest.mark.parametrize("law", ["bioinspired", "conventional"])
def test_fmu_loop_tracks_helix(law):
    """Trajectory -> BacksteppingController -> Quadrotor FMUs at 0.01 s in the master's
    timing contract: at t_k read the sources and the plant, set and read the controller
    (feedthrough), set the plant inputs, then doStep every FMU with inputs held."""
    paths = _fmus()
    traj = Instance(paths["Trajectory"], "traj")
    ctrl = Instance(paths["BacksteppingController"], "ctrl", {"law": law})
    plant = Instance(paths["Quadrotor"], "plant")
    ref_names, st_names, u_names = REFERENCE_NAMES, STATE_NAMES, CONTROL_NAMES
    n = int(round(T_HELIX / DT))
    max_after = max_yaw = 0.0
    try:
        for k in range(n + 1):
            t = k * DT
            r = traj.get_real(ref_names)
            x = plant.get_real(st_names)
            e = math.sqrt((r[0] - x[0]) ** 2 + (r[3] - x[2]) ** 2 + (r[6] - x[4]) ** 2)
            assert math.isfinite(e) and e < 1e3
            if t >= 40.0:
                max_after = max(max_after, e)
                max_yaw = max(max_yaw, abs(r[9] - x[10]))
            if k == n:
                break
            ctrl.set_real(ref_names + st_names, r + x)
            plant.set_real(u_names, ctrl.get_real(u_names))
            for s in (traj, ctrl, plant):
                s.step(DT, t)
    finally:
        for s in (traj, ctrl, plant):
            s.close()
    ref = simulate(law, T=T_HELIX, t_settle=40.0)
    assert e < 0.01 and max_after < 0.01 and max_yaw < 1e-3
    # the FMU loop is the model loop (same arithmetic)
    assert e == pytest.approx(ref["final_pos_err"], rel=1e-6, abs=1e-9)


@pytest.mark.fmu
def test_fmus_validate():
    from fmpy.validation import validate_fmu
    paths = _fmus()
    assert validate_fmu(paths["BacksteppingController"]) == []
    assert validate_fmu(paths["Trajectory"]) == []


@pytest.mark.fmu
def test_fmu_declares_direct_dependencies():
    from fmpy import read_model_description
    md = read_model_description(_fmus()["BacksteppingController"])
    outs = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert set(outs) == set(OUTPUT_NAMES)
    assert outs["thrust"] == {"x_d", "vx_d", "ax_d", "y_d", "vy_d", "ay_d", "z_d", "vz_d",
                              "az_d", "x", "vx", "y", "vy", "z", "vz"}
    assert outs["Vs1_x"] == {"x_d", "x"}
    assert all(outs[n] for n in OUTPUT_NAMES)
    assert set(SHUNT_NAMES) <= set(outs)


@pytest.mark.fmu
def test_fmu_rejects_bad_parameters_through_fmpy():
    """A bad parameter stops initialisation with a message naming it, through a real master.

    The shared base never lets an exception reach pythonfmu's C layer (its error path
    double-frees the instance, docs/decisions.md "pythonfmu 0.7.0"), so this is safe to run
    repeatedly in one process."""
    from quadrotor_cosim.system.engine import ComponentConfig, Master, SimulationError
    path = _fmus()["BacksteppingController"]
    for name, value in (("law", "fuzzy"), ("xi_d_dot", "raw"), ("tau_xi_d", -1.0),
                        ("A1_x", -1.0)):
        try:
            Master([ComponentConfig("ctl", path, {name: value})], []).run(0.02, lambda r: None)
        except (SimulationError, ValueError) as e:
            assert repr(name) in str(e), str(e)
        else:
            pytest.fail(f"{name} = {value!r} was accepted")


@pytest.mark.unit
def test_fmu_class_rejects_bad_parameters():
    """On the FMU class in plain Python: the error is recorded and every later doStep fails."""
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    for name, value, setter in (("law", "fuzzy", "set_string"), ("A1_x", -1.0, "set_real"),
                                ("m", float("nan"), "set_real")):
        c = BacksteppingController(instance_name="bad")
        getattr(c, setter)([c.vr[name]], [value])
        c.exit_initialization_mode()
        assert c._error is not None and name in c._error
        assert c.do_step(0.0, 0.01) is False
