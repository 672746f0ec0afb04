"""RotorPy's multirotor behind the plant contract (components/rotorpy_plant; docs/vendor_plant.md).

Cross-checks against our plant: with RotorPy's aerodynamics off, its motor lag removed and our
rotor inertia and drag at zero, the two are the same rigid body in two coordinates (quaternion
and body rates; Euler angles and their rates), so they must agree to the integration error:
RK4 truncation at one step per 0.01 s, round-off with substeps or tight tolerances. Our `paper`
plant (eq 13, Euler-angle rates integrated as if they were body rates) agrees one axis at a
time and differs when axes combine, by exactly what separates it from `rigid_body`.
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers import Instance

rotorpy = pytest.importorskip("rotorpy", reason="the optional extra rotorpy is not installed")

from quadrotor_cosim.components.common.interface import (  # noqa: E402
    CONTROL_NAMES, DISTURBANCE_NAMES, PROCESS_NOISE_NAMES, STATE_NAMES, TABLE1,
)
from quadrotor_cosim.components.plant.model import (  # noqa: E402
    QuadrotorModel, QuadrotorParams, delivered_controls, rotor_speeds,
)
from quadrotor_cosim.components.rotorpy_plant.model import (  # noqa: E402
    RotorPyModel, controller_model, euler_from_quat, hover_speed, quat_from_euler, vehicle_params,
)

ROOT = Path(__file__).resolve().parents[1]
H = 0.01
X0 = (0.1, 0.2, -0.1, 0.0, 1.0, 0.1, 0.05, 0.1, -0.04, 0.2, 0.3, -0.1)
WEIGHT = TABLE1["m"] * TABLE1["g"]


def controls(k, axes=("roll", "pitch", "yaw")):
    """Open-loop thrust and body moments exciting the chosen rotation axes."""
    t = k * H
    return (WEIGHT * (1.0 + 0.05 * math.sin(2.0 * t)),
            2e-3 * math.sin(3.0 * t) if "roll" in axes else 0.0,
            1.5e-3 * math.cos(2.5 * t) if "pitch" in axes else 0.0,
            5e-4 * math.sin(1.7 * t) if "yaw" in axes else 0.0)


def fly(model, n, axes=("roll", "pitch", "yaw"), d=(0.0,) * 6):
    return [model.step(H, *controls(k, axes), d) for k in range(n)]


def ours(model="rigid_body", x0=X0, substeps=1):
    """Our plant without what RotorPy does not model: rotor inertia (eq 11), drag (eq 8)."""
    return QuadrotorModel(QuadrotorParams(Ir=0.0, c_dx=0.0, c_dy=0.0, c_dz=0.0), model, x0, substeps)


def rotorpy_ideal(integrator="rk4", substeps=1, rtol=1e-3, vehicle="paper_plus", x0=X0):
    return RotorPyModel(vehicle, aero=False, motor_dynamics=False, integrator=integrator,
                        rtol=rtol, atol=rtol * 1e-2, substeps=substeps, initial_state=x0)


def gap(a, b):
    return max(abs(p - q) for ra, rb in zip(a, b) for p, q in zip(ra, rb))


# ---------------------------------------------------------------- the rigid body, two coordinates
@pytest.mark.unit
def test_rigid_body_agrees_to_the_rk4_truncation():
    """One RK4 step per 0.01 s on each side: apart by the two discretisations' truncation, which
    shrinks as h^4 (halving the step divides the gap by about 16: it is integration error)."""
    n = 200
    one = gap(fly(ours(), n), fly(rotorpy_ideal(), n))
    two = gap(fly(ours(substeps=2), n), fly(rotorpy_ideal(substeps=2), n))
    assert 1e-13 < one < 1e-9, one
    assert 10.0 < one / two < 24.0, (one, two)


@pytest.mark.unit
def test_rigid_body_agrees_to_round_off_with_substeps_and_tight_tolerances():
    n = 200
    assert gap(fly(ours(substeps=10), n), fly(rotorpy_ideal(substeps=10), n)) < 1e-12
    # RotorPy's own integrator (solve_ivp) at tight tolerances against our RK4 at 50 substeps
    assert gap(fly(ours(substeps=50), n), fly(rotorpy_ideal("DOP853", rtol=1e-13), n)) < 1e-12


@pytest.mark.unit
def test_disturbances_have_our_rigid_body_meaning():
    """d_x..d_z add to the world acceleration, d_phi..d_psi to the body angular acceleration."""
    d = (0.1, -0.05, 0.08, 0.4, 0.3, -0.2)
    a = fly(ours(substeps=10), 150, d=d)
    b = fly(rotorpy_ideal(substeps=10), 150, d=d)
    assert gap(a, b) < 1e-12
    assert gap(a, fly(ours(substeps=10), 150)) > 1e-3     # and they do act


@pytest.mark.unit
def test_x_layout_same_motion_other_rotor_speeds():
    """Thrust and moments are layout-free; the rotor speeds of an X vehicle are not eq 15's."""
    a = rotorpy_ideal(substeps=10)
    b = rotorpy_ideal(substeps=10, vehicle="paper_x")
    assert gap(fly(a, 100), fly(b, 100)) < 1e-12
    p = QuadrotorParams()
    u = controls(99)
    assert a.rotor_speeds() == pytest.approx(rotor_speeds(p, *u)[:4], rel=1e-12)   # + is eq 15
    # a pure roll moment on the X vehicle, its rotor speeds read through eq 15 (+): the thrust is
    # right, the moment is not: -tau/sqrt(2) on roll and on pitch (X: 4 rotors at l/sqrt(2) per axis)
    tau = 2e-3
    b.step(H, WEIGHT, tau, 0.0, 0.0)
    plus_reading = delivered_controls(p, *b.rotor_speeds())
    assert plus_reading[0] == pytest.approx(WEIGHT, rel=1e-12)
    assert plus_reading[1:3] == pytest.approx((-tau / math.sqrt(2), -tau / math.sqrt(2)), rel=1e-9)


# ---------------------------------------------------------------- the paper's eq 13
@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_paper_plant_agrees_one_axis_at_a_time(axis):
    """From level flight with one moment only, Euler-angle rates are the body rates and the
    cross terms vanish: eq 13 is the rigid body, to the integration error."""
    x0 = (0.0,) * 12
    a = fly(ours("paper", x0, substeps=10), 200, axes=(axis,))
    b = fly(rotorpy_ideal(substeps=10, x0=x0), 200, axes=(axis,))
    assert gap(a, b) < 1e-12
    angle = STATE_NAMES.index({"roll": "phi", "pitch": "theta", "yaw": "psi"}[axis])
    assert max(abs(r[angle]) for r in a) > 1e-3   # it did turn


@pytest.mark.unit
@pytest.mark.slow
def test_paper_plant_differs_when_axes_combine_by_its_euler_rate_simplification():
    """With all three moments the paper plant leaves the rigid body; the gap to RotorPy is the
    gap to our rigid_body plant (eq 13's simplification, docs/vendor_plant.md), to round-off."""
    x0 = (0.0,) * 12
    paper = fly(ours("paper", x0, substeps=10), 300)
    rigid = fly(ours("rigid_body", x0, substeps=10), 300)
    rp = fly(rotorpy_ideal(substeps=10, x0=x0), 300)
    assert gap(paper, rp) > 1e-5
    for r_paper, r_rigid, r_rp in zip(paper, rigid, rp):
        for p, q, r in zip(r_paper, r_rigid, r_rp):
            assert abs((p - r) - (p - q)) < 1e-12


# ---------------------------------------------------------------- conversions and vehicles
@pytest.mark.unit
@pytest.mark.parametrize("angles", [(0.3, -0.2, 2.9), (-1.2, 0.4, -3.1), (0.0, 1.4, 0.5), (0.1, 0.1, 0.1)])
def test_euler_quaternion_round_trip(angles):
    q = quat_from_euler(*angles)
    assert abs(math.fsum(c * c for c in q) - 1.0) < 1e-15
    back = euler_from_quat(*q)
    assert max(abs(a - b) for a, b in zip(angles, back)) < 1e-12


@pytest.mark.unit
def test_yaw_stays_continuous_through_pi():
    """A steady yaw moment spins the vehicle past +-pi: psi keeps counting, its rate agrees."""
    m = rotorpy_ideal(substeps=4, x0=(0.0,) * 11 + (2.0,))
    rows = [m.step(H, WEIGHT, 0.0, 0.0, 0.0) for _ in range(400)]   # 2 rad/s for 4 s
    psi = [r[10] for r in rows]
    assert psi[-1] > 2 * math.pi - 0.1
    assert max(abs(b - a) for a, b in zip(psi, psi[1:])) < 0.03


@pytest.mark.unit
def test_motor_lag_and_hover_start():
    """Rotors start at hover; with the motor lag on, a step of command is followed with RotorPy's
    time constant (the Crazyflie's 72 ms), without it at once."""
    p = vehicle_params("crazyflie")
    w_h = hover_speed(p)
    assert w_h == pytest.approx(math.sqrt(0.03 * 9.81 / (4 * 2.3e-8)))
    lag = RotorPyModel("crazyflie", aero=False, motor_dynamics=True, integrator="RK45", rtol=1e-9, atol=1e-9)
    now = RotorPyModel("crazyflie", aero=False, motor_dynamics=False)
    assert lag.rotor_speeds() == pytest.approx((w_h,) * 4)
    thrust = 1.2 * 0.03 * 9.81
    lag.step(H, thrust, 0.0, 0.0, 0.0)
    now.step(H, thrust, 0.0, 0.0, 0.0)
    w_cmd = lag.cmd[0]
    assert now.rotor_speeds() == pytest.approx((w_cmd,) * 4, rel=1e-12)
    expected = w_cmd + (w_h - w_cmd) * math.exp(-H / 0.072)      # first-order lag, tau_m = 72 ms
    assert lag.rotor_speeds()[0] == pytest.approx(expected, rel=1e-7)


@pytest.mark.unit
def test_saturation_is_reported():
    m = RotorPyModel("hummingbird", aero=False, motor_dynamics=False)
    m.step(H, 100.0, 0.0, 0.0, 0.0)                  # far above 4 k_eta w_max^2
    assert m.saturated and max(m.cmd) == pytest.approx(1500.0)
    m.step(H, 0.5 * 9.81, 0.0, 0.0, 0.0)
    assert not m.saturated


@pytest.mark.unit
def test_controller_overlays_are_the_vehicles():
    """Each shipped overlay sets the controller's model from the vehicle (controller_model)."""
    import tomllib
    for name in ("hummingbird", "crazyflie", "px4_sih", "paper_x"):
        data = tomllib.loads((ROOT / "scenarios" / "vehicles" / f"{name}.toml").read_text())
        assert data["parameters"]["plant"]["vehicle"] == name
        assert data["parameters"]["controller"] == pytest.approx(controller_model(name), rel=1e-12), name
    hb = controller_model("hummingbird")
    w_h = hover_speed(vehicle_params("hummingbird"))
    assert hb["c_dx"] == pytest.approx(4 * w_h * 1.19e-4) and hb["Ir"] == 0.0
    assert controller_model("paper_plus")["l"] == TABLE1["l"]


# ---------------------------------------------------------------- the FMU
@pytest.mark.fmu
def test_fmu_against_our_plant_fmu(project_fmus):
    """Both FMUs through fmpy, the same inputs (controls, disturbances, process noise): the
    12 states agree to round-off, the extra outputs are RotorPy's state."""
    rng = __import__("random").Random(7)
    inputs = CONTROL_NAMES + DISTURBANCE_NAMES + PROCESS_NOISE_NAMES
    start = {n + "_0": v for n, v in zip(STATE_NAMES, X0)}
    ours_fmu = Instance(project_fmus["Quadrotor"], "ours", params={
        "model": "rigid_body", "Ir": 0.0, "c_dx": 0.0, "c_dy": 0.0, "c_dz": 0.0, "substeps": 10, **start})
    rp_fmu = Instance(project_fmus["RotorPyQuadrotor"], "rotorpy", params={
        "vehicle": "paper_plus", "aero": False, "motor_dynamics": False, "integrator": "rk4",
        "substeps": 10, **start})
    extra = ["rotor_speed_1", "rotor_speed_2", "rotor_speed_3", "rotor_speed_4"]
    with ours_fmu, rp_fmu:
        assert max(abs(a - b) for a, b in zip(ours_fmu.get_real(STATE_NAMES), rp_fmu.get_real(STATE_NAMES))) < 1e-15
        worst = 0.0
        for k in range(100):
            u = list(controls(k)) + [0.05 * rng.uniform(-1, 1) for _ in range(6)] \
                + [1e-5 * rng.gauss(0, 1) for _ in range(12)]
            for f in (ours_fmu, rp_fmu):
                f.set_real(inputs, u)
                f.step(H)
            a, b = ours_fmu.get_real(STATE_NAMES), rp_fmu.get_real(STATE_NAMES)
            worst = max(worst, max(abs(p - q) for p, q in zip(a, b)))
            # the + layout numbers its rotors as eq 15: the same speeds, here commanded = actual
            assert rp_fmu.get_real(extra) == pytest.approx(ours_fmu.get_real(extra), rel=1e-9)
        assert worst < 1e-12
        q = rp_fmu.get_real(["q_x", "q_y", "q_z", "q_w"])
        assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)
        assert rp_fmu.get_real(["rotor_saturated"]) == [0.0]


@pytest.mark.system
@pytest.mark.slow
def test_scenario_swaps_the_plant_and_flies(tmp_path):
    """The shipped swap scenario: nothing but the plant changed, the helix is tracked."""
    import quadrotor_cosim as qc
    res = qc.simulate("rotorpy_paper", stop_time=20.0)    # the transient ends at 10 s
    assert res.complete
    rmse = res.metrics["tracking_rmse_after_transient"]
    assert max(rmse["x"], rmse["y"], rmse["z"]) < 0.2, rmse


@pytest.mark.system
def test_missing_rotorpy_is_bad_input_naming_the_package(tmp_path):
    """Without rotorpy a scenario that uses the FMU stops with exit 2 before anything is written,
    and the FMU itself (in a host that skips our check) fails its initialisation saying why."""
    out = tmp_path / "out"
    code = textwrap.dedent(f"""
        import runpy, sys
        sys.modules["rotorpy"] = None          # as if the extra were not installed
        sys.argv = ["run.py", "scenarios/rotorpy_paper.toml", "--out", {str(out)!r}, "--stop-time", "0.1"]
        runpy.run_path({str(ROOT / "system" / "run.py")!r}, run_name="__main__")
    """)
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "RotorPyQuadrotor needs the Python package(s) rotorpy" in p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


@pytest.mark.fmu
def test_missing_rotorpy_in_the_fmu_is_its_initialisation_error(project_fmus):
    messages: list = []
    saved = {k: v for k, v in sys.modules.items() if k == "rotorpy" or k.startswith("rotorpy.")}
    sys.modules.update({k: None for k in saved} | {"rotorpy": None})
    try:
        inst = Instance(project_fmus["RotorPyQuadrotor"], "no_rotorpy", init=False, log=messages)
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        with pytest.raises(Exception):
            inst.fmu.exitInitializationMode()
    finally:
        sys.modules.pop("rotorpy", None)
        sys.modules.update(saved)
    text = " ".join(str(m) for m in messages)
    assert "needs the Python package rotorpy" in text and "pip install" in text
