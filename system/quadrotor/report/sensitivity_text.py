"""The report's section on the sensitivity grids (numbers: sensitivity.py, cells: grids.py)."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .claims import MARGINS
from .grids import GAMMA_DEFAULT, GRID_SEEDS, MASS_GAMMAS, MASS_FACTORS, SCALES, TAU_DEFAULT
from .sensitivity import SIDES, crossing, reproducing, table3_equal_gammas
from .tables import fmt, md_table

MARK = {st.REPRODUCED: "✓", st.NOT_REPRODUCED: "✗", st.INCONCLUSIVE: "?", st.EQUAL: "=", st.PARTLY: "partly"}
ANGULAR = ("phi_dot", "theta_dot", "psi_dot")


def _finite(x) -> bool:
    """A number (tables.json holds a NaN as null)."""
    return isinstance(x, (int, float)) and math.isfinite(x)


def _pm(d: dict, nd=3) -> str:
    return fmt(d["mean"], nd) + (f" ± {d['half_width']:.2g}" if d.get("half_width") is not None else "")


def _scale(s: float) -> str:
    return "noise only (Table 3)" if s == 0 else f"disturbances ×{s:g}"


def table4_rows(t4: dict, scale: float) -> list[list]:
    rows = [["paper KF" if scale else "paper (ASIF = KF)", "", *(fmt(PAPER_TABLE4["kf"][s] if scale else PAPER_TABLE3[s])
                                                               for s in RATES)] + ([""] if scale == 0 else [])]
    if scale:
        rows.append(["paper ASIF", "", *(fmt(PAPER_TABLE4["asif"][s]) for s in RATES)])
    for e in t4.values():
        if e["setting"]["scale"] != scale:
            continue
        g = e["setting"].get("gamma")
        gamma = "" if g is None else f"{g:g}" + (" (default)" if g == GAMMA_DEFAULT else "")
        cells = [f"{_pm(e['rows'][s])} {MARK.get(e['rows'][s]['verdict'], '')}".rstrip() for s in RATES]
        row = [SIDES[e["side"]], gamma, *cells]
        if scale == 0:
            eq = e.get("equal_to_kf")
            row.append("–" if eq is None else f"{eq['equal']}/{eq['of']} {MARK.get(eq['verdict'], '')}")
        rows.append(row)
    return rows


def _gammas(gs: list) -> str:
    return ", ".join(f"{g:g}" for g in gs)


def table4_findings(t4: dict) -> list[str]:
    L = []
    for side in ("kf", "asif", "asif_switching"):
        parts = []
        for scale in SCALES:
            hit = reproducing(t4, side, scale)
            if side == "kf":
                txt = ", ".join(s for s in RATES if s in hit) or "none"
            else:
                txt = "; ".join(f"{s} at γ {_gammas(hit[s])}" for s in RATES if s in hit) or "none"
            parts.append(f"{_scale(scale)}: {txt}")
        L.append(f"- {SIDES[side]}, rows within 10 % of the paper: " + "; ".join(parts) + ".")
    for side in ("asif",):
        for scale in (2.0, 4.0):
            spans = []
            for s in ANGULAR:
                ys = sorted((e["setting"]["gamma"], e["rows"][s]["mean"]) for e in t4.values()
                            if e["side"] == side and e["setting"]["scale"] == scale)
                at = crossing(t4, side, scale, s, PAPER_TABLE4["asif"][s])
                spans.append(f"{s} {fmt(ys[0][1])} (γ {ys[0][0]:g}) to {fmt(ys[-1][1])} (γ {ys[-1][0]:g}), the paper's "
                             f"{fmt(PAPER_TABLE4['asif'][s])} " + (f"near γ ≈ {at:.1f}" if at else "outside this range"))
            L.append(f"- γ sets the rate magnitudes of the {SIDES[side]} ({_scale(scale)}): " + "; ".join(spans) + ".")
    for side in ("asif", "asif_switching"):
        g3 = table3_equal_gammas(t4, side)
        both = {scale: [g for g in g3 if all(g in reproducing(t4, side, scale).get(s, []) for s in ANGULAR)]
                for scale in (2.0, 4.0)}
        L.append(f"- {SIDES[side]}: Table 3's 'identical state estimates' (all 12 states to the paper's printed digit) "
                 f"holds at γ {_gammas(g3) or 'none of the grid'}; of these, the three rate rows of Table 4 are within "
                 f"10 % at " + "; ".join(f"{_scale(s)}: γ {_gammas(v) or 'none'}" for s, v in both.items()) + ".")
    return L


def table4_section(t4: dict) -> list[str]:
    L = ["### Table 4: disturbance scale × γ, both ASIF rules and the KF (×1e-4)\n",
         "Velocity and rate RMSE (the rows the disturbance moves; positions and angles: the Table 3 and 4 "
         "claims above). ✓: the 95 % interval lies within ±10 % of the paper's number (Table 3's at noise only, Table "
         "4's column of that filter otherwise), ✗ entirely outside, ? across the edge. At noise only the last "
         "column counts the states on which the ASIF equals the KF to the paper's printed digit (the Table 3 "
         "equality claim). The scale ×2 is the hypothesis of 'Table 4: one hypothesis' above, ×4 the paper's "
         "printed one.\n"]
    for scale in SCALES:
        L.append(f"**{_scale(scale)}**\n")
        head = ["filter", "γ", *RATES] + (["same as KF (states)"] if scale == 0 else [])
        L += [md_table(head, table4_rows(t4, scale)), ""]
    L.append("What the grid shows (generated from the cells above):\n")
    L += table4_findings(t4)
    L.append(f"\nThe verdicts above keep γ = {GAMMA_DEFAULT:g}: it was chosen from a false-alarm budget "
             "(docs/filter.md, 'ASIF constants') before Table 4 was compared, and a γ read off this grid to match "
             "Table 4 would make Table 4 a fit, not a reproduction.\n")
    return L


def _rel(e: dict) -> str:
    if not _finite(e.get("relative")):
        return "–"
    ci = e["ci95"]
    ref = e["reference"]
    band = "" if ci is None else f" [{100 * ci[0] / ref:+.1f}, {100 * ci[1] / ref:+.1f}]"
    return f"{100 * e['relative']:+.1f} %{band} {MARK.get(e['verdict'], '')}"


def mass_section(mg: dict) -> list[str]:
    L = ["### Sec 4.3: the size of the mass error × the filters\n",
         "The controller's mass (and so the acceleration the filter predicts with) times the factor; cells: the "
         "filter's noise-normalised RMSE over the 12 states against the KF's of the same mass, in % of the KF's, "
         f"95 % interval, judged as the Sec 4.3 claim (margin {MARGINS['better_estimate'].text}: ✓ better by more, "
         "= equal within it, ✗ worse by more, ? across an edge). ×1.2 is the main runs'.\n"]
    head = ["mass factor", "KF normalised RMSE", "KF vz ×1e-4",
            *(f"ASIF (variable boundary) γ {g:g}" for g in MASS_GAMMAS), "ASIF (switching)"]
    rows = []
    for f in MASS_FACTORS:
        kf = mg[f"m={f:g},kf"]
        rows.append([f"{f:g}", _pm(kf["normalised"]), _pm(kf["vz"]),
                     *(_rel(mg[f"m={f:g},asif,gamma={g:g}"]) for g in MASS_GAMMAS), _rel(mg[f"m={f:g},asif_switching"])])
    L += [md_table(head, rows), ""]
    default = {f: mg[f"m={f:g},asif,gamma={GAMMA_DEFAULT:g}"]["verdict"] for f in MASS_FACTORS}
    L.append(f"With γ = {GAMMA_DEFAULT:g} the variable-boundary ASIF is better by more than the margin at mass factor "
             + (", ".join(f"{f:g}" for f, v in default.items() if v == st.REPRODUCED) or "none")
             + "; equal within it at " + (", ".join(f"{f:g}" for f, v in default.items() if v == st.EQUAL) or "none")
             + ". The vertical model error has to exceed the fixed boundary (γ innovation standard deviations) "
             "before the gain leaves the KF's (docs/filter.md), so the size of the error and γ decide together.\n")
    return L


def xi_section(xg: dict) -> list[str]:
    L = ["### Figs 3-5: the eq 36 reading of ξ̇_d and the dirty derivative's τ\n",
         "Bioinspired and conventional law under noise, paired by seed. TV ratio = conventional / bioinspired "
         "total variation (mean over seeds); Fig 5 and Figs 3-4 judged as their claims (margins "
         f"{MARGINS['chatter'].text}; {MARGINS['tracking'].text}). τ = {TAU_DEFAULT:g} s is the main runs' dirty "
         "derivative (our option); the backward difference is the default reading.\n"]
    rows = []
    for key, e in xg.items():
        s = e["setting"]
        label = s["reading"] + (f", τ = {s['tau']:g} s" if "tau" in s else "")
        rows.append([label, e["n"], f"{e['bio_completed']}/{e['n']}", _pm(e["tv_ratio"]["tau_roll"]),
                     _pm(e["tv_ratio"]["tau_pitch"]), MARK.get(e["fig5"], e["fig5"]), _pm(e["bio_position"]),
                     _pm(e["conv_position"]),
                     "–" if not _finite(e["figs34_relative"]) else f"{100 * e['figs34_relative']:+.1f} %",
                     MARK.get(e["figs34"], e["figs34"])])
    L += [md_table(["reading", "seeds", "bio completed", "TV ratio tau_roll", "TV ratio tau_pitch", "Fig 5",
                    "bio position RMSE after 10 s [m]", "conv [m]", "bio − conv", "Figs 3-4"], rows), ""]
    def label(e):
        return e["setting"]["reading"] + (f" (τ = {e['setting']['tau']:g} s)" if "tau" in e["setting"] else "")
    f5 = [label(e) for e in xg.values() if e["fig5"] == st.REPRODUCED]
    f34 = [label(e) for e in xg.values() if e["figs34"] == st.REPRODUCED]
    L.append(f"Fig 5 reproduces under: {', '.join(f5) or 'none'}; Figs 3-4 under: {', '.join(f34) or 'none'}. "
             "The size of the chattering ratio is set by the reading (and τ): it is a property of how ξ̇_d is "
             "formed, which the paper does not state.\n")
    return L


def section(sens: dict) -> list[str]:
    L = ["## Sensitivity: the free constants, varied\n",
         "Each constant that decides a verdict and is not fixed by the paper, varied on the same seeds "
         f"(a cell the main runs already make reuses their seeds; the others run the first {GRID_SEEDS}). "
         "Nothing here is fitted, and no verdict above changes with it.\n"]
    return L + table4_section(sens["table4"]) + mass_section(sens["mass"]) + xi_section(sens["xi_d_dot"])
