"""FMU shell of the quadrotor plant (model name ``Quadrotor``).

The interface is the plant contract an external vehicle model must offer; see
README "Interface". Outputs depend on no input (the plant integrates), so the
plant breaks every feedback loop for the master.
"""
from components.common.states import STATE_DESC
from components.common.fmi import ProjectSlave as Fmi2Slave
from components.common.fmi import Var, int_par, real_in, real_out, real_par, str_par
from components.plant.model import (
    CONTROL_NAMES, DISTURBANCE_NAMES, MODELS, STATE_NAMES, STATE_UNITS,
    QuadrotorModel, QuadrotorParams,
)

_STATE_DESC = STATE_DESC

_PARAM_DECL = {
    "m": ("kg", "vehicle mass (Table 1)", "m", 1e-6, None),
    "g": ("m/s2", "gravitational acceleration (Table 1)", "g", 0.0, None),
    "Ixx": ("kg.m2", "inertia about body x (Table 1)", "I_xx", 1e-12, None),
    "Iyy": ("kg.m2", "inertia about body y (Table 1)", "I_yy", 1e-12, None),
    "Izz": ("kg.m2", "inertia about body z (Table 1)", "I_zz", 1e-12, None),
    "Ir": ("kg.m2", "rotor inertia, gyroscopic term eq 11/13 (Table 1)", "I_r", 0.0, None),
    "l": ("m", "arm length, centre of mass to rotor (Table 1 'd (m)')", "l", 1e-9, None),
    "k_d": ("N.s2/rad2", "rotor thrust factor eq 7/15 (Table 1 'd (N.m.s2)')", "k_d", 1e-15, None),
    "k_p": ("N.m.s2/rad2", "rotor drag factor eq 12/15 (Table 1 'k_p (N.s2)')", "k_p", 1e-15, None),
    "c_dx": ("kg/s", "translational drag x, eq 8 (Table 1)", "c_dx", 0.0, None),
    "c_dy": ("kg/s", "translational drag y, eq 8 (Table 1)", "c_dy", 0.0, None),
    "c_dz": ("kg/s", "translational drag z, eq 8 (Table 1)", "c_dz", 0.0, None),
    "k_dx": ("N.m.s2/rad2", "rotational friction x, eq 10 (not in Table 1)", "k_dx", 0.0, None),
    "k_dy": ("N.m.s2/rad2", "rotational friction y, eq 10 (not in Table 1)", "k_dy", 0.0, None),
    "k_dz": ("N.m.s2/rad2", "rotational friction z, eq 10 (not in Table 1)", "k_dz", 0.0, None),
    "omega_max": ("rad/s", "maximum rotor speed, 0 for none (eq 15 clamp)", None, 0.0, None),
}


def _variables():
    out = []
    ctl = {
        "thrust": ("N", "total rotor thrust U1 (eq 7, 13)", "U_1"),
        "tau_roll": ("N.m", "body roll torque = l*U2 (eq 13, 45)", "l U_2"),
        "tau_pitch": ("N.m", "body pitch torque = l*U3 (eq 13, 46)", "l U_3"),
        "tau_yaw": ("N.m", "body yaw torque = U4 (eq 13, 47)", "U_4"),
    }
    for name in CONTROL_NAMES:
        unit, desc, sym = ctl[name]
        out.append(real_in(name, unit, desc, symbol=sym))
    for name in DISTURBANCE_NAMES:
        axis = name[2:]
        unit = "m/s2" if axis in ("x", "y", "z") else "rad/s2"
        out.append(real_in(name, unit, f"disturbance acceleration on {axis} (eq 13)", symbol=f"d_{axis}"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_in("w_" + name, unit,
                           f"process-noise increment added to {name} once per communication step"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        desc, sym = _STATE_DESC[name]
        out.append(real_out(name, unit, desc, symbol=sym))
    for i in range(1, 5):
        out.append(real_out(f"rotor_speed_{i}", "rad/s",
                            f"speed of rotor {i} over the last step, from eq 15 (clamped)",
                            symbol=f"Omega_{i}"))
    defaults = QuadrotorParams()
    for name in QuadrotorParams.names():
        unit, desc, sym, lo, hi = _PARAM_DECL[name]
        out.append(real_par(name, unit, desc, getattr(defaults, name), symbol=sym, min=lo, max=hi))
    out.append(str_par("model", "dynamics: 'paper' (eq 13) or 'rigid_body' (eq 1-6)", "paper", MODELS))
    out.append(int_par("substeps", "RK4 steps per communication step", 1, min=1, max=100000))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_par(name + "_0", unit, f"initial {name}", 0.0))
    return tuple(out)


class Quadrotor(Fmi2Slave):
    """Quadrotor plant, eq 1-15 of the paper, RK4 inside each communication step."""

    description = "Quadrotor plant (paper eq 1-15), thrust/torque inputs, 12 states out"
    VARIABLES = _variables()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        self._in_ctl = [vr[n] for n in CONTROL_NAMES]
        self._in_d = [vr[n] for n in DISTURBANCE_NAMES]
        self._in_w = [vr["w_" + n] for n in STATE_NAMES]
        self._out_x = [vr[n] for n in STATE_NAMES]
        self._out_rotor = [vr[f"rotor_speed_{i}"] for i in range(1, 5)]

    def setup(self):
        params = QuadrotorParams(**{n: self.p(n) for n in QuadrotorParams.names()})
        x0 = [self.p(n + "_0") for n in STATE_NAMES]
        self.model = QuadrotorModel(params, self.p("model"), x0, self.p("substeps"))
        self._write_outputs()

    def _write_outputs(self):
        v = self.values
        for i, x in zip(self._out_x, self.model.state()):
            v[i] = x
        for i, x in zip(self._out_rotor, self.model.rotor):
            v[i] = x

    def step(self, t, h):
        v = self.values
        c = self._in_ctl
        self.model.step(h, v[c[0]], v[c[1]], v[c[2]], v[c[3]],
                        [v[i] for i in self._in_d], [v[i] for i in self._in_w])
        self._write_outputs()
