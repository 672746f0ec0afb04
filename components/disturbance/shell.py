"""FMU shell of the disturbance and noise source (model name ``DisturbanceGenerator``).

No inputs. Outputs at the FMU's current time (after doStep(t, h): values at
t + h): the disturbance accelerations d (eq 13, Sec 4.2), the process noise
w_<state> (variance Q_<state> per communication step) and the measurement
noise v_<state> (variance R_<state>). See docs/disturbance_sensor.md.
"""
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, bool_par, int_par, real_out, real_par, str_par
from ..common.units import SQUARED
from ..common.interface import (
    HELIX_RUN_TIME, SAMPLING_TIME,
    AXES as _AXES, DISTURBANCE_NAMES, DISTURBANCE_UNITS, MEASUREMENT_NOISE_PREFIX as V,
    PROCESS_NOISE_PREFIX as W, STATE_NAMES, STATE_UNITS,
)
from .model import (
    DRAG_RATIO_DEFAULT, DRYDEN_LENGTH_DEFAULT, DRYDEN_SIGMA_DEFAULT,
    GUST_SHAPES, PAPER_VARIANCES, PROFILES,
    DisturbanceProfile, DrydenTurbulence, NoiseSource, noise_generators,
)

_D_UNIT = dict(zip(_AXES, DISTURBANCE_UNITS))


def _variables():
    out = []
    for name, axis in zip(DISTURBANCE_NAMES, _AXES):
        out.append(real_out(name, _D_UNIT[axis],
                            f"disturbance acceleration on {axis} (eq 13, Sec 4.2), times scale",
                            symbol=f"d_{axis}"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_out(W + name, unit,
                            f"process noise on {name} for the step starting now, N(0, Q_{name})"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_out(V + name, unit,
                            f"measurement noise on {name} at the current time, N(0, R_{name})"))
    out.append(str_par("profile", "disturbance profile", "none", PROFILES))
    out.append(real_par("scale", "1", "factor multiplying every disturbance d (Table 4: 4)", 1.0))
    out.append(real_par("onset", "s", "time before which every disturbance d is zero", 0.0))
    for name, axis in zip(DISTURBANCE_NAMES, _AXES):
        out.append(real_par(name + "_value", _D_UNIT[axis],
                            f"{name} of the 'constant' and 'step' profiles", 0.0))
    for axis in ("x", "y", "z"):
        out.append(real_par(f"gust_{axis}", "m/s",
                            f"1-cosine gust amplitude V_m along {axis} (MIL-F-8785C 3.7.4)", 0.0))
    out.append(real_par("gust_rise_time", "s",
                        "time for the gust to build up, t_m = d_m / V (gust length / airspeed)",
                        1.0, min=1e-9))
    out.append(str_par("gust_shape",
                       "'ramp': rise over t_m then hold V_m (MIL-F-8785C); "
                       "'pulse': full 1-cosine, back to 0 at 2 t_m", "ramp", GUST_SHAPES))
    for axis, k in zip(("x", "y", "z"), DRAG_RATIO_DEFAULT):
        out.append(real_par(f"drag_{axis}", "1/s",
                            f"wind-to-acceleration coupling c_d{axis}/m (eq 8, Table 1)", k,
                            symbol=f"c_d{axis}/m", min=0.0))
    for axis, comp, sg, L in zip(("x", "y", "z"), ("u", "v", "w"),
                                 DRYDEN_SIGMA_DEFAULT, DRYDEN_LENGTH_DEFAULT):
        out.append(real_par(f"dryden_sigma_{axis}", "m/s",
                            f"Dryden intensity sigma_{comp} along {axis} (MIL-F-8785C; default: "
                            "10 m above ground, W20 = 15 kt)", sg, symbol=f"sigma_{comp}", min=0.0))
        out.append(real_par(f"dryden_length_{axis}", "m",
                            f"Dryden scale length L_{comp} along {axis} (MIL-F-8785C low altitude)",
                            L, symbol=f"L_{comp}", min=1e-6))
    out.append(real_par("dryden_airspeed", "m/s",
                        "speed V of the vehicle relative to the frozen turbulence field (omega = V Omega)",
                        5.0, symbol="V", min=1e-6))
    out.append(int_par("seed", "seed of the noise streams (SeedSequence(seed).spawn)", 0,
                       min=0, max=2**31 - 1))
    out.append(bool_par("process_noise", "false: every w_<state> is 0", True))
    out.append(bool_par("measurement_noise", "false: every v_<state> is 0", True))
    for name, unit, q in zip(STATE_NAMES, STATE_UNITS, PAPER_VARIANCES):
        out.append(real_par("Q_" + name, SQUARED[unit],
                            f"process-noise variance of {name} per step (Sec 4.1)", q,
                            symbol=f"Q_{name}", min=0.0))
    for name, unit, r in zip(STATE_NAMES, STATE_UNITS, PAPER_VARIANCES):
        out.append(real_par("R_" + name, SQUARED[unit],
                            f"measurement-noise variance of {name} (Sec 4.1)", r,
                            symbol=f"R_{name}", min=0.0))
    return tuple(out)


class DisturbanceGenerator(Fmi2Slave):
    """Disturbances d (Sec 4.2 and gusts) and the noises w, v (Sec 4.1); no inputs."""

    EQUATIONS = ("eq 13 and Sec 4.2 (disturbances d), Sec 4.1 (process noise w ~ N(0, Q), measurement "
                 "noise v ~ N(0, R)); gusts and Dryden turbulence from MIL-F-8785C")
    description = "Disturbance accelerations d (eq 13, Sec 4.2), process noise w and measurement noise v"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        # slices of self.values (block: consecutive value references)
        self._out_d = block([vr[n] for n in DISTURBANCE_NAMES])
        self._out_w = block([vr[W + n] for n in STATE_NAMES])
        self._out_v = block([vr[V + n] for n in STATE_NAMES])
        self._noise = None

    def setup(self):
        p = self.p
        profile = DisturbanceProfile(
            profile=p("profile"), scale=p("scale"), onset=p("onset"),
            values=[p(n + "_value") for n in DISTURBANCE_NAMES],
            gust_amplitude=[p("gust_" + a) for a in ("x", "y", "z")],
            gust_rise_time=p("gust_rise_time"), gust_shape=p("gust_shape"),
            drag_ratio=[p("drag_" + a) for a in ("x", "y", "z")],
        )
        noise = NoiseSource(
            seed=p("seed"),
            Q=[p("Q_" + n) for n in STATE_NAMES], R=[p("R_" + n) for n in STATE_NAMES],
            process=bool(self.values[self.vr["process_noise"]]),
            measurement=bool(self.values[self.vr["measurement_noise"]]),
        )
        turb = None
        if profile.profile == "dryden":
            turb = DrydenTurbulence(
                noise_generators(p("seed"))[2],
                sigma=[p("dryden_sigma_" + a) for a in ("x", "y", "z")],
                length=[p("dryden_length_" + a) for a in ("x", "y", "z")],
                airspeed=p("dryden_airspeed"),
            )
        self.model = (profile, noise, turb)

    def compute_outputs(self):
        profile, noise, turb = self.model
        v = self.values
        v[self._out_d] = profile.at(self.time) if turb is None else profile.at(self.time, turb.velocity())
        v[self._out_w] = noise.w    # 6, 12, 12 values
        v[self._out_v] = noise.v

    def step(self, t, h):
        self.model[1].advance()
        if self.model[2] is not None:
            self.model[2].advance(h)
