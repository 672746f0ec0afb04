"""Validation of a tuned candidate against the baseline, and the equal-budget comparison.

Both run candidates on the held-out seeds (never used in tuning) of the base scenario at its
own stop time and of every validation scenario, and compare two candidates paired by seed:
for each metric the per-seed difference d_i = a_i - b_i, its mean and the 95 % confidence
interval mean +- t(0.975, n-1) * sd / sqrt(n) (Student's t; the seeds are independent noise
realisations, so the paired differences are independent). A pair whose run failed on either
side is left out and counted.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from . import adapter
from .outputs import seed_objective, write_atomic
from .spec import Spec
from .study import run_tasks

REPORT_METRICS = ("tracking_position_rmse_after_transient_m", "torque_total_variation",
                  "peaks.thrust", "peaks.tau_roll", "peaks.tau_pitch", "peaks.tau_yaw",
                  "peak_tilt_rad", "saturated_share")
BASE = "base"


def _label(path: Path) -> str:
    """Scenario label without a law suffix: every candidate runs with its own law."""
    from .adapter import LAWS
    for law in LAWS:
        if path.stem.endswith(f"_{law}"):
            return path.stem[: -len(law) - 1]
    return path.stem


def scenarios_of(spec: Spec) -> list[tuple[str, Path]]:
    return [(BASE, spec.scenario)] + [(_label(p), p) for p in spec.validation_scenarios]


def run_candidates(spec: Spec, candidates: dict, pool, out: Path) -> list[dict]:
    """candidates: label -> (spec of its law, tuned values or {} for the baseline).
    Returns one row per candidate, scenario and held-out seed."""
    tasks, keys = [], []
    for label, (sp, values) in candidates.items():
        for sname, path in scenarios_of(sp):
            for seed in sp.holdout_seeds:
                over = sp.overrides(values, seed, stop_time=False)
                tasks.append({"scenario": str(path), "overrides": over, "native": sp.native})
                keys.append((label, sname, seed, sp))
    results = run_tasks(pool, tasks, "val")
    rows = []
    for (label, sname, seed, sp), res in zip(keys, results):
        row = {"candidate": label, "scenario": sname, "seed": seed, "status": res["status"],
               "error": res.get("error", "")}
        for m in REPORT_METRICS:
            row[m] = res["metrics"].get(m)
        m_all = dict(res["metrics"])
        m_all["status"] = res["status"]
        for obj in sp.objectives:
            row[f"objective.{obj.name}"] = seed_objective(sp, m_all, obj)
        rows.append(row)
    return rows


def read_rows(path: Path) -> list[dict]:
    """The rows of a validation.csv or comparison.csv, typed as run_candidates makes them."""
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            rows.append({k: (v if k in ("candidate", "scenario", "status", "error") else
                             int(v) if k == "seed" else float(v) if v else None) for k, v in r.items()})
    return rows


def write_rows(rows: list[dict], path: Path) -> Path:
    cols = list(rows[0]) if rows else ["candidate", "scenario", "seed", "status"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return write_atomic(path, buf.getvalue())


def paired(rows: list[dict], a: str, b: str, scenario: str, metric: str) -> dict:
    """Paired difference a - b over the seeds where both runs are ok."""
    from scipy import stats
    by = {(r["candidate"], r["seed"]): r for r in rows if r["scenario"] == scenario}
    seeds = sorted({r["seed"] for r in rows if r["scenario"] == scenario})
    xa, xb, dropped = [], [], 0
    for s in seeds:
        ra, rb = by.get((a, s)), by.get((b, s))
        va = ra.get(metric) if ra and ra["status"] == "ok" else None
        vb = rb.get(metric) if rb and rb["status"] == "ok" else None
        if isinstance(va, float) and isinstance(vb, float):
            xa.append(va)
            xb.append(vb)
        else:
            dropped += 1
    n = len(xa)
    out = {"scenario": scenario, "metric": metric, "n": n, "dropped": dropped,
           "mean_a": None, "mean_b": None, "diff": None, "ci_low": None, "ci_high": None,
           "rel": None}
    if n == 0:
        return out
    d = [x - y for x, y in zip(xa, xb)]
    mean = sum(d) / n
    out.update(mean_a=sum(xa) / n, mean_b=sum(xb) / n, diff=mean)
    if n >= 2:
        sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1))
        h = stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)
        out.update(ci_low=mean - h, ci_high=mean + h)
    if out["mean_b"]:
        out["rel"] = mean / out["mean_b"]
    return out


def verdict(c: dict, a: str, b: str) -> str:
    if c["ci_low"] is None:
        return "n/a"
    if c["ci_high"] < 0:
        return f"{a} lower"
    if c["ci_low"] > 0:
        return f"{b} lower"
    return "no significant difference"


def _g(v, fmt=".4g") -> str:
    return "n/a" if v is None else format(v, fmt)


def table(rows, a, b, metrics_by_scenario) -> list[str]:
    lines = [f"| scenario | metric | n | mean {a} | mean {b} | {a} - {b} [95 % CI] | relative | verdict |",
             "|---|---|---|---|---|---|---|---|"]
    out = []
    for sname, metrics in metrics_by_scenario:
        for m in metrics:
            c = paired(rows, a, b, sname, m)
            out.append(c)
            if c["n"] == 0 and c["dropped"] == 0:
                continue
            rel = "n/a" if c["rel"] is None else f"{100 * c['rel']:+.1f} %"
            lines.append(f"| {sname} | {m} | {c['n']}" + (f" ({c['dropped']} dropped)" if c["dropped"] else "")
                         + f" | {_g(c['mean_a'])} | {_g(c['mean_b'])} | {_g(c['diff'], '+.3g')} "
                         f"[{_g(c['ci_low'], '+.3g')}, {_g(c['ci_high'], '+.3g')}] | {rel} | {verdict(c, a, b)} |")
    return lines


def failures(rows: list[dict]) -> list[str]:
    """Markdown lines: per candidate and scenario, the runs that failed and the first error
    (a failed run is a result: e.g. the candidate diverges there)."""
    by: dict = {}
    for r in rows:
        by.setdefault((r["candidate"], r["scenario"]), []).append(r)
    lines = []
    for (cand, sname), rs in by.items():
        bad = [r for r in rs if r["status"] != "ok"]
        if bad:
            lines.append(f"| {cand} | {sname} | {len(bad)} of {len(rs)} | {bad[0]['error'][:160]} |")
    if not lines:
        return ["No run failed.", ""]
    return ["Failed runs (left out of the paired comparisons below):", "",
            "| candidate | scenario | failed | first error |", "|---|---|---|---|"] + lines + [""]


def validate(spec: Spec, trial, pool, out: Path, rows: list[dict] | None = None
             ) -> tuple[list[Path], list[dict]]:
    """Best candidate vs the baseline (the base scenario's own values, for the default spec
    Table 2) on the held-out seeds: validation.csv and validation.md; returns (files, rows).
    ``rows`` (read back from validation.csv) writes the files again without running."""
    tuned = dict(trial.params)
    if rows is None:
        rows = run_candidates(spec, {"tuned": (spec, tuned), "baseline": (spec, {})}, pool, out)
    csv_path = write_rows(rows, out / "validation.csv")
    metrics = [(s, [f"objective.{o.name}" for o in spec.objectives] + list(REPORT_METRICS))
               for s, _ in scenarios_of(spec)]
    failed = sum(r["status"] != "ok" for r in rows)
    lines = [f"## Validation of the tuned {spec.law} candidate (trial {trial.number})", "",
             f"Held-out seeds {spec.holdout_seeds} (tuning used {spec.seeds}); each scenario at its own "
             f"stop time and the candidate's law; baseline = the base scenario's own values of the tuned parameters. "
             f"Paired by seed, 95 % Student-t confidence intervals of the mean difference; "
             f"negative = the tuned candidate is lower. Blocks: {adapter.blocks_label(spec.native)}. "
             f"{failed} of {len(rows)} runs failed.", "",
             "Tuned values: " + ", ".join(f"{n} = {v:.4g}" for n, v in tuned.items()), ""]
    from .prepare import describe
    lines += describe(spec) + ([""] if describe(spec) else [])
    lines += failures(rows)
    lines += table(rows, "tuned", "baseline", metrics)
    md = write_atomic(out / "validation.md", "\n".join(lines) + "\n")
    return [csv_path, md], rows


def compare(specs: dict, trials: dict, pool, out: Path, validated: dict | None = None
            ) -> tuple[list[Path], list[dict]]:
    """The equal-budget comparison: tuned bioinspired vs tuned conventional (and the two laws
    with the baseline gains, for reference) on the same held-out seeds. ``validated``: law ->
    the rows of its validation (the same runs: same seeds and scenarios), reused as they are.
    Returns (files, rows)."""
    from .prepare import describe
    laws = list(specs)
    a, b = laws
    rows = []
    for law in laws:
        if validated and validated.get(law):
            rows += [{**r, "candidate": f"{r['candidate']}_{law}"} for r in validated[law]]
        else:
            rows += run_candidates(specs[law], {f"tuned_{law}": (specs[law], dict(trials[law].params)),
                                                f"baseline_{law}": (specs[law], {})}, pool, out)
    csv_path = write_rows(rows, out / "comparison.csv")
    sp = specs[a]
    metrics = [(s, ["tracking_position_rmse_after_transient_m", "torque_total_variation"]
                if s == BASE else list(REPORT_METRICS)) for s, _ in scenarios_of(sp)]
    failed = sum(r["status"] != "ok" for r in rows)
    budget = (f"{sp.trials} candidates x {len(sp.seeds)} seeds (seeds {sp.seeds}) per law, sampler "
              f"{sp.sampler} (seed {sp.sampler_seed}), the same search space, objective and constraints")
    lines = ["## Equal-budget comparison of the two laws", "",
             f"Spec `{sp.path.name}`; base scenario `{sp.scenario.name}`; budget: {budget}. "
             f"Both laws tuned from the same starting point (the base scenario's gains). "
             f"Compared on held-out seeds {sp.holdout_seeds}, each scenario at its own stop time, "
             f"paired by seed, 95 % Student-t confidence intervals of the mean difference "
             f"(negative = {a} lower). Blocks: {adapter.blocks_label(sp.native)}. "
             f"{failed} of {len(rows)} runs failed.", ""]
    for law in laws:
        t = trials[law]
        lines.append(f"- tuned {law}: trial {t.number}, score "
                     + ", ".join(f"{s:.4g}" for s in t.user_attrs["scores"]) + "; "
                     + ", ".join(f"{n} = {v:.4g}" for n, v in t.params.items()))
    lines += [line for law in laws for line in describe(specs[law])]
    lines += [""] + failures(rows)
    lines += [f"### Tuned {a} vs tuned {b}", ""]
    lines += table(rows, f"tuned_{a}", f"tuned_{b}", metrics)
    lines += ["", f"### For reference: {a} vs {b} with the baseline gains", ""]
    lines += table(rows, f"baseline_{a}", f"baseline_{b}", metrics)
    lines += ["", "Metrics: tracking = position RMSE after the transient [m]; torque total variation "
              "= sum over tau_roll, tau_pitch, tau_yaw of the step-to-step changes [N.m]; peaks = max |input| "
              "[N, N.m] and max tilt [rad]. Each tuned candidate is the one with the best robust score "
              "on the tuning seeds; nothing here is selected on the held-out seeds."]
    md = write_atomic(out / "comparison.md", "\n".join(lines) + "\n")
    return [csv_path, md], rows

