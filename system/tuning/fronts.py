"""The two laws compared on their Pareto fronts (tracking against smoothness, one NSGA-II study per
law with the same spec and budget): hypervolume, and tracking at matched smoothness checked on
held-out seeds. Rules of our own, stated where they are used:

* hypervolume in log10 of both objectives (unit-free: a factor counts the same on either axis),
  up to the reference point twice the worse of the two laws' baseline (Table 2) scores on each
  objective, so every baseline point counts;
* matched smoothness: at each level L (the two laws' baseline torque variations and their
  geometric mean), the candidate of each law with the best tracking among those whose smoothness
  score is at most L; the pair is then run on the held-out seeds and compared paired by seed.
"""
from __future__ import annotations

import math
from pathlib import Path

from . import validate
from .outputs import feasible, pareto_front, write_atomic

TRACKING, SMOOTHNESS = 0, 1   # the objectives' order in the Pareto spec (scenarios/tuning/pareto.toml)


def _scores(t) -> tuple[float, float]:
    s = t.user_attrs["scores"]
    return float(s[TRACKING]), float(s[SMOOTHNESS])


def baseline(study):
    return next((t for t in feasible(study) if t.user_attrs.get("origin") == "baseline"), None)


def log_hypervolume(points: list, ref: tuple) -> float:
    """Area dominated by ``points`` (minimised pairs, each > 0) in log10 space up to ``ref``
    (log10 coordinates); points beyond ref on either axis count nothing."""
    pts = sorted((math.log10(a), math.log10(b)) for a, b in points)   # by tracking, ascending
    area, prev_y = 0.0, ref[1]
    for x, y in pts:                 # a staircase: each non-dominated point adds the slab below the last
        if x >= ref[0] or y >= prev_y:
            continue
        area += (ref[0] - x) * (prev_y - y)
        prev_y = y
    return area


def reference(studies: dict) -> tuple[float, float]:
    bases = [_scores(baseline(s)) for s in studies.values() if baseline(s) is not None]
    return (math.log10(2 * max(b[0] for b in bases)), math.log10(2 * max(b[1] for b in bases)))


def matched(study, level: float):
    ok = [t for t in feasible(study) if _scores(t)[SMOOTHNESS] <= level]
    return min(ok, key=lambda t: (_scores(t)[TRACKING], t.number)) if ok else None


def levels(studies: dict) -> list[float]:
    base = sorted(_scores(baseline(s))[SMOOTHNESS] for s in studies.values())
    return [base[0], math.sqrt(base[0] * base[-1]), base[-1]]


def compare(specs: dict, studies: dict, pool, out: Path) -> tuple[list[Path], dict]:
    """fronts.md, fronts.csv, fronts.png in ``out``; returns (files, summary for summary.py)."""
    laws = list(specs)
    a, b = laws
    ref = reference(studies)
    hv = {law: log_hypervolume([_scores(t) for t in pareto_front(feasible(studies[law]))], ref) for law in laws}
    lv = levels(studies)
    picks = {(i, law): matched(studies[law], L) for i, L in enumerate(lv) for law in laws}
    cands = {f"L{i}_{law}": (specs[law], dict(t.params)) for (i, law), t in picks.items() if t is not None}
    rows = validate.run_candidates(specs[a], cands, pool, out) if cands else []
    validate.write_rows(rows, out / "fronts.csv")
    results = []
    for i, L in enumerate(lv):
        if picks[i, a] is None or picks[i, b] is None:
            results.append({"level": L, "missing": True, "none_of": [law for law in laws if picks[i, law] is None]})
            continue
        results.append({"level": L, "trials": {law: picks[i, law].number for law in laws},
                        "tuning": {law: _scores(picks[i, law]) for law in laws},
                        "tracking": validate.paired(rows, f"L{i}_{a}", f"L{i}_{b}", validate.BASE,
                                                    "tracking_position_rmse_after_transient_m"),
                        "smoothness": validate.paired(rows, f"L{i}_{a}", f"L{i}_{b}", validate.BASE,
                                                      "torque_total_variation")})
    summary = {"hypervolume": hv, "reference": ref, "levels": results,
               "baselines": {law: _scores(baseline(studies[law])) for law in laws},
               "fronts": {law: len(pareto_front(feasible(studies[law]))) for law in laws}}
    files = [write_atomic(out / "fronts.md", "\n".join(markdown(specs, summary)) + "\n"), out / "fronts.csv"]
    files.append(figure(studies, summary, out))
    return files, summary


def _g(v, f=".4g") -> str:
    return "n/a" if v is None else format(v, f)


def markdown(specs: dict, s: dict) -> list[str]:
    a, b = list(specs)
    sp = specs[a]
    L = ["### Pareto fronts: tracking against smoothness, one study per law", "",
         f"Spec `{sp.path.name}`: {sp.trials} candidates x {len(sp.seeds)} seeds per law, NSGA-II (population "
         f"{sp.population}, seed {sp.sampler_seed}), objectives tracking (position RMSE after the transient, m) and "
         "smoothness (torque total variation, N.m), each mean + "
         f"{sp.robust_c:g} std over the tuning seeds.", "",
         "| law | front members | baseline (Table 2) tracking, smoothness | hypervolume (log10 space) |",
         "|---|---|---|---|"]
    for law in (a, b):
        t, sm = s["baselines"][law]
        L.append(f"| {law} | {s['fronts'][law]} | {t:.4g} m, {sm:.4g} N.m | {s['hypervolume'][law]:.3f} |")
    L += ["", f"Hypervolume: the area a front dominates in log10(tracking) x log10(smoothness) up to the reference "
          f"point ({10 ** s['reference'][0]:.4g} m, {10 ** s['reference'][1]:.4g} N.m), twice the worse baseline on "
          "each axis (our rule); larger is better.", "",
          "Tracking at matched smoothness: at each level, each law's best-tracking candidate whose smoothness "
          f"score is at most the level, then both run on the held-out seeds {sp.holdout_seeds} and paired by seed "
          f"({a} − {b}; 95 % Student-t interval).", "",
          f"| smoothness level [N.m] | trials ({a}, {b}) | tuning seeds: tracking [m] ({a}, {b}) | held-out tracking "
          f"{a} − {b} [m] | held-out smoothness {a}, {b} [N.m] |", "|---|---|---|---|---|"]
    for r in s["levels"]:
        if r.get("missing"):
            L.append(f"| {r['level']:.4g} | no {' or '.join(r.get('none_of', ['one law']))} candidate this smooth | | | |")
            continue
        tr, sm = r["tracking"], r["smoothness"]
        L.append(f"| {r['level']:.4g} | {r['trials'][a]}, {r['trials'][b]} | {r['tuning'][a][0]:.4g}, "
                 f"{r['tuning'][b][0]:.4g} | {_g(tr['mean_a'])} − {_g(tr['mean_b'])} = {_g(tr['diff'], '+.3g')} "
                 f"[{_g(tr['ci_low'], '+.3g')}, {_g(tr['ci_high'], '+.3g')}] ({validate.verdict(tr, a, b)}) | "
                 f"{_g(sm['mean_a'])}, {_g(sm['mean_b'])} |")
    return L + [""]


def figure(studies: dict, s: dict, out: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colors = {"bioinspired": "tab:blue", "conventional": "tab:red"}
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    for law, st in studies.items():
        ok = feasible(st)
        c = colors.get(law, "k")
        ax.plot([_scores(t)[1] for t in ok], [_scores(t)[0] for t in ok], ".", color=c, alpha=0.25, ms=4)
        fr = sorted((_scores(t) for t in pareto_front(ok)), key=lambda p: p[1])
        ax.plot([p[1] for p in fr], [p[0] for p in fr], "o-", color=c, ms=4, lw=1.2, label=f"{law}: front")
        bt, bs = s["baselines"][law]
        ax.plot([bs], [bt], "s", color=c, mec="k", ms=8, label=f"{law}: Table 2")
    for r in s["levels"]:
        ax.axvline(r["level"], color="0.5", lw=0.7, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("smoothness: torque total variation, mean + std over the tuning seeds [N.m]")
    ax.set_ylabel("tracking: position RMSE after the transient [m]")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8)
    ax.set_title("Pareto fronts of the two laws (dotted: the matched smoothness levels)", fontsize=9)
    fig.tight_layout()
    p = out / "fronts.png"
    fig.savefig(p, dpi=200)
    plt.close(fig)
    return p
