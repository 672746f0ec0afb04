"""Tests of the reference trajectory (components/trajectory)."""
import math

import pytest
from helpers import Instance

from quadrotor_cosim.components.common.interface import REFERENCE_NAMES
from quadrotor_cosim.components.trajectory.model import PROFILES, TrajectoryModel, TrajectoryParams

WAYPOINTS = "0 0 0 0 0; 4 2 -1 3 0.5; 9 -3 2 1 -1; 12 -3 2 5 2"


def _model(profile, **kw):
    base = dict(profile=profile, yaw_rate=0.05, waypoints=WAYPOINTS, t_step=2.5,
                step_x=1.0, step_y=-2.0, step_z=0.5, step_psi=0.3)
    base.update(kw)
    return TrajectoryModel(TrajectoryParams(**base))


def _times(profile):
    ts = [0.37 * k + 0.013 for k in range(45)]
    if profile == "step":           # derivatives are not defined at the jump
        ts = [t for t in ts if abs(t - 2.5) > 0.01]
    return ts


@pytest.mark.unit
@pytest.mark.parametrize("profile", PROFILES)
def test_derivatives_match_central_differences(profile):
    m = _model(profile)
    h = 1e-3
    for t in _times(profile):
        r0, rp, rm = m.at(t), m.at(t + h), m.at(t - h)
        for k in range(4):      # x, y, z, psi: (position, velocity, acceleration)
            i = 3 * k
            fd_v = (rp[i] - rm[i]) / (2 * h)
            fd_a = (rp[i] - 2 * r0[i] + rm[i]) / (h * h)
            fd_a_from_v = (rp[i + 1] - rm[i + 1]) / (2 * h)
            scale = 1.0 + abs(r0[i + 1])
            assert r0[i + 1] == pytest.approx(fd_v, abs=1e-5 * scale), (profile, t, k)
            assert r0[i + 2] == pytest.approx(fd_a, abs=2e-4), (profile, t, k)
            assert r0[i + 2] == pytest.approx(fd_a_from_v, abs=1e-5), (profile, t, k)


@pytest.mark.unit
def test_helix_is_the_papers():
    m = TrajectoryModel(TrajectoryParams())
    for t in (0.0, 3.3, 17.0, 63.0):
        r = dict(zip(REFERENCE_NAMES, m.at(t)))
        assert r["x_d"] == pytest.approx(1 + 8 * math.sin(0.1 * t), abs=1e-12)
        assert r["y_d"] == pytest.approx(-8 + 8 * math.cos(0.1 * t), abs=1e-12)
        assert r["z_d"] == pytest.approx(2 + 0.2 * t, abs=1e-12)
        assert r["psi_d"] == 0.2 and r["psi_dot_d"] == 0.0 and r["psi_ddot_d"] == 0.0


@pytest.mark.unit
def test_waypoints_pass_through_with_zero_velocity_and_acceleration():
    m = _model("waypoints")
    rows = [[float(v) for v in w.split()] for w in WAYPOINTS.split(";")]
    for t, x, y, z, psi in rows:
        r = m.at(t)
        assert (r[0], r[3], r[6], r[9]) == pytest.approx((x, y, z, psi), abs=1e-12)
        assert r[1::3] == pytest.approx((0.0,) * 4, abs=1e-12)
        assert r[2::3] == pytest.approx((0.0,) * 4, abs=1e-12)
    assert m.at(-5.0)[0] == 0.0 and m.at(100.0)[6] == 5.0
    # midway through a minimum-jerk segment: half the displacement, peak speed 15/8 d/T
    r = m.at(2.0)
    assert r[0] == pytest.approx(1.0) and r[1] == pytest.approx(15 / 8 * 2 / 4)


@pytest.mark.unit
def test_bad_waypoints_rejected():
    for text in ("0 0 0 0", "1 0 0 0 0; 1 1 1 1 1", "", "0 0 0 0 nan"):
        with pytest.raises(ValueError):
            _model("waypoints", waypoints=text)
    with pytest.raises(ValueError):
        TrajectoryModel(TrajectoryParams(profile="spiral"))


@pytest.mark.unit
def test_step_and_hover():
    m = _model("step")
    assert m.at(2.49)[0] == 1.0 and m.at(2.5)[0] == 2.0 and m.at(3.0)[3] == -10.0
    assert m.at(3.0)[9] == pytest.approx(0.5)
    h = _model("hover", yaw_rate=0.0)
    assert h.at(7.0) == (1.0, 0.0, 0.0, -8.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.2, 0.0, 0.0)


def _slave(**params):
    from quadrotor_cosim.system.build.library import ensure_built
    fmu = Instance(ensure_built(["Trajectory"])["Trajectory"], "traj", params)
    return fmu.fmu, fmu.vr


@pytest.mark.fmu
def test_fmu_outputs_are_values_at_current_time():
    s, vr = _slave(profile="waypoints", waypoints=WAYPOINTS)
    m = _model("waypoints")
    out = [vr[n] for n in REFERENCE_NAMES]
    t, h = 0.0, 0.01
    try:
        assert s.getReal(out) == pytest.approx(m.at(0.0), abs=1e-15)
        for k in range(500):
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = (k + 1) * h
            assert s.getReal(out) == pytest.approx(m.at(t), abs=1e-12)
    finally:
        s.terminate()
        s.freeInstance()


@pytest.mark.fmu
def test_fmu_validates_and_has_no_inputs():
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    from quadrotor_cosim.system.build.library import ensure_built
    path = ensure_built(["Trajectory"])["Trajectory"]
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert not [v for v in md.modelVariables if v.causality == "input"]
    assert [o.variable.name for o in md.outputs] == list(REFERENCE_NAMES)
    assert all(o.dependencies == [] for o in md.outputs)


@pytest.mark.unit
def test_fmu_class_rejects_bad_waypoints():
    """On the FMU class in Python: the error is recorded and every later doStep fails."""
    from quadrotor_cosim.components.trajectory.shell import Trajectory
    t = Trajectory(instance_name="bad")
    t.set_string([t.vr["profile"]], ["waypoints"])
    t.set_string([t.vr["waypoints"]], ["0 1 2"])
    t.exit_initialization_mode()
    assert t._error is not None and "5 numbers" in t._error
    assert t.do_step(0.0, 0.01) is False
