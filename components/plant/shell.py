"""FMU shell of the quadrotor plant (model name ``Quadrotor``).

The interface is the plant contract an external vehicle model must offer; see
README "Interface". Outputs depend on no input (the plant integrates), so the
plant breaks every feedback loop for the master.
"""
from ..common.contract import ContractSlices, ContractStep, contract_inputs, state_outputs
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, int_par, real_out, real_par, str_par
from ..common.interface import HELIX_RUN_TIME, SAMPLING_TIME, STATE_NAMES, STATE_UNITS, VEHICLE_PARAM_DECL
from .model import MODELS, QuadrotorModel, QuadrotorParams

_CONTROL_DESC = {
    "thrust": "total rotor thrust U1 (eq 7, 13)",
    "tau_roll": "body roll torque = l*U2 (eq 13, 45)",
    "tau_pitch": "body pitch torque = l*U3 (eq 13, 46)",
    "tau_yaw": "body yaw torque = U4 (eq 13, 47)",
}


def _variables():
    out = contract_inputs(_CONTROL_DESC, lambda axis, unit: f"disturbance acceleration on {axis} (eq 13)")
    out += state_outputs()
    for i in range(1, 5):
        out.append(real_out(f"rotor_speed_{i}", "rad/s",
                            f"speed of rotor {i} over the last step, from eq 15 (clamped)",
                            symbol=f"Omega_{i}"))
    defaults = QuadrotorParams()
    for name in QuadrotorParams.names():
        unit, desc, sym, lo = VEHICLE_PARAM_DECL[name]
        out.append(real_par(name, unit, desc, getattr(defaults, name), symbol=sym, min=lo))
    out.append(str_par("model", "dynamics: 'paper' (eq 13) or 'rigid_body' (eq 1-6)", "paper", MODELS))
    out.append(int_par("substeps", "RK4 steps per communication step", 1, min=1, max=100000))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_par(name + "_0", unit, f"initial {name}", 0.0))
    return tuple(out)


class Quadrotor(ContractStep, Fmi2Slave):
    """Quadrotor plant, eq 1-15 of the paper, RK4 inside each communication step."""

    EQUATIONS = ("eq 1 (rotation), eq 3-4 (Euler-angle kinematics), eq 5-6 (Newton-Euler, model "
                 "rigid_body), eq 8 (translational drag), eq 10 (rotational friction), eq 11 "
                 "(gyroscopic torque), eq 13 (model paper), eq 15 (rotor speeds, clamped)")
    description = "Quadrotor plant (paper eq 1-15), thrust/torque inputs, 12 states out"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        self._io = ContractSlices(vr)   # slices of self.values (block: consecutive value references)
        self._out_rotor = block([vr[f"rotor_speed_{i}"] for i in range(1, 5)])

    def setup(self):
        params = QuadrotorParams(**{n: self.p(n) for n in QuadrotorParams.names()})
        x0 = [self.p(n + "_0") for n in STATE_NAMES]
        self.model = QuadrotorModel(params, self.p("model"), x0, self.p("substeps"))
        self._write_outputs()

    def _write_outputs(self, state=None):
        v = self.values
        v[self._io.states] = self.model.state() if state is None else state   # 12 states
        v[self._out_rotor] = self.model.rotor                               # 4 speeds
