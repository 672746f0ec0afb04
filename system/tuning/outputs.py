"""What a study writes into DIR: evaluations.csv, best.toml, convergence.png, pareto.png.

Every file is rewritten atomically (temporary file, then rename) from the study journal, so the
outputs of an interrupted or resumed study are always those of its told candidates.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Optional

from .spec import Spec, value_of


def write_atomic(path: Path, text: str) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def complete(study) -> list:
    from optuna.trial import TrialState
    return sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)


def feasible(study) -> list:
    return [t for t in complete(study) if t.user_attrs.get("feasible")]


def pareto_front(trials: list) -> list:
    """Feasible trials no other trial dominates (all objectives minimised)."""
    def dominates(a, b):
        sa, sb = a.user_attrs["scores"], b.user_attrs["scores"]
        return all(x <= y for x, y in zip(sa, sb)) and any(x < y for x, y in zip(sa, sb))
    return [t for t in trials if not any(dominates(o, t) for o in trials if o is not t)]


def best_trial(study, spec: Spec):
    """One objective: the lowest feasible score (ties: the earliest trial). Two objectives: the
    Pareto-front member nearest the utopia point after scaling each objective to [0, 1] over
    the front (a rule of our own: a balanced compromise; pareto.csv lists the whole front)."""
    ok = feasible(study)
    if not ok:
        return None
    if len(spec.objectives) == 1:
        return min(ok, key=lambda t: (t.user_attrs["scores"][0], t.number))
    front = pareto_front(ok)
    n = len(spec.objectives)
    lo = [min(t.user_attrs["scores"][i] for t in front) for i in range(n)]
    hi = [max(t.user_attrs["scores"][i] for t in front) for i in range(n)]

    def dist(t):
        return math.sqrt(sum(((t.user_attrs["scores"][i] - lo[i]) / (hi[i] - lo[i])) ** 2
                             if hi[i] > lo[i] else 0.0 for i in range(n)))
    return min(front, key=lambda t: (dist(t), t.number))


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def seed_objective(spec: Spec, row: dict, obj) -> Optional[float]:
    vals = [row.get(m) for m in obj.terms]
    if row.get("status") != "ok" or not all(isinstance(v, float) for v in vals):
        return None
    return sum(w * v for w, v in zip(obj.terms.values(), vals))


def write_evaluations(study, spec: Spec, out: Path) -> Path:
    """evaluations.csv: every candidate (told or interrupted), its parameters, scores,
    constraint status and per-seed metrics."""
    names = list(spec.space)
    obj_names = [o.name for o in spec.objectives]
    cols = ["trial", "state", "origin", "feasible", "constraint_status"] + names + \
        [f"score.{o}" for o in obj_names]
    per = []
    for s in spec.seeds:
        per += [f"seed{s}.status"] + [f"seed{s}.{o}" for o in obj_names] + \
            [f"seed{s}.{m}" for m in spec.metrics] + [f"seed{s}.error"]
    cols += per
    interrupted = set(study.user_attrs.get("interrupted", []))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        state = "interrupted" if t.number in interrupted else t.state.name.lower()
        if state in ("waiting", "running"):
            continue
        a = t.user_attrs
        row = {"trial": t.number, "state": state, "origin": a.get("origin", "sampler"),
               "feasible": a.get("feasible", ""),
               "constraint_status": ("ok" if a.get("feasible") else a.get("reason", "")) if "feasible" in a else ""}
        row.update({n: t.params.get(n) for n in names})
        for o, s in zip(obj_names, a.get("scores") or [None] * len(obj_names)):
            row[f"score.{o}"] = s
        for s, r in (a.get("per_seed") or {}).items():
            row[f"seed{s}.status"] = r.get("status")
            row[f"seed{s}.error"] = r.get("error")
            for m in spec.metrics:
                row[f"seed{s}.{m}"] = r.get(m)
            for obj in spec.objectives:
                row[f"seed{s}.{obj.name}"] = seed_objective(spec, r, obj)
        w.writerow({k: _cell(v) for k, v in row.items()})
    return write_atomic(out / "evaluations.csv", buf.getvalue())


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    raise TypeError(f"cannot write {v!r} to TOML")


def write_best(spec: Spec, trial, out: Path, name: str = "best.toml") -> Path:
    """A scenario overlay run.py accepts as is: extends the base scenario, sets the fixed
    overrides of the spec and the tuned values."""
    dotted = dict(spec.fixed)
    dotted.update(value_of(dict(trial.params), spec))
    tables: dict = {}
    for k, v in dotted.items():
        parts = k.split(".")
        tables.setdefault(".".join(parts[:-1]), {})[parts[-1]] = v
    scores = ", ".join(f"{o.name} {s:.6g}" for o, s in zip(spec.objectives, trial.user_attrs["scores"]))
    rel = os.path.relpath(spec.scenario, Path(out).resolve())
    lines = [f"description = {json.dumps(f'Tuned by system/tune.py from {spec.path.name}: trial {trial.number} of {spec.law}, {scores} (robust score over seeds {spec.seeds})')}",
             f"extends = {json.dumps(Path(rel).as_posix())}"]
    if spec.stop_time is not None:   # the spec's runs were this long: the best candidate's too
        lines.append(f"stop_time = {_toml_value(float(spec.stop_time))}")
    lines.append("")
    for table in sorted(tables):
        lines.append(f"[{table}]")
        for k, v in tables[table].items():
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
    return write_atomic(out / name, "\n".join(lines))


def write_pareto_csv(study, spec: Spec, out: Path) -> Path:
    front = sorted(pareto_front(feasible(study)), key=lambda t: t.user_attrs["scores"][0])
    names = list(spec.space)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["trial"] + [f"score.{o.name}" for o in spec.objectives] + names)
    for t in front:
        w.writerow([t.number] + [repr(s) for s in t.user_attrs["scores"]] + [repr(t.params[n]) for n in names])
    return write_atomic(out / "pareto.csv", buf.getvalue())


def figures(study, spec: Spec, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    trials = complete(study)
    written = []
    n_obj = len(spec.objectives)
    fig, axes = plt.subplots(1, n_obj, figsize=(6.5 * n_obj, 4.2), squeeze=False)
    for i, (ax, obj) in enumerate(zip(axes[0], spec.objectives)):
        xs, ys, best, bx, by_ = [], [], math.inf, [], []
        bad = []
        for k, t in enumerate(trials, start=1):
            s = (t.user_attrs.get("scores") or [None] * n_obj)[i]
            if t.user_attrs.get("feasible") and s is not None:
                xs.append(k)
                ys.append(s)
                best = min(best, s)
            else:
                bad.append(k)
            if math.isfinite(best):
                bx.append(k)
                by_.append(best)
        ax.plot(xs, ys, ".", color="tab:blue", alpha=0.6, label="feasible candidate")
        ax.step(bx, by_, where="post", color="tab:red", label="best so far")
        base = [k for k, t in enumerate(trials, start=1) if t.user_attrs.get("origin") == "baseline"]
        for k in base:
            t = trials[k - 1]
            s = (t.user_attrs.get("scores") or [None] * n_obj)[i]
            if s is not None:
                ax.plot([k], [s], "s", color="tab:green", label="baseline (base scenario's values)")
        if bad:
            ax.plot(bad, [max(ys) if ys else 1.0] * len(bad), "x", color="gray",
                    label="infeasible (drawn at the top)")
        if ys and min(ys) > 0 and max(ys) / min(ys) > 20:
            ax.set_yscale("log")
        ax.set_xlabel("evaluation (candidate, in ask order)")
        ax.set_ylabel(f"{obj.name}: mean + {spec.robust_c:g} std over {len(spec.seeds)} seeds")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{spec.name} ({spec.law}, {spec.sampler}): convergence", fontsize=11)
    fig.tight_layout()
    p = out / "convergence.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    if n_obj == 2:
        ok = feasible(study)
        front = sorted(pareto_front(ok), key=lambda t: t.user_attrs["scores"][0])
        fig, ax = plt.subplots(figsize=(6.5, 5))
        ax.plot([t.user_attrs["scores"][0] for t in ok], [t.user_attrs["scores"][1] for t in ok],
                ".", color="tab:blue", alpha=0.5, label="feasible candidate")
        ax.plot([t.user_attrs["scores"][0] for t in front], [t.user_attrs["scores"][1] for t in front],
                "o-", color="tab:red", label="Pareto front")
        for t in ok:
            if t.user_attrs.get("origin") == "baseline":
                ax.plot(*t.user_attrs["scores"], "s", color="tab:green", ms=8, label="baseline")
        b = best_trial(study, spec)
        if b is not None:
            ax.plot(*b.user_attrs["scores"], "*", color="k", ms=12, label=f"best.toml (trial {b.number})")
        for i, axis in enumerate((ax.xaxis, ax.yaxis)):
            vals = [t.user_attrs["scores"][i] for t in ok]
            if vals and min(vals) > 0 and max(vals) / min(vals) > 20:
                (ax.set_xscale if i == 0 else ax.set_yscale)("log")
        ax.set_xlabel(f"{spec.objectives[0].name}: mean + {spec.robust_c:g} std over {len(spec.seeds)} seeds")
        ax.set_ylabel(f"{spec.objectives[1].name}: mean + {spec.robust_c:g} std over {len(spec.seeds)} seeds")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{spec.name} ({spec.law}): Pareto front", fontsize=11)
        fig.tight_layout()
        p = out / "pareto.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written


def write_all(study, spec: Spec, out: Path) -> list[Path]:
    """evaluations.csv always; best.toml, figures (pareto.csv) once a candidate is feasible."""
    written = [write_evaluations(study, spec, out)]
    best = best_trial(study, spec)
    if best is not None:
        written.append(write_best(spec, best, out))
        if len(spec.objectives) == 2:
            written.append(write_pareto_csv(study, spec, out))
    if complete(study):
        written += figures(study, spec, out)
    return written
