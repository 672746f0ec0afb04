"""FMU shell of the backstepping controller (model name ``BacksteppingController``).

String parameter ``law``: ``bioinspired`` (BBSMC, eq 16-47) or ``conventional``
(Sec 4 baseline, saturation instead of shunting models). All outputs are direct
feedthrough of the inputs at t_k (computed in compute_outputs from the current
inputs and the current shunting states); step(t, h) advances the shunting states
(exact solution of eq 16 with the errors held) and the state of the xi_d_dot
reading (choice parameter ``xi_d_dot``, eq 36). See docs/controller.md.
"""
from operator import itemgetter

from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import block, real_in, real_out, real_par, str_par
from ..common.interface import (
    HELIX_RUN_TIME, SAMPLING_TIME,
    REFERENCE_NAMES as REF, REFERENCE_UNITS as REF_UNITS, STATE_NAMES as STATE,
    STATE_UNITS, VEHICLE_PARAM_DECL,
)
from .model import (
    LAWS, OUTPUT_NAMES, ROT_AXES, TRANS_AXES, XI_D_DOT_READINGS,
    BacksteppingModel, ControllerParams, default_gains, gain_names,
)

# where the controller uses its model of the vehicle (VEHICLE_PARAM_DECL), added to the description
_USED_IN = {
    "Ir": "eq 45-46, where the print omits it", "k_d": "eq 15", "k_p": "eq 15",
    "c_dx": "f(eta) eq 27", "c_dy": "f(eta) eq 27", "c_dz": "f(eta) eq 27",
    "k_dx": "eq 45", "k_dy": "eq 46", "k_dz": "eq 47", "omega_max": "thrust/torque limits",
}
# the controller's own parameters beside its model of the vehicle
_OPTION_DECL = {
    "tau_xi_d": ("s", "time constant of the dirty derivative of phi_d, theta_d, used only "
                 "when xi_d_dot = filtered (eq 36)", None, 0.0),
}
_ERR_UNIT = {1: "m", 2: "m/s", 3: "rad", 4: "rad/s"}
_ERR_NAME = {1: "e_p (eq 19)", 2: "e_v (eq 24)", 3: "e_omega (eq 33)", 4: "e_mu (eq 38)"}

TRANS_IN = REF[:9] + STATE[:6]


def _deps():
    """Direct dependencies of each output on the inputs (union over both laws)."""
    ax = {"x": (0, 0), "y": (1, 2), "z": (2, 4)}
    d = {}
    att_ref = TRANS_IN + ("psi_d",)           # phi_d, theta_d (eq 27, 31)
    for a, (k, si) in ax.items():
        d[f"acc_cmd_{a}"] = REF[3 * k:3 * k + 3] + STATE[si:si + 2]
        d[f"Vs1_{a}"] = (REF[3 * k], STATE[si])
        d[f"Vs2_{a}"] = (REF[3 * k], REF[3 * k + 1], STATE[si], STATE[si + 1])
    d["thrust"] = TRANS_IN
    d["phi_d"] = d["theta_d"] = att_ref
    for a, si in (("phi", 6), ("theta", 8)):
        d[f"Vs3_{a}"] = att_ref + (STATE[si], STATE[si + 1])
        d[f"Vs4_{a}"] = att_ref + (STATE[si], STATE[si + 1])
        d[f"acc_cmd_{a}"] = att_ref + (STATE[si], STATE[si + 1])
    yaw = ("psi_d", "psi_dot_d", "psi", "psi_dot")
    d["Vs3_psi"] = d["Vs4_psi"] = yaw
    d["acc_cmd_psi"] = yaw + ("psi_ddot_d",)
    for n in ("tau_roll", "tau_pitch", "tau_yaw", "saturated"):
        d[n] = REF + STATE
    # keep the declaration order of the inputs
    order = REF + STATE
    return {k: tuple(n for n in order if n in set(v)) for k, v in d.items()}


def _variables():
    out = []
    for n, u in zip(REF, REF_UNITS):
        out.append(real_in(n, u, f"reference {n} from the trajectory"))
    for n, u in zip(STATE, STATE_UNITS):
        out.append(real_in(n, u, f"estimated state {n}"))
    dep = _deps()
    desc = {
        "thrust": ("N", "total thrust U1 (eq 32), limited when omega_max > 0", "U_1"),
        "tau_roll": ("N.m", "body roll torque l*U2 = Ixx(...) (eq 45)", "l U_2"),
        "tau_pitch": ("N.m", "body pitch torque l*U3 = Iyy(...) (eq 46)", "l U_3"),
        "tau_yaw": ("N.m", "body yaw torque U4 (eq 47)", "U_4"),
        "acc_cmd_x": ("m/s2", "commanded x acceleration, velocity row of u_k (eq 48)", None),
        "acc_cmd_y": ("m/s2", "commanded y acceleration, velocity row of u_k (eq 48)", None),
        "acc_cmd_z": ("m/s2", "commanded z acceleration, velocity row of u_k (eq 48)", None),
        "acc_cmd_phi": ("rad/s2", "commanded roll acceleration, rate row of u_k (eq 48)", None),
        "acc_cmd_theta": ("rad/s2", "commanded pitch acceleration, rate row of u_k (eq 48)", None),
        "acc_cmd_psi": ("rad/s2", "commanded yaw acceleration, rate row of u_k (eq 48)", None),
        "phi_d": ("rad", "desired roll angle (eq 31)", "phi_d"),
        "theta_d": ("rad", "desired pitch angle (eq 31)", "theta_d"),
        "saturated": ("1", "1 when a thrust or torque limit is active, else 0", None),
    }
    for lvl in (1, 2, 3, 4):
        for a in (TRANS_AXES if lvl <= 2 else ROT_AXES):
            desc[f"Vs{lvl}_{a}"] = (_ERR_UNIT[lvl],
                                    f"shunting state of {_ERR_NAME[lvl]}, axis {a} (eq 16); "
                                    "sat(e) for the conventional law", f"V_s{lvl},{a}")
    for n in OUTPUT_NAMES:
        unit, text, sym = desc[n]
        out.append(real_out(n, unit, text, depends=dep[n], symbol=sym))
    gains = default_gains()
    for n in gain_names():
        letter, lvl = n[0], int(n[1])
        unit = "1/s" if letter in "AK" else _ERR_UNIT[lvl]
        what = {"A": "decay rate", "B": "upper bound", "D": "lower bound (magnitude)",
                "K": "gain"}[letter]
        out.append(real_par(n, unit, f"{what} of level {lvl} (Table 2)", gains[n],
                            symbol=n.replace("_", ","), min=0.0))
    defaults = ControllerParams()
    for n in ControllerParams.real_names():
        if n in VEHICLE_PARAM_DECL:
            unit, text, sym, lo = VEHICLE_PARAM_DECL[n]
            text = "controller's model: " + text + (f"; used in {_USED_IN[n]}" if n in _USED_IN else "")
        else:
            unit, text, sym, lo = _OPTION_DECL[n]
        out.append(real_par(n, unit, text, getattr(defaults, n), symbol=sym, min=lo))
    out.append(str_par("law", "control law: bioinspired (BBSMC, eq 16-47) or conventional "
                       "(Sec 4 saturation baseline)", "bioinspired", LAWS))
    out.append(str_par("xi_d_dot", "xi_d_dot of phi_d, theta_d in alpha2 (eq 36): difference "
                       "(backward difference over the communication step, as the paper keeps it), "
                       "filtered (dirty derivative, tau_xi_d) or dropped (not the paper's reading)",
                       defaults.xi_d_dot, XI_D_DOT_READINGS))
    return tuple(out)


class BacksteppingController(Fmi2Slave):
    """Bioinspired (or conventional) backstepping sliding mode controller, paper eq 16-48."""

    EQUATIONS = ("eq 16-18 (shunting model), eq 19-31 (position loop, phi_d and theta_d eq 31), "
                 "eq 32 (thrust), eq 33-44 (attitude loop, xi_d_dot eq 36), eq 45-47 (torques); "
                 "conventional law: Sec 4 saturation")
    description = "Backstepping sliding mode controller with shunting models (paper eq 16-48)"
    VARIABLES = _variables()
    default_stop_time = HELIX_RUN_TIME   # DefaultExperiment: the Sec 4 run
    default_step_size = SAMPLING_TIME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vr = self.vr
        # the inputs as tuples (what compute takes); the outputs a slice of self.values
        self._in_r = itemgetter(*(vr[n] for n in REF))
        self._in_s = itemgetter(*(vr[n] for n in STATE))
        self._out = block([vr[n] for n in OUTPUT_NAMES])

    def setup(self):
        params = ControllerParams(**{n: self.p(n) for n in ControllerParams.names()})
        gains = {n: self.p(n) for n in gain_names()}
        self.model = BacksteppingModel(params, gains, self.p("law"))

    def compute_outputs(self):
        v = self.values
        v[self._out] = self.model.compute(self._in_r(v), self._in_s(v))   # 25 outputs

    def step(self, t, h):
        self.model.advance(h)
