"""Backstepping sliding mode controller of the paper, eq 16-48 (no FMI).

Two laws with one structure (docs/controller.md):

* ``bioinspired`` (BBSMC): each error vector e_p, e_v, e_omega, e_mu drives a
  shunting model (eq 16-18) whose state V_s replaces the error in the law.
* ``conventional`` (Sec 4 baseline): V_s is replaced by sat(e; -D, B) of the raw
  error and dV_s/dt by the time derivative of the clipped error.

Interface order of the estimated state (plant outputs):
    x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot, psi, psi_dot
Reference order (trajectory outputs):
    x_d, vx_d, ax_d, y_d, vy_d, ay_d, z_d, vz_d, az_d, psi_d, psi_dot_d, psi_ddot_d

Shunting-state order (index into ``V``): Vs1_x, Vs1_y, Vs1_z, Vs2_x, Vs2_y, Vs2_z,
Vs3_phi, Vs3_theta, Vs3_psi, Vs4_phi, Vs4_theta, Vs4_psi.

Plain float arithmetic only (the per-step hot path).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..common.interface import (
    ACC_CMD_NAMES, CONTROL_NAMES, ROTATION_AXES, TABLE2, TRANSLATION_AXES, VehicleParams,
)

LAWS = ("bioinspired", "conventional")
# Readings of xi_d_dot of phi_d, theta_d in eq 36 (docs/controller.md 2.4); FMI enumeration
# values 1..3 in this order. "dropped" is not the paper's reading.
XI_D_DOT_READINGS = ("difference", "filtered", "dropped")
TRANS_AXES = TRANSLATION_AXES
ROT_AXES = ROTATION_AXES
SHUNT_NAMES = tuple(f"Vs{i}_{a}" for i in (1, 2) for a in TRANS_AXES) + \
    tuple(f"Vs{i}_{a}" for i in (3, 4) for a in ROT_AXES)
OUTPUT_NAMES = CONTROL_NAMES + ACC_CMD_NAMES + ("phi_d", "theta_d", "saturated") + SHUNT_NAMES

# Project defaults: Table 2 literally. With these gains the loop tracks the helix only
# when xi_d_dot of phi_d, theta_d is kept in alpha2 (eq 36), as the paper writes it
# (docs/controller.md, "Stability investigation").
DEFAULT_GAINS = dict(TABLE2)


def gain_names():
    out = []
    for lvl in (1, 2, 3, 4):
        axes = TRANS_AXES if lvl <= 2 else ROT_AXES
        for letter in "ABDK":
            for a in axes:
                out.append(f"{letter}{lvl}_{a}")
    return tuple(out)


def default_gains(table=None):
    table = table or DEFAULT_GAINS
    out = {}
    for lvl in (1, 2, 3, 4):
        axes = TRANS_AXES if lvl <= 2 else ROT_AXES
        for j, letter in enumerate("ABDK"):
            for a in axes:
                out[f"{letter}{lvl}_{a}"] = table[lvl][j]
    return out


@dataclass
class ControllerParams(VehicleParams):
    """The controller's own model of the vehicle (Table 1) and its options."""

    tau_xi_d: float = 0.1    # s; time constant of the "filtered" reading of xi_d_dot
    xi_d_dot: str = "difference"   # one of XI_D_DOT_READINGS (eq 36)

    @classmethod
    def real_names(cls):
        """The Real parameters (all but the choice ``xi_d_dot``)."""
        return tuple(f.name for f in fields(cls) if f.name != "xi_d_dot")


def shunt_step(V, e, A, B, D, h):
    """Exact solution of eq 16 over h with e held constant.

    eq 16: dV/dt = -A V + (B - V) max(e,0) - (D + V) max(-e,0)
                 = -(A + |e|) V + G,  G = B e (e >= 0), D e (e < 0)   (eq 17-18)
    Linear with constant coefficients: V(h) = V* + (V0 - V*) exp(-lam h),
    lam = A + |e|, V* = G / lam. V(h) is a convex combination of V0 and V*, both in
    (-D, B), so V stays in (-D, B) for any e and any h >= 0 (docs/controller.md).
    """
    if e >= 0.0:
        lam = A + e
        G = B * e
    else:
        lam = A - e
        G = D * e
    if lam <= 0.0:          # A = 0 and e = 0: dV/dt = 0
        return V
    x = lam * h
    Vs = G / lam
    if x < 700.0:
        Vs = Vs + (V - Vs) * math.exp(-x)
    # float guard: the exact value lies in (-D, B); rounding of the line above can
    # land one ulp outside when V or V* sits at a bound (e.g. |e| >> A). Not a limiter.
    if Vs > B:
        return B
    if Vs < -D:
        return -D
    return Vs


def shunt_rate(V, e, A, B, D):
    """Right-hand side of eq 16 (eq 17 vector form), used for K dVs/dt (eq 27, 41)."""
    if e >= 0.0:
        return -(A + e) * V + B * e
    return -(A - e) * V + D * e


def _wrap(a):
    """Angle to (-pi, pi]."""
    if -math.pi < a <= math.pi:
        return a
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class BacksteppingModel:
    """Controller state (12 shunting states, derivative-filter state) and the law."""

    def __init__(self, params: ControllerParams, gains: dict | None = None,
                 law: str = "bioinspired"):
        if law not in LAWS:
            raise ValueError(f"BacksteppingController: law {law!r} is not one of {', '.join(LAWS)}")
        if params.xi_d_dot not in XI_D_DOT_READINGS:
            raise ValueError(f"BacksteppingController: xi_d_dot {params.xi_d_dot!r} is not one of "
                             f"{', '.join(XI_D_DOT_READINGS)}")
        if params.xi_d_dot == "filtered" and not params.tau_xi_d > 0.0:
            raise ValueError(f"BacksteppingController: tau_xi_d = {params.tau_xi_d!r} must be > 0 s "
                             "when xi_d_dot = 'filtered'")
        g = default_gains()
        if gains:
            unknown = set(gains) - set(g)
            if unknown:
                raise ValueError(f"BacksteppingController: unknown gains {sorted(unknown)}")
            g.update(gains)
        self.p = params
        self.law = law
        self.bio = law == "bioinspired"
        order = [f"{lvl}_{a}" for lvl in (1, 2) for a in TRANS_AXES] + \
                [f"{lvl}_{a}" for lvl in (3, 4) for a in ROT_AXES]
        self.A = tuple(float(g["A" + k]) for k in order)
        self.B = tuple(float(g["B" + k]) for k in order)
        self.D = tuple(float(g["D" + k]) for k in order)
        self.K = tuple(float(g["K" + k]) for k in order)
        self.reading = params.xi_d_dot
        self.V = [0.0] * 12
        self.q = None            # "filtered": filter state (phi_d, theta_d), None until first step
        self.xi_prev = None      # "difference": (phi_d, theta_d) of the previous step, None at first
        self.h_prev = 0.0        # "difference": length of the previous communication step
        self._e = (0.0,) * 12    # errors of the last compute(), used by advance()
        self._xi_d = (0.0, 0.0)

    # ------------------------------------------------------------------ one level
    def _level(self, i, e, e_dot):
        """(V_s, dV_s/dt) of error i: shunting state (eq 16) or sat(e) (Sec 4)."""
        if self.bio:
            V = self.V[i]
            return V, shunt_rate(V, e, self.A[i], self.B[i], self.D[i])
        B, D = self.B[i], self.D[i]
        if e >= B:
            return B, 0.0
        if e <= -D:
            return -D, 0.0
        return e, e_dot

    def compute(self, r, s):
        """Control outputs from reference r (12) and estimated state s (12).

        Returns (thrust, tau_roll, tau_pitch, tau_yaw, acc_cmd x,y,z, acc_cmd phi,theta,psi,
        phi_d, theta_d, saturated, V_s (12)).
        """
        p = self.p
        K = self.K
        m = p.m
        x, vx, y, vy, z, vz, phi, dphi, th, dth, psi, dpsi = s
        pos = (x, y, z)
        vel = (vx, vy, vz)
        cd = (p.c_dx, p.c_dy, p.c_dz)
        Vout = [0.0] * 12
        errs = [0.0] * 12
        U = [0.0, 0.0, 0.0]
        acc = [0.0, 0.0, 0.0]
        for k in range(3):
            pd, vd, ad = r[3 * k], r[3 * k + 1], r[3 * k + 2]
            ep = pd - pos[k]                                   # eq 19
            V1, dV1 = self._level(k, ep, vd - vel[k])
            alpha1 = vd + K[k] * V1                            # eq 22
            ev = alpha1 - vel[k]                               # eq 24
            V2, _ = self._level(3 + k, ev, 0.0)
            f = -cd[k] / m * vel[k]                            # eq 13 (drag; -g goes into U_z, eq 30)
            a_cmd = ad + K[k] * dV1 + ep + K[3 + k] * V2       # eq 27 without -f: eq 48 row
            acc[k] = a_cmd
            U[k] = a_cmd - f                                   # eq 27
            errs[k], errs[3 + k] = ep, ev
            Vout[k], Vout[3 + k] = V1, V2
        Ux, Uy, Uz = U
        psi_d = r[9]
        cps, sps = math.cos(psi_d), math.sin(psi_d)
        den = Uz + p.g
        if den < 1e-6:          # eq 31 needs U_z + g > 0 (upward thrust); guard
            den = 1e-6
        theta_d = math.atan((Ux * cps + Uy * sps) / den)                       # eq 31
        phi_d = math.atan(math.cos(theta_d) * (Ux * sps - Uy * cps) / den)     # eq 31
        U1 = m * math.sqrt(Ux * Ux + Uy * Uy + (Uz + p.g) * (Uz + p.g))        # eq 32

        # xi_d_dot of phi_d, theta_d (alpha2, eq 36; docs/controller.md 2.4)
        reading = self.reading
        if reading == "difference" and self.xi_prev is not None:
            # backward difference over the last communication step
            dphi_d = (phi_d - self.xi_prev[0]) / self.h_prev
            dth_d = (theta_d - self.xi_prev[1]) / self.h_prev
        elif reading == "filtered" and self.q is not None:
            # dirty derivative (ours, not the paper's)
            dphi_d = (phi_d - self.q[0]) / p.tau_xi_d
            dth_d = (theta_d - self.q[1]) / p.tau_xi_d
        else:
            dphi_d = dth_d = 0.0     # first step, or "dropped" (not the paper's reading)
        self._xi_d = (phi_d, theta_d)
        xi_d = (phi_d, theta_d, psi_d)
        xi_dd = (dphi_d, dth_d, r[10])
        xi_ddd = (0.0, 0.0, r[11])          # eq 42 / Remark 3: phi_d, theta_d second derivatives dropped
        ang = (phi, th, psi)
        rate = (dphi, dth, dpsi)
        # Omega_bar (eq 13) from eq 15 with U2 = U3 = 0 (exact to first order in U2, U3)
        a = U1 / p.k_d
        b = 0.0  # filled after U4
        Ixx, Iyy, Izz = p.Ixx, p.Iyy, p.Izz
        racc = [0.0, 0.0, 0.0]
        for k in range(3):
            i3, i4 = 6 + k, 9 + k
            ew = xi_d[k] - ang[k]                              # eq 33
            if k == 2:
                ew = _wrap(ew)                                 # yaw error wrapped to (-pi, pi]
            V3, dV3 = self._level(i3, ew, xi_dd[k] - rate[k])
            alpha2 = xi_dd[k] + K[i3] * V3                     # eq 36
            emu = alpha2 - rate[k]                             # eq 38
            V4, _ = self._level(i4, emu, 0.0)
            racc[k] = xi_ddd[k] + K[i3] * dV3 + ew + K[i4] * V4   # eq 41-42 without -f: eq 48 row
            errs[i3], errs[i4] = ew, emu
            Vout[i3], Vout[i4] = V3, V4
        # eq 47: U4 = Izz (-f_psi + ...); f_psi from eq 13 row 6
        f_psi = (Ixx - Iyy) / Izz * dphi * dth - p.k_dz / Izz * dpsi * dpsi
        tau_yaw = Izz * (racc[2] - f_psi)                                          # eq 47
        b = tau_yaw / p.k_p
        s13, s24 = 0.5 * (a + b), 0.5 * (a - b)
        om_bar = 2.0 * (math.sqrt(max(s13, 0.0) * 0.5) - math.sqrt(max(s24, 0.0) * 0.5))
        gyro = p.Ir * om_bar
        f_phi = (Iyy - Izz) / Ixx * dth * dpsi - gyro / Ixx * dth - p.k_dx / Ixx * dphi * dphi  # eq 13 row 4
        f_th = (Izz - Ixx) / Iyy * dphi * dpsi - gyro / Iyy * dphi - p.k_dy / Iyy * dth * dth   # eq 13 row 5
        tau_roll = Ixx * (racc[0] - f_phi)     # eq 45: l*U2 = Ixx (...)
        tau_pitch = Iyy * (racc[1] - f_th)     # eq 46: l*U3 = Iyy (...)
        self._e = tuple(errs)

        sat = 0.0
        if p.omega_max > 0.0:
            U1, tau_roll, tau_pitch, tau_yaw, sat = self._limit(U1, tau_roll, tau_pitch, tau_yaw)
        return (U1, tau_roll, tau_pitch, tau_yaw, acc[0], acc[1], acc[2],
                racc[0], racc[1], racc[2], phi_d, theta_d, sat) + tuple(Vout)

    def _limit(self, T, tr, tp, ty):
        """Thrust to [0, 4 k_d w_max^2]; torques scaled by one factor so eq 15 gives
        squared rotor speeds in [0, w_max^2] (thrust priority, torque direction kept)."""
        p = self.p
        w2 = p.omega_max * p.omega_max
        sat = 0.0
        Tmax = 4.0 * p.k_d * w2
        if T > Tmax:
            T, sat = Tmax, 1.0
        elif T < 0.0:
            T, sat = 0.0, 1.0
        s0 = T / (4.0 * p.k_d)           # common squared speed from thrust
        # eq 15 inverse: squared speed deviations produced by the torques
        u2 = tr / (p.l * p.k_d)
        u3 = tp / (p.l * p.k_d)
        u4 = ty / (4.0 * p.k_p)
        ds = (-0.5 * u3 + u4, 0.5 * u2 - u4, 0.5 * u3 + u4, -0.5 * u2 - u4)
        lam = 1.0
        for d in ds:
            if d > 0.0:
                top = (w2 - s0) / d
                if top < lam:
                    lam = top
            elif d < 0.0:
                top = s0 / -d
                if top < lam:
                    lam = top
        if lam < 1.0:
            lam = max(lam, 0.0)
            tr, tp, ty = lam * tr, lam * tp, lam * ty
            sat = 1.0
        return T, tr, tp, ty, sat

    def advance(self, h):
        """Advance the shunting states (eq 16, exact, errors of the last compute held)
        and the state of the xi_d_dot reading over h."""
        if self.bio:
            V, e, A, B, D = self.V, self._e, self.A, self.B, self.D
            for i in range(12):
                V[i] = shunt_step(V[i], e[i], A[i], B[i], D[i], h)
        reading = self.reading
        if reading == "difference":
            if h > 0.0:      # a zero-length step keeps the previous difference
                self.xi_prev = self._xi_d
                self.h_prev = h
        elif reading == "filtered":
            tau = self.p.tau_xi_d
            pd, td = self._xi_d
            if self.q is None:
                self.q = (pd, td)
            else:
                c = 1.0 - math.exp(-h / tau)
                q0, q1 = self.q
                self.q = (q0 + (pd - q0) * c, q1 + (td - q1) * c)
