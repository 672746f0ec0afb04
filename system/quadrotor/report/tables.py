"""The report's tables (tables.json: means and 95 % half-widths per experiment, side and
metric; the claims' statistics) and the markdown helpers the text uses."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import SCALE
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .analysis import table4_hypotheses
from .experiments import AXES, EXPERIMENTS, INPUTS, READING_EXPERIMENT, READING_LABEL, TORQUES, completed, series


def fmt(x, nd=3):
    return f"{x:.{nd}g}" if isinstance(x, (int, float)) and math.isfinite(x) else "–"


def ci_text(ci, nd=3) -> str:
    return "no CI" if ci is None else f"[{fmt(ci[0], nd)}, {fmt(ci[1], nd)}]"


def md_table(headers, rows):
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def pm(d):
    """A table cell: mean ± 95 % half-width."""
    return fmt(d["mean"]) + (f" ± {d['half_width']:.2g}" if d["half_width"] is not None else "")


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


def json_safe(obj):
    """NaN and infinities (a diverged run's missing metric) as JSON null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
