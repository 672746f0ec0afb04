"""FMU shell of the state sensor (model name ``Sensor``).

Inputs: the 12 true states (named as the plant outputs) and the measurement
noise v_<state>. Outputs: <state>_meas = state + v_<state> (eq 51's measured
states), direct feedthrough, with optional faults (Sec 4.3). A measured output
is never NaN: a non-finite value is replaced by the channel's last good output.
See docs/disturbance_sensor.md.
"""
from ..common.fmi import ParameterError
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, real_in, real_out, real_par, str_par
from ..common.interface import (
    HELIX_RUN_TIME, SAMPLING_TIME,
    MEASURED_SUFFIX, MEASUREMENT_NOISE_PREFIX as V, STATE_NAMES, STATE_UNITS,
)
from .model import FAULT_KINDS, FaultSpecError, SensorModel, parse_faults

_FAULT_DESC = {
    "scale": "scale-factor faults 'channel=factor[@onset], ...': z = factor * (x + v)",
    "bias": "bias faults 'channel=bias[@onset], ...': z = x + v + bias (channel's unit)",
    "stuck": "stuck-at faults 'channel=value[@onset], ...': z = value (channel's unit)",
    "dropout": "dropout faults 'channel[@onset], ...': z holds the last output before onset",
}


def _variables():
    out = []
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_in(name, unit, f"true {name} (plant output)"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_in(V + name, unit, f"measurement noise on {name}"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_out(name + MEASURED_SUFFIX, unit, f"measured {name} = {name} + {V}{name}, with faults",
                            depends=(name, V + name), symbol=f"P~ ({name}), eq 51"))
    for kind in FAULT_KINDS:
        out.append(str_par("fault_" + kind, _FAULT_DESC[kind], ""))
        out.append(real_par(f"fault_{kind}_onset", "s",
                            f"onset of the {kind} faults without their own '@onset'", 0.0))
    return tuple(out)


class Sensor(Fmi2Slave):
    """Measured states z = x + v with per-channel bias/scale/stuck/dropout faults."""

    EQUATIONS = "eq 51 (measured states z = x + v); scale, bias, stuck-at, dropout faults (our own)"
    description = "State sensor: measured states = true states + measurement noise (eq 51), with faults"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        # slices of self.values (block: consecutive value references)
        self._in_x = block([vr[n] for n in STATE_NAMES])
        self._in_v = block([vr[V + n] for n in STATE_NAMES])
        self._out = block([vr[n + MEASURED_SUFFIX] for n in STATE_NAMES])

    def setup(self):
        faults = {}
        for kind in FAULT_KINDS:
            try:
                faults[kind] = parse_faults(kind, self.p("fault_" + kind), self.p(f"fault_{kind}_onset"))
            except FaultSpecError as e:
                raise ParameterError(f"Sensor ({self.instance_name}): parameter 'fault_{kind}': {e}") from None
        self.model = SensorModel(faults)

    def _measure(self, t):
        v = self.values
        return self.model.measure(t, v[self._in_x], v[self._in_v])

    def compute_outputs(self):
        self.values[self._out] = self._measure(self.time)   # 12 measured states

    def step(self, t, h):
        # the outputs at t (inputs held at t) become the last good values; doStep has just
        # brought them up to date at self.time, so at t == self.time they are measure(t)
        if t == self.time:
            self.model.commit(self.values[self._out])
        else:
            self.model.commit(self._measure(t))
