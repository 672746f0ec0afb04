"""report.md's sections on the results: Tables 3 and 4 beside the paper's, the Table 4 analysis,
Sec 4.3, the eq 36 readings, tracking and chattering, Remark 7."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.components.common.interface import STATE_SYMBOL_PRINTED as SYMBOL
from quadrotor_cosim.system.quadrotor.paper import SEC42_ROTATIONAL_DISTURBANCE
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .analysis import kf_gain
from .experiments import ANGULAR_RATES, INPUTS, VELOCITIES
from .tables import fmt, md_table, pm


def table3(c) -> list[str]:
    t3, lq = c.tables["table3"], c.tables["literal_qr"]
    return ["## Table 3: estimation RMSE under noise only (×1e-4)\n",
            "Consistent after fitting Q/R to Table 3: Q = R was chosen so that Table 3 comes out (a "
            f"steady-state random-walk KF with q = r gives {math.sqrt(kf_gain()):.3f} sqrt(r) whatever the plant), so the left "
            "block is a consistency check, not an independent reproduction. The right block runs the "
            "Sec 4.1 Q/R list as printed, read in the state order.\n",
            md_table(["state", "paper (ASIF = KF)", "ours KF", "ours ASIF", "ours ASIF switching",
                      "printed Q/R: KF", "printed Q/R: ASIF"],
                     [[f"{SYMBOL[s]} ({s})", fmt(PAPER_TABLE3[s]), pm(t3["kf"][s]), pm(t3["asif"][s]),
                       pm(t3["asif_switching"][s]), pm(lq["kf"][s]), pm(lq["asif"][s])] for s in STATES]),
            ""]


def table4(c) -> list[str]:
    t4 = c.tables["table4"]
    return ["## Table 4: estimation RMSE under disturbances ×4 (×1e-4)\n",
            md_table(["state", "paper ASIF", "paper KF", "ours ASIF", "ours ASIF switching", "ours KF"],
                     [[f"{SYMBOL[s]} ({s})", fmt(PAPER_TABLE4['asif'][s]), fmt(PAPER_TABLE4['kf'][s]),
                       pm(t4["asif"][s]), pm(t4["asif_switching"][s]), pm(t4["kf"][s])] for s in STATES]),
            ""] + table4_text(c.tables["table4_hypotheses"])


def table4_text(h: dict) -> list[str]:
    """Table 4's explanation: one hypothesis, its alternative, the rows it does not fit."""
    L = ["## Table 4: one hypothesis for the KF's magnitudes, its alternative, the rows it does not fit\n"]
    L.append("A random-walk KF (eq 50-53, A = C = 1) with q = r has the steady-state gain K = 0.618; if its "
             "prediction misses a constant acceleration d it settles at the bias (1 − K)·d·Δt/K. The RMSE of a "
             "row is then sqrt(bias² + random²), the random part being the noise-only RMSE (Table 3). "
             f"Removing it, the paper's KF rate rows imply the d below; Sec 4.2's rotational disturbance is "
             f"{SEC42_ROTATIONAL_DISTURBANCE:g} rad/s² (psi: {SEC42_ROTATIONAL_DISTURBANCE:g} sin t, whose bias "
             "has RMS amplitude/sqrt 2). All of this is our analysis, not the paper's.\n")
    rows = []
    for s, r in h.items():
        rows.append([s, fmt(r["paper_x4"]), fmt(r["paper_nominal"]), fmt(r["paper_bias"]),
                     fmt(r["ours_x4"]), fmt(r["ours_nominal"]), fmt(r["ours_bias"]),
                     fmt(r.get("predicted_bias_x4", math.nan)), fmt(r.get("paper_d", math.nan)),
                     fmt(r.get("paper_scale", math.nan), 2), fmt(r["fitting_scale"], 2),
                     fmt(r.get("q_over_r_at_x4", math.nan), 2)])
    L.append(md_table(["row", "paper KF x4", "paper Table 3", "paper bias", "ours KF x4", "ours noise only",
                       "ours bias", "formula bias at x4", "paper's d [rad/s²]", "paper's d / 0.4",
                       "scale fitting our bias to the paper's", "q/r fitting the paper at x4"], rows))
    rates = [h[s] for s in ANGULAR_RATES]
    L.append("")
    L.append(f"**Hypothesis** (one of two): the paper ran Table 4 with the disturbances ×2, not ×4. The rate "
             f"rows support it: the paper's d / 0.4 is {', '.join(fmt(r['paper_scale'], 2) for r in rates)} "
             f"(phi_dot, theta_dot, psi_dot), and our KF's rate bias is the formula's value at ×4. "
             f"**Alternative that fits equally well:** the disturbances ×4 with the rate rows' q/r ≈ "
             f"{', '.join(fmt(r['q_over_r_at_x4'], 2) for r in rates)} instead of 1 (a larger gain, a smaller "
             "bias); the rate rows alone cannot tell the two apart. **Rows it does not fit:** the translational "
             "velocities. If their bias grew linearly with the disturbance, the scale fitting our KF's bias to "
             f"the paper's would be {', '.join(fmt(h[s]['fitting_scale'], 2) for s in VELOCITIES)} "
             "(vx, vy, vz): no single scale fits them, nor the rate rows' ≈2, so the hypothesis explains the "
             "rate rows only.\n")
    return L


MASS_ERROR_PLACEMENT = (
    "Placement. The paper's filter has no mass: eq 48 obtains its input u_k by substituting the "
    "control law into the dynamics (eq 13-14), which assumes the controller's model equals the plant, "
    "so u_k is the acceleration the controller intends (no m in it), and the filter model (eq 49-51: "
    "A = I, B = Δt, C = I) has no mass either; our filter FMUs have no mass parameter or "
    "mass-dependent prediction to put an error into. The error is therefore placed where the paper's "
    "structure lets it act on the filter: in the controller's model (m = 1.2 × 0.486 kg). The "
    "controller commands thrust for that mass, the plant responds with its true mass, and the "
    "acceleration u_k the filter predicts with no longer matches the plant's on the vertical axis: a "
    "model error of the filter's prediction, as Sec 4.3 intends. The mass enters only the "
    "translational dynamics (eq 13: 1/m); the rotational ones (eq 14) hold the inertias only, so the "
    "angular-rate rows see no model error from it and both filters agree there. The paper gives no "
    "numbers, only the claim that the ASIF is more accurate than the KF.\n")


def mass_error(c) -> list[str]:
    m = c.tables["mass_error"]
    return ["## Sec 4.3: wrong mass (+20 %), noise only (×1e-4)\n", MASS_ERROR_PLACEMENT,
            md_table(["state", "ours ASIF", "ours ASIF switching", "ours KF"],
                     [[f"{SYMBOL[s]} ({s})", pm(m["asif"][s]), pm(m["asif_switching"][s]), pm(m["kf"][s])]
                      for s in STATES]),
            ""]


def readings(c) -> list[str]:
    n = c.n
    L = ["## Eq 36 readings: Fig 5 and tracking per reading of xi_d_dot (issue 14 item 2)\n",
         "The paper writes xi_d_dot into eq 36 and removes only the second derivatives of phi_d, theta_d "
         "(docs/controller.md 2.4): the backward difference is the default; the dirty derivative is our "
         "option; dropping xi_d_dot is a non-paper reading. Ratio = conventional / bioinspired total "
         "variation, per seed, then mean ± 95 % half-width.\n"]
    rows = []
    for reading, r in c.tables["eq36_readings"].items():
        exp = r["experiment"]
        trb, trc = c.tables["tracking"][exp]["bioinspired"], c.tables["tracking"][exp]["conventional"]
        rows.append([r["label"], f"{r['completed']['bioinspired']}/{n}, {r['completed']['conventional']}/{n}",
                     pm(r["tv_ratio_tau_roll"]), pm(r["tv_ratio_tau_pitch"]),
                     " / ".join(pm(trb[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z")),
                     " / ".join(pm(trc[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z"))])
    L.append(md_table(["xi_d_dot reading", "completed (bio, conv)", "TV ratio tau_roll", "TV ratio tau_pitch",
                       "bio RMSE x/y/z after transient [m]", "conv RMSE x/y/z after transient [m]"], rows))
    L.append("\nA diverged run has no full-run metrics: its cells are '–'.\n")
    return L


def tracking(c) -> list[str]:
    L = ["## Tracking and chattering\n"]
    rows = []
    for exp, d in c.tables["tracking"].items():
        for var, tr in d.items():
            tv = c.tables["chattering"][exp][var]
            rows.append([exp, var, pm(tr["tracking_position_rmse_m"]),
                         " / ".join(pm(tr[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z")),
                         pm(tr["tracking_rmse_after_transient.psi"]), pm(tr["tracking_position_error_final_m"]),
                         pm(tv["tau_roll"]), pm(tv["tau_pitch"]), pm(tv["thrust"]), f"{tr['completed']}/{c.n}"])
    L.append(md_table(["experiment", "controller", "position RMSE [m]", "RMSE x/y/z after transient [m]",
                       "RMSE psi after [rad]", "final position error [m]", "TV tau_roll [N.m]",
                       "TV tau_pitch [N.m]", "TV thrust [N]", "completed"], rows))
    L.append("\nTV is the total variation (sum of absolute step-to-step changes), the chattering measure of "
             "Fig 5. 'After transient' starts at 10 s.\n")
    return L


def remark7(c) -> list[str]:
    pk = c.tables["peaks"]
    return ["## Remark 7: large initial tracking error (vehicle starts 10 m from the helix start)\n",
            md_table(["controller", "peak thrust [N]", "peak tau_roll", "peak tau_pitch", "peak tau_yaw",
                      "peak |phi| [rad]", "peak |theta| [rad]"],
                     [[v, *(pm(pk[v][k]) for k in INPUTS + ("phi", "theta"))] for v in pk]),
            ""]
