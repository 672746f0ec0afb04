"""FMU shell of RotorPy's multirotor behind the plant contract (model name ``RotorPyQuadrotor``).

The inputs and the 12 state outputs are exactly the ``Quadrotor`` plant's (same names, units,
meaning; docs/vendor_plant.md "The interface contract"), so a scenario swaps it in with one line
(``[components.plant] fmu = "RotorPyQuadrotor"``). Its parameters are RotorPy's (vehicle, aero,
motor dynamics, integrator), its extra outputs RotorPy's own state (quaternion, body rates,
actual and commanded rotor speeds, saturation). Outputs depend on no input.
"""
from ..common.contract import ContractSlices, ContractStep, contract_inputs, state_outputs
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, bool_par, int_par, real_out, real_par, str_par
from ..common.interface import HELIX_RUN_TIME, SAMPLING_TIME, STATE_NAMES, STATE_UNITS
from .model import INTEGRATORS, VEHICLES, RotorPyModel

_CONTROL_DESC = {
    "thrust": "collective thrust (RotorPy cmd_ctbm cmd_thrust)",
    "tau_roll": "body x moment (cmd_moment[0])",
    "tau_pitch": "body y moment (cmd_moment[1])",
    "tau_yaw": "body z moment (cmd_moment[2])",
}
QUATERNION_NAMES = ("q_x", "q_y", "q_z", "q_w")
BODY_RATE_NAMES = ("omega_x", "omega_y", "omega_z")


def _variables():
    out = contract_inputs(_CONTROL_DESC, lambda axis, unit: f"disturbance on {axis}, added to the "
                          + ("world acceleration" if unit == "m/s2" else "body angular acceleration"))
    out += state_outputs(lambda name, unit: " (ZYX Euler, from the quaternion)" if unit == "rad" else "")
    for i in range(1, 5):
        out.append(real_out(f"rotor_speed_{i}", "rad/s", f"actual speed of rotor {i} at the end of the "
                            "step (RotorPy's motor state)", symbol=f"Omega_{i}"))
    for i in range(1, 5):
        out.append(real_out(f"cmd_rotor_speed_{i}", "rad/s", f"commanded speed of rotor {i} over the "
                            "last step (RotorPy's allocation, clipped to the rotor limits)"))
    for name, axis in zip(QUATERNION_NAMES, ("i", "j", "k", "w")):
        out.append(real_out(name, "1", f"attitude quaternion, {axis} component (body to world, "
                            "RotorPy's [i, j, k, w])"))
    for name, axis in zip(BODY_RATE_NAMES, "xyz"):
        out.append(real_out(name, "rad/s", f"body angular velocity about body {axis} (RotorPy's w)"))
    out.append(real_out("rotor_saturated", "1", "1 when a commanded rotor speed was clipped to the "
                        "vehicle's limits over the last step, else 0"))
    out.append(str_par("vehicle", "RotorPy parameter set: paper_plus / paper_x = Table 1's vehicle "
                       "in + / X layout, hummingbird, crazyflie, px4_sih (RotorPy's)", "paper_plus", VEHICLES))
    out.append(bool_par("aero", "RotorPy's aerodynamics (parasitic drag, rotor drag, induced inflow, "
                        "translational lift)", True))
    out.append(bool_par("motor_dynamics", "RotorPy's first-order motor lag; false: each rotor at its "
                        "command from the start of the step", True))
    out.append(str_par("integrator", "RK45, RK23, DOP853: scipy solve_ivp (RotorPy's own: RK45); "
                       "rk4: one fixed RK4 step per substep", "RK45", INTEGRATORS))
    out.append(real_par("rtol", "1", "relative tolerance of solve_ivp", 1e-3, min=1e-14, max=1.0))
    out.append(real_par("atol", "1", "absolute tolerance of solve_ivp", 1e-6, min=1e-16, max=1.0))
    out.append(int_par("substeps", "integrator calls per communication step", 1, min=1, max=100000))
    out.append(real_par("tau_m", "s", "motor time constant; 0: the vehicle's own (Table 1 vehicle "
                        "and Hummingbird 5 ms, Crazyflie 72 ms, PX4 SIH 50 ms)", 0.0, min=0.0))
    out.append(real_par("rotor_speed_max", "rad/s", "rotor speed limit; 0: the vehicle's own "
                        "(Table 1 vehicle: none)", 0.0, min=0.0))
    out.append(real_par("rotor_speed_0", "rad/s", "initial speed of every rotor; negative: the "
                        "vehicle's hover speed", -1.0))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_par(name + "_0", unit, f"initial {name}", 0.0))
    return tuple(out)


class RotorPyQuadrotor(ContractStep, Fmi2Slave):
    """RotorPy's Multirotor (quaternion rigid body, motor lag, aerodynamics) as the plant."""

    EQUATIONS = ("RotorPy Multirotor (Folk et al. 2023, arXiv:2306.04485) under cmd_ctbm; eq 1 "
                 "(ZYX Euler angles from the quaternion), eq 3-4 (body rates to Euler-angle rates)")
    description = "RotorPy multirotor behind the plant contract: thrust/moments in, 12 states out"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        self._io = ContractSlices(vr)
        self._out_rotor = block([vr[f"rotor_speed_{i}"] for i in range(1, 5)])
        self._out_cmd = block([vr[f"cmd_rotor_speed_{i}"] for i in range(1, 5)])
        self._out_q = block([vr[n] for n in QUATERNION_NAMES])
        self._out_w = block([vr[n] for n in BODY_RATE_NAMES])
        self._out_sat = vr["rotor_saturated"]

    def setup(self):
        self.model = RotorPyModel(
            vehicle=self.p("vehicle"), aero=bool(self.p("aero")),
            motor_dynamics=bool(self.p("motor_dynamics")),
            integrator=self.p("integrator"), rtol=self.p("rtol"), atol=self.p("atol"),
            substeps=self.p("substeps"), tau_m=self.p("tau_m"),
            rotor_speed_max=self.p("rotor_speed_max"), rotor_speed_0=self.p("rotor_speed_0"),
            initial_state=[self.p(n + "_0") for n in STATE_NAMES])
        self._write_outputs()

    def _write_outputs(self, state=None):
        v, m = self.values, self.model
        v[self._io.states] = m.state() if state is None else state
        v[self._out_rotor] = m.rotor_speeds()
        v[self._out_cmd] = m.cmd
        v[self._out_q] = m.quaternion()
        v[self._out_w] = m.body_rates()
        v[self._out_sat] = 1.0 if m.saturated else 0.0
