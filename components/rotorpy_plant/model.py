"""RotorPy's multirotor behind the plant contract: a plain Python model (no FMI).

RotorPy (PyPI ``rotorpy``, MIT; Folk et al., "RotorPy: A Python-based Multirotor Simulator with
Aerodynamics for Education and Research", arXiv:2306.04485) integrates a quaternion rigid body
with first-order motor dynamics, rotor drag, induced inflow, translational lift and parasitic
drag. This module drives its ``Multirotor`` with the project's plant inputs and returns the
plant's outputs, converting on the way (docs/vendor_plant.md, "The RotorPy plant"):

* controls: collective thrust and body moments are RotorPy's ``cmd_ctbm`` abstraction; its own
  allocation turns them into commanded rotor speeds, clipped to the vehicle's limits;
* attitude: RotorPy's quaternion [i, j, k, w] (body to world) <-> ZYX Euler angles
  (R = Rz(psi) Ry(theta) Rx(phi), the paper's eq 1), psi unwrapped so it stays continuous;
* rates: RotorPy's body rates <-> Euler-angle rates (eq 3-4, ``common/kinematics.py``, as our plant);
* disturbances d: added to the world acceleration and to the body angular acceleration, the
  meaning they have in our ``rigid_body`` plant (eq 5-6 + d);
* process noise w: added once per communication step to the interface states, as our plant does.

RotorPy itself is imported when a model is made (it is an optional extra); nothing here
changes its code: the derivative is RotorPy's ``Multirotor._s_dot_fn`` with the disturbances
added, integrated by RotorPy's own choice (scipy's ``solve_ivp``, RK45) or a fixed-step RK4.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from ..common.interface import STATE_NAMES, TABLE1
from ..common.kinematics import body_rates, euler_rates

VEHICLES = ("paper_plus", "paper_x", "hummingbird", "crazyflie", "px4_sih")
INTEGRATORS = ("RK45", "RK23", "DOP853", "rk4")   # scipy's solve_ivp methods, or fixed-step RK4
G = 9.81   # m/s2: RotorPy's gravity (Multirotor.g, not a parameter of RotorPy)

INSTALL_HINT = ("RotorPyQuadrotor needs the Python package rotorpy (an optional extra of this "
                "project): pip install 'rotorpy==3.0.0', or python3 make.py setup in a checkout")

# RotorPy's parameter modules of the vehicles it ships
_ROTORPY_MODULES = {
    "hummingbird": "rotorpy.vehicles.hummingbird_params",
    "crazyflie": "rotorpy.vehicles.crazyflie_params",
    "px4_sih": "rotorpy.vehicles.px4_sihsim_quadx_params",
}
# aerodynamic coefficients of the Table 1 vehicle: Table 1 has only the linear drag of eq 8,
# which RotorPy cannot express; the Hummingbird's (the nearest vehicle: 0.5 kg) stand in (ours)
_AERO_KEYS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")


class MissingRotorPy(ImportError):
    """rotorpy is not installed in the Python that runs the FMU."""


def rotorpy_multirotor():
    """RotorPy's ``Multirotor`` class, or MissingRotorPy with the install command."""
    try:
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as e:
        raise MissingRotorPy(f"{INSTALL_HINT} (import failed: {e})") from None
    return Multirotor


def _paper_vehicle(layout: str) -> dict:
    """Table 1's vehicle as a RotorPy parameter dictionary, + or X rotor layout.

    + layout: rotor 1 on +x, 2 on +y, 3 on -x, 4 on -y, so RotorPy's allocation is eq 15
    (roll k_d l (s2 - s4), pitch k_d l (s3 - s1), yaw k_p (s1 - s2 + s3 - s4)) and rotor i is
    the paper's rotor i. X layout: the Hummingbird's arm directions at Table 1's arm length."""
    import importlib
    hb = importlib.import_module(_ROTORPY_MODULES["hummingbird"]).quad_params
    ell = TABLE1["l"]
    if layout == "plus":
        pos = {"r1": ell * np.array([1.0, 0.0, 0.0]), "r2": ell * np.array([0.0, 1.0, 0.0]),
               "r3": ell * np.array([-1.0, 0.0, 0.0]), "r4": ell * np.array([0.0, -1.0, 0.0])}
    else:
        pos = {k: ell / np.linalg.norm(v) * v for k, v in hb["rotor_pos"].items()}
    params = {
        "mass": TABLE1["m"], "Ixx": TABLE1["Ixx"], "Iyy": TABLE1["Iyy"], "Izz": TABLE1["Izz"],
        "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0,
        "num_rotors": 4, "rotor_pos": pos, "rotor_directions": np.array([1, -1, 1, -1]),
        "rI": np.zeros(3),
        "k_eta": TABLE1["k_d"], "k_m": TABLE1["k_p"],
        "tau_m": hb["tau_m"],                       # Table 1 gives no motor lag: the Hummingbird's
        "rotor_speed_min": 0.0, "rotor_speed_max": math.inf,   # like our plant's omega_max = 0
        "motor_noise_std": 0.0,
    }
    params.update({k: hb[k] for k in _AERO_KEYS})
    return params


def vehicle_params(name: str) -> dict:
    """RotorPy's parameter dictionary of a vehicle (a copy: RotorPy's module stays untouched)."""
    if name == "paper_plus":
        return _paper_vehicle("plus")
    if name == "paper_x":
        return _paper_vehicle("x")
    if name not in _ROTORPY_MODULES:
        raise ValueError(f"RotorPyQuadrotor: vehicle {name!r} is not one of {', '.join(VEHICLES)}")
    import importlib
    return copy.deepcopy(importlib.import_module(_ROTORPY_MODULES[name]).quad_params)


def hover_speed(params: dict) -> float:
    """Rotor speed [rad/s] at which four rotors carry the weight: sqrt(m g / (4 k_eta))."""
    return math.sqrt(params["mass"] * G / (params["num_rotors"] * params["k_eta"]))


def controller_model(name: str) -> dict:
    """The controller's model of a vehicle (its VehicleParams) set from RotorPy's parameters.

    Mass and inertias as they are; thrust and yaw factors k_eta, k_m; the arm length of the +
    layout the controller's eq 15 assumes: l = |r_x| of a + vehicle, l = 2 |r_x| of an X vehicle
    (the + arm whose rotor pair needs the same squared-speed change for a roll moment as the X
    vehicle's four rotors; it only matters to the controller's omega_max limits); Ir = 0 (RotorPy models no rotor inertia); the
    drag of eq 8 linearised at hover and zero airspeed: rotor drag -Omega k_d v per rotor gives
    c_dx = c_dy = 4 Omega_h k_d and c_dz = 4 Omega_h k_z (parasitic drag |v| c_D v has zero slope
    there); omega_max the vehicle's rotor limit (0 where it has none). Ours, docs/vendor_plant.md."""
    p = vehicle_params(name)
    omega_h = hover_speed(p)
    n = p["num_rotors"]
    r1 = [abs(float(c)) for c in p["rotor_pos"]["r1"][:2]]
    arm = 2.0 * r1[0] if min(r1) > 1e-9 else max(r1)   # X: both components; +: one
    wmax = p["rotor_speed_max"]
    return {
        "m": float(p["mass"]), "Ixx": float(p["Ixx"]), "Iyy": float(p["Iyy"]), "Izz": float(p["Izz"]),
        "Ir": 0.0, "l": arm, "k_d": float(p["k_eta"]), "k_p": float(p["k_m"]),
        "c_dx": n * omega_h * float(p.get("k_d", 0.0)), "c_dy": n * omega_h * float(p.get("k_d", 0.0)),
        "c_dz": n * omega_h * float(p.get("k_z", 0.0)),
        "omega_max": 0.0 if math.isinf(wmax) else float(wmax),
    }


# ---------------------------------------------------------------- attitude conversions
def quat_from_euler(phi, th, psi):
    """ZYX Euler angles (eq 1: R = Rz(psi) Ry(theta) Rx(phi)) -> quaternion [i, j, k, w]."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * th), math.sin(0.5 * th)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def euler_from_quat(qx, qy, qz, qw, psi_prev=None):
    """Quaternion [i, j, k, w] -> ZYX Euler angles; psi taken within pi of ``psi_prev``."""
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    phi = math.atan2(r21, r22)
    th = math.asin(max(-1.0, min(1.0, -r20)))
    psi = math.atan2(r10, r00)
    if psi_prev is not None:   # continuous yaw: the branch nearest the last value
        psi += 2.0 * math.pi * round((psi_prev - psi) / (2.0 * math.pi))
    return phi, th, psi


class RotorPyModel:
    """One RotorPy multirotor with the plant contract's state, inputs and outputs."""

    def __init__(self, vehicle: str = "paper_plus", aero: bool = True, motor_dynamics: bool = True,
                 integrator: str = "RK45", rtol: float = 1e-3, atol: float = 1e-6,
                 substeps: int = 1, tau_m: float = 0.0, rotor_speed_max: float = 0.0,
                 rotor_speed_0: float = -1.0, initial_state=None):
        if integrator not in INTEGRATORS:
            raise ValueError(f"RotorPyQuadrotor: integrator {integrator!r} is not one of "
                             f"{', '.join(INTEGRATORS)}")
        if substeps < 1:
            raise ValueError(f"RotorPyQuadrotor: substeps must be >= 1, got {substeps}")
        Multirotor = rotorpy_multirotor()
        params = vehicle_params(vehicle)
        if tau_m > 0.0:
            params["tau_m"] = float(tau_m)
        if rotor_speed_max > 0.0:
            params["rotor_speed_max"] = float(rotor_speed_max)
        self.params = params
        self.vehicle_name = vehicle
        self.motor_dynamics = bool(motor_dynamics)
        self.integrator = integrator
        self.rtol, self.atol = float(rtol), float(atol)
        self.substeps = int(substeps)
        self.omega_0 = hover_speed(params) if rotor_speed_0 < 0.0 else float(rotor_speed_0)
        x0 = [float(v) for v in initial_state] if initial_state is not None else [0.0] * 12
        if len(x0) != 12:
            raise ValueError("RotorPyQuadrotor: initial state must have 12 entries")
        self.vehicle = Multirotor(params, control_abstraction="cmd_ctbm", aero=bool(aero),
                                  enable_ground=False,
                                  integrator_kwargs={"method": integrator if integrator != "rk4"
                                                     else "RK45", "rtol": self.rtol, "atol": self.atol})
        self.psi = x0[10]
        self.s = self._pack(x0, (self.omega_0,) * 4)
        self.cmd = (0.0, 0.0, 0.0, 0.0)
        self.saturated = False

    # ------------------------------------------------------------ RotorPy's state vector
    def _pack(self, x, rotor):
        """Interface state (Euler angles and rates) + rotor speeds -> RotorPy's 20-vector."""
        q = quat_from_euler(x[6], x[8], x[10])
        pr, qr, rr = body_rates(x[6], x[8], x[7], x[9], x[11])   # eq 4
        s = np.zeros(20)
        s[0:3] = (x[0], x[2], x[4])
        s[3:6] = (x[1], x[3], x[5])
        s[6:10] = q
        s[10:13] = (pr, qr, rr)
        s[16:20] = rotor
        return s

    def state(self):
        """The 12 interface states: positions, velocities, ZYX Euler angles, Euler-angle rates."""
        s = self.s.tolist()
        phi, th, psi = euler_from_quat(s[6], s[7], s[8], s[9], self.psi)
        dphi, dth, dpsi = euler_rates(phi, th, s[10], s[11], s[12])   # eq 3-4
        return (s[0], s[3], s[1], s[4], s[2], s[5], phi, dphi, th, dth, psi, dpsi)

    def rotor_speeds(self):
        return tuple(self.s[16:20].tolist())

    def quaternion(self):
        return tuple(self.s[6:10].tolist())

    def body_rates(self):
        return tuple(self.s[10:13].tolist())

    # ------------------------------------------------------------ one communication step
    def _command(self, thrust, tau_roll, tau_pitch, tau_yaw):
        """RotorPy's cmd_ctbm allocation (its TM_to_f), clipped to the rotor limits."""
        v = self.vehicle
        raw = v.get_cmd_motor_speeds(None, {"cmd_thrust": thrust,
                                            "cmd_moment": np.array((tau_roll, tau_pitch, tau_yaw))})
        cmd = np.clip(raw, v.rotor_speed_min, v.rotor_speed_max)
        self.saturated = bool(np.any(cmd != raw))
        return cmd

    def step(self, h, thrust, tau_roll, tau_pitch, tau_yaw, d=(0.0,) * 6, w=None):
        """Advance by h with the controls and disturbances held (zero-order hold)."""
        cmd = self._command(thrust, tau_roll, tau_pitch, tau_yaw)
        self.cmd = tuple(cmd.tolist())
        s = self.s.copy()
        if not self.motor_dynamics:
            s[16:20] = cmd   # the rotor state at the command: RotorPy's lag term is then exactly 0
        f = self.vehicle._s_dot_fn
        d_lin = np.array(d[0:3], dtype=float)
        d_ang = np.array(d[3:6], dtype=float)
        disturbed = any(d)

        def deriv(t, y):
            out = f(t, y, cmd)
            if disturbed:            # the meaning of d in our rigid_body plant (eq 5-6 + d)
                out[3:6] += d_lin
                out[10:13] += d_ang
            return out

        dt = h / self.substeps
        for _ in range(self.substeps):
            if self.integrator == "rk4":
                k1 = deriv(0.0, s)
                k2 = deriv(0.5 * dt, s + 0.5 * dt * k1)
                k3 = deriv(0.5 * dt, s + 0.5 * dt * k2)
                k4 = deriv(dt, s + dt * k3)
                s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            else:
                sol = self._solve_ivp(deriv, (0.0, dt), s, method=self.integrator,
                                      rtol=self.rtol, atol=self.atol)
                if not sol.success:
                    raise RuntimeError(f"RotorPyQuadrotor: {self.integrator} failed over a step of "
                                       f"{dt!r} s: {sol.message}")
                s = sol.y[:, -1].copy()
            s[6:10] /= np.linalg.norm(s[6:10])   # RotorPy's Multirotor.step renormalises too
        self.s = s
        x = self.state()
        self.psi = x[10]
        if w is not None and any(w):
            # process noise: added once per communication step, on the interface states
            x = tuple(a + b for a, b in zip(x, w))
            self.s = self._pack(x, s[16:20].copy())
            self.psi = x[10]
        return x

    @property
    def _solve_ivp(self):
        import scipy.integrate
        return scipy.integrate.solve_ivp


__all__ = ["G", "INSTALL_HINT", "INTEGRATORS", "MissingRotorPy", "RotorPyModel", "STATE_NAMES",
           "VEHICLES", "controller_model", "euler_from_quat", "hover_speed", "quat_from_euler",
           "rotorpy_multirotor", "vehicle_params"]
