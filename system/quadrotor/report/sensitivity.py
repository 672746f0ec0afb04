"""The sensitivity grids' numbers (tables.json "sensitivity") and their section of report.md.

Every cell is judged by the rule and margin of the claim it varies (claims.MARGINS): Table 4's
cells against the paper's printed number (within 10 %), Table 3's cells for "the same as the KF"
(to the paper's printed digit), the mass cells and the xi_d_dot cells as the Sec 4.3, Fig 5 and
Figs 3-4 claims. A mark says which cells match the paper; the defaults and the verdicts above
do not change with it.
"""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import SCALE
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .claims import MARGINS, direction_part
from .experiments import EXPERIMENTS, FILTER_LABEL, TORQUES, noise_sigma, normalised_rmse, position_rmse_after_transient
from .grids import CELLS, GAMMA_DEFAULT, GAMMAS, MASS_FACTORS, MASS_GAMMAS, SCALES, TAUS

SIDES = {"kf": "KF", **FILTER_LABEL}


def _values(metrics: list, key: str, scale: float = 1.0) -> list[float]:
    return [math.nan if m is None or m.get("completed", 1.0) == 0.0 or key not in m else m[key] / scale
            for m in metrics]


def _pair(a: list, b: list) -> tuple[list, list]:
    """Two cells' per-seed lists over their common seeds (both start at seed 1)."""
    n = min(len(a), len(b))
    return a[:n], b[:n]


def _summary(xs: list) -> dict:
    m = st.mean_ci(xs)
    return {"n": m["n"], "mean": m["mean"], "half_width": m["half_width"]}


def table4_grid(g: dict) -> dict:
    """Per cell: the velocity and rate RMSE (x1e-4) against the paper's (Table 3 at scale 0, else
    Table 4's column of that filter), within 10 %; at scale 0 an ASIF cell's equality with the KF."""
    margin = MARGINS["magnitude"].relative
    out = {}
    for c in CELLS["table4"]:
        scale = c.setting["scale"]
        rows = {}
        for s in RATES:
            xs = _values(g["table4"][c.key], f"estimation_rmse.{s}", SCALE)
            paper = PAPER_TABLE3[s] if scale == 0 else PAPER_TABLE4["kf" if c.side == "kf" else "asif"][s]
            stat = st.paired(xs, [paper] * len(xs))
            rows[s] = {**_summary(xs), "paper": paper, "verdict": st.band_verdict(stat, margin * paper)}
        entry = {"side": c.side, "setting": c.setting, "rows": rows}
        if scale == 0 and c.side != "kf":
            kf = g["table4"][f"scale={scale:g},kf"]
            verdicts = []
            for s in STATES:
                a, b = _pair(_values(g["table4"][c.key], f"estimation_rmse.{s}", SCALE),
                             _values(kf, f"estimation_rmse.{s}", SCALE))
                verdicts.append(st.band_verdict(st.paired(a, b), MARGINS["equal"].values({s: PAPER_TABLE3[s]})[s]))
            entry["equal_to_kf"] = {"verdict": st.combine(verdicts), "equal": verdicts.count(st.REPRODUCED),
                                    "of": len(verdicts)}
        out[c.key] = entry
    return out


def mass_grid(g: dict) -> dict:
    """Per mass factor and filter: the noise-normalised RMSE against the KF's of the same mass,
    judged as the Sec 4.3 claim (margin 1 % of the KF's)."""
    sigma = noise_sigma(EXPERIMENTS["mass_error"]["kf"])
    out = {}
    for c in CELLS["mass"]:
        kf_key = f"m={c.setting['mass_factor']:g},kf"
        agg = normalised_rmse(g["mass"][c.key], sigma)
        entry = {"side": c.side, "setting": c.setting, "normalised": _summary(agg),
                 "vz": _summary(_values(g["mass"][c.key], "estimation_rmse.vz", SCALE))}
        if c.side != "kf":
            a, b = _pair(agg, normalised_rmse(g["mass"][kf_key], sigma))
            part = direction_part({"normalised RMSE": (a, b)}, MARGINS["better_estimate"])
            q = "normalised RMSE"
            entry.update(relative=part["mean_difference"][q] / part["reference"][q], ci95=part["ci95"][q],
                         reference=part["reference"][q], verdict=part["verdicts"][q])
        out[c.key] = entry
    return out


def xi_grid(g: dict) -> dict:
    """Per reading (and dirty-derivative tau): Fig 5's torque variation ratio and verdict, Figs
    3-4's 3-D position RMSE after the transient and verdict (the claims' margins)."""
    out = {}
    bio = [c for c in CELLS["xi_d_dot"] if c.side == "bioinspired"]
    for cb in bio:
        key = cb.key.rsplit(",", 1)[0]
        b, c = g["xi_d_dot"][cb.key], g["xi_d_dot"][f"{key},conventional"]
        b, c = _pair(b, c)
        tv = {u: (_values(b, f"control_total_variation.{u}"), _values(c, f"control_total_variation.{u}")) for u in TORQUES}
        fig5 = direction_part(tv, MARGINS["chatter"])
        track = direction_part({"position": (position_rmse_after_transient(b), position_rmse_after_transient(c))},
                               MARGINS["tracking"])
        done = sum(1 for m in b if m is not None and m.get("completed", 1.0) == 1.0)
        out[key] = {"setting": cb.setting, "n": len(b), "bio_completed": done,
                    "tv_ratio": {u: _summary([y / x for x, y in zip(*tv[u])]) for u in TORQUES},
                    "fig5": st.combine(list(fig5["verdicts"].values())),
                    "bio_position": _summary(position_rmse_after_transient(b)),
                    "conv_position": _summary(position_rmse_after_transient(c)),
                    "figs34": track["verdicts"]["position"],
                    "figs34_relative": track["mean_difference"]["position"] / track["reference"]["position"]
                    if math.isfinite(track["reference"]["position"]) and track["reference"]["position"] else math.nan}
    return out


def sensitivity(g: dict) -> dict:
    return {"table4": table4_grid(g), "mass": mass_grid(g), "xi_d_dot": xi_grid(g),
            "settings": {"scales": list(SCALES), "gammas": {k: list(v) for k, v in GAMMAS.items()},
                         "gamma_default": GAMMA_DEFAULT, "mass_factors": list(MASS_FACTORS),
                         "mass_gammas": list(MASS_GAMMAS), "taus": list(TAUS)}}


def reproducing(t4: dict, side: str, scale: float) -> dict:
    """{state: [gamma (None for the KF) of every cell of that side and scale within 10 %]}."""
    out = {}
    for key, e in t4.items():
        if e["side"] == side and e["setting"]["scale"] == scale:
            for s, r in e["rows"].items():
                if r["verdict"] == st.REPRODUCED:
                    out.setdefault(s, []).append(e["setting"].get("gamma"))
    return out


def crossing(t4: dict, side: str, scale: float, state: str, target: float) -> float | None:
    """The gamma at which the side's mean RMSE of ``state`` reaches ``target`` (linear between the
    grid's gammas; None if the grid does not bracket it): where the paper's number lies, not a fit."""
    pts = sorted((e["setting"]["gamma"], e["rows"][state]["mean"]) for e in t4.values()
                 if e["side"] == side and e["setting"]["scale"] == scale)
    for (g0, y0), (g1, y1) in zip(pts, pts[1:]):
        if (y0 - target) * (y1 - target) <= 0 and y1 != y0:
            return g0 + (target - y0) * (g1 - g0) / (y1 - y0)
    return None


def table3_equal_gammas(t4: dict, side: str) -> list[float]:
    return sorted(e["setting"]["gamma"] for e in t4.values() if e["side"] == side and e["setting"]["scale"] == 0
                  and e.get("equal_to_kf", {}).get("verdict") == st.REPRODUCED)
