"""Quadrotor plant: the paper's dynamics as a plain Python model (no FMI).

State order (the paper's P, eq 51, and the plant interface):
    x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot, psi, psi_dot

Two models with the same interface:

* ``paper``: eq 13, Euler-angle rates as states, printed signs kept (see
  docs/decisions.md, "Plant").
* ``rigid_body``: Newton-Euler eq 5-6 with body rates p, q, r as internal
  states, eq 3-4 kinematics (with the Sθ typo of eq 4 corrected), eq 1 rotation.

Inputs are body thrust and torques: tau_roll = l*U2, tau_pitch = l*U3,
tau_yaw = U4. Rotor speeds come from eq 15 (clamped at zero and optionally at
``omega_max``); when a clamp is active the delivered thrust and torques are
those of the clamped rotor speeds.

Plain float arithmetic: for 12 states it is several times faster than numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.interface import (  # the contract: names, order, Table 1
    CONTROL_NAMES, DISTURBANCE_NAMES, STATE_NAMES, STATE_UNITS, VehicleParams,
)
from ..common.kinematics import body_rates, euler_rates  # eq 3-4

MODELS = ("paper", "rigid_body")
__all__ = ["CONTROL_NAMES", "DISTURBANCE_NAMES", "MODELS", "STATE_NAMES", "STATE_UNITS",
           "QuadrotorParams", "QuadrotorModel"]


@dataclass
class QuadrotorParams(VehicleParams):
    """The plant's parameters: Table 1 and the extras of ``VehicleParams`` (docs/decisions.md)."""


def rotor_speeds(p: QuadrotorParams, thrust, tau_roll, tau_pitch, tau_yaw):
    """Eq 15 solved for the squared rotor speeds, clamped; returns (Omega1..4, limited)."""
    U2 = tau_roll / p.l
    U3 = tau_pitch / p.l
    a = thrust / p.k_d               # s1 + s2 + s3 + s4
    b = tau_yaw / p.k_p              # s1 - s2 + s3 - s4
    s13 = 0.5 * (a + b)
    s24 = 0.5 * (a - b)
    s = (0.5 * (s13 - U3 / p.k_d),   # eq 15 row 3: U3 = k_d (s3 - s1)
         0.5 * (s24 + U2 / p.k_d),   # eq 15 row 2: U2 = k_d (s2 - s4)
         0.5 * (s13 + U3 / p.k_d),
         0.5 * (s24 - U2 / p.k_d))
    limited = False
    out = []
    wmax2 = p.omega_max * p.omega_max
    for si in s:
        if si < 0.0:
            si = 0.0
            limited = True
        elif wmax2 > 0.0 and si > wmax2:
            si = wmax2
            limited = True
        out.append(math.sqrt(si))
    return out[0], out[1], out[2], out[3], limited


def delivered_controls(p: QuadrotorParams, w1, w2, w3, w4):
    """Eq 15 forward: thrust and body torques produced by rotor speeds."""
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    thrust = p.k_d * (s1 + s2 + s3 + s4)
    tau_roll = p.l * p.k_d * (s2 - s4)
    tau_pitch = p.l * p.k_d * (s3 - s1)
    tau_yaw = p.k_p * (s1 - s2 + s3 - s4)
    return thrust, tau_roll, tau_pitch, tau_yaw


def deriv_paper(p: QuadrotorParams, s, U1, t_r, t_p, t_y, om_bar, d):
    """Eq 13 with torques t_r = l*U2, t_p = l*U3, t_y = U4 and disturbances d."""
    x, vx, y, vy, z, vz, phi, dphi, th, dth, psi, dpsi = s
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(psi), math.sin(psi)
    m = p.m
    ax = -p.c_dx / m * vx + (cph * cps * sth + sph * sps) * U1 / m + d[0]   # eq 13 row 1
    ay = -p.c_dy / m * vy + (cph * sps * sth - sph * cps) * U1 / m + d[1]   # eq 13 row 2
    az = -p.c_dz / m * vz - p.g + (cph * cth) * U1 / m + d[2]               # eq 13 row 3
    Ixx, Iyy, Izz = p.Ixx, p.Iyy, p.Izz
    gyro = p.Ir * om_bar
    aphi = ((Iyy - Izz) / Ixx * dth * dpsi - gyro / Ixx * dth
            - p.k_dx / Ixx * dphi * dphi + t_r / Ixx + d[3])                 # eq 13 row 4
    ath = ((Izz - Ixx) / Iyy * dphi * dpsi - gyro / Iyy * dphi
           - p.k_dy / Iyy * dth * dth + t_p / Iyy + d[4])                    # eq 13 row 5
    apsi = ((Ixx - Iyy) / Izz * dphi * dth
            - p.k_dz / Izz * dpsi * dpsi + t_y / Izz + d[5])                 # eq 13 row 6
    return (vx, ax, vy, ay, vz, az, dphi, aphi, dth, ath, dpsi, apsi)


def deriv_rigid(p: QuadrotorParams, s, U1, t_r, t_p, t_y, om_bar, d):
    """Eq 5-6 (Newton-Euler) on the state (pos, vel, phi, p, theta, q, psi, r)."""
    x, vx, y, vy, z, vz, phi, pr, th, qr, psi, rr = s
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(psi), math.sin(psi)
    m = p.m
    # eq 5: m a = J_r [0 0 U1] + [0 0 -m g] + F_D (eq 8); J_r third column (eq 1)
    ax = ((cph * cps * sth + sph * sps) * U1 - p.c_dx * vx) / m + d[0]
    ay = ((cph * sps * sth - sph * cps) * U1 - p.c_dy * vy) / m + d[1]
    az = ((cph * cth) * U1 - p.c_dz * vz) / m - p.g + d[2]
    Ixx, Iyy, Izz = p.Ixx, p.Iyy, p.Izz
    gyro = p.Ir * om_bar
    # eq 6: I w_dot = -w x I w + G_f + tau_M + tau_c, tau_M = -Ir Om_bar (w x e3) (eq 11)
    dp = ((Iyy - Izz) * qr * rr - gyro * qr - p.k_dx * pr * pr + t_r) / Ixx + d[3]
    dq = ((Izz - Ixx) * pr * rr + gyro * pr - p.k_dy * qr * qr + t_p) / Iyy + d[4]
    dr = ((Ixx - Iyy) * pr * qr - p.k_dz * rr * rr + t_y) / Izz + d[5]
    dphi, dth, dpsi = euler_rates(phi, th, pr, qr, rr)
    return (vx, ax, vy, ay, vz, az, dphi, dp, dth, dq, dpsi, dr)


class QuadrotorModel:
    """State, parameters and a fixed-step RK4 integrator."""

    def __init__(self, params: QuadrotorParams, model: str = "paper",
                 initial_state=None, substeps: int = 1):
        if model not in MODELS:
            raise ValueError(f"Quadrotor: model {model!r} is not one of {', '.join(MODELS)}")
        if substeps < 1:
            raise ValueError(f"Quadrotor: substeps must be >= 1, got {substeps}")
        self.p = params
        self.model = model
        self.substeps = int(substeps)
        self._f = deriv_paper if model == "paper" else deriv_rigid
        x0 = list(initial_state) if initial_state is not None else [0.0] * 12
        if len(x0) != 12:
            raise ValueError("Quadrotor: initial state must have 12 entries")
        self.s = self._to_internal(x0)
        self.rotor = (0.0, 0.0, 0.0, 0.0)
        self.limited = False

    def _to_internal(self, x):
        if self.model == "paper":
            return tuple(float(v) for v in x)
        pr, qr, rr = body_rates(x[6], x[8], x[7], x[9], x[11])
        return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], pr, x[8], qr, x[10], rr)

    def state(self):
        """The 12 interface states (Euler-angle rates for both models)."""
        s = self.s
        if self.model == "paper":
            return s
        dphi, dth, dpsi = euler_rates(s[6], s[8], s[7], s[9], s[11])
        return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], dphi, s[8], dth, s[10], dpsi)

    def step(self, h, thrust, tau_roll, tau_pitch, tau_yaw, d=(0.0,) * 6, w=None):
        """Advance by h with controls and disturbances held (zero-order hold)."""
        p = self.p
        w1, w2, w3, w4, limited = rotor_speeds(p, thrust, tau_roll, tau_pitch, tau_yaw)
        if limited:
            thrust, tau_roll, tau_pitch, tau_yaw = delivered_controls(p, w1, w2, w3, w4)
        self.rotor = (w1, w2, w3, w4)
        self.limited = limited
        om_bar = w1 - w2 + w3 - w4   # eq 13: Omega_bar
        f = self._f
        n = self.substeps
        dt = h / n
        s = self.s
        for _ in range(n):  # classic RK4
            k1 = f(p, s, thrust, tau_roll, tau_pitch, tau_yaw, om_bar, d)
            s2 = tuple(a + 0.5 * dt * b for a, b in zip(s, k1))
            k2 = f(p, s2, thrust, tau_roll, tau_pitch, tau_yaw, om_bar, d)
            s3 = tuple(a + 0.5 * dt * b for a, b in zip(s, k2))
            k3 = f(p, s3, thrust, tau_roll, tau_pitch, tau_yaw, om_bar, d)
            s4 = tuple(a + dt * b for a, b in zip(s, k3))
            k4 = f(p, s4, thrust, tau_roll, tau_pitch, tau_yaw, om_bar, d)
            s = tuple(a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                      for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
        self.s = s
        if w is not None and any(w):
            # process noise: added once per communication step, on interface states
            x = [a + b for a, b in zip(self.state(), w)]
            self.s = self._to_internal(x)
        return self.state()
