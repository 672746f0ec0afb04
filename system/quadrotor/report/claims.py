"""Every claim of the paper as a paired comparison over the seeds, with its verdict
(statistics.VERDICT_RULE), and the likely reasons of the claims that do not reproduce."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .experiments import (AXES, FILTER_LABEL, INPUTS, READING_EXPERIMENT, READING_LABEL, TORQUES,
                          TRACKING_LIMIT_M, completed, est, series)


def _entry(cid, claim, kind, sides, unit, stats: dict, verdicts: dict, reference: dict, note="") -> dict:
    n = max((s["n_seeds"] for s in stats.values()), default=0)
    return {"id": cid, "claim": claim, "kind": kind, "sides": list(sides), "unit": unit, "n_seeds": n,
            "quantities": list(stats),
            "mean_a": {q: s["mean_a"] for q, s in stats.items()},
            "mean_b": {q: s["mean_b"] for q, s in stats.items()},
            "mean_difference": {q: s["mean_difference"] for q, s in stats.items()},
            "ci95": {q: s["ci95"] for q, s in stats.items()},
            "reference": reference, "verdicts": verdicts, "verdict": (v := st.combine(list(verdicts.values()))),
            "label": v,   # the verdict as shown; claims() may qualify it
            "differences": {q: s["differences"] for q, s in stats.items()}, "note": note}


def _direction(cid, claim, sides, unit, pairs: dict, claimed="negative", note=""):
    stats = {q: st.paired(a, b) for q, (a, b) in pairs.items()}
    verdicts = {q: st.direction_verdict(s, claimed) for q, s in stats.items()}
    ref = {q: abs(s["mean_b"]) for q, s in stats.items()}
    return _entry(cid, claim, "direction (" + claimed + ")", sides, unit, stats, verdicts, ref, note)


def _magnitude(cid, claim, unit, ours: dict, paper: dict, note=""):
    stats = {q: st.paired(x, [paper[q]] * len(x)) for q, x in ours.items()}
    verdicts = {q: st.band_verdict(s, paper[q], st.MAGNITUDE_TOLERANCE) for q, s in stats.items()}
    return _entry(cid, claim, f"magnitude (±{100 * st.MAGNITUDE_TOLERANCE:.0f} % of the paper)",
                  ("ours", "paper"), unit, stats, verdicts, {q: abs(paper[q]) for q in ours}, note)


def _equal(cid, claim, sides, unit, pairs: dict, note=""):
    stats = {q: st.paired(a, b) for q, (a, b) in pairs.items()}
    verdicts = {q: st.band_verdict(s, s["mean_b"], st.EQUAL_TOLERANCE) for q, s in stats.items()}
    return _entry(cid, claim, f"equality (±{100 * st.EQUAL_TOLERANCE:.0f} % of the KF)", sides, unit,
                  stats, verdicts, {q: abs(s["mean_b"]) for q, s in stats.items()}, note)


U4 = "x1e-4 (m, m/s, rad, rad/s)"


def claims(data) -> list[dict]:
    """Every claim, in the report's order: estimation (Tables 3, 4, Sec 4.3), then control."""
    return estimation_claims(data) + control_claims(data)


def estimation_claims(data) -> list[dict]:
    out = []
    # Table 3 (noise only)
    for cid, exp, what in (("table3_fitted", "table3", "consistent after fitting Q/R to Table 3: Q = R "
                            "was chosen from Table 3 itself, so agreement here is not an independent test"),
                           ("table3_printed_qr", "literal_qr", "with the Sec 4.1 Q/R list as printed, read "
                            "in the state order")):
        ours = {f"{f}.{s}": est(data, exp, f, s) for f in ("kf", "asif") for s in STATES}
        out.append(_magnitude(cid, f"Table 3 (noise only): RMSE of every state within 10 % of the paper, "
                              f"KF and ASIF, {what}", U4, ours,
                              {f"{f}.{s}": PAPER_TABLE3[s] for f in ("kf", "asif") for s in STATES}))
    if out[0]["verdict"] == st.REPRODUCED:   # not an independent test: say so where readers quote it
        out[0]["label"] = "consistent after fitting Q/R to Table 3"
    for cid, var in (("table3_equal", "asif"), ("table3_equal_switching", "asif_switching")):
        out.append(_equal(cid, f"Table 3: the {FILTER_LABEL[var]} gives the same estimates as the KF in normal "
                          "conditions", (FILTER_LABEL[var], "KF"), U4,
                          {s: (est(data, "table3", var, s), est(data, "table3", "kf", s)) for s in STATES}))
    # Table 4 (disturbances x4)
    for cid, var in (("table4_direction", "asif"), ("table4_direction_switching", "asif_switching")):
        out.append(_direction(cid, f"Table 4 (disturbances x4): the {FILTER_LABEL[var]}'s RMSE is below the "
                              "KF's on every velocity and angular-rate state", (FILTER_LABEL[var], "KF"), U4,
                              {s: (est(data, "table4", var, s), est(data, "table4", "kf", s)) for s in RATES}))
    ours = {f"{f}.{s}": est(data, "table4", f, s) for f in ("kf", "asif") for s in RATES}
    out.append(_magnitude("table4_magnitude", "Table 4: velocity and rate RMSE within 10 % of the paper, "
                          "KF and ASIF (variable boundary)", U4, ours,
                          {f"{f}.{s}": PAPER_TABLE4[f][s] for f in ("kf", "asif") for s in RATES}))
    out.append(_magnitude("table4_magnitude_switching", "Table 4: velocity and rate RMSE of the ASIF (switching "
                          "rule, alternative) within 10 % of the paper", U4,
                          {f"asif_switching.{s}": est(data, "table4", "asif_switching", s) for s in RATES},
                          {f"asif_switching.{s}": PAPER_TABLE4["asif"][s] for s in RATES}))
    # Sec 4.3
    for cid, var in (("mass_error", "asif"), ("mass_error_switching", "asif_switching")):
        out.append(_direction(cid, f"Sec 4.3: with a wrong mass (+20 %, in the controller) the {FILTER_LABEL[var]} "
                              "is more accurate than the KF on every velocity and rate state",
                              (FILTER_LABEL[var], "KF"), U4,
                              {s: (est(data, "mass_error", var, s), est(data, "mass_error", "kf", s))
                               for s in RATES}))
    return out


def control_claims(data) -> list[dict]:
    out = []
    # Fig 5 and Figs 3-4, per eq 36 reading
    for reading, exp in READING_EXPERIMENT.items():
        out += _reading_claims(data, reading, exp)
    # Fig 6
    pair = lambda key: (series(data, "disturbance", "bioinspired", key),  # noqa: E731
                        series(data, "disturbance", "conventional", key))
    q = {"position (whole run)": pair("tracking_position_rmse_m")}
    q.update({f"{a} after transient": pair(f"tracking_rmse_after_transient.{a}") for a in ("x", "y", "z")})
    out.append(_direction("fig6", "Fig 6: under the Sec 4.2 disturbances the bioinspired controller tracks "
                          "better (position RMSE, and x, y, z after the transient)", ("bioinspired", "conventional"),
                          "m", q))
    # Remark 7
    out.append(_direction("remark7", "Remark 7: with a large initial error the bioinspired controller's initial "
                          "inputs are smaller than the conventional one's (peak |input|)",
                          ("bioinspired", "conventional"), "N, N.m",
                          {u: (series(data, "large_initial_error", "bioinspired", f"peaks.{u}"),
                               series(data, "large_initial_error", "conventional", f"peaks.{u}")) for u in INPUTS}))
    # Table 2: tracking with the printed gains; a diverged run counts as an infinite error
    for cid, exp, lab in (("table2", "noise", READING_LABEL["difference"]),
                          ("table2_dropped", "noise_dropped", READING_LABEL["dropped"])):
        err = series(data, exp, "bioinspired", "tracking_position_error_final_m", missing=math.inf)
        n_div = len(err) - completed(data, exp, "bioinspired")
        out.append(_direction(cid, f"Table 2 gains as printed track the helix: final position error below "
                              f"{100 * TRACKING_LIMIT_M:.0f} cm (our threshold); xi_d_dot of eq 36: {lab}",
                              ("final position error", "threshold"), "m",
                              {"final position error": (err, [TRACKING_LIMIT_M] * len(err))},
                              note=f"diverged in {n_div} of {len(err)} seeds" if n_div else ""))
    return out


def _reading_claims(data, reading: str, exp: str) -> list[dict]:
    """Fig 5 and Figs 3-4 under one eq 36 reading of xi_d_dot."""
    sfx = "" if reading == "difference" else f"_{reading}"
    lab = READING_LABEL[reading]
    note = "" if completed(data, exp, "bioinspired") == len(data[exp]["bioinspired"]) else \
        (f"the bioinspired run diverged in {len(data[exp]['bioinspired']) - completed(data, exp, 'bioinspired')} "
         f"of {len(data[exp]['bioinspired'])} seeds")
    pair = lambda key: (series(data, exp, "bioinspired", key), series(data, exp, "conventional", key))  # noqa: E731
    return [_direction(f"fig5{sfx}", f"Fig 5: under noise the bioinspired controller's tau_roll and "
                       f"tau_pitch (U2, U3) chatter less (lower total variation) than the conventional "
                       f"one's; xi_d_dot of eq 36: {lab}", ("bioinspired", "conventional"), "N.m",
                       {u: pair(f"control_total_variation.{u}") for u in TORQUES}, note=note),
            _direction(f"figs34{sfx}", f"Figs 3-4: under noise the bioinspired controller tracks better "
                       f"(RMSE after the 10 s transient); xi_d_dot of eq 36: {lab}",
                       ("bioinspired", "conventional"), "m, psi in rad",
                       {a: pair(f"tracking_rmse_after_transient.{a}") for a in AXES}, note=note)]


# likely reasons of claims that are not reproduced (analysis; the numbers are in the report)
REASONS = {
    "table3_printed_qr": "read in the state order, the printed list gives x, vx variances 10x smaller, y, vy, z, "
                         "vz 100x smaller and the angles and angular rates 10x larger than the order that "
                         "reproduces Table 3 (docs/filter.md, 'Q/R order'); the RMSE scales with sqrt(R)",
    "table3_equal": "the ASIF's gain leaves the KF's during the take-off transient on vx, where the commanded "
                    "acceleration the filter predicts with is far from the true one (docs/filter.md)",
    "table3_equal_switching": "the switching rule sets the gain to 1 during the take-off transient",
    "table4_magnitude": "see 'Table 4: one hypothesis' below: our KF's rate bias is the bias formula's value "
                        "for the disturbances x4",
    "table4_magnitude_switching": "when the switching rule fires the rate estimates equal the measurement "
                                  "(RMSE = sqrt(R) = 10.0e-4)",
    "mass_error": "the mass enters only the translational prediction (eq 13), so the angular-rate rows of "
                  "the two filters coincide; under the rule any significant difference counts, however small "
                  "(see the statistics table and 'Sec 4.3' below)",
    "mass_error_switching": "the mass enters only the translational prediction (the thrust); see 'Sec 4.3' below",
    "figs34": "(a possibility, not tested) the shunting states low-pass and bound the errors (B1 = 2 m, A1 = 1 1/s), which also slows "
              "the correction of slowly varying errors",
    "figs34_filtered": "as for the backward difference: the shunting states may slow the correction of slowly "
                       "varying errors (a possibility, not tested)",
    "remark7": "the conventional baseline of Sec 4 saturates its errors at B and -D too, so its initial inputs "
               "are bounded as well; the thrust is set by the z error and g",
    "table2_dropped": "with xi_d_dot dropped the attitude loop lags the moving phi_d, theta_d: the linearised "
                      "x/pitch cascade has poles at +0.208 +/- 1.12j (docs/controller.md, section 3)",
    "fig5_dropped": "the bioinspired controller diverges with xi_d_dot dropped",
    "figs34_dropped": "the bioinspired controller diverges with xi_d_dot dropped",
}
