"""FMU shell of the reference trajectory (model name ``Trajectory``).

No inputs; outputs are the reference at the FMU's current time ``self.time``
(the base sets it to t+h after each step), see docs/contributing.md.
"""
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, real_out, real_par, str_par
from ..common.interface import HELIX_RUN_TIME, SAMPLING_TIME, REFERENCE_DESC, REFERENCE_NAMES, REFERENCE_UNITS
from .model import PROFILES, TrajectoryModel, TrajectoryParams

_PAR = {
    "center_x": ("m", "centre x (helix/circle/figure_eight), position (hover/step)"),
    "center_y": ("m", "centre y (helix/circle/figure_eight), position (hover/step)"),
    "center_z": ("m", "start height (helix), height (others)"),
    "radius": ("m", "radius R (helix/circle), x amplitude (figure_eight; y amplitude R/2)"),
    "omega": ("rad/s", "angular frequency w (helix/circle/figure_eight)"),
    "climb_rate": ("m/s", "climb rate (helix)"),
    "psi0": ("rad", "yaw at t = 0 (all but waypoints)"),
    "yaw_rate": ("rad/s", "constant yaw rate added to psi0 (all but step, waypoints)"),
    "step_x": ("m", "step in x at t_step (step)"),
    "step_y": ("m", "step in y at t_step (step)"),
    "step_z": ("m", "step in z at t_step (step)"),
    "step_psi": ("rad", "step in yaw at t_step (step)"),
    "t_step": ("s", "time of the step (step)"),
}


def _variables():
    out = [real_out(n, unit, REFERENCE_DESC[n][0], symbol=REFERENCE_DESC[n][1])
           for n, unit in zip(REFERENCE_NAMES, REFERENCE_UNITS)]
    d = TrajectoryParams()
    for name, (unit, desc) in _PAR.items():
        out.append(real_par(name, unit, desc, getattr(d, name)))
    out.append(str_par("profile", "reference profile; helix is the paper's (Sec 4)", "helix", PROFILES))
    out.append(str_par("waypoints", "waypoints profile: 't x y z psi; t x y z psi; ...' [s m m m rad], "
                       "joined by minimum-jerk segments", d.waypoints))
    return tuple(out)


class Trajectory(Fmi2Slave):
    """Reference trajectory with analytic derivatives (helix of the paper and test profiles)."""

    EQUATIONS = ("Sec 4: helix x_d = 1 + 8 sin(0.1 t), y_d = -8 + 8 cos(0.1 t), z_d = 2 + 0.2 t, "
                 "psi_d = 0.2 with analytic derivatives; hover, step, circle, figure_eight, "
                 "waypoints are test profiles (our own)")
    description = "Reference trajectory: position, velocity, acceleration and yaw with derivatives"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._out = block([self.vr[n] for n in REFERENCE_NAMES])   # a slice of self.values

    def setup(self):
        from ..common.fmi import ParameterError
        kw = {n: self.p(n) for n in _PAR}
        kw["profile"] = self.p("profile")
        kw["waypoints"] = self.p("waypoints")
        try:
            self.model = TrajectoryModel(TrajectoryParams(**kw))
        except ValueError as exc:
            raise ParameterError(f"Trajectory ({self.instance_name}): {exc}") from None

    def compute_outputs(self):
        self.values[self._out] = self.model.at(self.time)   # the 12 reference values

    def step(self, t, h):
        pass
