"""The plant contract's variables, declared once for every plant FMU (docs/vendor_plant.md "The
interface contract"): the controls, disturbances d_<axis> and process-noise increments w_<state> in,
the 12 states out (paper P order), and the slices of ``ProjectSlave.values`` that hold them. Our
plant and the RotorPy plant both declare their interface from here, so each packs only its own
folder and ``common``."""
from .fmi import block, real_in, real_out
from .interface import (
    CONTROL_NAMES, CONTROL_SYMBOLS, CONTROL_UNITS, DISTURBANCE_NAMES, DISTURBANCE_UNITS,
    PROCESS_NOISE_PREFIX, STATE_DESC, STATE_NAMES, STATE_UNITS,
)


def contract_inputs(control_desc: dict, disturbance_desc) -> list:
    """The plant contract's inputs: controls, disturbances d_<axis> (``disturbance_desc(axis,
    unit)`` describes one), process-noise increments w_<state>. Every plant FMU declares these."""
    out = []
    for name, unit, sym in zip(CONTROL_NAMES, CONTROL_UNITS, CONTROL_SYMBOLS):
        out.append(real_in(name, unit, control_desc[name], symbol=sym))
    for name, unit in zip(DISTURBANCE_NAMES, DISTURBANCE_UNITS):
        axis = name[2:]
        out.append(real_in(name, unit, disturbance_desc(axis, unit), symbol=f"d_{axis}"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_in(PROCESS_NOISE_PREFIX + name, unit,
                           f"process-noise increment added to {name} once per communication step"))
    return out


def state_outputs(note=lambda name, unit: "") -> list:
    """The contract's 12 state outputs (paper P order), ``note`` appended to a description."""
    out = []
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        desc, sym = STATE_DESC[name]
        out.append(real_out(name, unit, desc + note(name, unit), symbol=sym))
    return out


class ContractSlices:
    """The slices of ``ProjectSlave.values`` that hold the contract's inputs and state outputs."""

    def __init__(self, vr: dict):
        self.controls = block([vr[n] for n in CONTROL_NAMES])
        self.disturbances = block([vr[n] for n in DISTURBANCE_NAMES])
        self.noise = block([vr[PROCESS_NOISE_PREFIX + n] for n in STATE_NAMES])
        self.states = block([vr[n] for n in STATE_NAMES])


class ContractStep:
    """The doStep of a plant FMU (a mixin before ``ProjectSlave``): the contract's controls,
    disturbances and noise from ``self._io`` (ContractSlices) into ``self.model.step(h, thrust,
    tau_roll, tau_pitch, tau_yaw, d, w)``, whose 12 states the shell's ``_write_outputs`` writes."""

    def step(self, t, h):
        v = self.values
        io = self._io
        thrust, tau_roll, tau_pitch, tau_yaw = v[io.controls]
        self._write_outputs(self.model.step(h, thrust, tau_roll, tau_pitch, tau_yaw,
                                            v[io.disturbances], v[io.noise]))
