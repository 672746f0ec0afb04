"""Reproduce the paper's Section 4 over many noise seeds and judge every claim (``quadrotor-cosim
report``; system/report.py calls ``main`` here).

examples:
    quadrotor-cosim report --seeds 1 --stop-time 1 --serial --out my_report   # a smoke run
    quadrotor-cosim report --seeds 1             # a quick look: one seed, no intervals
    quadrotor-cosim report                       # 20 seeds, full length, into out/report/
With --tuning DIR (the --out of `quadrotor-cosim tune SPEC --compare`) the report has the
equal-budget tuning section.
In a source checkout, the committed report and README's verdict block:
    python -m quadrotor_cosim.system.report --out docs/report --update-readme

Every scenario of ``EXPERIMENTS`` runs once per seed 1..n on the sweep engine's task function
(system/quadrotor/statistics.py: a LocalCluster of 2 worker processes, or ``--scheduler``).
Compared sides use the same seeds, so each pair sees the same noise. Writes ``DIR/report.md``
(tables as mean ± 95 % half-width beside the paper's numbers, one verdict per claim under the
rule of ``statistics.VERDICT_RULE``), ``DIR/tables.json`` (with a ``statistics`` entry per
claim), ``DIR/verdicts.md`` (the verdict table README includes between its markers),
``DIR/fig_paired_differences.png`` and the seed-1 figures. ``--tuning DIR`` adds the
equal-budget tuning comparison of system/tune.py as its own section (system/tuning/report_section.py). Nothing here is hard-coded but the
paper's own numbers (system/quadrotor/paper.py). Exit status 2 on bad input.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.components.common.interface import TRANSLATION_AXES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.components.common.interface import STATE_SYMBOL_PRINTED as SYMBOL
from quadrotor_cosim.components.controller.model import XI_D_DOT_READINGS
from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.results import write_json
from quadrotor_cosim.system.project import OUT, ROOT, SCENARIOS, load_scenario
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import SCALE, SEC42_ROTATIONAL_DISTURBANCE
from quadrotor_cosim.system.quadrotor.plots import RASTER_DPI
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

SEEDS_DEFAULT = 20
TABLE4_SCALE = 4.0           # Sec 4.2: Table 4 runs the disturbances x4
TRACKING_LIMIT_M = 0.05      # our own: "tracks the helix" = final position error below 5 cm
AXES = ("x", "y", "z", "psi")
TORQUES = ("tau_roll", "tau_pitch")   # the paper's U2, U3 (Fig 5 text)
INPUTS = ("thrust", "tau_roll", "tau_pitch", "tau_yaw")
ANGULAR_RATES = RATES[len(TRANSLATION_AXES):]   # phi_dot, theta_dot, psi_dot
VELOCITIES = RATES[:len(TRANSLATION_AXES)]      # vx, vy, vz

# experiment key -> {variant: scenario file}
EXPERIMENTS = {
    "noise": {"bioinspired": "default.toml", "conventional": "helix_noise_conventional.toml"},
    "noise_filtered": {"bioinspired": "helix_noise_xi_d_filtered.toml",
                       "conventional": "helix_noise_xi_d_filtered_conventional.toml"},
    "noise_dropped": {"bioinspired": "table2_literal.toml",
                      "conventional": "helix_noise_xi_d_dropped_conventional.toml"},
    "disturbance": {"bioinspired": "helix_disturbance_bioinspired.toml",
                    "conventional": "helix_disturbance_conventional.toml"},
    "large_initial_error": {"bioinspired": "large_initial_error_bioinspired.toml",
                            "conventional": "large_initial_error_conventional.toml"},
    "table3": {"asif": "estimation_nominal_asif.toml", "asif_switching": "estimation_nominal_asif_switching.toml",
               "kf": "estimation_nominal_kf.toml"},
    "table4": {"asif": "estimation_disturbance_x4_asif.toml",
               "asif_switching": "estimation_disturbance_x4_asif_switching.toml",
               "kf": "estimation_disturbance_x4_kf.toml"},
    "mass_error": {"asif": "estimation_mass_error_asif.toml",
                   "asif_switching": "estimation_mass_error_asif_switching.toml",
                   "kf": "estimation_mass_error_kf.toml"},
    "literal_qr": {"asif": "estimation_nominal_literal_qr_asif.toml", "kf": "estimation_nominal_literal_qr_kf.toml"},
}
# eq 36 readings of xi_d_dot (controller parameter xi_d_dot) -> the helix-under-noise experiment
READING_EXPERIMENT = dict(zip(XI_D_DOT_READINGS, ("noise", "noise_filtered", "noise_dropped")))
READING_LABEL = {"difference": "backward difference (default; eq 36 as written)",
                 "filtered": "dirty derivative, 0.1 s (our option, not in the paper)",
                 "dropped": "xi_d_dot dropped (non-paper reading)"}
FILTER_LABEL = {"asif": "ASIF (variable boundary)", "asif_switching": "ASIF (switching rule, alternative)",
                "kf": "KF"}

README_BEGIN = "<!-- verdicts: generated by `python system/report.py --update-readme` from docs/report/verdicts.md; do not edit -->"
README_END = "<!-- end of generated verdicts -->"


class ReportInputError(Exception):
    """Bad command-line input or README without its markers (exit 2)."""


# ----------------------------------------------------------------------------- runs
def scenario_files() -> dict:
    """{scenario name: path} of every experiment (name = file stem)."""
    return {f[:-5]: SCENARIOS / f for d in EXPERIMENTS.values() for f in d.values()}


def collect(raw: dict, seeds: list[int]) -> dict:
    """{exp: {variant: [flat metrics or None per seed]}} from run_seeds' output."""
    return {exp: {var: [raw[f[:-5]].get(s) for s in seeds] for var, f in d.items()}
            for exp, d in EXPERIMENTS.items()}


def series(data, exp, var, key, scale=1.0, partial=False, missing=math.nan) -> list[float]:
    """One metric over the seeds; a failed or (unless partial) incomplete run gives ``missing``."""
    out = []
    for m in data[exp][var]:
        if m is None or (not partial and m.get("completed", 1.0) == 0.0) or key not in m:
            out.append(missing)
        else:
            out.append(m[key] / scale)
    return out


def completed(data, exp, var) -> int:
    return sum(1 for m in data[exp][var] if m is not None and m.get("completed", 1.0) == 1.0)


def _est(data, exp, var, s):
    return series(data, exp, var, f"estimation_rmse.{s}", SCALE)


# ----------------------------------------------------------------------------- Table 4 analysis
def kf_gain(q_over_r: float = 1.0) -> float:
    """Steady-state gain of a scalar random-walk KF (A = C = 1, eq 50-53) with q/r = rho:
    P-/r = (rho + sqrt(rho^2 + 4 rho)) / 2, K = P- / (P- + r)."""
    p = (q_over_r + math.sqrt(q_over_r ** 2 + 4.0 * q_over_r)) / 2.0
    return p / (p + 1.0)


def kf_bias(d: float, dt: float = 0.01, q_over_r: float = 1.0) -> float:
    """Steady-state bias of that KF whose prediction misses a constant acceleration d:
    e = (1 - K) d dt / K (K = 0.618 for q = r)."""
    K = kf_gain(q_over_r)
    return (1.0 - K) * d * dt / K


def d_for_bias(bias: float, dt: float = 0.01, q_over_r: float = 1.0) -> float:
    """The constant acceleration d whose kf_bias is ``bias``."""
    K = kf_gain(q_over_r)
    return bias * K / ((1.0 - K) * dt)


def q_over_r_for_bias(bias: float, d: float, dt: float = 0.01) -> float:
    """The q/r at which kf_bias(d) equals ``bias``: K = d dt / (bias + d dt), rho = p^2/(p + 1)
    with p = K / (1 - K)."""
    K = d * dt / (bias + d * dt)
    p = K / (1.0 - K)
    return p * p / (p + 1.0)


def bias_part(rmse: float, random_rmse: float) -> float:
    """The bias part of an RMSE whose random part (noise only, Table 3) is random_rmse."""
    return math.sqrt(max(rmse ** 2 - random_rmse ** 2, 0.0))


def table4_hypotheses(data) -> dict:
    """Why our Table 4 KF differs from the paper's: per row, the disturbance scale at which our
    KF's bias would match the paper's (if the bias grows linearly with the disturbance), the d
    the paper's rate rows imply (random part removed), and the q/r that fits them at x4."""
    rows = {}
    for s in RATES:
        ours4 = st.mean_ci(_est(data, "table4", "kf", s))["mean"]
        ours3 = st.mean_ci(_est(data, "table3", "kf", s))["mean"]
        b_ours = bias_part(ours4, ours3)
        b_paper = bias_part(PAPER_TABLE4["kf"][s], PAPER_TABLE3[s])
        row = {"ours_x4": ours4, "ours_nominal": ours3, "ours_bias": b_ours,
               "paper_x4": PAPER_TABLE4["kf"][s], "paper_nominal": PAPER_TABLE3[s], "paper_bias": b_paper,
               "fitting_scale": TABLE4_SCALE * b_paper / b_ours if b_ours > 0 else math.nan}
        if s in ANGULAR_RATES:
            # psi's disturbance is 0.4 sin t: the RMS of its bias is the amplitude's / sqrt(2)
            rms = 1.0 / math.sqrt(2.0) if s == "psi_dot" else 1.0
            d = d_for_bias(b_paper * SCALE) / rms
            row.update(paper_d=d, paper_scale=d / SEC42_ROTATIONAL_DISTURBANCE,
                       predicted_bias_x4=kf_bias(TABLE4_SCALE * SEC42_ROTATIONAL_DISTURBANCE) * rms / SCALE,
                       q_over_r_at_x4=q_over_r_for_bias(b_paper * SCALE / rms,
                                                         TABLE4_SCALE * SEC42_ROTATIONAL_DISTURBANCE))
        rows[s] = row
    return rows


# ----------------------------------------------------------------------------- claims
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


def claims(data) -> list[dict]:
    out = []
    u4 = "x1e-4 (m, m/s, rad, rad/s)"
    # Table 3 (noise only)
    for cid, exp, what in (("table3_fitted", "table3", "consistent after fitting Q/R to Table 3: Q = R "
                            "was chosen from Table 3 itself, so agreement here is not an independent test"),
                           ("table3_printed_qr", "literal_qr", "with the Sec 4.1 Q/R list as printed, read "
                            "in the state order")):
        ours = {f"{f}.{s}": _est(data, exp, f, s) for f in ("kf", "asif") for s in STATES}
        out.append(_magnitude(cid, f"Table 3 (noise only): RMSE of every state within 10 % of the paper, "
                              f"KF and ASIF, {what}", u4, ours,
                              {f"{f}.{s}": PAPER_TABLE3[s] for f in ("kf", "asif") for s in STATES}))
    if out[0]["verdict"] == st.REPRODUCED:   # not an independent test: say so where readers quote it
        out[0]["label"] = "consistent after fitting Q/R to Table 3"
    for cid, var in (("table3_equal", "asif"), ("table3_equal_switching", "asif_switching")):
        out.append(_equal(cid, f"Table 3: the {FILTER_LABEL[var]} gives the same estimates as the KF in normal "
                          "conditions", (FILTER_LABEL[var], "KF"), u4,
                          {s: (_est(data, "table3", var, s), _est(data, "table3", "kf", s)) for s in STATES}))
    # Table 4 (disturbances x4)
    for cid, var in (("table4_direction", "asif"), ("table4_direction_switching", "asif_switching")):
        out.append(_direction(cid, f"Table 4 (disturbances x4): the {FILTER_LABEL[var]}'s RMSE is below the "
                              "KF's on every velocity and angular-rate state", (FILTER_LABEL[var], "KF"), u4,
                              {s: (_est(data, "table4", var, s), _est(data, "table4", "kf", s)) for s in RATES}))
    ours = {f"{f}.{s}": _est(data, "table4", f, s) for f in ("kf", "asif") for s in RATES}
    out.append(_magnitude("table4_magnitude", "Table 4: velocity and rate RMSE within 10 % of the paper, "
                          "KF and ASIF (variable boundary)", u4, ours,
                          {f"{f}.{s}": PAPER_TABLE4[f][s] for f in ("kf", "asif") for s in RATES}))
    out.append(_magnitude("table4_magnitude_switching", "Table 4: velocity and rate RMSE of the ASIF (switching "
                          "rule, alternative) within 10 % of the paper", u4,
                          {f"asif_switching.{s}": _est(data, "table4", "asif_switching", s) for s in RATES},
                          {f"asif_switching.{s}": PAPER_TABLE4["asif"][s] for s in RATES}))
    # Sec 4.3
    for cid, var in (("mass_error", "asif"), ("mass_error_switching", "asif_switching")):
        out.append(_direction(cid, f"Sec 4.3: with a wrong mass (+20 %, in the controller) the {FILTER_LABEL[var]} "
                              "is more accurate than the KF on every velocity and rate state",
                              (FILTER_LABEL[var], "KF"), u4,
                              {s: (_est(data, "mass_error", var, s), _est(data, "mass_error", "kf", s))
                               for s in RATES}))
    # Fig 5 and Figs 3-4, per eq 36 reading
    for reading, exp in READING_EXPERIMENT.items():
        sfx = "" if reading == "difference" else f"_{reading}"
        lab = READING_LABEL[reading]
        note = "" if completed(data, exp, "bioinspired") == len(data[exp]["bioinspired"]) else \
            (f"the bioinspired run diverged in {len(data[exp]['bioinspired']) - completed(data, exp, 'bioinspired')} "
             f"of {len(data[exp]['bioinspired'])} seeds")
        pair = lambda key: (series(data, exp, "bioinspired", key), series(data, exp, "conventional", key))  # noqa: E731
        out.append(_direction(f"fig5{sfx}", f"Fig 5: under noise the bioinspired controller's tau_roll and "
                              f"tau_pitch (U2, U3) chatter less (lower total variation) than the conventional "
                              f"one's; xi_d_dot of eq 36: {lab}", ("bioinspired", "conventional"), "N.m",
                              {u: pair(f"control_total_variation.{u}") for u in TORQUES}, note=note))
        out.append(_direction(f"figs34{sfx}", f"Figs 3-4: under noise the bioinspired controller tracks better "
                              f"(RMSE after the 10 s transient); xi_d_dot of eq 36: {lab}",
                              ("bioinspired", "conventional"), "m, psi in rad",
                              {a: pair(f"tracking_rmse_after_transient.{a}") for a in AXES}, note=note))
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


# ----------------------------------------------------------------------------- tables
def _fmt(x, nd=3):
    return f"{x:.{nd}g}" if isinstance(x, (int, float)) and math.isfinite(x) else "–"


def _ci(ci, nd=3) -> str:
    return "no CI" if ci is None else f"[{_fmt(ci[0], nd)}, {_fmt(ci[1], nd)}]"


def _md_table(headers, rows):
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def build_tables(data, stats: list[dict], seeds: list[int]) -> dict:
    def mean_table(exp, var, keys, scale=1.0, prefix=""):
        return {k: {"mean": (m := st.mean_ci(series(data, exp, var, prefix + k, scale)))["mean"],
                    "half_width": m["half_width"]} for k in keys}
    t = {"n_seeds": len(seeds), "seeds": list(seeds), "unit_scale": SCALE, "verdict_rule": st.VERDICT_RULE}
    for key in ("table3", "table4", "mass_error", "literal_qr"):
        t[key] = {var: mean_table(key, var, STATES, SCALE, "estimation_rmse.") for var in EXPERIMENTS[key]}
    t["table3"]["paper"] = dict(PAPER_TABLE3)
    t["literal_qr"]["paper"] = dict(PAPER_TABLE3)
    t["table4"]["paper"] = {k: dict(v) for k, v in PAPER_TABLE4.items()}
    track_keys = [f"tracking_rmse_after_transient.{a}" for a in AXES] + \
        ["tracking_position_rmse_m", "tracking_position_error_final_m"]
    t["tracking"] = {exp: {var: dict(mean_table(exp, var, track_keys), completed=completed(data, exp, var))
                           for var in EXPERIMENTS[exp]}
                     for exp in ("noise", "noise_filtered", "noise_dropped", "disturbance", "large_initial_error")}
    t["chattering"] = {exp: {var: mean_table(exp, var, INPUTS, prefix="control_total_variation.")
                             for var in EXPERIMENTS[exp]}
                       for exp in ("noise", "noise_filtered", "noise_dropped", "disturbance", "large_initial_error")}
    t["peaks"] = {var: mean_table("large_initial_error", var, INPUTS + ("phi", "theta"), prefix="peaks.")
                  for var in EXPERIMENTS["large_initial_error"]}
    t["eq36_readings"] = readings_table(data)
    t["table4_hypotheses"] = table4_hypotheses(data)
    t["statistics"] = {e["id"]: {k: v for k, v in e.items() if k != "id"} for e in stats}
    return t


def readings_table(data) -> dict:
    """Fig 5 ratio (conventional / bioinspired total variation, per seed) and tracking, per eq 36 reading."""
    out = {}
    for reading, exp in READING_EXPERIMENT.items():
        row = {"label": READING_LABEL[reading], "experiment": exp,
               "completed": {v: completed(data, exp, v) for v in EXPERIMENTS[exp]}}
        for u in TORQUES:
            b = series(data, exp, "bioinspired", f"control_total_variation.{u}")
            c = series(data, exp, "conventional", f"control_total_variation.{u}")
            m = st.mean_ci([y / x for x, y in zip(b, c)])
            row[f"tv_ratio_{u}"] = {"mean": m["mean"], "half_width": m["half_width"], "ci95": m["ci95"]}
        out[reading] = row
    return out


# ----------------------------------------------------------------------------- figures
def paired_figure(out: Path, stats: list[dict]) -> str:
    """Per-seed paired differences of every claim, in % of the reference side (|b|, or the paper)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = len(stats)
    cols = 4
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.1 * rows), squeeze=False)
    for ax, e in zip(axes.flat, stats):
        qs = e["quantities"]
        for i, q in enumerate(qs):
            ref = e["reference"][q] or 1.0
            ys = [100.0 * d / ref for d in e["differences"][q] if math.isfinite(d)]
            ax.plot([i] * len(ys), ys, "o", ms=2.5, alpha=0.55, color="tab:blue")
            m, ci = e["mean_difference"][q], e["ci95"][q]
            if math.isfinite(m):
                ax.plot([i - 0.3, i + 0.3], [100 * m / ref] * 2, color="k", lw=1.2)
            if ci is not None and all(math.isfinite(c) for c in ci):
                ax.errorbar([i + 0.25], [100 * m / ref], yerr=[[100 * (m - ci[0]) / ref], [100 * (ci[1] - m) / ref]],
                            fmt="none", ecolor="tab:red", capsize=2, lw=1)
            if not ys:
                ax.text(i, 0, "diverged", rotation=90, fontsize=6, ha="center", va="bottom")
        ax.axhline(0.0, color="0.4", lw=0.7)
        if e["kind"].startswith("magnitude"):
            for y in (-100 * st.MAGNITUDE_TOLERANCE, 100 * st.MAGNITUDE_TOLERANCE):
                ax.axhline(y, color="tab:green", lw=0.7, ls="--")
        elif e["kind"].startswith("equality"):
            for y in (-100 * st.EQUAL_TOLERANCE, 100 * st.EQUAL_TOLERANCE):
                ax.axhline(y, color="tab:green", lw=0.7, ls="--")
        ax.set_xticks(range(len(qs)))
        ax.set_xticklabels([q.replace("asif_switching.", "sw.").replace(" after transient", "")
                            .replace("position (whole run)", "pos") for q in qs], rotation=90, fontsize=6)
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"{e['id']}: {e['verdict']}", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle("Per-seed paired differences a − b in % of |b| (magnitude claims: ours − paper in % of the "
                 "paper); black: mean, red: 95 % CI, green: tolerance band", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    name = "fig_paired_differences.png"
    fig.savefig(out / name, dpi=RASTER_DPI)
    plt.close(fig)
    return name


FIGURE_RUNS = (("noise", "bioinspired"), ("noise", "conventional"),
               ("disturbance", "bioinspired"), ("disturbance", "conventional"))   # their rows are kept


def figure_traces(seed: int) -> list[tuple[str, int]]:
    """(scenario name, seed) of the runs whose rows the figures draw."""
    return [(EXPERIMENTS[exp][var][:-5], seed) for exp, var in FIGURE_RUNS]


def comparison_figures(out: Path, seed: int, traces: dict) -> list[str]:
    """Figs 4, 5 and 6 style overlays of the two controllers, one seed (the first), from the
    rows run_seeds kept (``traces``: {(scenario name, seed): api.Results})."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []

    def run_key(exp, var):
        return (EXPERIMENTS[exp][var][:-5], seed)

    def load(exp, var):
        r = traces[run_key(exp, var)]
        return {c: r.data[:, i] for i, c in enumerate(r.columns)}

    if not all(run_key(k, v) in traces for k, v in FIGURE_RUNS):
        return made
    b, c = load("noise", "bioinspired"), load("noise", "conventional")
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for ax, u, unit in zip(axes, INPUTS, ("N", "N.m", "N.m", "N.m")):
        ax.plot(c["time"], c[f"controller.{u}"], lw=0.6, label="conventional", color="tab:red")
        ax.plot(b["time"], b[f"controller.{u}"], lw=0.9, label="bioinspired", color="tab:blue")
        ax.set_ylabel(f"{u} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"Control inputs under noise (paper Fig 5), seed {seed}: bioinspired vs conventional")
    axes[-1].set_xlabel("time [s]")
    fig.savefig(out / "fig5_controls_noise.png", dpi=RASTER_DPI, bbox_inches="tight")
    plt.close(fig)
    made.append("fig5_controls_noise.png")
    for key, title, name in (("noise", "Tracking error under noise (paper Fig 4)", "fig4_tracking_noise.png"),
                             ("disturbance", "Tracking error under disturbances (paper Fig 6)",
                              "fig6_tracking_disturbance.png")):
        b, c = load(key, "bioinspired"), load(key, "conventional")
        fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
        for ax, (a, r) in zip(axes, (("x", "x_d"), ("y", "y_d"), ("z", "z_d"), ("psi", "psi_d"))):
            ax.plot(c["time"], c[f"trajectory.{r}"] - c[f"plant.{a}"], lw=0.7, label="conventional", color="tab:red")
            ax.plot(b["time"], b[f"trajectory.{r}"] - b[f"plant.{a}"], lw=0.9, label="bioinspired", color="tab:blue")
            ax.set_ylabel(f"e_{a} [{'rad' if a == 'psi' else 'm'}]")
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right")
        axes[0].set_title(f"{title}, seed {seed}")
        axes[-1].set_xlabel("time [s]")
        fig.savefig(out / name, dpi=RASTER_DPI, bbox_inches="tight")
        plt.close(fig)
        made.append(name)
    # Fig 3: 3D path of the main job (the run's own plots)
    from quadrotor_cosim.system.quadrotor import plots
    folder = out / "fig3_main_job"
    folder.mkdir(exist_ok=True)
    sc = load_scenario(SCENARIOS / EXPERIMENTS["noise"]["bioinspired"])
    main = traces[run_key("noise", "bioinspired")]
    if "path3d.png" in plots.plot_data(main.columns, main.data, folder, sc, only=("path3d",)):
        made.append(str((folder / "path3d.png").relative_to(out)))
    return made




# ----------------------------------------------------------------------------- text
def _claim_summary(e: dict, nd=3) -> str:
    """One line of numbers for a claim: per quantity a/b, difference [CI]."""
    parts = []
    for q in e["quantities"]:
        m, ci = e["mean_difference"][q], e["ci95"][q]
        v = e["verdicts"][q]
        short = {"reproduced": "yes", "not reproduced": "no", "inconclusive": "?"}.get(v, v)
        if e["kind"].startswith("magnitude"):
            ref = e["mean_b"][q]
            parts.append(f"{q} {_fmt(e['mean_a'][q], nd)} vs {_fmt(ref, nd)} ({_fmt(100 * m / ref, 2)} %"
                         f"{'' if ci is None else ', CI ' + _ci([100 * c / ref for c in ci], 2)}) {short}")
        else:
            parts.append(f"{q} {_fmt(e['mean_a'][q], nd)}/{_fmt(e['mean_b'][q], nd)}, Δ {_fmt(m, nd)} {_ci(ci, nd)} {short}")
    return "; ".join(parts)


def _short_measure(e: dict) -> str:
    """The README's 'measured' cell: counts of quantities per verdict and the extreme one."""
    vs = list(e["verdicts"].values())
    counts = ", ".join(f"{vs.count(v)} {v}" for v in (st.REPRODUCED, st.NOT_REPRODUCED, st.INCONCLUSIVE) if vs.count(v))
    if not counts:   # one seed: the direction (or band) only
        good = sum(1 for v in vs if "(on the claimed side)" in v or "(inside" in v)
        where = "inside the band" if e["kind"].startswith(("magnitude", "equality")) else "on the claimed side"
        counts = f"one seed: {good} {where}"
    ref = {q: (e["reference"][q] or 1.0) for q in e["quantities"]}
    rel = {q: e["mean_difference"][q] / ref[q] for q in e["quantities"]}
    finite = {q: r for q, r in rel.items() if math.isfinite(r)}
    if finite:
        q = max(finite, key=lambda k: abs(finite[k]))
        ci = e["ci95"][q]
        worst = (f"largest: {q} {100 * finite[q]:+.1f} %"
                 + ("" if ci is None else f" (CI {100 * ci[0] / ref[q]:+.1f} to {100 * ci[1] / ref[q]:+.1f} %)"))
    else:
        worst = "no finite difference"
    return f"{counts} of {len(vs)}; {worst}" + (f"; {e['note']}" if e["note"] else "")


def verdicts_markdown(stats: list[dict], seeds: list[int]) -> str:
    lines = [f"Generated by `python system/report.py` over {len(seeds)} noise seed"
             f"{'s' if len(seeds) != 1 else ''} (verdict rule: [docs/report/report.md](docs/report/report.md#verdict-rule)). "
             "Differences in % of the compared side (magnitudes: of the paper's number).", "",
             "| claim of the paper | verdict | measured (quantities per verdict; largest mean difference) |",
             "|---|---|---|"]
    for e in stats:
        lines.append(f"| {e['claim'].replace('|', '/')} | **{e['label']}** | {_short_measure(e)} |")
    return "\n".join(lines) + "\n"


def update_readme(readme: Path, verdicts_md: str) -> bool:
    """Rewrite README's block between README_BEGIN and README_END; True if it changed."""
    text = readme.read_text()
    i, j = text.find(README_BEGIN), text.find(README_END)
    if i < 0 or j < i:
        raise ReportInputError(f"{readme}: the markers of the generated verdict block are missing "
                               f"(expected a line {README_BEGIN!r} and, after it, {README_END!r})")
    new = text[:i + len(README_BEGIN)] + "\n" + verdicts_md + text[j:]
    if new != text:
        tmp = readme.with_name(readme.name + ".part")
        tmp.write_text(new)
        tmp.replace(readme)
    return new != text


def readme_block(readme: Path) -> str:
    text = readme.read_text()
    i, j = text.find(README_BEGIN), text.find(README_END)
    if i < 0 or j < i:
        raise ReportInputError(f"{readme}: the markers of the generated verdict block are missing "
                               f"(expected a line {README_BEGIN!r} and, after it, {README_END!r})")
    return text[i + len(README_BEGIN) + 1:j]


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def write_report(out: Path, data, tables: dict, stats: list[dict], figures: list[str], args, seeds,
                 run_info: dict) -> Path:
    commit = _commit()
    n = len(seeds)
    cmd = "python system/report.py" + (f" --seeds {n}" if n != SEEDS_DEFAULT else "") + \
        (f" --stop-time {args.stop_time:g}" if args.stop_time else "")
    L = ["# Reproduction of the paper's Section 4\n"]
    L.append(f"Generated by `{cmd}` on {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
             f"commit {commit}"
             + (f" from the runs of an earlier call (`--reuse-runs`; runs at commit {run_info.get('commit', 'not recorded')})"
                if args.reuse_runs else "") +
             f": {len(scenario_files())} scenarios × {n} noise seed{'s' if n != 1 else ''} "
             f"({', '.join(map(str, seeds[:3]))}{', ...' if n > 3 else ''}) = {run_info['runs']} runs on "
             f"{run_info['where']} in {run_info['wall_s']:.0f} s wall (load average {run_info['load'][0]:.1f} "
             f"at the start, {run_info['load'][1]:.1f} at the end, on a machine of {os.cpu_count()} cores: "
             "a timing under that load, not a clean figure; the runs' own CPU time was "
             f"{run_info['cpu_s_total']:.0f} s, {run_info['cpu_s_total'] / 2:.0f} s per core on 2 cores). "
             "Every number of ours below is measured in this run; "
             "the paper's are quoted from its Tables 3 and 4. Co-simulation at 0.01 s (Gauss-Seidel). "
             "Q = R = diag 1e-6 [1, 10, 1, 10, 1, 10, 0.1, 1, 0.1, 1, 0.1, 1] in the state order "
             "(docs/filter.md, 'Q/R order') except where the printed list is named. Tables give the mean "
             "over the seeds ± the half-width of its 95 % confidence interval (Student t).\n")
    L.append("## Verdict rule\n")
    L.append(st.VERDICT_RULE + "\n")
    L.append("## Verdicts\n")
    for e in stats:
        reason = REASONS.get(e["id"])
        extra = f" Likely reason: {reason}." if reason and e["verdict"] == st.NOT_REPRODUCED else ""
        note = f" Note: {e['note']}." if e["note"] else ""
        L.append(f"- **{e['label']}** ({e['id']}): {e['claim']}. {_short_measure(e)}.{note}{extra}")
    L.append("")
    L.append("## Statistics per claim\n")
    L.append(f"a − b per seed, n = {n} seeds; 95 % CI of the mean difference (Student t on the paired "
             "differences). Units: estimation ×1e-4, tracking m (psi rad), total variation N.m, peaks N / N.m.\n")
    rows = []
    for e in stats:
        for q in e["quantities"]:
            rows.append([e["id"], q, f"{e['sides'][0]}: {_fmt(e['mean_a'][q], 4)}", f"{e['sides'][1]}: {_fmt(e['mean_b'][q], 4)}",
                         _fmt(e["mean_difference"][q], 3), _ci(e["ci95"][q], 3), e["verdicts"][q]])
    L.append(_md_table(["claim", "quantity", "mean a", "mean b", "mean a − b", "95 % CI", "verdict"], rows))
    L.append("")
    # Table 3
    t3, lq = tables["table3"], tables["literal_qr"]

    def pm(d):
        return _fmt(d["mean"]) + (f" ± {d['half_width']:.2g}" if d["half_width"] is not None else "")
    L.append("## Table 3: estimation RMSE under noise only (×1e-4)\n")
    L.append("Consistent after fitting Q/R to Table 3: Q = R was chosen so that Table 3 comes out (a "
             f"steady-state random-walk KF with q = r gives {math.sqrt(kf_gain()):.3f} sqrt(r) whatever the plant), so the left "
             "block is a consistency check, not an independent reproduction. The right block runs the "
             "Sec 4.1 Q/R list as printed, read in the state order.\n")
    L.append(_md_table(["state", "paper (ASIF = KF)", "ours KF", "ours ASIF", "ours ASIF switching",
                        "printed Q/R: KF", "printed Q/R: ASIF"],
                       [[f"{SYMBOL[s]} ({s})", _fmt(PAPER_TABLE3[s]), pm(t3["kf"][s]), pm(t3["asif"][s]),
                         pm(t3["asif_switching"][s]), pm(lq["kf"][s]), pm(lq["asif"][s])] for s in STATES]))
    L.append("")
    t4 = tables["table4"]
    L.append("## Table 4: estimation RMSE under disturbances ×4 (×1e-4)\n")
    L.append(_md_table(["state", "paper ASIF", "paper KF", "ours ASIF", "ours ASIF switching", "ours KF"],
                       [[f"{SYMBOL[s]} ({s})", _fmt(PAPER_TABLE4['asif'][s]), _fmt(PAPER_TABLE4['kf'][s]),
                         pm(t4["asif"][s]), pm(t4["asif_switching"][s]), pm(t4["kf"][s])] for s in STATES]))
    L.append("")
    L += table4_text(tables["table4_hypotheses"])
    m = tables["mass_error"]
    L.append("## Sec 4.3: wrong mass (+20 %), noise only (×1e-4)\n")
    L.append("Placement. The paper's filter has no mass: eq 48 obtains its input u_k by substituting the "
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
    L.append(_md_table(["state", "ours ASIF", "ours ASIF switching", "ours KF"],
                       [[f"{SYMBOL[s]} ({s})", pm(m["asif"][s]), pm(m["asif_switching"][s]), pm(m["kf"][s])]
                        for s in STATES]))
    L.append("")
    L.append("## Eq 36 readings: Fig 5 and tracking per reading of xi_d_dot (issue 14 item 2)\n")
    L.append("The paper writes xi_d_dot into eq 36 and removes only the second derivatives of phi_d, theta_d "
             "(docs/controller.md 2.4): the backward difference is the default; the dirty derivative is our "
             "option; dropping xi_d_dot is a non-paper reading. Ratio = conventional / bioinspired total "
             "variation, per seed, then mean ± 95 % half-width.\n")
    rows = []
    for reading, r in tables["eq36_readings"].items():
        exp = r["experiment"]
        trb, trc = tables["tracking"][exp]["bioinspired"], tables["tracking"][exp]["conventional"]
        rows.append([r["label"], f"{r['completed']['bioinspired']}/{n}, {r['completed']['conventional']}/{n}",
                     pm(r["tv_ratio_tau_roll"]), pm(r["tv_ratio_tau_pitch"]),
                     " / ".join(pm(trb[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z")),
                     " / ".join(pm(trc[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z"))])
    L.append(_md_table(["xi_d_dot reading", "completed (bio, conv)", "TV ratio tau_roll", "TV ratio tau_pitch",
                        "bio RMSE x/y/z after transient [m]", "conv RMSE x/y/z after transient [m]"], rows))
    L.append("\nA diverged run has no full-run metrics: its cells are '–'.\n")
    L.append("## Tracking and chattering\n")
    rows = []
    for exp, d in tables["tracking"].items():
        for var, tr in d.items():
            tv = tables["chattering"][exp][var]
            rows.append([exp, var, pm(tr["tracking_position_rmse_m"]),
                         " / ".join(pm(tr[f"tracking_rmse_after_transient.{a}"]) for a in ("x", "y", "z")),
                         pm(tr["tracking_rmse_after_transient.psi"]), pm(tr["tracking_position_error_final_m"]),
                         pm(tv["tau_roll"]), pm(tv["tau_pitch"]), pm(tv["thrust"]), f"{tr['completed']}/{n}"])
    L.append(_md_table(["experiment", "controller", "position RMSE [m]", "RMSE x/y/z after transient [m]",
                        "RMSE psi after [rad]", "final position error [m]", "TV tau_roll [N.m]",
                        "TV tau_pitch [N.m]", "TV thrust [N]", "completed"], rows))
    L.append("\nTV is the total variation (sum of absolute step-to-step changes), the chattering measure of "
             "Fig 5. 'After transient' starts at 10 s.\n")
    L.append("## Remark 7: large initial tracking error (vehicle starts 10 m from the helix start)\n")
    pk = tables["peaks"]
    L.append(_md_table(["controller", "peak thrust [N]", "peak tau_roll", "peak tau_pitch", "peak tau_yaw",
                        "peak |phi| [rad]", "peak |theta| [rad]"],
                       [[v, *(pm(pk[v][k]) for k in INPUTS + ("phi", "theta"))] for v in pk]))
    L.append("")
    from quadrotor_cosim.system.tuning.report_section import section
    L += section(getattr(args, "tuning", None), out, ROOT) + [""]
    L.append("## Figures\n")
    L.append(f"Per-seed paired differences of every claim (`{figures[0]}`); then seed {seeds[0]} "
             "overlays of the two controllers (Figs 4-6 style) and the main job's 3D path (Fig 3).\n")
    for f in figures:
        L.append(f"![{f}]({f})\n")
    L.append("## Runs\n")
    L.append(f"Each scenario ran with seeds {seeds[0]}..{seeds[-1]} on {run_info.get('where', '?')}; "
             "every run's metrics are in `runs/metrics.json`, the rows of the figures' runs in "
             "`runs/traces.npz` (`--reuse-runs` rebuilds the report from them).\n")
    for exp, d in EXPERIMENTS.items():
        for var, fname in d.items():
            done = completed(data, exp, var)
            L.append(f"- {exp} / {var}: `scenarios/{fname}`: {done} of {n} completed")
    errors = run_info.get("errors") or {}
    if errors:
        L.append("\nRuns that failed without metrics:\n")
        L += [f"- {rid}: {err}" for rid, err in sorted(errors.items())]
    path = out / "report.md"
    tmp = path.with_name("report.md.part")
    tmp.write_text("\n".join(L) + "\n")
    tmp.replace(path)
    return path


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
        rows.append([s, _fmt(r["paper_x4"]), _fmt(r["paper_nominal"]), _fmt(r["paper_bias"]),
                     _fmt(r["ours_x4"]), _fmt(r["ours_nominal"]), _fmt(r["ours_bias"]),
                     _fmt(r.get("predicted_bias_x4", math.nan)), _fmt(r.get("paper_d", math.nan)),
                     _fmt(r.get("paper_scale", math.nan), 2), _fmt(r["fitting_scale"], 2),
                     _fmt(r.get("q_over_r_at_x4", math.nan), 2)])
    L.append(_md_table(["row", "paper KF x4", "paper Table 3", "paper bias", "ours KF x4", "ours noise only",
                        "ours bias", "formula bias at x4", "paper's d [rad/s²]", "paper's d / 0.4",
                        "scale fitting our bias to the paper's", "q/r fitting the paper at x4"], rows))
    rates = [h[s] for s in ANGULAR_RATES]
    L.append("")
    L.append(f"**Hypothesis** (one of two): the paper ran Table 4 with the disturbances ×2, not ×4. The rate "
             f"rows support it: the paper's d / 0.4 is {', '.join(_fmt(r['paper_scale'], 2) for r in rates)} "
             f"(phi_dot, theta_dot, psi_dot), and our KF's rate bias is the formula's value at ×4. "
             f"**Alternative that fits equally well:** the disturbances ×4 with the rate rows' q/r ≈ "
             f"{', '.join(_fmt(r['q_over_r_at_x4'], 2) for r in rates)} instead of 1 (a larger gain, a smaller "
             "bias); the rate rows alone cannot tell the two apart. **Rows it does not fit:** the translational "
             "velocities. If their bias grew linearly with the disturbance, the scale fitting our KF's bias to "
             f"the paper's would be {', '.join(_fmt(h[s]['fitting_scale'], 2) for s in VELOCITIES)} "
             "(vx, vy, vz): no single scale fits them, nor the rate rows' ≈2, so the hypothesis explains the "
             "rate rows only.\n")
    return L


def json_safe(obj):
    """NaN and infinities (a diverged run's missing metric) as JSON null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    from quadrotor_cosim.system import DISTRIBUTION
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(OUT / "report"), help="output folder (default out/report)")
    ap.add_argument("--seeds", type=int, default=SEEDS_DEFAULT,
                    help=f"noise seeds 1..N per scenario (default {SEEDS_DEFAULT}; 1: a quick look, no intervals)")
    ap.add_argument("--stop-time", type=float, help="shorten every run [s] (a smoke run)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    ap.add_argument("--python-blocks", action="store_true",
                    help="run the Python FMUs (default: every block's native build, bit-identical, where it can be built)")
    ap.add_argument("--update-readme", action="store_true",
                    help="rewrite README.md's generated verdict block from this report's verdicts.md")
    ap.add_argument("--reuse-runs", action="store_true",
                    help="rebuild the report from the runs a previous call left in --out (no running)")
    ap.add_argument("--tuning", metavar="DIR",
                    help="include DIR/comparison.md of `quadrotor-cosim tune --compare ... --out DIR` "
                         "as the section on the equal-budget tuning of the two laws")
    ap.add_argument("--tuning-only", action="store_true",
                    help="with --tuning: only put that section into the existing --out/report.md (no runs)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    from quadrotor_cosim.system.tuning import report_section
    try:
        if args.tuning_only and not args.tuning:
            raise ReportInputError("--tuning-only needs --tuning DIR (the folder of `python system/tune.py --compare`)")
        if args.tuning:
            report_section.check_folder(args.tuning)
        if args.tuning_only:
            report = Path(args.out) / "report.md"
            report_section.check_report(report)
            path = report_section.replace_section(report, report_section.section(args.tuning, report.parent, ROOT))
            print(f"tuning section from {args.tuning} written into {path}")
            return 0
    except (ReportInputError, report_section.SectionError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        if args.seeds < 1:
            raise ReportInputError(f"--seeds must be >= 1, got {args.seeds}")
        if args.workers < 1:
            raise ReportInputError(f"--workers must be >= 1, got {args.workers}")
        if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
            raise ReportInputError(f"--stop-time must be a positive number of seconds, got {args.stop_time}")
        if args.update_readme and not Path(args.readme).is_file():
            raise ReportInputError(f"--update-readme rewrites the verdict block of a source checkout's README.md, "
                                   f"and {args.readme} does not exist (an installed package has none); the "
                                   f"verdict table is written to --out as verdicts.md")
        if args.update_readme:
            readme_block(Path(args.readme))      # markers present, before anything is written
        files = scenario_files()
        for name, p in files.items():            # every scenario loads before any run starts
            load_scenario(p, overrides={"stop_time": args.stop_time})
    except (ReportInputError, ConfigurationError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    seeds = list(range(1, args.seeds + 1))
    info_path = out / "runs" / "run_info.json"
    if args.reuse_runs:
        try:
            run_info = json.loads(info_path.read_text())
        except (OSError, ValueError) as e:
            print(f"error: --reuse-runs: {info_path}: no record of a previous run ({e})", file=sys.stderr)
            return 2
        if run_info.get("seeds") != seeds or run_info.get("stop_time") != args.stop_time:
            print(f"error: --reuse-runs: {info_path} records seeds 1..{len(run_info.get('seeds') or [])} and "
                  f"stop time {run_info.get('stop_time')}; pass the same --seeds and --stop-time", file=sys.stderr)
            return 2
        raw = st.load_runs(files, seeds, out)
    else:
        out.mkdir(parents=True, exist_ok=True)
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        try:
            raw = st.run_seeds(files, seeds, out, stop_time=args.stop_time, workers=args.workers,
                               scheduler=args.scheduler, serial=args.serial, traces=figure_traces(seeds[0]),
                               native=False if args.python_blocks else None)
        except KeyboardInterrupt:
            print("interrupted: no report written (the finished runs are under runs/)", file=sys.stderr)
            return 130
        wall = time.perf_counter() - t0
        where = raw.pop("_where")
        cpu = [m.get("cpu_s", math.nan) for k, d in raw.items() if not k.startswith("_") for m in d.values() if m]
        run_info = {"runs": len(files) * len(seeds), "seeds": seeds, "stop_time": args.stop_time,
                    "wall_s": wall, "where": where, "load": [load0, os.getloadavg()[0]],
                    "cpu_s_total": math.fsum(c for c in cpu if math.isfinite(c)), "commit": _commit(),
                    "errors": raw["_errors"]}
        write_json(info_path, run_info)
    raw.pop("_errors")
    traces = raw.pop("_traces")
    data = collect(raw, seeds)
    stats = claims(data)
    tables = build_tables(data, stats, seeds)
    tables["run"] = {k: v for k, v in run_info.items() if k != "errors"}
    figures = [paired_figure(out, stats)] + comparison_figures(out, seeds[0], traces)
    write_json(out / "tables.json", json_safe(tables))
    verdicts_md = verdicts_markdown(stats, seeds)
    (out / "verdicts.md").write_text(verdicts_md)
    path = write_report(out, data, tables, stats, figures, args, seeds, run_info)
    for e in stats:
        print(f"[{e['label']}] {e['id']}: {_short_measure(e)}")
    print(f"{run_info['runs']} runs in {run_info['wall_s']:.0f} s wall; report: {path}")
    if args.update_readme:
        changed = update_readme(Path(args.readme), verdicts_md)
        print(f"README verdict block {'rewritten' if changed else 'unchanged'}: {args.readme}")
    return 0
