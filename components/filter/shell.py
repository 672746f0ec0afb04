"""Shared FMU base of the two filter FMUs (``KalmanFilter``, ``ASIF``).

Two FMU classes, one core (:class:`components.filter.model.DiagonalFilter`):
``kalman_filter_fmu.py`` (class ``KalmanFilter``) and ``asif_filter_fmu.py``
(class ``ASIF``) only set ``ADAPTIVE`` and their variable list. Two classes
rather than one FMU with a ``mode`` parameter, so that a system file names the
estimator it uses and the ASIF-only parameters (``rule``, ``gamma``, ``window``) exist
only where they mean something.

Timing (docs/contributing.md): the FMU's state is the prior (x-, P-) at the
current communication point. ``compute_outputs`` = posterior from the prior and
the current ``<state>_meas`` inputs (outputs depend on the meas inputs only);
``step(t, h)`` commits that posterior and predicts to t + h with the
``acc_cmd_*`` inputs as set (u_k of eq 48) and the posterior's estimated rates.
"""
from ..common.fmi import ProjectSlave, block, int_par, real_in, real_out, real_par, str_par
from ..common.interface import (
    HELIX_RUN_TIME, SAMPLING_TIME,
    ACC_CMD_NAMES as ACC_NAMES, MEASURED_SUFFIX, STATE_DESC, STATE_NAMES, STATE_UNITS,
)
from ..common.units import SQUARED
from .model import (
    GAMMA_DEFAULT, P0_DEFAULT, Q_DEFAULT, R_DEFAULT, RULE_DEFAULT, RULES, WINDOW_DEFAULT, WINDOW_MAX,
    DiagonalFilter,
)

_DESC = STATE_DESC
_ACC_DESC = {
    "acc_cmd_x": ("m/s2", "commanded x acceleration, u_k of eq 48 (velocity row)"),
    "acc_cmd_y": ("m/s2", "commanded y acceleration, u_k of eq 48"),
    "acc_cmd_z": ("m/s2", "commanded z acceleration, u_k of eq 48"),
    "acc_cmd_phi": ("rad/s2", "commanded roll angular acceleration, u_k of eq 48"),
    "acc_cmd_theta": ("rad/s2", "commanded pitch angular acceleration, u_k of eq 48"),
    "acc_cmd_psi": ("rad/s2", "commanded yaw angular acceleration, u_k of eq 48"),
}
VAR_MAX = 1e100  # bound on Q, R, P0 entries so that S = P + R stays finite


def filter_variables(adaptive: bool):
    meas = tuple(n + MEASURED_SUFFIX for n in STATE_NAMES)
    out = []
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        desc, sym = _DESC[name]
        out.append(real_in(name + "_meas", unit, f"measured {desc} (z, eq 51)", symbol="P~ " + sym))
    for name in ACC_NAMES:
        unit, desc = _ACC_DESC[name]
        out.append(real_in(name, unit, desc + "; used only in the prediction (doStep)", symbol="u_k"))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        desc, sym = _DESC[name]
        out.append(real_out(name, unit, f"posterior estimate of {desc} (eq 53)",
                            depends=(name + "_meas",), symbol="P^ " + sym))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_out("innov_" + name, unit, f"innovation z - x- of {name} (eq 51)",
                            depends=(name + "_meas",), symbol="z~"))
    for name in STATE_NAMES:
        out.append(real_out("nis_" + name, "1",
                            f"normalised innovation (z - x-)/sqrt(S) of {name} (eq 55)",
                            depends=(name + "_meas",)))
    for name in STATE_NAMES:
        out.append(real_out("gain_" + name, "1", f"gain diagonal entry K of {name} (eq 52/57)",
                            depends=(name + "_meas",), symbol="K"))
    # trace of the posterior covariance: sum of variances of mixed units, reported as a number
    out.append(real_out("trace_P", "1",
                        "trace of the posterior covariance (eq 54), SI variances summed",
                        depends=meas))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):   # after trace_P: the C core's outputs end there
        out.append(real_out("var_" + name, SQUARED[unit],
                            f"posterior variance of {name}, diagonal of P (eq 54): the sigma bands "
                            f"of the estimation-error plots", depends=(name + "_meas",)))
    Q_list = Q_DEFAULT
    for name, unit, q in zip(STATE_NAMES, STATE_UNITS, Q_list):
        out.append(real_par("Q_" + name, SQUARED[unit],
                            f"process-noise variance of {name} per step (eq 50)", q,
                            symbol="Q", min=0.0, max=VAR_MAX))
    for name, unit, r in zip(STATE_NAMES, STATE_UNITS, R_DEFAULT):
        out.append(real_par("R_" + name, SQUARED[unit],
                            f"measurement-noise variance of {name} (eq 54-55), > 0", r,
                            symbol="R", min=1e-300, max=VAR_MAX))
    for name, unit in zip(STATE_NAMES, STATE_UNITS):
        out.append(real_par(name + "_0", unit, f"initial prior estimate of {name}", 0.0))
    for name, unit, p in zip(STATE_NAMES, STATE_UNITS, P0_DEFAULT):
        out.append(real_par("P0_" + name, SQUARED[unit], f"initial prior variance of {name}", p,
                            min=0.0, max=VAR_MAX))
    if adaptive:
        out.append(str_par("rule",
                           "boundary-layer rule of the gain (docs/filter.md): variable_boundary = "
                           "rho = min(rho_opt of eq 56, rho_fixed), the SVSF-VBL form; switching = "
                           "gain 1 when |nu| or the windowed mean exceeds gamma (project rule)",
                           RULE_DEFAULT, choices=RULES))
        out.append(real_par("gamma", "1",
                            "variable_boundary: innovation standard deviations at which the "
                            "steady-state gain leaves the KF's (sets rho_fixed); switching: "
                            "threshold on |nu| and on the windowed |sum nu|/sqrt(n) (docs/filter.md)",
                            GAMMA_DEFAULT, min=1e-3, max=1e3))
        out.append(int_par("window", "switching rule: length of the normalised-innovation window "
                           "(samples)", WINDOW_DEFAULT, min=1, max=WINDOW_MAX))
    return tuple(out)


class FilterSlave(ProjectSlave):
    """Common behaviour of ``KalmanFilter`` and ``ASIF`` (timing: module docstring)."""

    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    ADAPTIVE = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        # slices of self.values (block: consecutive value references)
        self._in_z = block([vr[n + MEASURED_SUFFIX] for n in STATE_NAMES])
        self._in_u = block([vr[n] for n in ACC_NAMES])
        self._out_x = block([vr[n] for n in STATE_NAMES])
        self._out_e = block([vr["innov_" + n] for n in STATE_NAMES])
        self._out_nis = block([vr["nis_" + n] for n in STATE_NAMES])
        self._out_k = block([vr["gain_" + n] for n in STATE_NAMES])
        self._out_tr = vr["trace_P"]
        self._out_var = block([vr["var_" + n] for n in STATE_NAMES])

    def setup(self):
        self._posterior = None   # (model, z, posterior) of the last compute_outputs
        Q = [self.p("Q_" + n) for n in STATE_NAMES]
        R = [self.p("R_" + n) for n in STATE_NAMES]
        x0 = [self.p(n + "_0") for n in STATE_NAMES]
        P0 = [self.p("P0_" + n) for n in STATE_NAMES]
        if self.ADAPTIVE:
            self.model = DiagonalFilter(Q, R, x0, P0, adaptive=True, gamma=self.p("gamma"),
                                        window=self.p("window"), rule=self.p("rule"))
        else:
            self.model = DiagonalFilter(Q, R, x0, P0, adaptive=False)

    def compute_outputs(self):
        v = self.values
        z = v[self._in_z]
        post = self.model.update(z)  # pure: prior unchanged
        self._posterior = (self.model, z, post)   # doStep commits it if z is still the same
        v[self._out_x] = post.x          # 12 values each
        v[self._out_e] = post.innov
        v[self._out_nis] = post.nis
        v[self._out_k] = post.gain
        v[self._out_tr] = sum(post.P)
        v[self._out_var] = post.P

    def step(self, t, h):
        v = self.values
        # posterior of the current inputs, then commit and predict over h (eq 48-50); the one
        # compute_outputs made for the same prior (same model object, not yet predicted) and z
        z = v[self._in_z]
        cached = self._posterior
        if cached is not None and cached[0] is self.model and cached[1] == z:
            post = cached[2]
        else:
            post = self.model.update(z)
        self._posterior = None                    # predict changes the prior
        self.model.predict(post, v[self._in_u], h)


class KalmanFilter(FilterSlave):
    """Kalman filter on A = I12, B = dt, C = I12 (eq 48-51, 54); gain K = P- (P- + R)^-1."""

    EQUATIONS = "eq 48-51 (model, prediction), eq 52 and 54 (Kalman gain, Joseph-form covariance)"
    description = "Kalman filter (paper eq 48-51, 54): 12 measured states + acc_cmd in, estimates out"
    ADAPTIVE = False
    VARIABLES = filter_variables(adaptive=False)


class ASIF(FilterSlave):
    """Adaptive sliding innovation filter (eq 48-57, rule in docs/filter.md)."""

    EQUATIONS = ("eq 48-51 (model, prediction), eq 53-57 (sliding innovation gain, boundary layer "
                 "eq 56, adaptive rule in docs/filter.md), eq 54 (Joseph-form covariance)")
    description = "Adaptive sliding innovation filter (paper eq 48-57): estimates + diagnostics"
    ADAPTIVE = True
    VARIABLES = filter_variables(adaptive=True)
