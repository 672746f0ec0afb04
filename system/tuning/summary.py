"""The fair comparison of the two laws over several tuning studies (``tune.py --compare SPEC SPEC
...``): DIR/comparison.md, the section the report includes. Every sentence of its caveats and its
conclusion is made from the studies' held-out runs: which ranking holds in every study, which
depends on the objective, and whether tuning on one scenario transfers to the others.
"""
from __future__ import annotations

from pathlib import Path

from . import validate
from .outputs import write_atomic
from .prepare import describe

TRACK = "tracking_position_rmse_after_transient_m"
TV = "torque_total_variation"


def _ci(c: dict) -> str:
    if c.get("diff") is None:
        return "n/a"
    ci = "" if c["ci_low"] is None else f" [{c['ci_low']:+.3g}, {c['ci_high']:+.3g}]"
    rel = "" if c.get("rel") is None else f" ({100 * c['rel']:+.0f} %)"
    return f"{c['diff']:+.3g}{ci}{rel}"


def _sign(c: dict, a: str, b: str) -> str | None:
    """The law that is lower with the interval excluding 0, else None."""
    if c.get("ci_low") is None:
        return None
    return a if c["ci_high"] < 0 else b if c["ci_low"] > 0 else None


def single_study(name: str, specs: dict, rows: list[dict]) -> dict:
    """The held-out numbers of one single-objective study's comparison rows."""
    a, b = list(specs)
    scen = [s for s, _ in validate.scenarios_of(specs[a])]
    return {"name": name, "kind": "single", "spec": specs[a].path.name,
            "objective": (" + ".join(f"{m} / (the law's own Table 2 value)" for m in specs[a].normalisers)
                          if specs[a].normalise else
                          " + ".join(f"{w:.4g} x {m}" for m, w in specs[a].objectives[0].terms.items())),
            "normalised": specs[a].normalise, "describe": [line for law in specs for line in describe(specs[law])],
            "tracking": {s: validate.paired(rows, f"tuned_{a}", f"tuned_{b}", s, TRACK) for s in scen},
            "tv": validate.paired(rows, f"tuned_{a}", f"tuned_{b}", validate.BASE, TV),
            "baseline_tracking": validate.paired(rows, f"baseline_{a}", f"baseline_{b}", validate.BASE, TRACK),
            "baseline_tv": validate.paired(rows, f"baseline_{a}", f"baseline_{b}", validate.BASE, TV),
            "transfer": {law: {s: validate.paired(rows, f"tuned_{law}", f"baseline_{law}", s, TRACK) for s in scen}
                         for law in specs}}


def pareto_study(name: str, specs: dict, fronts: dict) -> dict:
    return {"name": name, "kind": "pareto", "spec": list(specs.values())[0].path.name, "fronts": fronts,
            "describe": [line for law in specs for line in describe(specs[law])]}


def rankings(studies: list[dict], a: str, b: str) -> dict:
    """Per quantity, the lower law in each comparison (None: no significant difference)."""
    track, tv = [], []
    for s in studies:
        if s["kind"] == "single":
            track.append((f"{s['name']}: tuned, base scenario", _sign(s["tracking"][validate.BASE], a, b)))
            tv.append((f"{s['name']}: tuned, base scenario", _sign(s["tv"], a, b)))
        else:
            for r in s["fronts"]["levels"]:
                if not r.get("missing"):
                    track.append((f"{s['name']}: matched smoothness {r['level']:.3g} N.m", _sign(r["tracking"], a, b)))
    base = next((s for s in studies if s["kind"] == "single"), None)
    if base is not None:
        track.append(("Table 2 gains, base scenario", _sign(base["baseline_tracking"], a, b)))
        tv.append(("Table 2 gains, base scenario", _sign(base["baseline_tv"], a, b)))
    return {"tracking": track, "smoothness": tv}


def _robust(items: list) -> str | None:
    winners = {w for _, w in items}
    return winners.pop() if len(winners) == 1 and None not in winners and items else None


def transfer_lines(studies: list[dict]) -> list[str]:
    worse, total, cases = 0, 0, []
    for s in studies:
        if s["kind"] != "single":
            continue
        for law, by in s["transfer"].items():
            for scen, c in by.items():
                if scen == validate.BASE or c.get("ci_low") is None:
                    continue
                total += 1
                if c["ci_low"] > 0:
                    worse += 1
                    cases.append(f"{s['name']} / {law} / {scen} {_ci(c)} m")
    if not total:
        return []
    return [f"- Tuned on one scenario (the noise-only helix), the gains were validated on the others: in {worse} of "
            f"{total} cases (study / law / scenario) they track worse than the law's own Table 2 gains on held-out "
            "seeds" + (f" ({'; '.join(cases)})" if cases else "") + ". "
            + ("Tuning on one scenario does not transfer here; a score over several scenarios would be needed."
               if worse else "No case tracks worse; the transfer holds within these scenarios.")]


def markdown(studies: list[dict], laws: list[str]) -> list[str]:
    a, b = laws
    L = ["## Fair comparison of the two laws after tuning", "",
         f"Each study tunes each law with the same spec, budget, tuning seeds and sampler seed, then compares "
         f"them on held-out seeds (paired, 95 % Student-t intervals, {a} − {b}; negative: {a} lower). The first "
         "study shares one objective between the laws (its weight balances the terms for one law only); the "
         "second normalises each law's objective by its own Table 2 values; the third keeps both objectives "
         "and compares the laws on their Pareto fronts. Inert parameters (no effect at all) are detected and "
         "left out where the spec asks for it.", ""]
    L += ["| study | objective | held-out tracking after the transient [m] | held-out torque variation [N.m] |",
          "|---|---|---|---|"]
    for s in studies:
        if s["kind"] == "single":
            L.append(f"| {s['name']} (`{s['spec']}`) | {s['objective']} | "
                     f"{_ci(s['tracking'][validate.BASE])} | {_ci(s['tv'])} |")
        else:
            for r in s["fronts"]["levels"]:
                if r.get("missing"):
                    L.append(f"| {s['name']} (`{s['spec']}`), smoothness ≤ {r['level']:.3g} N.m | two objectives | "
                             f"no {' or '.join(r.get('none_of', ['']))} candidate this smooth | |")
                else:
                    L.append(f"| {s['name']} (`{s['spec']}`), smoothness ≤ {r['level']:.3g} N.m | two objectives | "
                             f"{_ci(r['tracking'])} | {r['smoothness']['mean_a']:.3g} vs {r['smoothness']['mean_b']:.3g} |")
            hv = s["fronts"]["hypervolume"]
            L.append(f"| {s['name']}: hypervolume (log10 space, larger better) | two objectives | "
                     f"{a} {hv[a]:.3f}, {b} {hv[b]:.3f} | |")
    base = next((s for s in studies if s["kind"] == "single"), None)
    if base is not None:
        L.append(f"| Table 2 gains (no tuning) | – | {_ci(base['baseline_tracking'])} | {_ci(base['baseline_tv'])} |")
    L += [""]
    for s in studies:
        L += [f"- {s['name']}: {line[2:]}" for line in s["describe"]]
    L += [""]
    L += caveats(studies, laws)
    return L


def caveats(studies: list[dict], laws: list[str]) -> list[str]:
    a, b = laws
    rk = rankings(studies, a, b)
    L = ["### Caveats and what holds", ""]
    for q, items in rk.items():
        winner = _robust(items)
        detail = "; ".join(f"{where}: {w or 'no significant difference'} lower" for where, w in items)
        L.append(f"- {q.capitalize()}: " + (f"{winner} is lower in every comparison ({detail}): this ranking is robust."
                                            if winner else f"the ranking depends on the study ({detail})."))
    L += transfer_lines(studies)
    L += ["- One base scenario scores each candidate; the budget is small (the specs' trials); a different "
          "objective, budget or sampler seed can move the tuned gains. Only what holds across the studies above "
          "is a finding about the laws; the rest is about the objective.", "", "### Conclusion", ""]
    win_t, win_s = _robust(rk["tracking"]), _robust(rk["smoothness"])
    matched = [w for where, w in rk["tracking"] if "matched smoothness" in where]
    free = [(where, w) for where, w in rk["tracking"] if "matched smoothness" not in where]
    hv = [s["fronts"]["hypervolume"] for s in studies if s["kind"] == "pareto"]
    L.append(f"Smoothness: {f'the {win_s} law is smoother in every comparison' if win_s else 'no law is smoother in every comparison'}.")
    if win_t:
        L.append(f"Tracking: the {win_t} law tracks better in every comparison, at equal effort and at matched smoothness.")
    else:
        w_m = _robust([("", w) for w in matched]) if matched else None
        L.append("Tracking: " + (f"at matched smoothness the {w_m} law tracks better at every level checked"
                                 + (f", and its front has the larger hypervolume ({', '.join(f'{k} {v:.3f}' for h in hv for k, v in h.items())})"
                                    if hv and max(hv[0], key=hv[0].get) == w_m else "") + "; "
                                 if w_m else "no law tracks better at every matched smoothness; ")
                 + "without matching the smoothness the ranking follows the objective ("
                 + "; ".join(f"{where}: {w or 'no significant difference'}" for where, w in free)
                 + "), so a tracking ranking from one tuned objective is a statement about that objective.")
    return L + [""]


def write(out: Path, studies: list[dict], laws: list[str], figures: list[str]) -> Path:
    lines = markdown(studies, laws)
    for f in figures:
        lines += [f"![{Path(f).name}]({f})", ""]
    return write_atomic(out / "comparison.md", "\n".join(lines) + "\n")
