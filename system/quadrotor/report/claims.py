"""Every claim of the paper as a paired comparison over the seeds, with its practical-equivalence
margin and its verdict (statistics.VERDICT_RULE), and the likely reasons of the claims that do not
reproduce.

A claim is tested as the paper words it. Where the paper names no quantity ("better state
estimates", "the steady state tracking error has been sufficiently reduced") the claim is tested
on one aggregate, named in the claim, and the per-state (or per-axis) table is kept beside it as
``breakdown``: shown, not voted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .experiments import (AXES, EXPERIMENTS, FILTER_LABEL, INPUTS, READING_EXPERIMENT, READING_LABEL, TORQUES,
                          TRACKING_LIMIT_M, completed, est, noise_sigma, normalised_rmse,
                          position_rmse_after_transient, series)

U4 = "x1e-4 (m, m/s, rad, rad/s)"
AGG_EST = "noise-normalised RMSE over the 12 states, sqrt(mean_s (RMSE_s / sqrt(R_s))^2)"
AGG_TRACK = "3-D position RMSE after the 10 s transient"


@dataclass(frozen=True)
class Margin:
    """A practical-equivalence margin: ``relative`` x |reference| per quantity (None: the
    printed-digit rule), what it is and why (one line)."""
    relative: float | None
    text: str
    why: str

    def values(self, reference: dict) -> dict:
        if self.relative is None:
            return {q: printed_half_unit(r) for q, r in reference.items()}
        return {q: self.relative * abs(r) for q, r in reference.items()}


def printed_half_unit(value: float) -> float:
    """Half a unit of the last digit the paper prints (7.88 -> 0.005, 24.8 -> 0.05, 25.0 -> 0.05)."""
    text = repr(float(value))
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** -decimals


MARGINS = {
    "magnitude": Margin(0.10, "10 % of the paper's number",
                        "the paper's own rows that share one noise level spread by up to 2.8 % (Table 3 rates "
                        "7.56-7.77) and what it leaves unsaid (its noise draws, start-up, integration) moves an "
                        "RMSE by a few per cent; 10 % still tells a wrong Q/R order (a factor of about 3) apart"),
    "equal": Margin(None, "half a unit of the paper's last printed digit of that row (0.005 on 7.88, 0.05 on 24.8)",
                    "the paper prints the ASIF and KF columns identical to the last digit; a smaller difference "
                    "is the largest its table could hide"),
    "better_estimate": Margin(0.01, "1 % of the KF's value",
                              "'better' / 'more accurate' names no size; the smallest gain Table 4 shows on a "
                              "velocity or rate row is 10 % (vz), and a change under 1 % alters no use of an "
                              "estimate"),
    "chatter": Margin(0.10, "10 % of the conventional law's total variation",
                      "the paper calls the difference 'large chattering', one seen in a plot of the inputs; a "
                      "difference under a tenth would not be seen"),
    "tracking": Margin(0.10, "10 % of the conventional law's RMSE",
                       "the paper claims an 'apparent' advantage, seen in its error plots; a tenth of the error "
                       "is the smallest difference we call apparent"),
    "inputs": Margin(0.10, "10 % of the conventional law's peak",
                     "Remark 7 contrasts 'large initial control inputs' with bounded ones; a peak within a tenth "
                     "of the other is not larger in the sense it argues"),
    "threshold": Margin(0.0, "none (0)", "the 5 cm threshold is itself our criterion of 'tracks the helix'"),
}

QUOTES = {
    "table3": "Table 3 RMSE under normal conditions",
    "table3_equal": "the ASIF provides identical state estimates as the Kalman filter does",
    "table4": "Table 4 RMSE under disturbances; such disturbances has been enlarged by four times",
    "table4_direction": "Table 4 clearly indicates that the ASIF has successfully provided better state "
                        "estimates than the KF under both disturbances and noises",
    "mass_error": "when modeling errors occur in the filter, such as the mass being wrongly calculated, the "
                  "ASIF is still capable of providing more accurate state estimates than KF",
    "fig5": "the control input for conventional backstepping control suffers from large chattering issue, "
            "especially for U2 and U3",
    "figs34": "the tracking performance of the proposed bioinspired control strategy has apparent advantages, "
              "the steady state tracking error has been sufficiently reduced under the noises",
    "fig6": "the proposed bioinspired control strategy is more robust than the conventional method",
    "remark7": "if large initial tracking errors occur, the conventional design will yield large initial "
               "control inputs; however, this issue is avoided in the bioinspired control design",
    "table2": "the control parameters for the bioinspired backstepping sliding mode control are shown in Table 2",
}


def _stats(pairs: dict) -> dict:
    return {q: st.paired(a, b) for q, (a, b) in pairs.items()}


def _part(stats: dict, verdicts: dict, reference: dict, margins: dict) -> dict:
    return {"quantities": list(stats),
            "mean_a": {q: s["mean_a"] for q, s in stats.items()},
            "mean_b": {q: s["mean_b"] for q, s in stats.items()},
            "mean_difference": {q: s["mean_difference"] for q, s in stats.items()},
            "ci95": {q: s["ci95"] for q, s in stats.items()},
            "differences": {q: s["differences"] for q, s in stats.items()},
            "reference": reference, "verdicts": verdicts, "margin_values": margins}


def _entry(cid, claim, kind, sides, unit, part: dict, margin: Margin, quote: str,
           aggregate=None, breakdown=None, note="") -> dict:
    n = max((len(d) for d in part["differences"].values()), default=0)
    verdict = st.combine(list(part["verdicts"].values()))
    return {"id": cid, "claim": claim, "paper": quote, "kind": kind, "sides": list(sides), "unit": unit,
            "n_seeds": n, **part, "verdict": verdict, "label": verdict,   # claims() may qualify the label
            "margin": {"relative": margin.relative, "text": margin.text, "why": margin.why},
            "aggregate": aggregate, "breakdown": breakdown, "note": note}


def direction_part(pairs: dict, margin: Margin, claimed="negative") -> dict:
    stats = _stats(pairs)
    ref = {q: abs(s["mean_b"]) if math.isfinite(s["mean_b"]) else math.nan for q, s in stats.items()}
    mv = margin.values({q: (r if math.isfinite(r) else 0.0) for q, r in ref.items()})
    return _part(stats, {q: st.direction_verdict(s, claimed, mv[q]) for q, s in stats.items()}, ref, mv)


def direction(cid, claim, sides, unit, pairs: dict, margin: Margin, quote: str, claimed="negative",
              aggregate=None, breakdown_pairs=None, note="") -> dict:
    """A direction claim; with ``aggregate`` its one quantity is that aggregate and
    ``breakdown_pairs`` the per-state (per-axis) comparisons shown beside it."""
    part = direction_part(pairs, margin, claimed)
    bd = direction_part(breakdown_pairs, margin, claimed) if breakdown_pairs else None
    kind = f"direction ({claimed}), margin {margin.text}"
    return _entry(cid, claim, kind, sides, unit, part, margin, quote, aggregate, bd, note)


def magnitude(cid, claim, unit, ours: dict, paper: dict, quote: str) -> dict:
    margin = MARGINS["magnitude"]
    stats = {q: st.paired(x, [paper[q]] * len(x)) for q, x in ours.items()}
    ref = {q: abs(paper[q]) for q in ours}
    mv = margin.values(ref)
    part = _part(stats, {q: st.band_verdict(s, mv[q]) for q, s in stats.items()}, ref, mv)
    return _entry(cid, claim, f"magnitude, margin {margin.text}", ("ours", "paper"), unit, part, margin, quote)


def equality(cid, claim, sides, unit, pairs: dict, printed: dict, quote: str) -> dict:
    margin = MARGINS["equal"]
    stats = _stats(pairs)
    mv = margin.values(printed)
    part = _part(stats, {q: st.band_verdict(s, mv[q]) for q, s in stats.items()},
                 {q: abs(s["mean_b"]) for q, s in stats.items()}, mv)
    return _entry(cid, claim, f"equality, margin {margin.text}", sides, unit, part, margin, quote)


def claims(data) -> list[dict]:
    """Every claim, in the report's order: estimation (Tables 3, 4, Sec 4.3), then control."""
    return table3_claims(data) + table4_claims(data) + control_claims(data)


def table3_claims(data) -> list[dict]:
    out = []
    for cid, exp, what in (("table3_fitted", "table3", "consistent after fitting Q/R to Table 3: Q = R "
                            "was chosen from Table 3 itself, so agreement here is not an independent test"),
                           ("table3_printed_qr", "literal_qr", "with the Sec 4.1 Q/R list as printed, read "
                            "in the state order")):
        ours = {f"{f}.{s}": est(data, exp, f, s) for f in ("kf", "asif") for s in STATES}
        out.append(magnitude(cid, f"Table 3 (noise only): RMSE of every state within 10 % of the paper, "
                             f"KF and ASIF, {what}", U4, ours,
                             {f"{f}.{s}": PAPER_TABLE3[s] for f in ("kf", "asif") for s in STATES}, QUOTES["table3"]))
    if out[0]["verdict"] == st.REPRODUCED:   # not an independent test: say so where readers quote it
        out[0]["label"] = "consistent after fitting Q/R to Table 3"
    for cid, var in (("table3_equal", "asif"), ("table3_equal_switching", "asif_switching")):
        out.append(equality(cid, f"Table 3: the {FILTER_LABEL[var]} gives the same estimates as the KF in normal "
                            "conditions (every state, to the paper's printed digit)", (FILTER_LABEL[var], "KF"), U4,
                            {s: (est(data, "table3", var, s), est(data, "table3", "kf", s)) for s in STATES},
                            dict(PAPER_TABLE3), QUOTES["table3_equal"]))
    return out


def better_estimate(data, cid, exp, var, claim, quote) -> dict:
    """ASIF vs KF on the noise-normalised RMSE over the 12 states; the states beside it."""
    sigma = noise_sigma(EXPERIMENTS[exp]["kf"])
    agg = {"normalised RMSE": (normalised_rmse(data[exp][var], sigma), normalised_rmse(data[exp]["kf"], sigma))}
    per_state = {s: (est(data, exp, var, s), est(data, exp, "kf", s)) for s in STATES}
    return direction(cid, claim, (FILTER_LABEL[var], "KF"), "1 (aggregate); states x1e-4", agg,
                     MARGINS["better_estimate"], quote, aggregate=AGG_EST, breakdown_pairs=per_state)


def table4_claims(data) -> list[dict]:
    out = []
    for cid, var in (("table4_direction", "asif"), ("table4_direction_switching", "asif_switching")):
        out.append(better_estimate(data, cid, "table4", var, f"Table 4 (disturbances x4): the {FILTER_LABEL[var]} "
                                   f"gives better state estimates than the KF ({AGG_EST})", QUOTES["table4_direction"]))
    ours = {f"{f}.{s}": est(data, "table4", f, s) for f in ("kf", "asif") for s in STATES}
    out.append(magnitude("table4_magnitude", "Table 4: RMSE of every state within 10 % of the paper, "
                         "KF and ASIF (variable boundary)", U4, ours,
                         {f"{f}.{s}": PAPER_TABLE4[f][s] for f in ("kf", "asif") for s in STATES}, QUOTES["table4"]))
    out.append(magnitude("table4_magnitude_switching", "Table 4: RMSE of every state of the ASIF (switching "
                         "rule, alternative) within 10 % of the paper", U4,
                         {f"asif_switching.{s}": est(data, "table4", "asif_switching", s) for s in STATES},
                         {f"asif_switching.{s}": PAPER_TABLE4["asif"][s] for s in STATES}, QUOTES["table4"]))
    for cid, var in (("mass_error", "asif"), ("mass_error_switching", "asif_switching")):
        out.append(better_estimate(data, cid, "mass_error", var, f"Sec 4.3: with a wrong mass (+20 %, in the "
                                   f"controller) the {FILTER_LABEL[var]} gives more accurate state estimates than "
                                   f"the KF ({AGG_EST})", QUOTES["mass_error"]))
    return out


def control_claims(data) -> list[dict]:
    out = []
    for reading, exp in READING_EXPERIMENT.items():   # Fig 5 and Figs 3-4, per eq 36 reading
        out += reading_claims(data, reading, exp)
    out.append(tracking_claim(data, "fig6", "disturbance", "Fig 6: under the Sec 4.2 disturbances the "
                              f"bioinspired controller tracks better ({AGG_TRACK})", QUOTES["fig6"], whole_run=True))
    out.append(direction("remark7", "Remark 7: with a large initial error the bioinspired controller's initial "
                         "inputs are smaller than the conventional one's (peak |input| of each input)",
                         ("bioinspired", "conventional"), "N, N.m",
                         {u: (series(data, "large_initial_error", "bioinspired", f"peaks.{u}"),
                              series(data, "large_initial_error", "conventional", f"peaks.{u}")) for u in INPUTS},
                         MARGINS["inputs"], QUOTES["remark7"]))
    # Table 2: tracking with the printed gains; a diverged run counts as an infinite error
    for cid, exp, lab in (("table2", "noise", READING_LABEL["difference"]),
                          ("table2_dropped", "noise_dropped", READING_LABEL["dropped"])):
        err = series(data, exp, "bioinspired", "tracking_position_error_final_m", missing=math.inf)
        n_div = len(err) - completed(data, exp, "bioinspired")
        out.append(direction(cid, f"Table 2 gains as printed track the helix: final position error below "
                             f"{100 * TRACKING_LIMIT_M:.0f} cm (our threshold); xi_d_dot of eq 36: {lab}",
                             ("final position error", "threshold"), "m",
                             {"final position error": (err, [TRACKING_LIMIT_M] * len(err))},
                             MARGINS["threshold"], QUOTES["table2"],
                             note=f"diverged in {n_div} of {len(err)} seeds" if n_div else ""))
    return out


def _divergence_note(data, exp) -> str:
    n, done = len(data[exp]["bioinspired"]), completed(data, exp, "bioinspired")
    return "" if done == n else f"the bioinspired run diverged in {n - done} of {n} seeds"


def tracking_claim(data, cid, exp, claim, quote, whole_run=False, note="") -> dict:
    """Bioinspired vs conventional on the 3-D position RMSE after the transient; the axes beside it."""
    agg = {"position after transient": (position_rmse_after_transient(data[exp]["bioinspired"]),
                                        position_rmse_after_transient(data[exp]["conventional"]))}
    pair = lambda key: (series(data, exp, "bioinspired", key), series(data, exp, "conventional", key))  # noqa: E731
    axes = {a: pair(f"tracking_rmse_after_transient.{a}") for a in AXES}
    if whole_run:
        axes["position (whole run)"] = pair("tracking_position_rmse_m")
    return direction(cid, claim, ("bioinspired", "conventional"), "m (psi rad)", agg, MARGINS["tracking"], quote,
                     aggregate=AGG_TRACK, breakdown_pairs=axes, note=note)


def reading_claims(data, reading: str, exp: str) -> list[dict]:
    """Fig 5 and Figs 3-4 under one eq 36 reading of xi_d_dot."""
    sfx = "" if reading == "difference" else f"_{reading}"
    lab = READING_LABEL[reading]
    note = _divergence_note(data, exp)
    pair = lambda key: (series(data, exp, "bioinspired", key), series(data, exp, "conventional", key))  # noqa: E731
    return [direction(f"fig5{sfx}", f"Fig 5: under noise the conventional controller's tau_roll and tau_pitch "
                      f"(U2, U3) chatter more (higher total variation) than the bioinspired one's; xi_d_dot of "
                      f"eq 36: {lab}", ("bioinspired", "conventional"), "N.m",
                      {u: pair(f"control_total_variation.{u}") for u in TORQUES}, MARGINS["chatter"],
                      QUOTES["fig5"], note=note),
            tracking_claim(data, f"figs34{sfx}", exp, f"Figs 3-4: under noise the bioinspired controller tracks "
                           f"better ({AGG_TRACK}); xi_d_dot of eq 36: {lab}", QUOTES["figs34"], note=note)]


# likely reasons of claims that are not (or only partly) reproduced (analysis; the numbers are in the report)
REASONS = {
    "table3_printed_qr": "read in the state order, the printed list gives x, vx variances 10x smaller, y, vy, z, "
                         "vz 100x smaller and the angles and angular rates 10x larger than the order that "
                         "reproduces Table 3 (docs/filter.md, 'Q/R order'); the RMSE scales with sqrt(R)",
    "table3_equal": "the ASIF's gain leaves the KF's during the take-off transient on vx, where the commanded "
                    "acceleration the filter predicts with is far from the true one (docs/filter.md); the "
                    "sensitivity grid below shows how it depends on gamma",
    "table3_equal_switching": "the switching rule sets the gain to 1 during the take-off transient",
    "table4_magnitude": "positions and angles match; velocities and rates do not: see 'Table 4: one hypothesis' "
                        "and the sensitivity grid below (our KF's rate bias is the bias formula's value for the "
                        "disturbances x4, the paper's that of x2)",
    "table4_magnitude_switching": "when the switching rule fires the rate estimates equal the measurement "
                                  "(RMSE = sqrt(R) = 10.0e-4)",
    "mass_error": "the mass enters only the translational prediction (eq 13), so only vz differs (see 'Sec 4.3')",
    "figs34": "the two laws' 3-D position errors after the transient differ by less than the margin or "
              "straddle it (the per-axis breakdown is beside the claim)",
    "figs34_filtered": "as for the backward difference",
    "remark7": "the thrust peak: the conventional baseline of Sec 4 saturates its errors at B and -D too, and "
               "the thrust is set by the z error, e_p (unshunted in eq 27) and g",
    "table2_dropped": "with xi_d_dot dropped the attitude loop lags the moving phi_d, theta_d: the linearised "
                      "x/pitch cascade has poles at +0.208 +/- 1.12j (docs/controller.md, section 3)",
    "fig5_dropped": "the bioinspired controller diverges with xi_d_dot dropped",
    "figs34_dropped": "the bioinspired controller diverges with xi_d_dot dropped",
}
