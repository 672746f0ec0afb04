"""Plant physics: hover, free fall with drag, eq 13 against solve_ivp, time slicing, rigid body."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadrotor_cosim.components.common.interface import (CONTROL_NAMES, DISTURBANCE_NAMES, PROCESS_NOISE_NAMES,
                                         STATE_NAMES)
from quadrotor_cosim.components.plant.model import QuadrotorModel, QuadrotorParams, rotor_speeds
from helpers import Instance

P = QuadrotorParams()


class PlantFMU(Instance):
    """The Quadrotor FMU (tests/helpers.py) with the plant's inputs in one call."""

    INPUTS = list(CONTROL_NAMES) + list(DISTURBANCE_NAMES) + list(PROCESS_NOISE_NAMES)

    def __init__(self, path, **params):
        super().__init__(path, "plant", params)

    def step(self, t, h, u=(0, 0, 0, 0), d=(0,) * 6, w=(0,) * 12):
        self.set_real(self.INPUTS, list(u) + list(d) + list(w))
        super().step(h, t)
        return np.array(self.get_real(STATE_NAMES))


@pytest.fixture(scope="module")
def plant_fmu_path(project_fmus):
    return project_fmus["Quadrotor"]


@pytest.mark.fmu
def test_hover_equilibrium_drift_below_1e_9(plant_fmu_path):
    fmu = PlantFMU(plant_fmu_path, z_0=2.0)
    thrust = P.m * P.g
    for k in range(1000):
        x = fmu.step(k * 0.01, 0.01, (thrust, 0, 0, 0))
    fmu.close()
    drift = np.abs(x[[0, 2, 4]] - [0, 0, 2.0])
    assert drift.max() < 1e-9, drift
    assert np.abs(x[[6, 8, 10]]).max() < 1e-12


@pytest.mark.fmu
def test_free_fall_with_drag_matches_closed_form(plant_fmu_path):
    fmu = PlantFMU(plant_fmu_path, z_0=100.0, vx_0=3.0)
    c, m, g = P.c_dz, P.m, P.g
    for k in range(500):
        x = fmu.step(k * 0.01, 0.01)
    fmu.close()
    t = 5.0
    tau = m / c
    vz = -g * tau * (1 - math.exp(-t / tau))
    z = 100.0 - g * tau * t + g * tau * tau * (1 - math.exp(-t / tau))
    vx = 3.0 * math.exp(-P.c_dx / m * t)
    assert abs(x[5] - vz) < 1e-9 * abs(vz)
    assert abs(x[4] - z) < 1e-9 * abs(z)
    assert abs(x[1] - vx) < 1e-12
    assert x[1] < 3.0  # drag really acts


def _eq13_rhs(t, s, u, d):
    """Independent numpy transcription of eq 13 (torques tau = l*U2, l*U3, U4)."""
    x, vx, y, vy, z, vz, ph, dph, th, dth, ps, dps = s
    U1, tr, tp, ty = u
    w = rotor_speeds(P, *u)
    ob = w[0] - w[1] + w[2] - w[3]
    R13 = np.cos(ph) * np.cos(ps) * np.sin(th) + np.sin(ph) * np.sin(ps)
    R23 = np.cos(ph) * np.sin(ps) * np.sin(th) - np.sin(ph) * np.cos(ps)
    R33 = np.cos(ph) * np.cos(th)
    return [vx, -P.c_dx / P.m * vx + R13 * U1 / P.m + d[0],
            vy, -P.c_dy / P.m * vy + R23 * U1 / P.m + d[1],
            vz, -P.c_dz / P.m * vz - P.g + R33 * U1 / P.m + d[2],
            dph, (P.Iyy - P.Izz) / P.Ixx * dth * dps - P.Ir * ob / P.Ixx * dth + tr / P.Ixx + d[3],
            dth, (P.Izz - P.Ixx) / P.Iyy * dph * dps - P.Ir * ob / P.Iyy * dph + tp / P.Iyy + d[4],
            dps, (P.Ixx - P.Iyy) / P.Izz * dph * dth + ty / P.Izz + d[5]]


def _inputs(t):
    u = (P.m * P.g * (1.0 + 0.05 * math.sin(2.0 * t)), 2e-3 * math.sin(3.0 * t),
         -1.5e-3 * math.cos(2.5 * t), 4e-4 * math.sin(1.3 * t))
    d = (0.1 * math.sin(t), 0.1 * math.sin(t), 0.1 * math.cos(t), 0.04, 0.04, 0.04 * math.sin(t))
    return u, d


@pytest.mark.fmu
def test_fmu_matches_solve_ivp_of_eq13(plant_fmu_path):
    """Time-varying inputs held over each 0.01 s step (zero-order hold) in both integrations."""
    fmu = PlantFMU(plant_fmu_path, x_0=0.5, y_0=-0.2, z_0=1.0)
    s = np.array([0.5, 0, -0.2, 0, 1.0, 0, 0, 0, 0, 0, 0, 0], float)
    worst = 0.0
    for k in range(500):
        t = k * 0.01
        u, d = _inputs(t)
        x = fmu.step(t, 0.01, u, d)
        sol = solve_ivp(_eq13_rhs, (t, t + 0.01), s, args=(u, d), rtol=1e-11, atol=1e-13, method="DOP853")
        s = sol.y[:, -1]
        worst = max(worst, float(np.max(np.abs(x - s))))
    fmu.close()
    assert worst < 1e-6, worst
    assert np.max(np.abs(s[[6, 8, 10]])) > 1e-2  # the attitude really moved


@pytest.mark.fmu
def test_result_does_not_depend_on_time_slicing(plant_fmu_path):
    a = PlantFMU(plant_fmu_path, substeps=2)
    b = PlantFMU(plant_fmu_path, substeps=2)
    for k in range(300):
        t = k * 0.01
        u, d = _inputs(t)
        xa = a.step(t, 0.01, u, d)
        b.step(t, 0.005, u, d)
        xb = b.step(t + 0.005, 0.005, u, d)
    a.close(), b.close()
    diff = np.max(np.abs(xa - xb))
    assert diff < 1e-7, diff   # RK4 local error scale at these steps
    assert diff > 0.0          # different slicing really integrated differently


@pytest.mark.unit
def test_rigid_body_matches_rotation_matrix_integration():
    """rigid_body (Euler angles + body rates) against an independent R(t) integration of eq 1-6."""
    m = QuadrotorModel(P, "rigid_body", [0, 0, 0, 0, 1, 0, 0.1, 0.2, -0.1, 0.1, 0.3, -0.2], substeps=4)

    def euler_to_R(ph, th, ps):  # eq 1
        c, s = np.cos, np.sin
        return np.array([[c(ps) * c(th), s(ph) * c(ps) * s(th) - c(ph) * s(ps), c(ph) * c(ps) * s(th) + s(ph) * s(ps)],
                         [s(ps) * c(th), s(ph) * s(ps) * s(th) + c(ph) * c(ps), c(ph) * s(ps) * s(th) - s(ph) * c(ps)],
                         [-s(th), s(ph) * c(th), c(ph) * c(th)]])

    ph, th, ps = 0.1, -0.1, 0.3
    W = np.array([[1, 0, -np.sin(th)], [0, np.cos(ph), np.sin(ph) * np.cos(th)],
                  [0, -np.sin(ph), np.cos(ph) * np.cos(th)]])
    om = W @ np.array([0.2, 0.1, -0.2])
    I = np.diag([P.Ixx, P.Iyy, P.Izz])

    def rhs(t, y, u):
        vel, R, w = y[3:6], y[6:15].reshape(3, 3), y[15:]
        U1, tr, tp, ty = u
        ws = rotor_speeds(P, *u)
        ob = ws[0] - ws[1] + ws[2] - ws[3]
        acc = (R @ np.array([0, 0, U1]) + np.array([0, 0, -P.m * P.g]) - np.array([P.c_dx, P.c_dy, P.c_dz]) * vel) / P.m
        tau_M = -P.Ir * ob * np.cross(w, [0, 0, 1.0])
        dw = np.linalg.solve(I, -np.cross(w, I @ w) + tau_M + np.array([tr, tp, ty]))
        Q = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])  # eq 2
        return np.concatenate([vel, acc, (R @ Q).ravel(), dw])

    y = np.concatenate([[0, 0, 1], [0, 0, 0], euler_to_R(ph, th, ps).ravel(), om])
    for k in range(200):
        u = (P.m * P.g * 1.02, 1e-3 * math.sin(k * 0.03), -8e-4, 2e-4)
        x = m.step(0.01, *u)
        y = solve_ivp(rhs, (0, 0.01), y, args=(u,), rtol=1e-11, atol=1e-13, method="DOP853").y[:, -1]
    R = y[6:15].reshape(3, 3)
    th_ref = -np.arcsin(R[2, 0])
    ph_ref = np.arctan2(R[2, 1], R[2, 2])
    ps_ref = np.arctan2(R[1, 0], R[0, 0])
    assert np.max(np.abs(np.array(x)[[0, 2, 4]] - y[:3])) < 1e-7
    assert abs(x[6] - ph_ref) < 1e-7 and abs(x[8] - th_ref) < 1e-7 and abs(x[10] - ps_ref) < 1e-7


@pytest.mark.unit
def test_rotor_speeds_invert_eq15_and_clamp():
    from quadrotor_cosim.components.plant.model import delivered_controls
    u = (5.0, 1e-3, -2e-3, 3e-4)
    w = rotor_speeds(P, *u)
    assert not w[4]
    back = delivered_controls(P, *w[:4])
    assert np.allclose(back, u, rtol=1e-12, atol=1e-15)
    # a torque no rotor set can deliver with this thrust: clamps at zero and reports it
    w = rotor_speeds(P, 0.1, 0.5, 0, 0)
    assert w[4] and min(w[:4]) == 0.0
    p = QuadrotorParams(omega_max=150.0)
    w = rotor_speeds(p, 10.0, 0, 0, 0)
    assert w[4] and max(w[:4]) == 150.0


@pytest.mark.unit
def test_model_rejects_bad_configuration():
    with pytest.raises(ValueError, match="model 'quaternion'"):
        QuadrotorModel(P, "quaternion")
    with pytest.raises(ValueError, match="substeps"):
        QuadrotorModel(P, "paper", substeps=0)
