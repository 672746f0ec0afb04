"""FMU shell of the reference trajectory (model name ``Trajectory``).

No inputs; outputs are the reference at the FMU's current time ``self.time``
(the base sets it to t+h after each step), see docs/contributing.md.
"""
from components.common.fmi import ProjectSlave as Fmi2Slave
from components.common.fmi import real_out, real_par, str_par
from components.trajectory.model import PROFILES, REFERENCE_NAMES, TrajectoryModel, TrajectoryParams

_OUT = {
    "x_d": ("m", "desired x position", "eta_d,x"),
    "vx_d": ("m/s", "desired x velocity", "eta_d,x_dot"),
    "ax_d": ("m/s2", "desired x acceleration", "eta_d,x_ddot"),
    "y_d": ("m", "desired y position", "eta_d,y"),
    "vy_d": ("m/s", "desired y velocity", "eta_d,y_dot"),
    "ay_d": ("m/s2", "desired y acceleration", "eta_d,y_ddot"),
    "z_d": ("m", "desired z position (up)", "eta_d,z"),
    "vz_d": ("m/s", "desired z velocity", "eta_d,z_dot"),
    "az_d": ("m/s2", "desired z acceleration", "eta_d,z_ddot"),
    "psi_d": ("rad", "desired yaw angle", "xi_d,psi"),
    "psi_dot_d": ("rad/s", "desired yaw rate", "xi_d,psi_dot"),
    "psi_ddot_d": ("rad/s2", "desired yaw acceleration", "xi_d,psi_ddot"),
}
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
    out = [real_out(n, _OUT[n][0], _OUT[n][1], symbol=_OUT[n][2]) for n in REFERENCE_NAMES]
    d = TrajectoryParams()
    for name, (unit, desc) in _PAR.items():
        out.append(real_par(name, unit, desc, getattr(d, name)))
    out.append(str_par("profile", "reference profile; helix is the paper's (Sec 4)", "helix", PROFILES))
    out.append(str_par("waypoints", "waypoints profile: 't x y z psi; t x y z psi; ...' [s m m m rad], "
                       "joined by minimum-jerk segments", d.waypoints))
    return tuple(out)


class Trajectory(Fmi2Slave):
    """Reference trajectory with analytic derivatives (helix of the paper and test profiles)."""

    description = "Reference trajectory: position, velocity, acceleration and yaw with derivatives"
    VARIABLES = _variables()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._out = [self.vr[n] for n in REFERENCE_NAMES]

    def setup(self):
        from components.common.fmi import ParameterError
        kw = {n: self.p(n) for n in _PAR}
        kw["profile"] = self.p("profile")
        kw["waypoints"] = self.p("waypoints")
        try:
            self.model = TrajectoryModel(TrajectoryParams(**kw))
        except ValueError as exc:
            raise ParameterError(f"Trajectory ({self.instance_name}): {exc}") from None

    def compute_outputs(self):
        v = self.values
        for i, x in zip(self._out, self.model.at(self.time)):
            v[i] = x

    def step(self, t, h):
        pass
